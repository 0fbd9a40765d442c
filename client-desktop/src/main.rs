//! `cas-desktop`: native front end of the context-aware-sample viewer and its headless tools.
//! `probe` flies a camera path against a server and reports bytes and latency per frame
//! (`cas-bench load` runs many at once).

mod local;
mod probe;
mod render_cmd;
mod render_dp;
mod view_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "cas-desktop",
    version,
    about = "Viewer and headless tools for streamed context-aware samples"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    access: cas_client::cli::AccessArgs,
}

#[derive(Subcommand, Debug)]
enum Command {
    Probe(probe::ProbeArgs),
    /// Render a model offscreen once its cut has converged, and write a PNG.
    Render(render_cmd::RenderArgs),
    /// Open the viewer window.
    View(view_cmd::ViewArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    if let Err(e) = cli.access.apply() {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result = runtime.block_on(async {
        match cli.command {
            Command::Probe(args) => probe::run(args).await,
            Command::Render(args) => render_cmd::main(&args),
            Command::View(args) => view_cmd::main(&args),
        }
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
