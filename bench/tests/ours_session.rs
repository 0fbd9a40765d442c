//! The in-process byte count of `cas_bench::ours` is what a real session puts on a socket: the
//! bunny served over loopback TCP to a real client connection, one View at three distances,
//! socket bytes received against the sweep's figures (Welcome, ModelInfo, the initial Update
//! and the view's Update, each framed).

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::sync::Arc;

use cas_bench::ours::OursModel;
use cas_bench::sweep::{SweepArgs, Systems, camera_at, run_sweep, write_csv};
use cas_client::connection::Connection;
use cas_protocol::msg::{ClientMsg, ServerMsg, View, ViewMode};
use cas_server::archive::Archive;
use cas_server::cli::build::{BuildOptions, build_archive};
use cas_server::cli::progress::NoProgress;
use cas_server::cut::ServedModel;
use cas_server::net::{self, Limits, Listeners, ModelEntry, ServerState};
use tokio::net::TcpListener;

/// The bundled bunny built into `dir`.
fn bunny_archive(dir: &Path) -> std::path::PathBuf {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/bunny.obj");
    std::fs::create_dir_all(dir).unwrap();
    let archive_path = dir.join("bunny.cas");
    let options = BuildOptions {
        params: cas_server::sp::BuildParams::default(),
        import: cas_server::import::ImportOptions::default(),
        point_map: false,
    };
    build_archive(&[input], &options, &archive_path, &NoProgress).unwrap();
    archive_path
}

#[test]
fn sweep_runs_against_the_real_qsplat_file() {
    let qs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/peers/qsplat/bunny.qs");
    if !qs.exists() {
        println!("{} not found; skipping", qs.display());
        return;
    }
    let dir = std::env::temp_dir().join(format!("cas-bench-sweep-{}", std::process::id()));
    let args = SweepArgs {
        systems: Systems::new(bunny_archive(&dir), Some(qs), None, "512x512"),
        distances: "2,48".into(),
        reference: None,
        images: None,
        csv: None,
    };
    let rows = run_sweep(&args).unwrap();
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert!(r.ours_scratch_packed < r.ours_scratch_plain, "{r:?}");
        assert!(
            r.ours_scratch_plain > r.ours_startup + r.ours_initial_packed,
            "{r:?}"
        );
        assert!(r.qsplat_scratch.is_some_and(|b| b > 40), "{r:?}");
    }
    // Far views need less of both systems; the step from near to far costs only merges.
    assert!(rows[1].ours_scratch_packed < rows[0].ours_scratch_packed);
    assert!(rows[1].qsplat_scratch < rows[0].qsplat_scratch);
    assert!(rows[1].ours_step_packed < rows[1].ours_scratch_packed);
    assert_eq!(
        rows[1].qsplat_step,
        Some(0),
        "a farther view needs no new QSplat groups"
    );
    let mut csv = Vec::new();
    write_csv(&rows, &mut csv).unwrap();
    assert_eq!(String::from_utf8(csv).unwrap().lines().count(), 3);
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sweep_bytes_equal_socket_bytes() {
    let dir = std::env::temp_dir().join(format!("cas-bench-ours-{}", std::process::id()));
    let archive_path = bunny_archive(&dir);
    let served =
        ServedModel::from_archive("bunny", &Archive::open(&archive_path).unwrap()).unwrap();
    let entry = ModelEntry::new(served);
    let state = ServerState::new("cas-server", vec![entry], Limits::default(), None).unwrap();
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("tcp://{}", listener.local_addr().unwrap());
    let listeners = Listeners {
        tcp: Some(listener),
        http: None,
        ..Listeners::default()
    };
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(net::run(listeners, Arc::new(state), async move {
        let _ = stopped.await;
    }));

    let ours = OursModel::open(&archive_path).unwrap();
    for (seq, distance) in [(1u32, 2.0f32), (2, 12.0), (3, 48.0)] {
        let camera = camera_at(ours.info(), distance);
        let (mut stream, first) = ours.open_stream().unwrap();
        let counted = ours.startup_bytes().unwrap()
            + first.packed
            + stream.view(camera, [1024, 1024]).unwrap().packed;

        let mut conn = Connection::connect(&url).await.unwrap();
        conn.send(&ClientMsg::hello("bytes")).await.unwrap();
        assert!(matches!(
            conn.recv().await.unwrap(),
            ServerMsg::Welcome { .. }
        ));
        conn.send(&ClientMsg::OpenModel {
            name: "bunny".into(),
        })
        .await
        .unwrap();
        assert!(matches!(
            conn.recv().await.unwrap(),
            ServerMsg::ModelInfo(_)
        ));
        assert!(matches!(conn.recv().await.unwrap(), ServerMsg::Update(_)));
        conn.send(&ClientMsg::View(View {
            seq,
            camera,
            viewport_px: [1024, 1024],
            mode: ViewMode::ViewDependent,
            budget_bytes: None,
        }))
        .await
        .unwrap();
        let ServerMsg::Update(update) = conn.recv().await.unwrap() else {
            panic!("expected an Update");
        };
        assert!(update.converged);
        assert_eq!(
            conn.bytes_in(),
            counted,
            "d = {distance}: socket bytes against the sweep's count"
        );
        conn.close().await;
    }
    let _ = stop.send(());
    let _ = std::fs::remove_dir_all(&dir);
}
