//! Where the tests find the Stanford bunny: the repository's `data/` or the shared data folder
//! beside the checkout. Included by every test binary that builds from it.

use std::path::{Path, PathBuf};

/// `bunny.obj`, or `None` (with a note, so a skipped test says why) when neither has it.
pub fn bunny_obj() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let found = [
        root.join("../data/bunny.obj"),
        root.join("../../shared/data/meshes/bunny.obj"),
    ]
    .into_iter()
    .find(|p| p.exists());
    if found.is_none() {
        println!("bunny.obj not found (data/ or ../shared/data); skipping");
    }
    found
}
