//! Our side of a byte comparison: a served archive and a cut mirror driven in process, every
//! server message encoded exactly as a session would send it (plain or packed) and counted
//! with its TCP frame prefix. No socket is involved, so the figures are the wire bytes
//! without the noise of a loopback run; `tests/` checks that a real session sends the same.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use cas_client::session::ClientSession;
use cas_protocol::frame::PREFIX_BYTES;
use cas_protocol::msg::decode_server;
use cas_protocol::msg::{
    Camera, ModelInfo, PROTOCOL_VERSION, RecordLayout, ServerMsg, Update, View, ViewMode,
    encode_server, encode_update_packed,
};
use cas_server::archive::Archive;
use cas_server::cut::{CutMirror, ServedModel};

/// Our archive of `input`, built into `dir` unless it is there already.
pub fn archive(dir: &Path, name: &str, input: &Path) -> anyhow::Result<PathBuf> {
    let path = dir.join(format!("{name}.cas"));
    if path.exists() {
        return Ok(path);
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let options = cas_server::cli::build::BuildOptions {
        params: cas_server::sp::BuildParams::default(),
        import: cas_server::import::ImportOptions::default(),
        point_map: false,
    };
    cas_server::cli::build::build_archive(
        &[input.to_path_buf()],
        &options,
        &path,
        &cas_server::cli::progress::NoProgress,
    )
    .with_context(|| format!("building {}", path.display()))?;
    Ok(path)
}

/// One archive, ready to stream.
pub struct OursModel {
    served: Arc<ServedModel>,
    info: ModelInfo,
    layout: RecordLayout,
}

/// Bytes of one Update, both ways of sending it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UpdateBytes {
    pub plain: u64,
    pub packed: u64,
    pub splits: u32,
    pub merges: u32,
    pub record_bytes: u64,
}

impl UpdateBytes {
    fn add(&mut self, other: UpdateBytes) {
        self.plain += other.plain;
        self.packed += other.packed;
        self.splits += other.splits;
        self.merges += other.merges;
        self.record_bytes += other.record_bytes;
    }
}

/// A session's mirror, counting what it sends, and the client session that applies what
/// arrives (decoded from the packed bytes, so every figure is of Updates that decode).
pub struct OursStream {
    mirror: CutMirror,
    client: ClientSession,
    layout: RecordLayout,
    seq: u32,
}

impl OursModel {
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("model")
            .to_owned();
        let archive = Archive::open(path).with_context(|| format!("opening {}", path.display()))?;
        let served = ServedModel::from_archive(&name, &archive)
            .with_context(|| format!("serving {}", path.display()))?;
        let info = served.info();
        let layout = RecordLayout::of(served.codec());
        Ok(OursModel {
            served: Arc::new(served),
            info,
            layout,
        })
    }

    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// The server's stream header, then Welcome (this model alone in its list) and ModelInfo,
    /// framed.
    pub fn startup_bytes(&self) -> anyhow::Result<u64> {
        let welcome = ServerMsg::Welcome {
            version: PROTOCOL_VERSION,
            server_name: "cas-server".into(),
            models: vec![self.served.summary()],
            packed_updates: true,
        };
        let info = ServerMsg::ModelInfo(self.info.clone());
        let header = cas_protocol::stream_header::HEADER_BYTES as u64;
        Ok(header + framed(&encode_server(&welcome)?) + framed(&encode_server(&info)?))
    }

    /// A new session: its mirror and the bytes of its initial Update.
    pub fn open_stream(&self) -> anyhow::Result<(OursStream, UpdateBytes)> {
        let (mirror, first) = CutMirror::new(Arc::clone(&self.served));
        let mut client = ClientSession::new(self.info.clone());
        let bytes = update_bytes(first, self.layout, &mut client)?;
        Ok((
            OursStream {
                mirror,
                client,
                layout: self.layout,
                seq: 0,
            },
            bytes,
        ))
    }
}

impl OursStream {
    /// Refines for `camera` until converged (the server's Updates for one View, with no
    /// budget, converge at once) and returns what was sent.
    pub fn view(&mut self, camera: Camera, viewport_px: [u32; 2]) -> anyhow::Result<UpdateBytes> {
        self.seq += 1;
        let view = View {
            seq: self.seq,
            camera,
            viewport_px,
            mode: ViewMode::ViewDependent,
            budget_bytes: None,
        };
        let mut total = UpdateBytes::default();
        loop {
            let update = self.mirror.apply_view(&view)?;
            let converged = update.converged;
            total.add(update_bytes(update, self.layout, &mut self.client)?);
            if converged {
                return Ok(total);
            }
        }
    }

    /// The client's side: what it holds after the Updates so far.
    pub fn session(&self) -> &ClientSession {
        &self.client
    }

    pub fn cut_len(&self) -> usize {
        self.mirror.cut_len()
    }
}

fn framed(payload: &[u8]) -> u64 {
    (PREFIX_BYTES + payload.len()) as u64
}

fn update_bytes(
    update: Update,
    layout: RecordLayout,
    client: &mut ClientSession,
) -> anyhow::Result<UpdateBytes> {
    let mut b = UpdateBytes {
        record_bytes: update.payload_bytes() as u64,
        ..UpdateBytes::default()
    };
    for op in &update.ops {
        match op {
            cas_protocol::msg::DeltaOp::Split { .. } => b.splits += 1,
            cas_protocol::msg::DeltaOp::Merge { .. } => b.merges += 1,
            cas_protocol::msg::DeltaOp::Root { .. } => {}
        }
    }
    let msg = ServerMsg::Update(update);
    b.plain = framed(&encode_server(&msg)?);
    let ServerMsg::Update(update) = msg else {
        return Ok(b);
    };
    let packed = encode_update_packed(update, layout)?;
    b.packed = framed(&packed);
    match decode_server(&packed)? {
        ServerMsg::Update(u) => {
            client.apply(&u)?;
        }
        other => anyhow::bail!("a packed Update decoded to {other:?}"),
    }
    Ok(b)
}
