//! The server's cut mirror driven by a client: the input is frames of client messages. Views
//! refine the bunny's cut, Resumes rebuild it from a named cut. Each Update, applied to a
//! plain set of node ids the way a client applies it, must give the length and digest it
//! carries.

use std::collections::HashSet;
use std::sync::{Arc, OnceLock};

use cas_protocol::frame;
use cas_protocol::msg::{ClientMsg, DeltaOp, Update, cut_digest, decode_client};
use cas_protocol::node_id::NodeId;
use cas_server::cut::{CutMirror, ServedModel};

/// Messages of one input that are acted on (a View of a large viewport costs milliseconds).
const MAX_MESSAGES: usize = 32;

pub fn mirror(data: &[u8]) {
    let model = Arc::clone(bunny());
    let (mut mirror, first) = CutMirror::new(Arc::clone(&model));
    let mut cut = HashSet::new();
    apply(&mut cut, &first);
    let mut rest = data;
    for _ in 0..MAX_MESSAGES {
        let Ok((payload, used)) = frame::parse(rest) else {
            return;
        };
        rest = &rest[used..];
        match decode_client(payload) {
            Ok(ClientMsg::View(view)) => {
                if let Ok(update) = mirror.apply_view(&view) {
                    apply(&mut cut, &update);
                }
            }
            Ok(ClientMsg::Resume { cut: named, .. }) => {
                if let Ok((resumed, update)) = CutMirror::resume(Arc::clone(&model), &named) {
                    mirror = resumed;
                    cut = named.iter().copied().collect();
                    assert_eq!(update.cut_digest, cut_digest(named.iter().copied()));
                    apply(&mut cut, &update);
                }
            }
            _ => {}
        }
        assert_eq!(mirror.cut_len(), cut.len());
        assert_eq!(mirror.digest(), cut_digest(cut.iter().copied()));
    }
}

/// Applies `update` as a client does, checking every op names what the cut holds.
fn apply(cut: &mut HashSet<NodeId>, update: &Update) {
    for op in &update.ops {
        match op {
            DeltaOp::Root { .. } => {
                cut.clear();
                cut.insert(NodeId::ROOT);
            }
            DeltaOp::Split { node, .. } => {
                assert!(cut.remove(node), "split of {node:?}, not in the cut");
                let [a, b] = children(*node);
                assert!(
                    cut.insert(a) && cut.insert(b),
                    "{node:?}'s children already held"
                );
            }
            DeltaOp::Merge { node } => {
                for child in children(*node) {
                    assert!(cut.remove(&child), "merge of {node:?} without {child:?}");
                }
                assert!(cut.insert(*node));
            }
        }
    }
    assert_eq!(update.cut_len as usize, cut.len(), "cut length");
    assert_eq!(update.cut_digest, cut_digest(cut.iter().copied()), "digest");
}

fn children(id: NodeId) -> [NodeId; 2] {
    [NodeId(id.0 << 1), NodeId((id.0 << 1) | 1)]
}

/// The bunny as the server serves it, built once per process from the real mesh.
fn bunny() -> &'static Arc<ServedModel> {
    static MODEL: OnceLock<Arc<ServedModel>> = OnceLock::new();
    MODEL.get_or_init(|| {
        let path = crate::files::scratch_path("bunny.cas");
        let options = cas_server::cli::build::BuildOptions {
            params: cas_server::sp::BuildParams::default(),
            import: cas_server::import::ImportOptions::default(),
            point_map: false,
        };
        cas_server::cli::build::build_archive(
            &[crate::files::shared_data("meshes/bunny.obj")],
            &options,
            &path,
            &cas_server::cli::progress::NoProgress,
        )
        .expect("the bunny builds");
        let archive = cas_server::archive::Archive::open(&path).expect("the bunny opens");
        Arc::new(ServedModel::from_archive("bunny", &archive).expect("the bunny serves"))
    })
}
