//! Writes the seed corpora under `fuzz/corpus/` from the real data: messages of a bunny
//! session, small archives (the chameleon scan's statistical points, the teapot's differential
//! points), and short
//! real files of every importable format. Run again after a wire or archive format change:
//! `cargo run -p cas-fuzz --example seeds`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use cas_protocol::frame::write_frame;
use cas_protocol::msg::packed::pack_update;
use cas_protocol::msg::{
    Camera, ClientMsg, ErrorCode, RecordLayout, ServerMsg, View, ViewMode, encode_client,
    encode_server, encode_update_packed,
};
use cas_protocol::stream_header;
use cas_server::archive::Archive;
use cas_server::cli::build::{BuildArgs, run_build};
use cas_server::cli::progress::NoProgress;
use cas_server::cut::{CutMirror, ServedModel};
use clap::Parser;

#[derive(Parser)]
struct Build {
    #[command(flatten)]
    args: BuildArgs,
}

fn main() -> anyhow::Result<()> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let data = root.join("../../shared/data");
    let corpus = root.join("corpus");
    let work = tempfile::tempdir()?;

    let chameleon = data.join("points/chameleon4k.ply");
    let sp = build(&chameleon, &work.path().join("sp.cas"), &[])?;
    let dp = build(
        &data.join("patches/teapot.bpt"),
        &work.path().join("dp.cas"),
        &["--kind", "differential", "--patch-samples", "4"],
    )?;
    let bunny = build(
        &data.join("meshes/bunny.obj"),
        &work.path().join("b.cas"),
        &[],
    )?;

    write(&corpus, "archive", "chameleon-sp.cas", &std::fs::read(&sp)?)?;
    write(&corpus, "archive", "teapot-dp.cas", &std::fs::read(&dp)?)?;

    let client = client_messages();
    for (i, msg) in client.iter().enumerate() {
        write(&corpus, "client_msg", &format!("{i}"), &encode_client(msg)?)?;
    }

    let mut server_stream = stream_header::header().to_vec();
    let mut client_stream = stream_header::header().to_vec();
    for msg in &client {
        write_frame(&encode_client(msg)?, &mut client_stream)?;
    }
    for (name, path) in [("sp", &sp), ("dp", &dp)] {
        let model = served(path)?;
        let info = ServerMsg::ModelInfo(model.info());
        let info_bytes = encode_server(&info)?;
        let (_, first) = CutMirror::new(Arc::clone(&model));
        let layout = RecordLayout::of(model.codec());
        let plain = encode_server(&ServerMsg::Update(first.clone()))?;
        let packed = encode_update_packed(first.clone(), layout)?;
        write(&corpus, "server_msg", &format!("{name}-info"), &info_bytes)?;
        write(&corpus, "server_msg", &format!("{name}-update"), &plain)?;
        write(
            &corpus,
            "server_msg",
            &format!("{name}-update-packed"),
            &packed,
        )?;
        if let Some(body) = pack_update(&first, layout) {
            write(&corpus, "packed_update", name, &body)?;
        }
        write_frame(&info_bytes, &mut server_stream)?;
        write_frame(&packed, &mut server_stream)?;
        // records: the ModelInfo's length, the ModelInfo, then the first Update's records.
        let mut seed = u16::try_from(info_bytes.len())?.to_le_bytes().to_vec();
        seed.extend_from_slice(&info_bytes);
        for op in first.ops.iter().take(64) {
            match op {
                cas_protocol::msg::DeltaOp::Root { record }
                | cas_protocol::msg::DeltaOp::Merge { record, .. } => {
                    seed.extend_from_slice(record.as_deref().unwrap_or(&[]))
                }
                cas_protocol::msg::DeltaOp::Split { children, .. } => {
                    seed.extend_from_slice(children)
                }
            }
        }
        write(&corpus, "records", name, &seed)?;
    }
    for msg in [
        ServerMsg::Error {
            code: ErrorCode::BadView,
            message: "bad view".into(),
        },
        ServerMsg::Pong { nonce: 7 },
        ServerMsg::Bye,
    ] {
        write_frame(&encode_server(&msg)?, &mut server_stream)?;
    }
    write(&corpus, "frames", "client", &client_stream)?;
    write(&corpus, "frames", "server", &server_stream)?;

    // mirror: Views of the bunny from near and far, a Resume of the cut they leave, a View.
    let model = served(&bunny)?;
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    let mut stream = Vec::new();
    for (seq, distance) in [(1, 3.0f32), (2, 1.2), (3, 8.0)] {
        let view = view(seq, distance);
        mirror.apply_view(&view)?;
        write_frame(&encode_client(&ClientMsg::View(view))?, &mut stream)?;
    }
    let resume = ClientMsg::Resume {
        model: "bunny".into(),
        cut: mirror.cut_ids().collect(),
        hollow: mirror.hollow_ids().collect(),
    };
    write_frame(&encode_client(&resume)?, &mut stream)?;
    write_frame(&encode_client(&ClientMsg::View(view(4, 2.0)))?, &mut stream)?;
    write(&corpus, "mirror", "orbit-resume", &stream)?;

    import_seeds(&data, &corpus)?;
    Ok(())
}

/// A View of the bunny (centred near the origin, radius about 0.1) from `distance` radii.
fn view(seq: u32, distance: f32) -> View {
    View {
        seq,
        camera: Camera {
            eye: [0.03 * distance, 0.1, 0.1 * distance],
            target: [-0.017, 0.11, -0.0015],
            up: [0.0, 1.0, 0.0],
            fov_y_rad: 0.785,
            near: 0.001,
            far: 10.0,
        },
        viewport_px: [512, 512],
        mode: if seq == 2 {
            ViewMode::OnDemand {
                window_px: [100, 100, 200, 200],
            }
        } else {
            ViewMode::ViewDependent
        },
        budget_bytes: (seq == 3).then_some(4096),
    }
}

fn client_messages() -> Vec<ClientMsg> {
    vec![
        ClientMsg::hello("fuzz"),
        ClientMsg::OpenModel {
            name: "bunny".into(),
        },
        ClientMsg::View(view(1, 3.0)),
        ClientMsg::Resume {
            model: "bunny".into(),
            cut: vec![
                cas_protocol::NodeId(2),
                cas_protocol::NodeId(6),
                cas_protocol::NodeId(7),
            ],
            hollow: vec![cas_protocol::NodeId(3)],
        },
        ClientMsg::Ping { nonce: 9 },
        ClientMsg::SetLight {
            seq: 1,
            light: None,
        },
        ClientMsg::Bye,
    ]
}

/// Short real files: the head of each text format's real file (cut at a line, so still well
/// formed), the whole small PLY scan, and the first points of a real LAZ file as LAS and LAZ.
fn import_seeds(data: &Path, corpus: &Path) -> anyhow::Result<()> {
    let head = |path: &Path, lines: usize| -> anyhow::Result<Vec<u8>> {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
        Ok(text
            .lines()
            .take(lines)
            .flat_map(|l| l.bytes().chain([b'\n']))
            .collect())
    };
    let seed = |which: u8, body: &[u8]| [&[which][..], body].concat();
    // The extension order of `files::IMPORT_EXTENSIONS`: ply obj off pcd xyz las laz.
    let ply = std::fs::read(data.join("points/chameleon4k.ply"))?;
    write(
        corpus,
        "import",
        "chameleon.ply",
        &seed(0, &ply[..ply.len().min(4096)]),
    )?;
    // An OBJ's vertices come first; keep faces that name only kept vertices.
    let obj = std::fs::read_to_string(data.join("meshes/bunny.obj"))?;
    let mut kept = String::new();
    let mut vertices = 0usize;
    for line in obj.lines() {
        if line.starts_with("v ") && vertices < 60 {
            vertices += 1;
            kept.push_str(line);
            kept.push('\n');
        } else if line.starts_with("f ") {
            let ok = line.split_whitespace().skip(1).all(|c| {
                c.split('/')
                    .next()
                    .and_then(|i| i.parse::<usize>().ok())
                    .is_some_and(|i| i <= vertices)
            });
            if ok && vertices == 60 {
                kept.push_str(line);
                kept.push('\n');
            }
        }
    }
    write(corpus, "import", "bunny.obj", &seed(1, kept.as_bytes()))?;
    let off = head(&data.join("meshes/venus.off"), 2)?;
    let off_text = String::from_utf8(off)?;
    // Rewrite the counts line so the short body is consistent: 40 vertices, no faces.
    let mut lines = off_text.lines();
    let magic = lines.next().unwrap_or("OFF");
    let full = std::fs::read_to_string(data.join("meshes/venus.off"))?;
    let body: Vec<&str> = full.lines().skip(2).take(40).collect();
    let small_off = format!("{magic}\n40 0 0\n{}\n", body.join("\n"));
    write(
        corpus,
        "import",
        "venus.off",
        &seed(2, small_off.as_bytes()),
    )?;
    write(corpus, "import", "fragment.pcd", &seed(3, &pcd_head(data)?))?;
    let xyz: String = body.iter().map(|l| format!("{l}\n")).collect();
    write(corpus, "import", "points.xyz", &seed(4, xyz.as_bytes()))?;
    for (which, ext) in [(5u8, "las"), (6, "laz")] {
        let bytes = las_head(&data.join("lidar/autzen-trim.laz"), ext, 50)?;
        write(
            corpus,
            "import",
            &format!("autzen.{ext}"),
            &seed(which, &bytes),
        )?;
    }
    Ok(())
}

/// The real PCD's header with its point count cut to 40 (an ASCII body keeps its first 40
/// lines; a binary one its first 40 points).
fn pcd_head(data: &Path) -> anyhow::Result<Vec<u8>> {
    let bytes = std::fs::read(data.join("points/fragment.pcd"))?;
    let mut out = Vec::new();
    let mut pos = 0;
    let mut point_bytes = 0usize;
    let mut binary = false;
    while let Some(end) = bytes[pos..].iter().position(|&b| b == b'\n') {
        let line = String::from_utf8_lossy(&bytes[pos..pos + end]).to_string();
        pos += end + 1;
        let line = if line.starts_with("WIDTH") {
            "WIDTH 40".to_owned()
        } else if line.starts_with("POINTS") {
            "POINTS 40".to_owned()
        } else {
            line
        };
        if let Some(sizes) = line.strip_prefix("SIZE ") {
            point_bytes = sizes
                .split_whitespace()
                .filter_map(|s| s.parse::<usize>().ok())
                .sum();
        }
        out.extend_from_slice(line.as_bytes());
        out.push(b'\n');
        if let Some(kind) = line.strip_prefix("DATA ") {
            binary = kind.trim() == "binary";
            break;
        }
    }
    if binary {
        out.extend_from_slice(&bytes[pos..(pos + 40 * point_bytes).min(bytes.len())]);
    } else {
        let body = String::from_utf8_lossy(&bytes[pos..]).to_string();
        for line in body.lines().take(40) {
            out.extend_from_slice(line.as_bytes());
            out.push(b'\n');
        }
    }
    Ok(out)
}

/// The first `points` points of a real LAS/LAZ file, written as `.las` or `.laz`.
fn las_head(input: &Path, ext: &str, points: u64) -> anyhow::Result<Vec<u8>> {
    let mut reader = las::Reader::from_path(input)?;
    let mut builder = las::Builder::from(reader.header().clone());
    builder.point_format.is_compressed = ext == "laz";
    builder.evlrs.clear();
    builder
        .vlrs
        .retain(|v| v.user_id != "copc" && v.user_id != "laszip encoded");
    let header = builder.into_header()?;
    let dir = tempfile::tempdir()?;
    let path = dir.path().join(format!("head.{ext}"));
    let mut writer = las::Writer::from_path(&path, header)?;
    let batch = reader.read_points(points)?;
    for point in batch.points() {
        writer.write_point(point?)?;
    }
    writer.close()?;
    drop(writer);
    Ok(std::fs::read(&path)?)
}

fn build(input: &Path, output: &Path, extra: &[&str]) -> anyhow::Result<PathBuf> {
    let mut argv = vec!["build".to_owned(), input.display().to_string()];
    argv.extend(["-o".to_owned(), output.display().to_string()]);
    argv.extend(extra.iter().map(|s| (*s).to_owned()));
    let args = Build::try_parse_from(argv)?.args;
    run_build(&args, &NoProgress)?;
    Ok(output.to_path_buf())
}

fn served(path: &Path) -> anyhow::Result<Arc<ServedModel>> {
    let archive = Archive::open(path)?;
    Ok(Arc::new(ServedModel::from_archive("seed", &archive)?))
}

fn write(corpus: &Path, target: &str, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = corpus.join(target);
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join(name), bytes)?;
    println!("{target}/{name}: {} bytes", bytes.len());
    Ok(())
}
