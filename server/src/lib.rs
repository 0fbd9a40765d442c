//! `cas-server` turns real scans into `.cas` archives and streams them. It owns the importers
//! (PLY, OBJ, OFF, PCD, LAS/LAZ/COPC, XYZ, Stanford `.conf`), normal estimation, the statistical
//! point builder (thesis §3.2.1, §4.2), the archive format, the quality measures of §6.2.3, and
//! the streaming server. Everything a client sees goes through `cas-protocol`.

pub mod archive;
pub mod cli;
pub mod cut;
pub mod dp;
pub mod eval;
pub mod import;
pub mod net;
pub mod normals;
pub mod serve;
pub mod shadow;
pub mod sp;
