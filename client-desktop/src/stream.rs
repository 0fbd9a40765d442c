//! One streaming session as the headless tools drive it: connect, Hello → Welcome, OpenModel →
//! ModelInfo + the initial Update, then one View per frame answered by one Update that the
//! client session applies and checks against the server's cut digest. Shared by `probe` and
//! `load` so both measure exactly the same exchange.

use std::time::Instant;

use anyhow::{Context, bail};
use cas_client::camera_path::{CameraPath, ModelFrame};
use cas_client::connection::Connection;
use cas_client::session::ClientSession;
use cas_protocol::msg::{Camera, ClientMsg, PROTOCOL_VERSION, ServerMsg, Update, View, ViewMode};
use clap::Args;

/// What to stream and how (the options `probe` and `load` share).
#[derive(Args, Debug, Clone)]
pub struct StreamArgs {
    /// tcp://HOST:PORT or ws://HOST:PORT/ws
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

pub fn parse_size(text: &str) -> Result<[u32; 2], String> {
    let bad = || format!("size {text:?}: expected WxH, e.g. 1024x1024");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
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

/// What one frame cost and produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameStats {
    /// Socket bytes received for this frame (framing included).
    pub bytes_in: u64,
    pub payload_bytes: usize,
    pub ops: usize,
    pub splits: usize,
    pub merges: usize,
    pub converged: bool,
    /// View sent → its Update received.
    pub update_ms: f64,
    pub apply_ms: f64,
    pub nodes_in_cut: usize,
}

/// A connected, started session.
pub struct Stream {
    conn: Connection,
    pub session: ClientSession,
    pub frame: ModelFrame,
    /// Socket bytes of the startup phase (handshake, ModelInfo, initial Update).
    pub startup_bytes_in: u64,
    pub startup_ms: f64,
    seq: u32,
}

impl Stream {
    pub async fn open(server: &str, model: &str, client_name: &str) -> anyhow::Result<Self> {
        let started = Instant::now();
        let mut conn = Connection::connect(server)
            .await
            .with_context(|| format!("connecting to {server}"))?;
        conn.send(&ClientMsg::hello(client_name)).await?;
        match conn.recv().await? {
            ServerMsg::Welcome { version, .. } if version == PROTOCOL_VERSION => {}
            ServerMsg::Welcome { version, .. } => {
                bail!("server speaks protocol {version}, not {PROTOCOL_VERSION}")
            }
            other => bail!("expected Welcome, got {}", describe(&other)),
        }
        conn.send(&ClientMsg::OpenModel { name: model.into() })
            .await?;
        let info = match conn.recv().await? {
            ServerMsg::ModelInfo(info) => info,
            other => bail!("expected ModelInfo for {model:?}, got {}", describe(&other)),
        };
        let frame = ModelFrame::of(&info);
        let mut session = ClientSession::new(info);
        let first = expect_update(&mut conn).await?;
        session.apply(&first).context("initial update")?;
        Ok(Stream {
            startup_bytes_in: conn.bytes_in(),
            startup_ms: started.elapsed().as_secs_f64() * 1e3,
            conn,
            session,
            frame,
            seq: 0,
        })
    }

    /// Sends one View and applies Updates until the one answering it has arrived; any digest
    /// or length mismatch is an error.
    pub async fn step(
        &mut self,
        camera: Camera,
        viewport_px: [u32; 2],
        mode: ViewMode,
        budget_bytes: Option<u32>,
    ) -> anyhow::Result<FrameStats> {
        self.seq = self.seq.wrapping_add(1);
        let before = self.conn.bytes_in();
        let sent = Instant::now();
        let view = View {
            seq: self.seq,
            camera,
            viewport_px,
            mode,
            budget_bytes,
        };
        self.conn.send(&ClientMsg::View(view)).await?;
        let mut stats = FrameStats::default();
        loop {
            let update = expect_update(&mut self.conn).await?;
            let received = Instant::now();
            let applied = self.session.apply(&update).with_context(|| {
                format!(
                    "update {} (view {}) does not match the server's cut",
                    update.seq, update.view_seq
                )
            })?;
            stats.apply_ms += received.elapsed().as_secs_f64() * 1e3;
            stats.ops += applied.ops;
            stats.splits += applied.splits;
            stats.merges += applied.merges;
            stats.payload_bytes += applied.payload_bytes;
            if update.view_seq == self.seq {
                stats.update_ms = (received - sent).as_secs_f64() * 1e3;
                stats.converged = update.converged;
                break;
            }
        }
        stats.bytes_in = self.conn.bytes_in() - before;
        stats.nodes_in_cut = self.session.cut_len();
        Ok(stats)
    }

    pub fn bytes_in(&self) -> u64 {
        self.conn.bytes_in()
    }

    pub fn bytes_out(&self) -> u64 {
        self.conn.bytes_out()
    }

    /// Says Bye and closes the transport.
    pub async fn close(mut self) {
        let _ = self.conn.send(&ClientMsg::Bye).await;
        self.conn.close().await;
    }
}

/// The next Update; Pongs are skipped, anything else ends the session with its reason.
async fn expect_update(conn: &mut Connection) -> anyhow::Result<Update> {
    loop {
        match conn.recv().await? {
            ServerMsg::Update(update) => return Ok(update),
            ServerMsg::Pong { .. } => {}
            other => bail!("expected an Update, got {}", describe(&other)),
        }
    }
}

fn describe(msg: &ServerMsg) -> String {
    match msg {
        ServerMsg::Error { code, message } => format!("error {}: {message}", code.as_str()),
        ServerMsg::Welcome { .. } => "Welcome".into(),
        ServerMsg::ModelInfo(_) => "ModelInfo".into(),
        ServerMsg::Update(_) => "Update".into(),
        ServerMsg::Pong { .. } => "Pong".into(),
        ServerMsg::Bye => "Bye".into(),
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
