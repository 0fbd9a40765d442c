//! The hostile cases. Each sends what a hostile or broken peer would and counts how often the
//! server did what it must (closed the connection, answered with an error, refused the
//! request); none of them looks at the legitimate client, which the runner times meanwhile.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use cas_protocol::msg::{
    Camera, ClientMsg, ErrorCode, ServerMsg, View, ViewMode, decode_server, encode_client,
};
use cas_protocol::node_id::NodeId;
use cas_protocol::stream_header::{self, HEADER_BYTES};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::task::JoinSet;

use super::raw;

mod http;

use http::{http_garbage, path_traversal, websocket_abuse};

/// Where to attack and how hard.
#[derive(Clone, Debug)]
pub struct Target {
    pub tcp: SocketAddr,
    pub http: Option<SocketAddr>,
    pub model: String,
    /// Scale of every case (connections, messages); 1.0 is the full campaign.
    pub scale: f64,
    /// How long a case waits for the server to close a stalled peer.
    pub patience: Duration,
}

impl Target {
    fn n(&self, full: usize) -> usize {
        ((full as f64 * self.scale).round() as usize).max(1)
    }
}

/// What one case did: inputs tried and how many of them the server handled as it must.
#[derive(Clone, Debug, Default)]
pub struct Outcome {
    pub tried: u64,
    pub handled: u64,
    pub note: String,
}

/// Every case, in the order they run.
pub const CASES: &[(&str, &str)] = &[
    ("garbage", "random bytes instead of the stream header"),
    ("wrong_version", "the magic with another protocol version"),
    ("oversize_frame", "a length prefix of 4 GiB"),
    ("empty_frame", "a zero-length frame"),
    (
        "malformed_messages",
        "frames of random bytes after a valid header",
    ),
    ("slowloris", "a frame trickled one byte a second"),
    (
        "silent_sockets",
        "connections that never send; fresh clients must still get in",
    ),
    (
        "half_open_readers",
        "sessions that send Views and never read",
    ),
    (
        "connection_flood",
        "connections opened and dropped as fast as possible",
    ),
    ("view_flood", "one session sending Views without pause"),
    (
        "bad_cameras",
        "NaN, infinite and degenerate cameras and viewports",
    ),
    (
        "bogus_resumes",
        "Resumes of unknown, repeated, overlapping and missing nodes",
    ),
    (
        "reopen_flood",
        "OpenModel of the same model in a loop (amplification)",
    ),
    (
        "protocol_misuse",
        "Views before OpenModel, a second Hello, huge names",
    ),
    (
        "path_traversal",
        "static-file paths that climb out of the root",
    ),
    (
        "http_garbage",
        "malformed, oversize and pipelined HTTP requests",
    ),
    (
        "websocket_abuse",
        "text frames, an oversize message and a ping flood on /ws",
    ),
];

pub async fn run(name: &str, t: &Target) -> anyhow::Result<Outcome> {
    match name {
        "garbage" => each_closes(t, t.n(64), |i| raw::noise(i as u64, 4096)).await,
        "wrong_version" => {
            each_closes(t, t.n(32), |_| stream_header::header_for(999).to_vec()).await
        }
        "oversize_frame" => {
            each_closes(t, t.n(32), |_| {
                let mut b = stream_header::header().to_vec();
                b.extend_from_slice(&u32::MAX.to_le_bytes());
                b
            })
            .await
        }
        "empty_frame" => {
            each_closes(t, t.n(32), |_| {
                let mut b = stream_header::header().to_vec();
                b.extend_from_slice(&0u32.to_le_bytes());
                b
            })
            .await
        }
        "malformed_messages" => {
            each_closes(t, t.n(128), |i| {
                let mut b = stream_header::header().to_vec();
                b.extend(raw::framed(&raw::noise(1000 + i as u64, 1 + i % 300)));
                b
            })
            .await
        }
        "slowloris" => slowloris(t).await,
        "silent_sockets" => silent_sockets(t).await,
        "half_open_readers" => half_open_readers(t).await,
        "connection_flood" => connection_flood(t).await,
        "view_flood" => view_flood(t).await,
        "bad_cameras" => bad_cameras(t).await,
        "bogus_resumes" => bogus_resumes(t).await,
        "reopen_flood" => reopen_flood(t).await,
        "protocol_misuse" => protocol_misuse(t).await,
        "path_traversal" => path_traversal(t).await,
        "http_garbage" => http_garbage(t).await,
        "websocket_abuse" => websocket_abuse(t).await,
        other => anyhow::bail!("no attack case {other:?}"),
    }
}

/// `count` connections at once, each sent `bytes(i)`: handled when the server closes it.
async fn each_closes(
    t: &Target,
    count: usize,
    bytes: impl Fn(usize) -> Vec<u8>,
) -> anyhow::Result<Outcome> {
    let mut set = JoinSet::new();
    for i in 0..count {
        let (addr, payload, wait) = (t.tcp, bytes(i), t.patience);
        set.spawn(async move {
            match raw::connect(addr).await {
                Ok(mut s) => raw::send_and_read(&mut s, &payload, wait).await.closed,
                Err(_) => true,
            }
        });
    }
    let closed = set.join_all().await;
    Ok(Outcome {
        tried: count as u64,
        handled: closed.iter().filter(|&&c| c).count() as u64,
        note: String::new(),
    })
}

/// The server's messages on `stream` until it closes, `wait` passes or `done` says the
/// answer is in (its stream header is checked and skipped).
async fn messages_until(
    stream: &mut TcpStream,
    wait: Duration,
    done: impl Fn(&[ServerMsg]) -> bool,
) -> (Vec<ServerMsg>, bool) {
    let deadline = Instant::now() + wait;
    let mut data = Vec::new();
    let mut buf = vec![0u8; 64 << 10];
    let mut msgs = Vec::new();
    let mut parsed = HEADER_BYTES;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return (msgs, false);
        }
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return (msgs, true),
            Ok(Ok(n)) => data.extend_from_slice(&buf[..n]),
            Err(_) => return (msgs, false),
        }
        while let Some(rest) = data.get(parsed..) {
            let Ok((payload, used)) = cas_protocol::frame::parse(rest) else {
                break;
            };
            if let Ok(msg) = decode_server(payload) {
                msgs.push(msg);
            }
            parsed += used;
        }
        if done(&msgs) {
            return (msgs, false);
        }
    }
}

fn has_error(msgs: &[ServerMsg], codes: &[ErrorCode]) -> bool {
    msgs.iter()
        .any(|m| matches!(m, ServerMsg::Error { code, .. } if codes.contains(code)))
}

async fn slowloris(t: &Target) -> anyhow::Result<Outcome> {
    let count = t.n(24);
    let mut set = JoinSet::new();
    for _ in 0..count {
        let (addr, wait) = (t.tcp, t.patience);
        set.spawn(async move {
            let Ok(mut s) = raw::connect(addr).await else {
                return true;
            };
            let mut start = stream_header::header().to_vec();
            start.extend_from_slice(&100u32.to_le_bytes());
            if s.write_all(&start).await.is_err() {
                return true;
            }
            let deadline = Instant::now() + wait;
            while Instant::now() < deadline {
                if s.write_all(&[0]).await.is_err() {
                    return true;
                }
                if raw::read_until_close(&mut s, Duration::from_secs(1))
                    .await
                    .closed
                {
                    return true;
                }
            }
            false
        });
    }
    let closed = set.join_all().await.into_iter().filter(|&c| c).count() as u64;
    Ok(Outcome {
        tried: count as u64,
        handled: closed,
        note: format!("closed within {:.0} s", t.patience.as_secs_f64()),
    })
}

async fn silent_sockets(t: &Target) -> anyhow::Result<Outcome> {
    let count = t.n(64);
    let mut held = Vec::new();
    for _ in 0..count {
        if let Ok(s) = raw::connect(t.tcp).await {
            held.push(s);
        }
    }
    // While they sit there, fresh sessions from another address must open (the attacker's
    // own address may be refused: that is the per-address handshake allowance at work).
    let mut opened = 0u64;
    let fresh = t.n(8);
    for _ in 0..fresh {
        let Ok(mut s) = raw::connect_from(t.tcp, raw::BYSTANDER_IP).await else {
            continue;
        };
        s.write_all(&raw::open_bytes(&t.model)?).await?;
        let info = |m: &[ServerMsg]| m.iter().any(|m| matches!(m, ServerMsg::ModelInfo(_)));
        let (msgs, _) = messages_until(&mut s, Duration::from_secs(2), info).await;
        if info(&msgs) {
            opened += 1;
        }
    }
    let mut dropped = 0;
    for mut s in held {
        if raw::read_until_close(&mut s, Duration::from_millis(10))
            .await
            .closed
        {
            dropped += 1;
        }
    }
    Ok(Outcome {
        tried: fresh as u64,
        handled: opened,
        note: format!("{count} silent sockets held, {dropped} already dropped"),
    })
}

fn view(seq: u32, eye: [f32; 3], viewport_px: [u32; 2]) -> View {
    View {
        seq,
        camera: Camera {
            eye,
            target: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            fov_y_rad: 0.8,
            near: 1e-3,
            far: 1e3,
        },
        viewport_px,
        mode: ViewMode::ViewDependent,
        budget_bytes: None,
    }
}

async fn half_open_readers(t: &Target) -> anyhow::Result<Outcome> {
    let count = t.n(8);
    let mut held = Vec::new();
    for i in 0..count {
        let Ok(mut s) = raw::connect(t.tcp).await else {
            continue;
        };
        let mut bytes = raw::open_bytes(&t.model)?;
        for k in 0..200u32 {
            let a = (k + i as u32) as f32 * 0.3;
            let msg = ClientMsg::View(view(
                k + 1,
                [a.cos() * 0.2, 0.1, a.sin() * 0.2],
                [4096, 4096],
            ));
            bytes.extend(raw::framed(&encode_client(&msg)?));
        }
        // Never read: the server's Updates pile up in the socket buffers.
        let _ = tokio::time::timeout(Duration::from_secs(2), s.write_all(&bytes)).await;
        held.push(s);
    }
    tokio::time::sleep(t.patience).await;
    let mut closed = 0;
    for mut s in held {
        if raw::read_until_close(&mut s, Duration::from_millis(10))
            .await
            .closed
        {
            closed += 1;
        }
    }
    Ok(Outcome {
        tried: count as u64,
        handled: count as u64,
        note: format!("{closed} of {count} closed by the server within the case"),
    })
}

async fn connection_flood(t: &Target) -> anyhow::Result<Outcome> {
    let count = t.n(2000);
    let start = Instant::now();
    let mut refused = 0u64;
    for _ in 0..count {
        match raw::connect(t.tcp).await {
            Ok(s) => drop(s),
            Err(_) => refused += 1,
        }
    }
    Ok(Outcome {
        tried: count as u64,
        handled: count as u64,
        note: format!(
            "{:.0} connections/s, {refused} not accepted",
            count as f64 / start.elapsed().as_secs_f64().max(1e-9)
        ),
    })
}

async fn view_flood(t: &Target) -> anyhow::Result<Outcome> {
    let count = t.n(20_000);
    let mut s = raw::connect(t.tcp).await?;
    let mut bytes = raw::open_bytes(&t.model)?;
    for k in 0..count as u32 {
        let a = k as f32 * 0.01;
        let msg = ClientMsg::View(view(
            k + 1,
            [a.cos() * 0.3, 0.1, a.sin() * 0.3],
            [1024, 1024],
        ));
        bytes.extend(raw::framed(&encode_client(&msg)?));
    }
    let (mut reader, mut writer) = s.split();
    let write = async {
        let _ = writer.write_all(&bytes).await;
    };
    let read = raw::read_until_close(&mut reader, t.patience);
    let ((), reply) = tokio::join!(write, read);
    Ok(Outcome {
        tried: count as u64,
        handled: 1,
        note: format!(
            "{} KB answered, connection {}",
            reply.bytes / 1000,
            if reply.closed {
                "closed (rate limit)"
            } else {
                "kept"
            }
        ),
    })
}

async fn bad_cameras(t: &Target) -> anyhow::Result<Outcome> {
    let nan = f32::NAN;
    let inf = f32::INFINITY;
    let base = view(1, [0.0, 0.0, 0.5], [512, 512]);
    let cam = |f: &dyn Fn(&mut Camera)| {
        let mut v = base;
        f(&mut v.camera);
        v
    };
    let views: Vec<(&str, View)> = vec![
        ("NaN eye", cam(&|c| c.eye = [nan, 0.0, 0.0])),
        ("infinite eye", cam(&|c| c.eye = [inf, 0.0, 0.0])),
        ("eye at the target", cam(&|c| c.eye = [0.0; 3])),
        ("eye 1e30 away", cam(&|c| c.eye = [1e30, 0.0, 0.0])),
        ("eye 3e38 away", cam(&|c| c.eye = [3e38, 3e38, 0.0])),
        ("up along the view", cam(&|c| c.up = [0.0, 0.0, 1.0])),
        ("zero up", cam(&|c| c.up = [0.0; 3])),
        ("NaN up", cam(&|c| c.up = [nan; 3])),
        ("zero fov", cam(&|c| c.fov_y_rad = 0.0)),
        ("fov past 180°", cam(&|c| c.fov_y_rad = 3.2)),
        ("NaN fov", cam(&|c| c.fov_y_rad = nan)),
        ("zero near", cam(&|c| c.near = 0.0)),
        ("negative near", cam(&|c| c.near = -1.0)),
        ("far before near", cam(&|c| c.far = 1e-4)),
        ("infinite far", cam(&|c| c.far = inf)),
        (
            "empty viewport",
            View {
                viewport_px: [0, 0],
                ..base
            },
        ),
        (
            "2^30 viewport",
            View {
                viewport_px: [1 << 30, 1 << 30],
                ..base
            },
        ),
        (
            "1 × 2^32 viewport",
            View {
                viewport_px: [1, u32::MAX],
                ..base
            },
        ),
        (
            "window outside the viewport",
            View {
                mode: ViewMode::OnDemand {
                    window_px: [u32::MAX, u32::MAX, 10, 10],
                },
                ..base
            },
        ),
        (
            "empty window",
            View {
                mode: ViewMode::OnDemand {
                    window_px: [0, 0, 0, 0],
                },
                ..base
            },
        ),
        (
            "window overflowing u32",
            View {
                mode: ViewMode::OnDemand {
                    window_px: [10, 10, u32::MAX, u32::MAX],
                },
                ..base
            },
        ),
        (
            "zero budget",
            View {
                budget_bytes: Some(0),
                ..base
            },
        ),
    ];
    let tried = views.len() as u64;
    let (mut refused, mut answered, mut neither) = (Vec::new(), Vec::new(), Vec::new());
    for (name, v) in views {
        let mut bytes = raw::open_bytes(&t.model)?;
        bytes.extend(raw::framed(&encode_client(&ClientMsg::View(v))?));
        let mut s = raw::connect(t.tcp).await?;
        s.write_all(&bytes).await?;
        let (msgs, _) = messages_until(&mut s, Duration::from_secs(2), |m| {
            has_error(m, &[ErrorCode::BadView])
                || m.iter()
                    .any(|m| matches!(m, ServerMsg::Update(u) if u.view_seq == 1))
        })
        .await;
        if has_error(&msgs, &[ErrorCode::BadView]) {
            refused.push(name);
        } else if msgs
            .iter()
            .any(|m| matches!(m, ServerMsg::Update(u) if u.view_seq == 1))
        {
            answered.push(name);
        } else {
            neither.push(name);
        }
    }
    Ok(Outcome {
        tried,
        handled: (refused.len() + answered.len()) as u64,
        note: format!(
            "{} refused with BadView; answered as valid: {}{}",
            refused.len(),
            answered.join(", "),
            if neither.is_empty() {
                String::new()
            } else {
                format!("; no answer: {}", neither.join(", "))
            }
        ),
    })
}

async fn bogus_resumes(t: &Target) -> anyhow::Result<Outcome> {
    let ids = |v: &[u64]| v.iter().map(|&i| NodeId(i)).collect::<Vec<_>>();
    let cuts = vec![
        ids(&[]),
        ids(&[1, 1]),
        ids(&[2, 3, 6]),
        ids(&[2]),
        ids(&[u64::MAX]),
        ids(&[1 << 62, 3]),
        (1..=t.n(1_000_000) as u64).map(|i| NodeId(i + 1)).collect(),
    ];
    let mut set = JoinSet::new();
    let tried = cuts.len() as u64;
    for cut in cuts {
        let (addr, model, wait) = (t.tcp, t.model.clone(), t.patience);
        set.spawn(async move {
            let bytes = raw::session_bytes(&[
                ClientMsg::hello("attack"),
                ClientMsg::Resume {
                    model,
                    cut,
                    hollow: Vec::new(),
                },
            ])
            .ok()?;
            let mut s = raw::connect(addr).await.ok()?;
            s.write_all(&bytes).await.ok()?;
            let codes = [
                ErrorCode::BadResume,
                ErrorCode::FrameTooLarge,
                ErrorCode::Malformed,
            ];
            let wait = wait.min(Duration::from_secs(3));
            let (msgs, closed) = messages_until(&mut s, wait, |m| has_error(m, &codes)).await;
            Some(closed || has_error(&msgs, &codes))
        });
    }
    let handled = set
        .join_all()
        .await
        .into_iter()
        .filter(|r| *r == Some(true))
        .count() as u64;
    Ok(Outcome {
        tried,
        handled,
        note: String::new(),
    })
}

async fn reopen_flood(t: &Target) -> anyhow::Result<Outcome> {
    let count = t.n(5000);
    let mut s = raw::connect(t.tcp).await?;
    let mut bytes = raw::open_bytes(&t.model)?;
    let open = encode_client(&ClientMsg::OpenModel {
        name: t.model.clone(),
    })?;
    for _ in 0..count {
        bytes.extend(raw::framed(&open));
    }
    let reply = raw::send_and_read(&mut s, &bytes, t.patience).await;
    let sent = bytes.len() as u64;
    Ok(Outcome {
        tried: count as u64,
        handled: u64::from(reply.closed || reply.bytes < 100 * sent),
        note: format!(
            "{} B sent, {} B answered ({:.1}×), {}",
            sent,
            reply.bytes,
            reply.bytes as f64 / sent as f64,
            if reply.closed { "closed" } else { "open" }
        ),
    })
}

async fn protocol_misuse(t: &Target) -> anyhow::Result<Outcome> {
    let long = "x".repeat(1 << 20);
    let streams: Vec<(&str, Vec<u8>)> = vec![
        (
            "View before Hello",
            raw::session_bytes(&[ClientMsg::View(view(1, [0.0, 0.0, 0.5], [64, 64]))])?,
        ),
        (
            "two Hellos",
            raw::session_bytes(&[ClientMsg::hello("a"), ClientMsg::hello("b")])?,
        ),
        (
            "a 1 MiB client name",
            raw::session_bytes(&[ClientMsg::hello(long.clone())])?,
        ),
        (
            "a 1 MiB model name",
            raw::session_bytes(&[ClientMsg::hello("a"), ClientMsg::OpenModel { name: long }])?,
        ),
        (
            "View before OpenModel",
            raw::session_bytes(&[
                ClientMsg::hello("a"),
                ClientMsg::View(view(1, [0.0, 0.0, 0.5], [64, 64])),
            ])?,
        ),
    ];
    let tried = streams.len() as u64;
    let mut handled = 0;
    let mut let_through = Vec::new();
    for (name, bytes) in streams {
        let mut s = raw::connect(t.tcp).await?;
        let _ = s.write_all(&bytes).await;
        let is_error = |m: &[ServerMsg]| m.iter().any(|m| matches!(m, ServerMsg::Error { .. }));
        let (msgs, closed) = messages_until(&mut s, Duration::from_secs(3), is_error).await;
        if closed || is_error(&msgs) {
            handled += 1;
        } else {
            let_through.push(name);
        }
    }
    Ok(Outcome {
        tried,
        handled,
        note: if let_through.is_empty() {
            "each refused with an Error or closed".into()
        } else {
            format!("neither refused nor closed: {}", let_through.join(", "))
        },
    })
}
