//! QSplat 1.0 (Rusinkiewicz & Levoy, SIGGRAPH 2000): a reader for its real `.qs` files
//! ([`QsModel::parse`]), a model of how Streaming QSplat fetches a file's groups for a view
//! ([`QsStream`]) and a software splat renderer of the cut it draws ([`splat`]).
//!
//! The format and the viewer's rules were taken from the description in
//! `shared/data/peers/qsplat/README.md` and the 1.0 source; no code was copied.

pub mod error;
pub mod model;
pub mod normal_code;
pub mod read;
pub mod sphere_code;
pub mod splat;
pub mod stream;

pub use error::QsError;
pub use model::{HEADER_BYTES, QsCounts, QsModel, QsNode};
pub use stream::{QsRules, QsStream, QsUpdate};
