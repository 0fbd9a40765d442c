//! `cas-bench tile-scan`: a large real-scan input for the out-of-core build's benchmark. The
//! input (e.g. autzen-full) is written COPIES times side by side on a grid (each copy moved by
//! the input's x-y extent plus a gap), with every point's attributes and colours kept, as one
//! LAS or LAZ file. Each copy is the input scan exactly; only the offsets are made up.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

/// Arguments of `cas-bench tile-scan`.
#[derive(Args, Debug)]
pub struct TileScanArgs {
    /// A LAS, LAZ or COPC scan.
    pub input: PathBuf,
    /// How many copies to write.
    #[arg(long, default_value_t = 20)]
    pub copies: u32,
    /// Output (.laz compresses, .las does not).
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Writes the tiled scan; returns what it wrote, to print.
pub fn run_tile_scan(args: &TileScanArgs) -> anyhow::Result<String> {
    anyhow::ensure!(args.copies >= 1, "--copies must be at least 1");
    let reader = las::Reader::from_path(&args.input)
        .with_context(|| format!("opening {}", args.input.display()))?;
    let header = reader.header().clone();
    drop(reader);
    let bounds = header.bounds();
    let gap = 0.02;
    let step = [
        (bounds.max.x - bounds.min.x) * (1.0 + gap),
        (bounds.max.y - bounds.min.y) * (1.0 + gap),
    ];
    let columns = (f64::from(args.copies).sqrt().ceil() as u32).max(1);
    let mut builder = las::Builder::from(header.clone());
    // Shifted copies must stay inside the integer coordinate range: centre the offsets on
    // the grid.
    let rows = args.copies.div_ceil(columns);
    builder.transforms.x.offset += step[0] * f64::from(columns - 1) / 2.0;
    builder.transforms.y.offset += step[1] * f64::from(rows - 1) / 2.0;
    let out_header = builder.into_header().context("output header")?;
    let mut writer = las::Writer::from_path(&args.output, out_header)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let mut written = 0u64;
    for copy in 0..args.copies {
        let (dx, dy) = (
            step[0] * f64::from(copy % columns),
            step[1] * f64::from(copy / columns),
        );
        let mut reader = las::Reader::from_path(&args.input)?;
        loop {
            let batch = reader
                .read_points(1 << 20)
                .with_context(|| format!("reading {}", args.input.display()))?;
            if batch.is_empty() {
                break;
            }
            for point in batch.points() {
                let mut point = point?;
                point.x += dx;
                point.y += dy;
                writer.write_point(point)?;
                written += 1;
            }
        }
    }
    writer.close()?;
    Ok(format!(
        "wrote {} ({} points: {} copies of {} on a {columns}-column grid)\n",
        args.output.display(),
        written,
        args.copies,
        args.input.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copies_keep_every_point_side_by_side() {
        let input = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/lidar/autzen-trim.laz");
        if !input.exists() {
            println!("{} not found; skipping", input.display());
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let output = dir.path().join("x3.laz");
        let args = TileScanArgs {
            input: input.clone(),
            copies: 3,
            output: output.clone(),
        };
        run_tile_scan(&args).unwrap();
        let source = las::Reader::from_path(&input).unwrap();
        let copy = las::Reader::from_path(&output).unwrap();
        let (a, b) = (source.header(), copy.header());
        assert_eq!(b.number_of_points(), 3 * a.number_of_points());
        assert!(b.point_format().has_color);
        let width = a.bounds().max.x - a.bounds().min.x;
        let grown = b.bounds().max.x - b.bounds().min.x;
        // Two columns of copies (3 copies: a 2-column grid), a 2 % gap between them.
        assert!(
            (grown - width * 2.02).abs() < 0.01 * width,
            "{grown} vs {width}"
        );
        assert!((b.bounds().min.z - a.bounds().min.z).abs() < 0.01);
    }
}
