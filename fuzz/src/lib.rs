//! The fuzz targets: one function per decoder that a network peer or a file reaches, each
//! taking arbitrary bytes. They must never panic, and where a decoder accepts its input they
//! check what it promises (an accepted message encodes back to what decodes the same; a cut
//! mirror's Updates, applied to a cut, give the length and digest they carry).
//!
//! `libfuzzer/` runs them under libFuzzer (`scripts/fuzz.sh`); `tests/replay.rs` runs them
//! over the committed corpora and over every input that once failed, on the stable toolchain.

mod files;
mod mirror;
mod net;
mod records;

/// One fuzz target: its name (a folder under `corpus/` and `regressions/`, a binary under
/// `libfuzzer/fuzz_targets/`) and its body.
#[derive(Clone, Copy)]
pub struct Target {
    pub name: &'static str,
    pub run: fn(&[u8]),
}

/// Every target.
pub const TARGETS: &[Target] = &[
    Target {
        name: "frames",
        run: net::frames,
    },
    Target {
        name: "client_msg",
        run: net::client_msg,
    },
    Target {
        name: "server_msg",
        run: net::server_msg,
    },
    Target {
        name: "packed_update",
        run: net::packed_update,
    },
    Target {
        name: "records",
        run: records::records,
    },
    Target {
        name: "mirror",
        run: mirror::mirror,
    },
    Target {
        name: "archive",
        run: files::archive,
    },
    Target {
        name: "import",
        run: files::import,
    },
];

/// The target called `name`.
pub fn target(name: &str) -> Option<Target> {
    TARGETS.iter().copied().find(|t| t.name == name)
}

pub use files::{archive, import};
pub use mirror::mirror;
pub use net::{client_msg, frames, packed_update, server_msg};
pub use records::records;
