//! The lion-takanawa scan (COPC LAZ, 342k coloured points) streamed until converged and
//! rendered offscreen on the GPU: silhouette against the input points splatted with the same
//! camera, and colours close to the input's (unlit render vs the input colours, compared as
//! block means so the Gaussian colour noise of single points averages out).

mod render_common;

use cas_client::render::orbit::UpAxis;
use cas_client::render::{RenderSettings, RenderedImage, Shading};
use render_common::*;

/// Mean colour of each `block`×`block` tile covered in both images, and the mean absolute
/// difference over tiles (0..1 per channel).
fn block_color_difference(a: &RenderedImage, b: &RenderedImage, block: u32) -> (f64, usize) {
    let (ma, mb) = (a.silhouette(), b.silhouette());
    let (mut sum, mut tiles) = (0.0, 0usize);
    for by in (0..a.height).step_by(block as usize) {
        for bx in (0..a.width).step_by(block as usize) {
            let mut acc = [[0.0f64; 3]; 2];
            let mut n = 0usize;
            for y in by..(by + block).min(a.height) {
                for x in bx..(bx + block).min(a.width) {
                    let i = (y * a.width + x) as usize;
                    if ma[i] && mb[i] {
                        let (pa, pb) = (a.pixel(x, y), b.pixel(x, y));
                        for c in 0..3 {
                            acc[0][c] += f64::from(pa[c]) / 255.0;
                            acc[1][c] += f64::from(pb[c]) / 255.0;
                        }
                        n += 1;
                    }
                }
            }
            if n * 2 >= (block * block) as usize {
                sum += (0..3)
                    .map(|c| (acc[0][c] - acc[1][c]).abs() / n as f64)
                    .sum::<f64>()
                    / 3.0;
                tiles += 1;
            }
        }
    }
    (if tiles > 0 { sum / tiles as f64 } else { 1.0 }, tiles)
}

#[test]
fn lion_silhouette_and_colours_match_the_input() {
    let Some(source) = shared_data("lidar/lion-takanawa.copc.laz") else {
        return;
    };
    let server = RenderServer::start("lion", &source);
    let size = [256, 256];
    let (client, camera) = converged_client(&server, "lion", None, size, UpAxis::Z);
    let reference = reference_render(&source, &camera, size, 1.8);
    keep(&reference, "lion-reference.png");
    let unlit = RenderSettings {
        shading: Shading {
            lit: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let Some((gpu, stats)) = gpu_render(&client, &camera, size, &unlit) else {
        return;
    };
    keep(&gpu, "lion-gpu-unlit.png");
    let iou = gpu.silhouette_iou(&reference).expect("size");
    let (color_diff, tiles) = block_color_difference(&gpu, &reference, 8);
    let (mg, mr) = (
        gpu.mean_rgb(&gpu.silhouette()),
        reference.mean_rgb(&reference.silhouette()),
    );
    println!(
        "{stats:?}\nIoU {iou:.3}; block colour difference {color_diff:.4} over {tiles} tiles; mean {mg:?} vs {mr:?}"
    );
    assert!(iou >= 0.9, "silhouette IoU {iou}");
    assert!(tiles > 50, "only {tiles} comparable tiles");
    assert!(color_diff < 0.06, "block colour difference {color_diff}");
}
