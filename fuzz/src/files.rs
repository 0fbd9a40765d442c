//! What a user's files reach: the archive reader (and the checks a server makes before serving
//! one) and every single-file importer. Both read paths, so each input is written to a
//! scratch file first.

use std::path::PathBuf;
use std::sync::Arc;

use cas_protocol::msg::{RecordLayout, ServerMsg, encode_server, encode_update_packed};
use cas_server::archive::Archive;
use cas_server::cut::{CutMirror, ServedModel};
use cas_server::import::{ImportOptions, import_paths};

/// Extensions the import target picks from with its first byte (`.conf` names other files,
/// so it is left out).
const IMPORT_EXTENSIONS: [&str; 7] = ["ply", "obj", "off", "pcd", "xyz", "las", "laz"];

/// A file in this process's scratch folder (made on first use).
pub(crate) fn scratch_path(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cas-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    dir.join(name)
}

/// A file of the shared data the tests use, beside the repository.
pub(crate) fn shared_data(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(relative)
}

/// An archive as `cas-server serve` opens it: checked, made servable, then its startup
/// messages and first Update encoded as a session sends them.
pub fn archive(data: &[u8]) {
    let path = scratch_path("input.cas");
    std::fs::write(&path, data).expect("the scratch file is written");
    let Ok(archive) = Archive::open(&path) else {
        return;
    };
    let _ = archive.unified();
    let Ok(model) = ServedModel::from_archive("fuzz", &archive) else {
        return;
    };
    let model = Arc::new(model);
    let info = ServerMsg::ModelInfo(model.info());
    encode_server(&info).expect("ModelInfo encodes");
    let (_, first) = CutMirror::new(Arc::clone(&model));
    encode_update_packed(first, RecordLayout::of(model.codec())).expect("the first Update encodes");
}

/// The importer contains panics of the `laz` decoder (it panics on some corrupt chunks) and
/// reports them as the file's error; the fuzzer's own panic hook would abort before that
/// catch, so it is skipped for panics raised inside `laz` and kept for everything else.
fn contain_laz_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let outer = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !info.location().is_some_and(|l| l.file().contains("/laz-")) {
                outer(info);
            }
        }));
    });
}

/// One file of any importable format (chosen by the first byte), normals completed as a build
/// does.
pub fn import(data: &[u8]) {
    contain_laz_panics();
    let Some((&which, body)) = data.split_first() else {
        return;
    };
    let extension = IMPORT_EXTENSIONS[usize::from(which) % IMPORT_EXTENSIONS.len()];
    let path = scratch_path(&format!("input.{extension}"));
    std::fs::write(&path, body).expect("the scratch file is written");
    let Ok(cloud) = import_paths(std::slice::from_ref(&path), &ImportOptions::default()) else {
        return;
    };
    assert_eq!(
        cloud.normals.len(),
        cloud.positions.len(),
        "a normal per point"
    );
    assert!(
        cloud.positions.iter().flatten().all(|c| c.is_finite()),
        "non-finite coordinates survived the import"
    );
    if let Some(colors) = &cloud.colors {
        assert_eq!(colors.len(), cloud.positions.len(), "a colour per point");
    }
    if let Some(faces) = &cloud.faces {
        let n = cloud.positions.len() as u64;
        assert!(
            faces.iter().flatten().all(|&i| u64::from(i) < n),
            "a face index past the points"
        );
    }
}
