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
            let bytes =
                raw::session_bytes(&[ClientMsg::hello("attack"), ClientMsg::Resume { model, cut }])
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

async fn path_traversal(t: &Target) -> anyhow::Result<Outcome> {
    let Some(http) = t.http else {
        return Ok(Outcome {
            note: "no HTTP address given".into(),
            ..Outcome::default()
        });
    };
    let paths = [
        "/../../../../etc/passwd",
        "/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
        "/..%2f..%2f..%2fetc%2fpasswd",
        "//etc/passwd",
        "/static/../../../../etc/passwd",
        "/%252e%252e/etc/passwd",
        "/.%00./etc/passwd",
        "/\\..\\..\\etc\\passwd",
    ];
    let mut handled = 0;
    for path in paths {
        let request =
            format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
        match raw::http_status(http, request.as_bytes(), Duration::from_secs(3)).await {
            Some((status, body)) if status >= 400 && !body.contains("root:") => handled += 1,
            None => handled += 1,
            Some(_) => {}
        }
    }
    Ok(Outcome {
        tried: paths.len() as u64,
        handled,
        note: "handled: a 4xx without the file".into(),
    })
}

async fn http_garbage(t: &Target) -> anyhow::Result<Outcome> {
    let Some(http) = t.http else {
        return Ok(Outcome {
            note: "no HTTP address given".into(),
            ..Outcome::default()
        });
    };
    let huge_header = format!(
        "GET / HTTP/1.1\r\nHost: localhost\r\nX-A: {}\r\n\r\n",
        "a".repeat(1 << 20)
    );
    let pipelined_count = t.n(1000);
    let pipelined = "GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n".repeat(pipelined_count);
    // Each must end (an answer then a close, or a close) within the wait, except the
    // pipelined requests, which a keep-alive connection answers one by one and holds open.
    let requests: Vec<(&str, Vec<u8>)> = vec![
        ("random bytes", raw::noise(7, 4096)),
        ("a request line without a path", b"GET\r\n\r\n".to_vec()),
        ("HTTP/9.9", b"GET / HTTP/9.9\r\nHost: x\r\n\r\n".to_vec()),
        ("a 1 MiB header", huge_header.into_bytes()),
        (
            "a body of 100 GB announced",
            b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 99999999999\r\n\r\nabc".to_vec(),
        ),
        (
            "a broken chunked body",
            b"GET / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n".to_vec(),
        ),
    ];
    let tried = requests.len() as u64 + 1;
    let mut handled = 0;
    let mut hung = Vec::new();
    let wait = t.patience.min(Duration::from_secs(5));
    for (name, request) in requests {
        let mut s = raw::connect(http).await?;
        if raw::send_and_read(&mut s, &request, wait).await.closed {
            handled += 1;
        } else {
            hung.push(name);
        }
    }
    let mut s = raw::connect(http).await?;
    s.write_all(pipelined.as_bytes()).await?;
    let answers = raw::count_http_responses(&mut s, pipelined_count, wait).await;
    if answers == pipelined_count {
        handled += 1;
    } else {
        hung.push("pipelined requests");
    }
    Ok(Outcome {
        tried,
        handled,
        note: if hung.is_empty() {
            format!("each ended within the wait; {answers} pipelined requests answered")
        } else {
            format!("still open after the wait: {}", hung.join(", "))
        },
    })
}

/// A masked client WebSocket frame.
fn ws_frame(opcode: u8, fin: bool, payload: &[u8]) -> Vec<u8> {
    let mask = [0x37u8, 0xfa, 0x21, 0x3d];
    let mut out = vec![if fin { 0x80 } else { 0 } | opcode];
    match payload.len() {
        n if n < 126 => out.push(0x80 | n as u8),
        n if n <= 0xffff => {
            out.push(0x80 | 126);
            out.extend_from_slice(&(n as u16).to_be_bytes());
        }
        n => {
            out.push(0x80 | 127);
            out.extend_from_slice(&(n as u64).to_be_bytes());
        }
    }
    out.extend_from_slice(&mask);
    out.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
    out
}

async fn ws_upgrade(addr: SocketAddr, origin: &str) -> anyhow::Result<(TcpStream, u16)> {
    let mut s = raw::connect(addr).await?;
    let request = format!(
        "GET /ws HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Origin: {origin}\r\n\r\n"
    );
    s.write_all(request.as_bytes()).await?;
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") && head.len() < 8192 {
        let n = tokio::time::timeout(Duration::from_secs(3), s.read(&mut byte)).await??;
        if n == 0 {
            break;
        }
        head.push(byte[0]);
    }
    let text = String::from_utf8_lossy(&head);
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    Ok((s, status))
}

async fn websocket_abuse(t: &Target) -> anyhow::Result<Outcome> {
    let Some(http) = t.http else {
        return Ok(Outcome {
            note: "no HTTP address given".into(),
            ..Outcome::default()
        });
    };
    let header = stream_header::header();
    // (name, bytes, whether an answer without a close is right: pings get pongs).
    let cases: Vec<(&str, Vec<u8>, bool)> = vec![
        ("a text frame", ws_frame(1, true, b"hello as text"), false),
        (
            "a binary message declaring 1 TiB",
            {
                let mut f = vec![0x82, 0x80 | 127];
                f.extend_from_slice(&(1u64 << 40).to_be_bytes());
                f.extend_from_slice(&[1, 2, 3, 4]);
                f
            },
            false,
        ),
        (
            "a message over the frame limit",
            [
                ws_frame(2, true, &header),
                ws_frame(2, true, &vec![0u8; 20 << 20]),
            ]
            .concat(),
            false,
        ),
        (
            "garbage after the header",
            [
                ws_frame(2, true, &header),
                ws_frame(2, true, &raw::noise(3, 512)),
            ]
            .concat(),
            false,
        ),
        (
            "a ping flood",
            (0..t.n(5000))
                .flat_map(|_| ws_frame(9, true, b"p"))
                .collect(),
            true,
        ),
        ("an unknown opcode", ws_frame(0x3, true, b"?"), false),
        ("unframed garbage", raw::noise(11, 2048), false),
    ];
    let tried = cases.len() as u64 + 1;
    let mut handled = 0;
    let mut wrong = Vec::new();
    for (name, bytes, answer_ok) in cases {
        let (mut s, status) = ws_upgrade(http, "http://localhost").await?;
        if status != 101 {
            handled += 1;
            continue;
        }
        let reply =
            raw::send_and_read(&mut s, &bytes, t.patience.min(Duration::from_secs(5))).await;
        if reply.closed || (answer_ok && reply.bytes > 0) {
            handled += 1;
        } else {
            wrong.push(name);
        }
    }
    // An upgrade from a foreign origin: refused when the server has an allow-list.
    let (_, status) = ws_upgrade(http, "http://evil.example").await?;
    let mut note = format!("a foreign Origin got HTTP {status}");
    if !wrong.is_empty() {
        note += &format!("; neither closed nor answered: {}", wrong.join(", "));
    }
    if status == 403 {
        handled += 1;
    }
    Ok(Outcome {
        tried,
        handled,
        note,
    })
}
