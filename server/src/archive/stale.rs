//! Temporary files and folders of writes that never finished. An archive write holds an
//! exclusive lock on its temporary file until the rename, and a job build without
//! `--work-dir` one on a lock file in its temporary work folder until it ends; a process killed
//! mid-write (SIGKILL, out of memory, a power cut) releases the lock but leaves the file or
//! the folder, which for a large scan holds gigabytes. The next archive write into the same
//! directory removes them: unlocked, and old enough that their writer is not between creating
//! and locking them.

use std::fs::{self, File, TryLockError};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Name prefix of an archive write's temporary file.
pub(crate) const TEMP_PREFIX: &str = ".cas.tmp";
/// Name prefix of a job build's temporary work folder.
pub(crate) const BUILD_DIR_PREFIX: &str = ".cas-build-";
/// The lock file inside such a folder.
const BUILD_DIR_LOCK: &str = ".lock";

/// A temporary file younger than this may belong to a write that has not locked it yet.
const MIN_AGE: Duration = Duration::from_secs(60);

/// Takes the lock that marks `file` as in use, for as long as it stays open. A file system
/// without locks gets none; the clean-up then removes nothing there either.
pub(crate) fn hold(file: &File, path: &Path) {
    if let Err(e) = file.try_lock() {
        tracing::debug!(path = %path.display(), "not locked: {e}");
    }
}

/// Creates and locks the lock file of a job build's temporary work folder; the folder counts
/// as in use while the returned file is open.
pub(crate) fn lock_build_dir(dir: &Path) -> std::io::Result<File> {
    let path = dir.join(BUILD_DIR_LOCK);
    let file = File::create(&path)?;
    hold(&file, &path);
    Ok(file)
}

/// Removes the abandoned temporary files and work folders in `dir` and returns their paths.
/// Errors (a file another user owns, a directory that cannot be listed) leave things alone:
/// cleaning up is a courtesy, never a reason for a build to fail.
pub(crate) fn remove_abandoned_temps(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = fs::read_dir(dir) else {
        return Vec::new();
    };
    let now = SystemTime::now();
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let path = entry.path();
        let gone = if name.starts_with(TEMP_PREFIX) {
            is_abandoned(&path, now) && fs::remove_file(&path).is_ok()
        } else if name.starts_with(BUILD_DIR_PREFIX) {
            // Only a folder with our lock file in it: anything else is not ours to remove.
            is_dir(&path)
                && is_abandoned(&path.join(BUILD_DIR_LOCK), now)
                && fs::remove_dir_all(&path).is_ok()
        } else {
            false
        };
        if gone {
            tracing::info!(
                path = %path.display(),
                "removed what a build that did not finish left behind"
            );
            removed.push(path);
        }
    }
    removed
}

fn is_dir(path: &Path) -> bool {
    fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_dir())
}

fn is_abandoned(path: &Path, now: SystemTime) -> bool {
    let Ok(meta) = fs::symlink_metadata(path) else {
        return false;
    };
    if !meta.file_type().is_file() {
        return false;
    }
    let old_enough = meta
        .modified()
        .ok()
        .and_then(|m| now.duration_since(m).ok())
        .is_some_and(|age| age >= MIN_AGE);
    if !old_enough {
        return false;
    }
    let Ok(file) = File::open(path) else {
        return false;
    };
    // Held by a live writer: WouldBlock. The lock goes when `file` drops.
    match file.try_lock() {
        Ok(()) => true,
        Err(TryLockError::WouldBlock | TryLockError::Error(_)) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aged(path: &Path, age: Duration) -> File {
        let file = File::create(path).unwrap();
        file.set_modified(SystemTime::now() - age).unwrap();
        file
    }

    #[test]
    fn only_old_unlocked_temporary_files_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let abandoned = dir.path().join(".cas.tmpDEAD");
        drop(aged(&abandoned, Duration::from_secs(3600)));
        let held = dir.path().join(".cas.tmpLIVE");
        let writer = aged(&held, Duration::from_secs(3600));
        writer.lock().unwrap();
        let fresh = dir.path().join(".cas.tmpNEW");
        drop(aged(&fresh, Duration::ZERO));
        let other = dir.path().join("model.cas.tmp-not-ours");
        drop(aged(&other, Duration::from_secs(3600)));

        let removed = remove_abandoned_temps(dir.path());
        assert_eq!(removed, vec![abandoned.clone()]);
        assert!(!abandoned.exists());
        assert!(held.exists(), "a live writer's file stays");
        assert!(
            fresh.exists(),
            "a file its writer may not have locked yet stays"
        );
        assert!(other.exists());

        writer.unlock().unwrap();
        assert!(remove_abandoned_temps(dir.path()).contains(&held));
    }

    #[test]
    fn only_abandoned_build_folders_with_our_lock_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let abandoned = dir.path().join(".cas-build-DEAD");
        fs::create_dir_all(abandoned.join("subtrees")).unwrap();
        fs::write(abandoned.join("subtrees/0.bin"), b"partial").unwrap();
        drop(aged(&abandoned.join(".lock"), Duration::from_secs(3600)));
        let live = dir.path().join(".cas-build-LIVE");
        fs::create_dir(&live).unwrap();
        let lock = lock_build_dir(&live).unwrap();
        lock.set_modified(SystemTime::now() - Duration::from_secs(3600))
            .unwrap();
        let foreign = dir.path().join(".cas-build-no-lock");
        fs::create_dir(&foreign).unwrap();

        assert_eq!(remove_abandoned_temps(dir.path()), vec![abandoned.clone()]);
        assert!(!abandoned.exists());
        assert!(live.exists(), "a running build's folder stays");
        assert!(
            foreign.exists(),
            "a folder without our lock file is not ours"
        );
        drop(lock);
        assert_eq!(remove_abandoned_temps(dir.path()), vec![live]);
    }

    #[test]
    fn a_missing_directory_is_not_an_error() {
        let dir = tempfile::tempdir().unwrap();
        assert!(remove_abandoned_temps(&dir.path().join("gone")).is_empty());
    }
}
