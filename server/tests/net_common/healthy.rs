//! The client-side cut tracker that checks every Update, orbit cameras, and the healthy
//! clients that keep refining while a test abuses the server.

use std::collections::HashSet;
use std::time::Duration;

use cas_protocol::NodeId;
use cas_protocol::msg::{
    Camera, ClientMsg, DeltaOp, ModelInfo, Update, View, ViewMode, cut_digest,
};
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::timeout;

use super::{Client, Kind, STEP, TestServer};

/// The client's view of its cut, checked against every Update's length and digest.
#[derive(Debug, Default, Clone)]
pub struct CutTracker {
    pub cut: HashSet<NodeId>,
    /// Ancestors of the cut held without a record (elided).
    pub hollow: HashSet<NodeId>,
    pub record_len: Option<usize>,
    pub updates: usize,
    pub payload_bytes: usize,
}

impl CutTracker {
    pub fn resumed(cut: &[NodeId], hollow: &[NodeId]) -> Self {
        Self {
            cut: cut.iter().copied().collect(),
            hollow: hollow.iter().copied().collect(),
            ..Self::default()
        }
    }

    /// The Resume that names this cut.
    pub fn resume(&self, model: &str) -> ClientMsg {
        ClientMsg::Resume {
            model: model.into(),
            cut: self.cut.iter().copied().collect(),
            hollow: self.hollow.iter().copied().collect(),
        }
    }

    pub fn apply(&mut self, update: &Update) {
        for op in &update.ops {
            match op {
                DeltaOp::Root { record } => {
                    self.cut = HashSet::from([NodeId::ROOT]);
                    self.hollow.clear();
                    match record {
                        Some(record) => self.record_len = Some(record.len()),
                        None => {
                            self.hollow.insert(NodeId::ROOT);
                        }
                    }
                }
                DeltaOp::Split {
                    node,
                    children,
                    elided,
                } => {
                    assert!(self.cut.remove(node), "split of {node:?} not in the cut");
                    let [a, b] = node.children().expect("children ids");
                    assert!(self.cut.insert(a) && self.cut.insert(b));
                    for (child, gone) in [(a, elided.left), (b, elided.right)] {
                        if gone {
                            self.hollow.insert(child);
                        }
                    }
                    if let Some(len) = self.record_len {
                        assert_eq!(
                            children.len(),
                            elided.records_sent() * len,
                            "split payload size"
                        );
                    }
                }
                DeltaOp::Merge { node, record } => {
                    let [a, b] = node.children().expect("children ids");
                    assert!(
                        self.cut.remove(&a) && self.cut.remove(&b),
                        "merge of {node:?}"
                    );
                    self.hollow.remove(&a);
                    self.hollow.remove(&b);
                    assert!(self.cut.insert(*node));
                    if record.is_some() {
                        assert!(self.hollow.remove(node), "record of held {node:?}");
                    }
                }
            }
        }
        assert!(
            self.cut.iter().all(|id| !self.hollow.contains(id)),
            "a node without its record left in the cut"
        );
        assert_eq!(
            self.cut.len(),
            update.cut_len as usize,
            "cut length after update {}",
            update.seq
        );
        assert_eq!(
            cut_digest(self.cut.iter().copied()),
            update.cut_digest,
            "cut digest after update {}",
            update.seq
        );
        self.updates += 1;
        self.payload_bytes += update.payload_bytes();
    }
}

/// Camera number `step` of an orbit around the model at `dist` bounding-box radii.
pub fn orbit_view(info: &ModelInfo, seq: u32, step: u32, dist: f32) -> View {
    let q = &info.codec.quant;
    let centre: [f32; 3] = std::array::from_fn(|i| 0.5 * (q.bbox_min[i] + q.bbox_max[i]));
    let radius = (0..3)
        .map(|i| (q.bbox_max[i] - q.bbox_min[i]).powi(2))
        .sum::<f32>()
        .sqrt()
        * 0.5;
    let angle = step as f32 * 0.4;
    let d = dist * radius.max(1e-3);
    View {
        seq,
        camera: Camera {
            eye: [
                centre[0] + d * angle.cos(),
                centre[1] + 0.3 * d,
                centre[2] + d * angle.sin(),
            ],
            target: centre,
            up: [0.0, 1.0, 0.0],
            fov_y_rad: 0.9,
            near: 0.01 * d,
            far: 10.0 * d,
        },
        viewport_px: [256, 256],
        mode: ViewMode::ViewDependent,
        budget_bytes: None,
    }
}

/// A well-behaved client that orbits and checks every Update, until told to stop.
pub struct Healthy {
    stop: watch::Sender<bool>,
    task: JoinHandle<(usize, usize)>,
}

impl Healthy {
    pub async fn start(server: &TestServer, kind: Kind) -> Self {
        let mut client = Client::connect(server, kind).await;
        let (info, mut tracker) = client.open().await;
        let (stop, stopped) = watch::channel(false);
        let task = tokio::spawn(async move {
            let mut step = 0u32;
            let mut ops = 0usize;
            // At least a few updates, then until stopped.
            while step < 4 || !*stopped.borrow() {
                step += 1;
                // Alternate near and far so both splits and merges happen.
                let dist = if step % 6 < 3 { 1.5 } else { 4.0 };
                client
                    .send(&ClientMsg::View(orbit_view(&info, step, step, dist)))
                    .await;
                let update = client.expect_update().await;
                assert_eq!(update.view_seq, step);
                tracker.apply(&update);
                ops += update.ops.len();
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            client.ping(7).await;
            (tracker.updates, ops)
        });
        Self { stop, task }
    }

    /// Stops the client and returns how many updates it verified.
    pub async fn finish(self) -> usize {
        let _ = self.stop.send(true);
        let (verified, ops) = timeout(STEP, self.task)
            .await
            .expect("healthy client finished")
            .expect("healthy client");
        assert!(
            verified >= 5,
            "healthy client verified only {verified} updates"
        );
        // The orbit alternates near and far, so the cut really changes under the checks.
        assert!(ops > 0, "healthy client's views never changed its cut");
        verified
    }
}

/// Both healthy clients, one per transport.
pub struct HealthyPair(Healthy, Healthy);

impl HealthyPair {
    pub async fn start(server: &TestServer) -> Self {
        Self(
            Healthy::start(server, Kind::Tcp).await,
            Healthy::start(server, Kind::Ws).await,
        )
    }

    pub async fn finish(self) {
        self.0.finish().await;
        self.1.finish().await;
    }
}
