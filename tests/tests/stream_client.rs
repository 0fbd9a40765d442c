//! The viewer's streaming client over both transports against an in-process `cas-server`
//! (bunny archive, loopback port 0): the blocking StreamClient used by `cas-desktop render`
//! converges to the same cut over `tcp://`, bare `HOST:PORT` and `ws://…/ws`, with byte
//! counters that include framing; and the window-free viewer controller connects over
//! WebSocket without blocking and mirrors the cut into a node store.

mod render_common;

use std::time::{Duration, Instant};

use cas_client::app::controller::{Controller, ViewRequest, ViewerStream};
use cas_client::app::stream::StreamClient;
use cas_client::render::NodeStore;
use cas_client::render::orbit::UpAxis;
use cas_protocol::msg::ViewMode;
use render_common::*;

const SIZE: [u32; 2] = [256, 256];
const GUARD: Duration = Duration::from_secs(120);

fn bunny_server() -> Option<RenderServer> {
    let source = data_or_shared("bunny.obj", "meshes/bunny.obj")?;
    Some(RenderServer::start("bunny", &source))
}

#[test]
fn stream_client_converges_to_the_same_cut_over_tcp_and_websocket() {
    let Some(server) = bunny_server() else { return };
    let bare = server.url().trim_start_matches("tcp://").to_owned();
    let mut cuts = Vec::new();
    for url in [server.url(), bare, server.ws_url()] {
        let mut client = StreamClient::connect(&url, "transport-test").expect("connect");
        assert_eq!(client.models.len(), 1, "{url}");
        let info = client.open("bunny").expect("open").clone();
        let camera = fitted_camera(&info, UpAxis::Y);
        client
            .converge(&camera, SIZE, None, GUARD)
            .expect("converge");
        let session = client.session().expect("session");
        let (bytes_in, bytes_out) = (client.bytes_in(), client.bytes_out());
        println!(
            "{url}: cut {} nodes, {} payload B, {bytes_in} B in, {bytes_out} B out",
            session.cut_len(),
            client.stats.payload_bytes
        );
        assert!(session.cut_len() > 1, "{url}: never refined");
        // Updates travel packed (the client asks for it): the socket carried fewer bytes than
        // the node payloads it delivered, startup and framing included.
        assert!(
            bytes_in > 0 && bytes_in < client.stats.payload_bytes,
            "{url}"
        );
        assert!(bytes_out > 0, "{url}");
        cuts.push((session.cut_len(), session.digest()));
    }
    assert!(cuts.windows(2).all(|w| w[0] == w[1]), "{cuts:?}");
}

#[test]
fn controller_streams_over_websocket_into_a_node_store() {
    let Some(server) = bunny_server() else { return };
    let mut ctl = Controller::new(server.ws_url());
    let mut store = NodeStore::new();
    ctl.connect_and_open("bunny");
    assert!(ctl.is_connecting());
    let deadline = Instant::now() + GUARD;
    let mut opened = false;
    // Until some View has been answered by a refining Update.
    while ctl
        .client()
        .and_then(ViewerStream::session)
        .is_none_or(|s| s.cut_len() <= 1)
    {
        assert!(
            Instant::now() < deadline,
            "{} / {:?}",
            ctl.status,
            ctl.error
        );
        assert_eq!(ctl.error, None);
        let camera = ctl
            .client()
            .and_then(ViewerStream::info)
            .map(|info| fitted_camera(info, UpAxis::Y));
        let view = camera.map(|camera| ViewRequest {
            camera,
            viewport_px: SIZE,
            mode: ViewMode::ViewDependent,
            budget_bytes: None,
        });
        opened |= ctl
            .pump(Some(Duration::from_millis(200)), Some(&mut store), view)
            .model_opened;
    }
    assert!(opened);
    let client = ctl.client().expect("connected");
    let session = client.session().expect("session");
    assert_eq!(store.len(), session.cut_len());
    assert!(client.bytes_in() > 0);
    assert!(ctl.status.starts_with("bunny:"), "{}", ctl.status);
}
