//! The software splat renderer on real QSplat files: a bunny three radii away covers a
//! plausible share of the screen with shaded (not flat) pixels, a colour model is drawn in
//! its decoded colours, and a view of nothing stays black. Set `CAS_BENCH_PPM_DIR` to also write the
//! images as PPM files there.

use std::path::{Path, PathBuf};

use cas_bench::qsplat::splat::{SplatImage, SplatShape, render_view};
use cas_bench::qsplat::stream::{DEFAULT_THRESHOLD_PX, framing_camera};
use cas_bench::qsplat::{QsModel, QsStream};
use cas_protocol::view::ViewGeometry;
use glam::Vec3;

const VIEWPORT_PX: [u32; 2] = [1024, 1024];

fn model(name: &str) -> Option<QsModel> {
    let dir: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/peers/qsplat");
    if !dir.is_dir() {
        eprintln!(
            "note: {} is missing; QSplat splat tests skipped",
            dir.display()
        );
        return None;
    }
    Some(QsModel::open(dir.join(format!("{name}.qs"))).unwrap_or_else(|e| panic!("{name}: {e}")))
}

fn view(m: &QsModel, d: f32) -> ViewGeometry {
    let (center, radius) = m.frame();
    ViewGeometry::new(&framing_camera(center, radius, d, Vec3::Z), VIEWPORT_PX)
}

fn maybe_write(image: &SplatImage, name: &str) {
    let Some(dir) = std::env::var_os("CAS_BENCH_PPM_DIR") else {
        return;
    };
    let mut ppm = format!("P6\n{} {}\n255\n", image.width_px, image.height_px).into_bytes();
    ppm.extend(image.pixels.iter().flat_map(|p| [p[0], p[1], p[2]]));
    let path = Path::new(&dir).join(format!("{name}.ppm"));
    std::fs::write(&path, ppm).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

#[test]
fn bunny_at_three_radii() {
    let Some(m) = model("bunny") else { return };
    for shape in [SplatShape::Square, SplatShape::Disc] {
        let mut stream = QsStream::new(&m);
        let (update, image) = render_view(&mut stream, &view(&m, 3.0), DEFAULT_THRESHOLD_PX, shape);
        maybe_write(&image, &format!("bunny_d3_{shape:?}"));
        let coverage = image.coverage();
        let lit: Vec<u8> = image
            .pixels
            .iter()
            .zip(&image.depth)
            .filter(|(_, d)| d.is_finite())
            .map(|(p, _)| p[0])
            .collect();
        let mut levels = lit.clone();
        levels.sort_unstable();
        levels.dedup();
        let mean = lit.iter().map(|&v| f64::from(v)).sum::<f64>() / lit.len().max(1) as f64;
        eprintln!(
            "bunny d=3 {shape:?}: {} splats, {:.1} % of pixels, {} grey levels, mean {mean:.0}",
            update.cut_nodes,
            100.0 * coverage,
            levels.len()
        );
        assert_eq!(image.pixels.len(), 1024 * 1024);
        // The bunny spans about a third of the view's width at three radii.
        assert!((0.08..0.5).contains(&coverage), "{coverage}");
        // Headlight Lambert: bright where the surface faces the eye, darker at the rims.
        assert!(levels.len() > 50, "{} levels", levels.len());
        assert!(mean > 90.0 && mean < 204.0, "mean {mean}");
        // Background stays black and opaque.
        assert_eq!(image.pixels[0], [0, 0, 0, 255]);
        // Holes are rare inside the silhouette: most covered pixels have covered neighbours.
        let w = 1024;
        let interior = (1..1023)
            .flat_map(|y| (1..1023).map(move |x| (x, y)))
            .filter(|&(x, y)| image.depth[y * w + x].is_finite())
            .filter(|&(x, y)| {
                [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)]
                    .iter()
                    .all(|&(a, b)| image.depth[b * w + a].is_finite())
            })
            .count();
        assert!(interior as f64 > 0.8 * image.covered_px() as f64);
    }
}

#[test]
fn colour_survives_and_an_empty_view_is_black() {
    let Some(m) = model("laurana") else { return };
    let mut stream = QsStream::new(&m);
    let (_, image) = render_view(
        &mut stream,
        &view(&m, 3.0),
        DEFAULT_THRESHOLD_PX,
        SplatShape::Square,
    );
    maybe_write(&image, "laurana_d3");
    // Every node colour is a 565 grey of at most (156, 154, 156) (see qsplat_read.rs), so lit
    // pixels keep red = blue, green a few levels off, and never pass 156, where the default
    // albedo would give r = g = b up to 204.
    let covered: Vec<[u8; 4]> = image
        .pixels
        .iter()
        .zip(&image.depth)
        .filter(|(_, d)| d.is_finite())
        .map(|(p, _)| *p)
        .collect();
    assert!(
        covered
            .iter()
            .all(|p| p[0] == p[2] && p[0].abs_diff(p[1]) <= 6 && p[0] <= 156)
    );
    assert!(covered.iter().any(|p| p[0] > 140));
    let tinted = covered.iter().filter(|p| p[1] != p[0]).count();
    assert!(tinted * 2 > covered.len(), "{tinted} of {}", covered.len());
    // Looking away: nothing drawn.
    let (center, radius) = m.frame();
    let mut camera = framing_camera(center, radius, 3.0, Vec3::Z);
    camera.target = (center + Vec3::Z * 10.0 * radius).to_array();
    let (update, image) = render_view(
        &mut stream,
        &ViewGeometry::new(&camera, VIEWPORT_PX),
        DEFAULT_THRESHOLD_PX,
        SplatShape::Disc,
    );
    assert_eq!(update.cut_nodes, 0);
    assert_eq!(image.covered_px(), 0);
    assert!(image.pixels.iter().all(|&p| p == [0, 0, 0, 255]));
}
