//! The report's plots: bytes to converge against eye distance, log–log, one line per system.

use std::path::Path;

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::sweep::SweepRow;

const WIDTH_PX: u32 = 900;
const HEIGHT_PX: u32 = 560;

/// Makes the bundled sans-serif face (egui's Ubuntu Light) the plots' font, once.
fn fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The only failure is a font that does not parse, which the bundled one does.
        let _ = register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// A tick label without trailing zeros.
fn tick(v: f64) -> String {
    if v >= 10.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

/// Line colours of the comparison plots: ours, then the peer.
const COLORS: [RGBColor; 3] = [
    RGBColor(200, 40, 40),
    RGBColor(40, 80, 200),
    RGBColor(60, 160, 60),
];

type Chart<'a, X, Y> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>;

/// A white canvas of the plots' size at `path`.
fn canvas(path: &Path) -> anyhow::Result<DrawingArea<BitMapBackend<'_>, Shift>> {
    let root = BitMapBackend::new(path, (WIDTH_PX, HEIGHT_PX)).into_drawing_area();
    root.fill(&WHITE).context("plot background")?;
    Ok(root)
}

/// The plots' caption and margins on `root`.
fn chart_builder<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(42)
        .y_label_area_size(64);
    builder
}

/// One system's line with its legend entry, and a dot at each point when `dots`.
fn draw_line<X, Y>(
    chart: &mut Chart<'_, X, Y>,
    label: &str,
    color: RGBColor,
    points: &[(f64, f64)],
    dots: bool,
) -> anyhow::Result<()>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart
        .draw_series(LineSeries::new(
            points.iter().copied(),
            color.stroke_width(2),
        ))
        .context("plot line")?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    if dots {
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .context("plot points")?;
    }
    Ok(())
}

/// The legend at `position`, then the PNG written.
fn finish<X, Y>(
    chart: &mut Chart<'_, X, Y>,
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    position: SeriesLabelPosition,
    path: &Path,
) -> anyhow::Result<()>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .context("plot legend")?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))
}

/// One line of a plot: its label, colour and (distance, bytes) points.
struct Series {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

fn series(rows: &[SweepRow], peer: &str) -> Vec<Series> {
    let kb = |b: u64| b as f64 / 1000.0;
    let mut out = vec![
        Series {
            label: "ours (statistical points, packed)".into(),
            color: COLORS[0],
            points: rows
                .iter()
                .map(|r| (f64::from(r.distance_radii), kb(r.ours_scratch_packed)))
                .collect(),
        },
        Series {
            label: "ours, plain Updates".into(),
            color: RGBColor(240, 150, 120),
            points: rows
                .iter()
                .map(|r| (f64::from(r.distance_radii), kb(r.ours_scratch_plain)))
                .collect(),
        },
    ];
    let peer_points: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| {
            r.qsplat_scratch
                .or(r.copc_scratch)
                .map(|b| (f64::from(r.distance_radii), kb(b)))
        })
        .collect();
    if !peer_points.is_empty() {
        out.push(Series {
            label: peer.into(),
            color: COLORS[1],
            points: peer_points,
        });
    }
    out
}

/// (x_lo, x_hi, y_lo, y_hi) over every point of `lines`.
fn extent<'a>(points: impl Iterator<Item = &'a (f64, f64)>) -> (f64, f64, f64, f64) {
    let mut e = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in points {
        e = (e.0.min(x), e.1.max(x), e.2.min(y), e.3.max(y));
    }
    e
}

/// Writes `path` (PNG): KB to converge from scratch against distance.
pub fn bytes_plot(path: &Path, title: &str, rows: &[SweepRow], peer: &str) -> anyhow::Result<()> {
    fonts();
    let lines = series(rows, peer);
    let (x_lo, x_hi, y_lo, y_hi) = extent(lines.iter().flat_map(|s| s.points.iter()));
    anyhow::ensure!(x_lo < x_hi && y_lo > 0.0, "nothing to plot for {title}");
    let root = canvas(path)?;
    let mut chart = chart_builder(&root, title)
        .build_cartesian_2d(
            (x_lo * 0.9..x_hi * 1.1).log_scale(),
            (y_lo * 0.7..y_hi * 1.4).log_scale(),
        )
        .context("plot axes")?;
    chart
        .configure_mesh()
        .x_desc("eye distance (bounding radii)")
        .y_desc("KB to converge, from scratch")
        .label_style(("sans-serif", 15))
        .light_line_style(WHITE)
        .bold_line_style(BLACK.mix(0.12))
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .context("plot grid")?;
    for s in &lines {
        draw_line(&mut chart, &s.label, s.color, &s.points, true)?;
    }
    finish(&mut chart, &root, SeriesLabelPosition::UpperRight, path)
}

/// Writes `path` (PNG): image PSNR against KB, one line per system (`(label, points)`).
pub fn psnr_plot(
    path: &Path,
    title: &str,
    lines: &[(&str, Vec<(f64, f64)>)],
) -> anyhow::Result<()> {
    fonts();
    let (x_lo, x_hi, y_lo, y_hi) = extent(lines.iter().flat_map(|(_, p)| p.iter()));
    anyhow::ensure!(
        x_lo < x_hi && x_lo > 0.0 && y_lo.is_finite() && y_hi.is_finite(),
        "nothing to plot for {title}"
    );
    let root = canvas(path)?;
    let mut chart = chart_builder(&root, title)
        .build_cartesian_2d(
            (x_lo * 0.8..x_hi * 1.25).log_scale(),
            (y_lo - 1.0)..(y_hi + 1.0),
        )
        .context("plot axes")?;
    chart
        .configure_mesh()
        .x_desc("KB to converge, from scratch")
        .y_desc("image PSNR against the mesh (dB)")
        .label_style(("sans-serif", 15))
        .light_line_style(WHITE)
        .bold_line_style(BLACK.mix(0.12))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .context("plot grid")?;
    for (i, (label, points)) in lines.iter().enumerate() {
        let mut sorted = points.clone();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        draw_line(&mut chart, label, COLORS[i % COLORS.len()], &sorted, true)?;
    }
    finish(&mut chart, &root, SeriesLabelPosition::LowerRight, path)
}

/// Writes `path` (PNG): cumulative KB against frame along a camera path, one line per system
/// (`(label, KB per frame)`).
pub fn path_plot(path: &Path, title: &str, lines: &[(&str, Vec<f64>)]) -> anyhow::Result<()> {
    fonts();
    let cumulative: Vec<Vec<(f64, f64)>> = lines
        .iter()
        .map(|(_, kb)| {
            kb.iter()
                .scan(0.0, |sum, k| {
                    *sum += k;
                    Some(*sum)
                })
                .enumerate()
                .map(|(i, s)| (i as f64, s))
                .collect()
        })
        .collect();
    let (_, x_hi, _, y_hi) = extent(cumulative.iter().flat_map(|c| c.iter()));
    anyhow::ensure!(x_hi > 0.0 && y_hi > 0.0, "nothing to plot for {title}");
    let root = canvas(path)?;
    let mut chart = chart_builder(&root, title)
        .build_cartesian_2d(0.0..x_hi, 0.0..y_hi * 1.1)
        .context("plot axes")?;
    chart
        .configure_mesh()
        .x_desc("frame")
        .y_desc("KB streamed so far")
        .label_style(("sans-serif", 15))
        .light_line_style(WHITE)
        .bold_line_style(BLACK.mix(0.12))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .context("plot grid")?;
    for (i, ((label, _), points)) in lines.iter().zip(&cumulative).enumerate() {
        draw_line(&mut chart, label, COLORS[i % COLORS.len()], points, false)?;
    }
    finish(&mut chart, &root, SeriesLabelPosition::LowerRight, path)
}
