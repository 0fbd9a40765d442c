//! `cas-server token`: mints an access token for a server started with `--token-key` (the
//! same key file), for one model or all, valid for a while.

use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use clap::Args;

use crate::net::token::{ANY_MODEL, KeyError, TokenKey, parse_ttl};

/// Mint an access token for `serve --token-key`.
#[derive(Args, Debug, Clone)]
pub struct TokenArgs {
    /// The server's key file (at least 32 secret bytes).
    #[arg(long, value_name = "FILE")]
    pub key: PathBuf,
    /// The model it grants (an archive's file stem), or `*` for every model.
    #[arg(long, value_name = "NAME")]
    pub model: String,
    /// How long it is valid: 90s, 15m, 12h, 7d (at most 366d).
    #[arg(long, value_name = "DURATION", default_value = "1h", value_parser = parse_ttl)]
    pub ttl: Duration,
}

/// The token, on a line of its own.
pub fn run(args: &TokenArgs) -> Result<String, KeyError> {
    let key = TokenKey::load(&args.key)?;
    let model = args.model.trim();
    let model = if model.is_empty() { ANY_MODEL } else { model };
    Ok(format!(
        "{}\n",
        key.mint(model, SystemTime::now() + args.ttl)
    ))
}
