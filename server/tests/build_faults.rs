//! A build that dies or runs out of space while writing leaves nothing under the output name,
//! and an archive already there survives untouched. The file-size limit (`ulimit -f`) stands in
//! for a full disk: with SIGXFSZ at its default the kernel kills the build in the middle of a
//! write (as `kill -9` would, no cleanup runs); with SIGXFSZ ignored the write fails with EFBIG,
//! the same path as ENOSPC, and the build must report it and remove its temporary file. What
//! a killed build leaves, the next build into the same folder removes.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

mod bunny_source;

use bunny_source::bunny_obj;

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cas_server::archive::Archive;

/// `cas-server -q build INPUT -o OUTPUT` under a file-size limit of `limit_kib` KiB; with
/// `ignore_xfsz` the process ignores SIGXFSZ (inherited across exec) and sees EFBIG instead.
fn build_limited(input: &Path, output: &Path, limit_kib: u64, ignore_xfsz: bool) -> Output {
    let trap = if ignore_xfsz { "trap '' XFSZ; " } else { "" };
    Command::new("bash")
        .arg("-c")
        .arg(format!("ulimit -f {limit_kib}; {trap}exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_cas-server"))
        .args(["-q", "build"])
        .arg(input)
        .arg("-o")
        .arg(output)
        .output()
        .unwrap()
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A complete archive of the bunny in `dir`, built without a limit, and its bytes.
fn reference_build(input: &Path, dir: &Path) -> (PathBuf, Vec<u8>) {
    let path = dir.join("reference.cas");
    let out = Command::new(env!("CARGO_BIN_EXE_cas-server"))
        .args(["-q", "build"])
        .arg(input)
        .arg("-o")
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes)
}

#[test]
fn a_build_killed_mid_write_leaves_no_archive_under_the_output_name() {
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (_, reference) = reference_build(&input, dir.path());
    // A quarter of the archive: the kill lands in the middle of the section data.
    let limit_kib = (reference.len() as u64 / 4 / 1024).max(1);
    assert!(
        limit_kib * 1024 * 2 < reference.len() as u64,
        "bunny archive too small"
    );

    let work = tempfile::tempdir().unwrap();
    let output = work.path().join("bunny.cas");
    let out = build_limited(&input, &output, limit_kib, false);
    assert_eq!(
        out.status.signal(),
        Some(25), // SIGXFSZ
        "the build was meant to die in a write: {:?} {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!output.exists(), "a partial archive under the output name");
    // What is left is the temporary file the write had reached, cut at the limit, which no
    // reader takes for an archive.
    let left = names_in(work.path());
    assert_eq!(left.len(), 1, "{left:?}");
    assert!(left[0].starts_with(".cas.tmp"), "{left:?}");
    let tmp = work.path().join(&left[0]);
    assert_eq!(std::fs::metadata(&tmp).unwrap().len(), limit_kib * 1024);
    assert!(
        Archive::open(&tmp).is_err(),
        "a cut temporary file opened as an archive"
    );

    // A killed build's work folder, as a job build without --work-dir leaves it.
    let folder = work.path().join(".cas-build-killed");
    std::fs::create_dir(&folder).unwrap();
    std::fs::write(folder.join("part-0.bin"), b"partial").unwrap();
    std::fs::write(folder.join(".lock"), b"").unwrap();

    // A minute later (a fresh one may be a live writer's that has not locked it yet), the next
    // build into the same folder removes both, completes, and is byte-identical to the
    // reference.
    let hour_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
    for file in [tmp.clone(), folder.join(".lock")] {
        let handle = std::fs::File::options().write(true).open(&file).unwrap();
        handle.set_modified(hour_ago).unwrap();
    }
    let out = build_limited(&input, &output, 1 << 30, false);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(names_in(work.path()), vec!["bunny.cas".to_owned()]);
    assert_eq!(std::fs::read(&output).unwrap(), reference);
    Archive::open(&output).unwrap();
}

#[test]
fn a_build_out_of_space_says_so_removes_its_temporary_file_and_keeps_the_old_archive() {
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (_, reference) = reference_build(&input, dir.path());
    let limit_kib = (reference.len() as u64 / 4 / 1024).max(1);

    // Into an empty folder: a clear error naming the output, and the folder left empty.
    let work = tempfile::tempdir().unwrap();
    let output = work.path().join("bunny.cas");
    let out = build_limited(&input, &output, limit_kib, true);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{:?} {stderr}", out.status);
    assert!(
        stderr.contains("bunny.cas"),
        "the error names the output: {stderr}"
    );
    assert!(
        stderr.contains("File too large"),
        "the error says what failed: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(names_in(work.path()), Vec::<String>::new());

    // Over an archive already there (a rebuild): the old one is untouched and still opens.
    let previous = b"an earlier archive stands here".to_vec();
    std::fs::write(&output, &previous).unwrap();
    let out = build_limited(&input, &output, limit_kib, true);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(std::fs::read(&output).unwrap(), previous);
    assert_eq!(names_in(work.path()), vec!["bunny.cas".to_string()]);
    std::fs::write(&output, &reference).unwrap();
    let out = build_limited(&input, &output, limit_kib, true);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(std::fs::read(&output).unwrap(), reference);
    Archive::open(&output).unwrap();
}
