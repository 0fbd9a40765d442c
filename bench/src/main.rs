//! `cas-bench`: measurement commands (the bandwidth comparison against real peers).

use clap::{Parser, Subcommand};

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
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Sweep(args) => {
            let rows = run_sweep(&args)?;
            print_table(&rows, &mut std::io::stdout().lock())?;
            if let Some(path) = &args.csv {
                let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
                write_csv(&rows, &mut file)?;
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
