//! The streaming options the headless tools share (`cas-desktop probe`, `cas-bench load`);
//! both drive the same session client ([`crate::remote::RemoteSession`]), so they measure
//! exactly the same exchange. Behind the `cli` feature (clap).

use std::path::PathBuf;

use crate::camera_path::CameraPath;
use crate::connection::{Trust, TrustError};
use cas_protocol::msg::ViewMode;
use clap::Args;

/// Whom `tls://` and `wss://` servers must prove themselves to, and the access token, for
/// every command that connects.
#[derive(Args, Debug, Clone, Default)]
pub struct AccessArgs {
    /// Trust only the certificates in this PEM file for tls:// and wss:// servers (a private
    /// CA or a self-signed server); default: the system's root certificates.
    #[arg(long, value_name = "FILE", global = true, conflicts_with = "insecure")]
    pub ca: Option<PathBuf>,
    /// Accept any server certificate: encrypted, but the server is not authenticated.
    /// Development only.
    #[arg(long, global = true)]
    pub insecure: bool,
    /// Access token for a server that needs one (`cas-server token` mints them); sent in
    /// Hello, never in a URL. Default: the CAS_TOKEN environment variable.
    #[arg(
        long,
        value_name = "TOKEN",
        global = true,
        env = "CAS_TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
}

impl AccessArgs {
    pub fn trust(&self) -> Trust {
        match (&self.ca, self.insecure) {
            (Some(path), _) => Trust::CaFile(path.clone()),
            (None, true) => Trust::Insecure,
            (None, false) => Trust::System,
        }
    }

    /// Makes these the process's settings. Of the trust, only `--ca` or `--insecure` sets
    /// anything now; the system roots are read at the first TLS connection, so plain runs
    /// never touch them.
    pub fn apply(&self) -> Result<(), TrustError> {
        crate::live::set_default_token(self.token.clone());
        match self.trust() {
            Trust::System => Ok(()),
            trust => crate::connection::set_trust(&trust),
        }
    }
}

/// What to stream and how (the options `probe` and `load` share).
#[derive(Args, Debug, Clone)]
pub struct StreamArgs {
    /// tcp://HOST:PORT or ws://HOST:PORT/ws (tls:// and wss:// in TLS)
    #[arg(long, value_name = "URL")]
    pub server: String,
    /// Model name as the server lists it (the archive's file stem).
    #[arg(long)]
    pub model: String,
    /// Camera path: orbit:DIST,FRAMES, approach:FAR,NEAR,FRAMES or fly:DIST,FRAMES (distances
    /// in bounding-box radii; add ,axis=z for z-up scans).
    #[arg(long, value_name = "SPEC", value_parser = parse_path)]
    pub path: CameraPath,
    /// Viewport in pixels.
    #[arg(long, value_name = "WxH", default_value = "1024x1024", value_parser = parse_size)]
    pub size: [u32; 2],
    /// Node payload bytes accepted per update (default: no limit).
    #[arg(long, value_name = "BYTES")]
    pub budget: Option<u32>,
    /// view (view-dependent) or window:x,y,w,h (on-demand refinement of that pixel window).
    #[arg(long, value_name = "MODE", default_value = "view", value_parser = parse_mode)]
    pub mode: ViewMode,
    /// Frames per second to send Views at; 0 sends the next as soon as an Update is in.
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
}

fn parse_path(text: &str) -> Result<CameraPath, String> {
    CameraPath::parse(text).map_err(|e| e.to_string())
}

/// Largest viewport side a tool accepts (an offscreen texture's limit on common GPUs).
pub const MAX_VIEWPORT_PX: u32 = 16_384;

/// `WxH`, each side 1 ..= [`MAX_VIEWPORT_PX`].
pub fn parse_size(text: &str) -> Result<[u32; 2], String> {
    let bad =
        || format!("size {text:?}: expected WxH with sides 1..={MAX_VIEWPORT_PX}, e.g. 1024x1024");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if !(1..=MAX_VIEWPORT_PX).contains(&w) || !(1..=MAX_VIEWPORT_PX).contains(&h) {
        return Err(bad());
    }
    Ok([w, h])
}

pub fn parse_mode(text: &str) -> Result<ViewMode, String> {
    if text == "view" {
        return Ok(ViewMode::ViewDependent);
    }
    let bad = || format!("mode {text:?}: expected view or window:x,y,w,h");
    let rect = text.strip_prefix("window:").ok_or_else(bad)?;
    let parts: Vec<u32> = rect
        .split(',')
        .map(|p| p.trim().parse().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    match parts[..] {
        [x, y, w, h] if w > 0 && h > 0 => Ok(ViewMode::OnDemand {
            window_px: [x, y, w, h],
        }),
        _ => Err(bad()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_sizes_and_modes() {
        assert_eq!(parse_size("1024x768"), Ok([1024, 768]));
        assert!(parse_size("1024").is_err());
        assert!(parse_size("0x10").is_err());
        assert!(parse_size("16385x10").is_err());
        assert_eq!(parse_size("16384X1"), Ok([16_384, 1]));
        assert_eq!(parse_mode("view"), Ok(ViewMode::ViewDependent));
        assert_eq!(
            parse_mode("window:1,2,30,40"),
            Ok(ViewMode::OnDemand {
                window_px: [1, 2, 30, 40]
            })
        );
        assert!(parse_mode("window:1,2,0,40").is_err());
        assert!(parse_mode("window:1,2,3").is_err());
        assert!(parse_mode("orbit").is_err());
    }
}
