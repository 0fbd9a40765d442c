//! The server's cut mirror driven by a client: the input is frames of client messages. Views
//! refine the bunny's cut, Resumes rebuild it from a named cut. Each Update, applied to a
//! plain set of node ids the way a client applies it, must give the length and digest it
//! carries, and may leave no node whose record was elided in the cut.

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
    let mut cut = Held::default();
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
            Ok(ClientMsg::Resume {
                cut: named, hollow, ..
            }) => {
                if let Ok((resumed, update)) =
                    CutMirror::resume(Arc::clone(&model), &named, &hollow)
                {
                    mirror = resumed;
                    cut = Held {
                        cut: named.iter().copied().collect(),
                        hollow: hollow.iter().copied().collect(),
                    };
                    assert_eq!(update.cut_digest, cut_digest(named.iter().copied()));
                    apply(&mut cut, &update);
                }
            }
            _ => {}
        }
        assert_eq!(mirror.cut_len(), cut.cut.len());
        assert_eq!(mirror.digest(), cut_digest(cut.cut.iter().copied()));
        let mirrored: HashSet<NodeId> = mirror.hollow_ids().collect();
        assert_eq!(mirrored, cut.hollow, "hollow sets");
    }
}

/// What a client holds: the cut, and the ancestors it holds without a record.
#[derive(Default)]
struct Held {
    cut: HashSet<NodeId>,
    hollow: HashSet<NodeId>,
}

/// Applies `update` as a client does, checking every op names what the cut holds and every
/// record is elided or sent as the protocol says.
fn apply(held: &mut Held, update: &Update) {
    let Held { cut, hollow } = held;
    for op in &update.ops {
        match op {
            DeltaOp::Root { record } => {
                cut.clear();
                hollow.clear();
                cut.insert(NodeId::ROOT);
                if record.is_none() {
                    hollow.insert(NodeId::ROOT);
                }
            }
            DeltaOp::Split { node, elided, .. } => {
                assert!(cut.remove(node), "split of {node:?}, not in the cut");
                let [a, b] = children(*node);
                assert!(
                    cut.insert(a) && cut.insert(b),
                    "{node:?}'s children already held"
                );
                for (child, gone) in [(a, elided.left), (b, elided.right)] {
                    if gone {
                        hollow.insert(child);
                    }
                }
            }
            DeltaOp::Merge { node, record } => {
                for child in children(*node) {
                    assert!(cut.remove(&child), "merge of {node:?} without {child:?}");
                    hollow.remove(&child);
                }
                assert!(cut.insert(*node));
                if record.is_some() {
                    assert!(hollow.remove(node), "record of {node:?}, which was held");
                }
            }
        }
    }
    assert_eq!(update.cut_len as usize, cut.len(), "cut length");
    assert_eq!(update.cut_digest, cut_digest(cut.iter().copied()), "digest");
    assert!(
        cut.iter().all(|id| !hollow.contains(id)),
        "a node without its record left in the cut"
    );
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
