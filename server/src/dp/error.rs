//! Errors of the differential point builder: malformed patch files, unusable meshes, bad
//! parameters and codec failures. Every one carries enough context to act on.

use cas_protocol::dp::DpCodecError;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum DpError {
    /// A `.bpt` patch file that does not follow the format (line numbers are one-based).
    #[error("patch file line {line}: {message}")]
    PatchFormat { line: usize, message: String },
    #[error("reading patch file: {0}")]
    Io(#[from] std::io::Error),
    /// A mesh input that cannot give any differential point.
    #[error("mesh: {0}")]
    Mesh(String),
    #[error("parameter {name} = {value}: {reason}")]
    BadParam {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error(
        "{per_side} samples per patch side would sample {samples} points from {patches} patches \
         (about {estimated_mib} MiB to build); at most {max_samples} are allowed, i.e. \
         --patch-samples {max_per_side} or fewer"
    )]
    TooManySamples {
        per_side: u32,
        patches: usize,
        samples: u64,
        estimated_mib: u64,
        max_samples: u64,
        max_per_side: u32,
    },
    #[error("input has no surface to sample ({0})")]
    Empty(&'static str),
    #[error("DP codec: {0}")]
    Codec(#[from] DpCodecError),
    /// An encoded DP set that cannot be read back.
    #[error("DP set bytes: {0}")]
    Malformed(String),
}
