//! Messages the server sends: the handshake answer with its model list, the startup phase of
//! §5.2.1 (a model's codec: quantization and codebooks), cut deltas, errors and keep-alive.

use serde::{Deserialize, Serialize};

use crate::node_id::NodeId;
use crate::quant::{ModelCodec, ModelKind};

/// Everything the server can say to a client.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ServerMsg {
    Welcome {
        version: u32,
        server_name: String,
        models: Vec<ModelSummary>,
        /// Whether this session's Updates may come packed (the client asked and the server
        /// agrees).
        packed_updates: bool,
    },
    ModelInfo(ModelInfo),
    Update(Update),
    Error {
        code: ErrorCode,
        message: String,
    },
    Pong {
        nonce: u64,
    },
    Bye,
    /// Light visibility of nodes of the cut (after SetLight; appended variant, protocol 5).
    Shadows(super::ShadowUpdate),
}

/// One entry of the Welcome model list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelSummary {
    pub name: String,
    pub kind: ModelKind,
    pub nodes: u64,
    pub input_points: u64,
}

/// The startup phase of one model: everything needed to decode its node records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    pub name: String,
    pub codec: ModelCodec,
    pub nodes: u64,
    pub max_depth: u32,
    pub input_points: u64,
    /// The model's up axis when its source says (LIDAR and the Bezier teaset are z-up);
    /// `None`: a client guesses from the bounding box.
    pub up: Option<UpAxisHint>,
}

/// A model-local axis that points up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum UpAxisHint {
    Y,
    Z,
}

/// One step of the server's mirror of the client's cut; applying `ops` in order to the
/// client's cut must give `cut_len` nodes with digest `cut_digest`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Update {
    /// Per-session update counter, from 0.
    pub seq: u64,
    /// `seq` of the View this answers (0 for the initial/resume update).
    pub view_seq: u32,
    pub ops: Vec<DeltaOp>,
    pub cut_len: u32,
    /// See [`crate::msg::cut_digest`].
    pub cut_digest: u64,
    /// False when the byte budget stopped refinement before the cut met the view.
    pub converged: bool,
}

/// One change of the cut. Node ids are heap ids, so children and parents need no bytes.
///
/// **Elided records.** A node that an Update creates (the Root, or a child of a Split) and
/// splits again in the same Update is never drawn, so its record does not travel: the client
/// holds it *hollow* (in the tree, without a record). A hollow node is never in the cut after
/// an Update. A Merge into a hollow node that stays in the cut carries its record; a Merge into
/// a hollow node that a later Merge of the same Update folds away carries none.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DeltaOp {
    /// First update of a session: the cut becomes {root}; `record` is the root's node record
    /// (`None` when the same Update splits the root).
    Root { record: Option<Vec<u8>> },
    /// `node` leaves the cut, `2n` and `2n+1` enter; `children` = the records of the children
    /// not `elided`, left before right.
    Split {
        node: NodeId,
        children: Vec<u8>,
        elided: Elided,
    },
    /// The two children of `node` leave the cut and `node` re-enters. The client keeps every
    /// ancestor of its cut, so `record` is `None` unless the client holds `node` hollow.
    Merge {
        node: NodeId,
        record: Option<Vec<u8>>,
    },
}

/// Which children of a Split travel without a record, because the same Update splits them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Elided {
    pub left: bool,
    pub right: bool,
}

impl Elided {
    /// Both records travel.
    pub const NONE: Elided = Elided {
        left: false,
        right: false,
    };

    /// How many children records the Split carries.
    pub fn records_sent(self) -> usize {
        2 - usize::from(self.left) - usize::from(self.right)
    }
}

impl DeltaOp {
    /// A Split carrying both children's records.
    pub fn split(node: NodeId, children: Vec<u8>) -> Self {
        DeltaOp::Split {
            node,
            children,
            elided: Elided::NONE,
        }
    }

    /// A Merge into a node the client holds with its record.
    pub fn merge(node: NodeId) -> Self {
        DeltaOp::Merge { node, record: None }
    }
}

/// Machine-readable reason of a [`ServerMsg::Error`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ErrorCode {
    BadVersion,
    UnknownModel,
    BadView,
    BadResume,
    FrameTooLarge,
    Malformed,
    RateLimited,
    TooManyClients,
    MemoryLimit,
    Internal,
    NoModelOpen,
    /// A SetLight the server cannot use (not finite, no radius for soft shadows, a
    /// differential model).
    BadLight,
    /// This server needs a token (Hello's `token`) and none was given, or it was not signed
    /// by this server's key, has expired, or does not grant the model asked for.
    Unauthorized,
}

impl ErrorCode {
    /// Every code, for metrics that report a counter per code.
    pub const ALL: [ErrorCode; 13] = [
        ErrorCode::BadVersion,
        ErrorCode::UnknownModel,
        ErrorCode::BadView,
        ErrorCode::BadResume,
        ErrorCode::FrameTooLarge,
        ErrorCode::Malformed,
        ErrorCode::RateLimited,
        ErrorCode::TooManyClients,
        ErrorCode::MemoryLimit,
        ErrorCode::Internal,
        ErrorCode::NoModelOpen,
        ErrorCode::BadLight,
        ErrorCode::Unauthorized,
    ];

    /// Stable snake_case name (metric labels, logs).
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorCode::BadVersion => "bad_version",
            ErrorCode::UnknownModel => "unknown_model",
            ErrorCode::BadView => "bad_view",
            ErrorCode::BadResume => "bad_resume",
            ErrorCode::FrameTooLarge => "frame_too_large",
            ErrorCode::Malformed => "malformed",
            ErrorCode::RateLimited => "rate_limited",
            ErrorCode::TooManyClients => "too_many_clients",
            ErrorCode::MemoryLimit => "memory_limit",
            ErrorCode::Internal => "internal",
            ErrorCode::NoModelOpen => "no_model_open",
            ErrorCode::BadLight => "bad_light",
            ErrorCode::Unauthorized => "unauthorized",
        }
    }
}

impl Update {
    /// Node payload bytes carried by this update (what a byte budget limits).
    pub fn payload_bytes(&self) -> usize {
        self.ops
            .iter()
            .map(|op| match op {
                DeltaOp::Root { record } | DeltaOp::Merge { record, .. } => {
                    record.as_ref().map_or(0, Vec::len)
                }
                DeltaOp::Split { children, .. } => children.len(),
            })
            .sum()
    }
}
