//! The `cas-server` subcommands as library code: each module holds its clap arguments and a
//! function that does the work and returns what to print, so tests call them without spawning
//! a process and the binary only parses, sets up logging and adds error context.

pub mod build;
pub mod build_args;
pub mod build_dp;
pub mod build_jobs;
pub mod build_sizing;
pub mod eval;
pub mod inspect;
pub mod progress;
pub mod shadows;
pub mod token;
