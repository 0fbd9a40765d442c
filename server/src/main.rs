//! The `cas-server` binary: parses the command line, sets up logging on stderr and runs one
//! subcommand from [`cas_server::cli`], adding context to its errors.

use std::io::{IsTerminal, Write};

use anyhow::Context;
use cas_server::cli::build::{BuildArgs, run_build};
use cas_server::cli::eval::EvalArgs;
use cas_server::cli::inspect::InspectArgs;
use cas_server::cli::progress::Bars;
use clap::{Parser, Subcommand};
use tracing_subscriber::EnvFilter;

/// Context-aware samples: build statistical or differential point archives from scans, meshes
/// and patches, inspect, evaluate and serve them.
#[derive(Parser, Debug)]
#[command(name = "cas-server", version, about)]
struct Cli {
    /// More log output on stderr (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Only warnings and errors on stderr.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Build a .cas archive from input scans or meshes.
    Build(BuildArgs),
    /// Describe an archive: counts, balance (APR, σAPR), sizes.
    Inspect(InspectArgs),
    /// Measure an archive against its input (PSNR at a cut, bits per vertex).
    Eval(EvalArgs),
    /// Hierarchical hard and soft shadows of an archive from a light (Table 7.1's figures).
    Shadows(cas_server::cli::shadows::ShadowsArgs),
    /// Stream archives to TCP/WebSocket clients and serve the web client over HTTP.
    Serve(Box<cas_server::serve::ServeArgs>),
    /// Mint an access token for a server started with --token-key.
    Token(cas_server::cli::token::TokenArgs),
}

fn init_logging(cli: &Cli) {
    let default = match (cli.quiet, cli.verbose) {
        (true, _) => "warn",
        (false, 0) => "info",
        (false, 1) => "debug",
        (false, _) => "trace",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
}

fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("writing to stdout")
}

/// glibc raises its mmap threshold to the size of each large block freed, after which blocks
/// of that size come from the heap arenas and stay there once freed: every session's first
/// Update on a large model (tens of MB of ops and frame, freed right after sending) then stays
/// in the server's RSS. A fixed threshold keeps blocks of 1 MiB and more mmapped, so they go
/// back to the system when freed (10 autzen-full clients: 482 → 246 MiB). Serving only; the
/// builder keeps glibc's default (not measured with this).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn release_large_blocks() {
    #[allow(unsafe_code)]
    // SAFETY: mallopt sets an allocator parameter and nothing else; it is called before the
    // server starts its threads.
    let set = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20) };
    if set != 1 {
        tracing::debug!("mallopt(M_MMAP_THRESHOLD) refused; large blocks may stay resident");
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn release_large_blocks() {}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    init_logging(&cli);
    match &cli.command {
        Command::Build(args) => {
            let what = args
                .output
                .as_ref()
                .or(args.work_dir.as_ref())
                .map_or_else(String::new, |p| format!(" {}", p.display()));
            let text = run_build(args, &Bars::new()).with_context(|| format!("building{what}"))?;
            print(&text)
        }
        Command::Inspect(args) => {
            let text = cas_server::cli::inspect::run(args)
                .with_context(|| format!("inspecting {}", args.archive.display()))?;
            print(&text)
        }
        Command::Eval(args) => {
            let text = cas_server::cli::eval::run(args, &Bars::new())
                .with_context(|| format!("evaluating {}", args.archive.display()))?;
            print(&text)
        }
        Command::Shadows(args) => {
            let text = cas_server::cli::shadows::run(args)
                .with_context(|| format!("shadows of {}", args.archive.display()))?;
            print(&text)
        }
        Command::Token(args) => print(&cas_server::cli::token::run(args)?),
        Command::Serve(args) => {
            release_large_blocks();
            cas_server::serve::run_serve((**args).clone())
        }
    }
}
