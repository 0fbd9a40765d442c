//! `cas-bench`: measurement commands (the bandwidth comparison against real peers).

use std::io::Write;

use clap::{Parser, Subcommand};

use cas_bench::curve::{CurveArgs, bytes_ratio_at_equal_psnr, psnr_gain_at_equal_bytes, run_curve};
use cas_bench::link::{LinksArgs, run_links};
use cas_bench::path::{PathArgs, run_path};
use cas_bench::points::{ExportArgs, PointsArgs, run_export, run_points};
use cas_bench::report::{ReportArgs, run_report};
use cas_bench::sweep::{SweepArgs, print_table, run_sweep, write_csv};

#[derive(Parser, Debug)]
#[command(
    name = "cas-bench",
    about = "Measure streaming bytes against real peers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Bytes to converge per eye distance: ours (plain and packed) against QSplat and COPC.
    Sweep(SweepArgs),
    /// The bandwidth report: sweeps of every model against its real peer, as CSV, PNG plots
    /// and report.md.
    Report(ReportArgs),
    /// Bytes against image PSNR at one distance, ours and a peer (QSplat or COPC) each over its threshold.
    Curve(CurveArgs),
    /// A decoded point set (e.g. Draco's) against its input, as JSON: the measures of
    /// `cas-server eval`.
    Points(PointsArgs),
    /// Bytes per frame along a camera path (orbit, approach, fly-through): ours against the
    /// real peers, each keeping what it fetched.
    Path(PathArgs),
    /// Time to the first image and to convergence over 2, 10 and 50 Mbit/s links with 20
    /// and 100 ms round trips (a model from each system's bytes and request rounds), as CSV.
    Links(LinksArgs),
    /// Write an input's points as the importer reads them (binary PLY, local frame), for a
    /// peer encoder.
    ExportPoints(ExportArgs),
    Load(cas_bench::load::LoadArgs),
    /// The hostile-input campaign against a local server while a legitimate client orbits:
    /// inputs tried, how many the server handled as it must, the client's latency per case.
    Attack(cas_bench::attack::AttackArgs),
    /// Statistical-point shadows against the mesh ray cast with exact shadow rays, per pixel.
    Shadows(cas_bench::shadow::ShadowArgs),
    /// A large input for the out-of-core build: a real scan written many times side by side.
    TileScan(cas_bench::tile_scan::TileScanArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Load(args) => {
            tracing_subscriber::fmt()
                .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
                .with_writer(std::io::stderr)
                .init();
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .build()?;
            runtime.block_on(cas_bench::load::run(args))
        }
        Command::Attack(args) => {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .build()?;
            let report = runtime.block_on(cas_bench::attack::run(&args))?;
            print!("{}", cas_bench::attack::markdown(&report));
            if report.crashes > 0 || report.legit_failures > 0 {
                anyhow::bail!(
                    "{} crashes, {} failed legitimate updates",
                    report.crashes,
                    report.legit_failures
                );
            }
            Ok(())
        }
        Command::Sweep(args) => {
            let rows = run_sweep(&args)?;
            print_table(&rows, &mut std::io::stdout().lock())?;
            if let Some(path) = &args.csv {
                let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
                write_csv(&rows, &mut file)?;
            }
            Ok(())
        }
        Command::Links(args) => {
            let rows = run_links(&args)?;
            cas_bench::link::write_csv(&rows, &mut std::io::stdout().lock())?;
            Ok(())
        }
        Command::Path(args) => {
            let rows = run_path(&args)?;
            let mut out = std::io::stdout().lock();
            cas_bench::path::write_csv(&rows, &mut out)?;
            if let Some(path) = &args.csv {
                let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
                cas_bench::path::write_csv(&rows, &mut file)?;
            }
            Ok(())
        }
        Command::ExportPoints(args) => {
            let n = run_export(&args)?;
            eprintln!("wrote {} ({n} points)", args.out.display());
            Ok(())
        }
        Command::Points(args) => {
            let report = run_points(&args)?;
            println!("{}", serde_json::to_string(&report)?);
            Ok(())
        }
        Command::Curve(args) => {
            let points = run_curve(&args)?;
            let mut out = std::io::stdout().lock();
            cas_bench::curve::write_csv(&points, &mut out)?;
            let ratios = bytes_ratio_at_equal_psnr(&points);
            for ((bytes, gain), (_, ratio)) in
                psnr_gain_at_equal_bytes(&points).into_iter().zip(ratios)
            {
                let gain = gain.map_or("outside our traced range".into(), |g| {
                    format!("ours {g:+.2} dB")
                });
                writeln!(
                    out,
                    "at the peer's {bytes} B: {gain}; ours' bytes for its PSNR / its bytes: {ratio}"
                )?;
            }
            if let Some(path) = &args.csv {
                let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
                cas_bench::curve::write_csv(&points, &mut file)?;
            }
            Ok(())
        }
        Command::TileScan(args) => {
            print!("{}", cas_bench::tile_scan::run_tile_scan(&args)?);
            Ok(())
        }
        Command::Shadows(args) => {
            let c = cas_bench::shadow::run_shadows(&args)?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&c)?);
            } else {
                println!(
                    "{}: {}x{}, {} covered px, {} leaves; shadowed: truth {:.1} %, ours {:.1} %; hard agreement {:.2} % (one value per leaf at best {:.2} %; unquantized {}); {:.2} s{}",
                    c.model,
                    c.size[0],
                    c.size[1],
                    c.covered_px,
                    c.queries,
                    100.0 * c.truth_shadowed,
                    100.0 * c.ours_shadowed,
                    100.0 * c.hard_agreement,
                    100.0 * c.hard_agreement_leaf_bound,
                    c.hard_agreement_unquantized
                        .map_or("n/a".into(), |a| format!("{:.2} %", 100.0 * a)),
                    c.hard_seconds,
                    c.soft_mean_abs_difference.map_or(String::new(), |d| format!(
                        "; soft mean |difference| {d:.4} (one value per leaf at best {:.4}; {:.2} s)",
                        c.soft_leaf_bound.unwrap_or(0.0),
                        c.soft_seconds.unwrap_or(0.0)
                    )),
                );
            }
            Ok(())
        }
        Command::Report(args) => {
            let report = run_report(&args)?;
            println!("wrote {}", report.display());
            Ok(())
        }
    }
}
