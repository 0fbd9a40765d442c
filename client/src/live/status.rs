//! Where a stream is and what it has received, as the front ends show and report it.

/// Where the stream is, as the page shows it.
#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    Connecting,
    Handshake,
    /// Greeted, no model asked for yet (a front end that lets the user pick).
    Connected,
    Opening,
    Resuming,
    Streaming,
    Reconnecting {
        attempt: u32,
    },
    Failed(String),
}

impl Status {
    pub fn label(&self) -> String {
        match self {
            Status::Connecting => "connecting".into(),
            Status::Handshake => "handshake".into(),
            Status::Connected => "connected".into(),
            Status::Opening => "opening model".into(),
            Status::Resuming => "resuming".into(),
            Status::Streaming => "streaming".into(),
            Status::Reconnecting { attempt } => format!("reconnecting (attempt {attempt})"),
            Status::Failed(why) => format!("failed: {why}"),
        }
    }
}

/// Totals over every connection of the page.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamTotals {
    pub updates: u64,
    pub splits: u64,
    pub merges: u64,
    /// Node record bytes received.
    pub payload_bytes: u64,
    pub connections: u32,
    /// Lost links after which the stream streamed again: resumed, or (a refused Resume, a
    /// model rebuilt under its name) opened afresh.
    pub resumes: u32,
    /// Ops applied (Root, Split, Merge).
    pub ops: u64,
    /// Node payload received again for nodes held when the link was lost: only a fresh
    /// reopen (a refused Resume, a model rebuilt under its name) sends any.
    pub resent_payload_bytes: u64,
    /// Light visibility values received (Shadows messages).
    pub shadow_values: u64,
}

/// The answer to the newest View answered so far.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Answer {
    pub view_seq: u32,
    pub converged: bool,
    pub ops: usize,
}
