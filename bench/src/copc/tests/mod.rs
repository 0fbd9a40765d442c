//! Tests of the COPC reader, decoder and stream model on the two real files in
//! `shared/data/lidar` (skipped with a note where they are missing), plus corrupted copies
//! parsed from memory.

use std::path::{Path, PathBuf};

use super::CopcFile;

mod corrupt;
mod decode;
mod read;
mod stream;

/// Both files: lion-takanawa (format 7, RGB, one octree level under the root) and lone-star
/// (format 6, georeferenced, two levels).
const FILES: [&str; 2] = ["lion-takanawa.copc.laz", "lone-star.copc.laz"];

fn data_path(name: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/lidar")
        .join(name);
    if path.exists() {
        Some(path)
    } else {
        eprintln!("note: {} is missing; skipping", path.display());
        None
    }
}

fn open(name: &str) -> Option<CopcFile> {
    data_path(name).map(|p| CopcFile::open(&p).expect("real COPC file parses"))
}

fn bytes(name: &str) -> Option<Vec<u8>> {
    data_path(name).map(|p| std::fs::read(p).expect("readable"))
}
