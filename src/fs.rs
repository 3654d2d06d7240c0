//! The ground floor's file helpers, the one place a file a user keeps is
//! written: [`write_atomic`] (temporary file in the same folder, fsync,
//! rename, folder fsync) and [`remove_orphans`] (the temporary files a
//! killed writer left). Owns nothing about what the bytes mean; the rooms
//! that write (`grasp_db`, `recording::tum`, `perception::cloud_io`,
//! `perception::detector::dataset`, the binary's plots) call it. The MCAP
//! writer streams into its own temporary file (`recording::BagWriter`)
//! with the same fsync-and-rename ending.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The folder `path` lives in (`.` for a bare name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `.<name>.` for a `path` whose file name is `name`: the prefix of its
/// temporary files and folders (which end in `.tmp`).
fn temp_prefix(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    format!(".{name}.")
}

/// Creates the folder of `path`, removes the orphans of its killed
/// writers, and gives the folder and the prefix of a new temporary entry.
fn prepare_beside(path: &Path) -> std::io::Result<(PathBuf, String)> {
    let dir = folder_of(path);
    std::fs::create_dir_all(&dir)?;
    remove_orphans(path);
    Ok((dir, temp_prefix(path)))
}

/// A temporary file beside `path` (`.<name>.XXXXXX.tmp`, folder created),
/// locked (an advisory exclusive lock) for as long as it is open: the mark
/// of a live writer that [`remove_orphans`] leaves alone. The orphans of
/// earlier, killed writers of `path` are removed first.
pub fn temp_beside(path: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let (dir, prefix) = prepare_beside(path)?;
    let tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .tempfile_in(&dir)?;
    // Where advisory locks are not supported the file is still written;
    // only its protection from a concurrent cleaner is lost.
    let _ = tmp.as_file().lock();
    Ok(tmp)
}

/// A temporary folder beside `path`, locked like [`temp_beside`]'s files
/// (the lock is held by the returned handle on the folder).
pub fn temp_dir_beside(path: &Path) -> std::io::Result<(tempfile::TempDir, Option<std::fs::File>)> {
    let (dir, prefix) = prepare_beside(path)?;
    let tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .tempdir_in(&dir)?;
    let lock = std::fs::File::open(tmp.path())
        .ok()
        .filter(|f| f.lock().is_ok());
    Ok((tmp, lock))
}

/// Write `bytes` to `path` atomically: a temporary file in the same
/// folder ([`temp_beside`]), fsync, rename over `path`, fsync of the
/// folder. A reader sees either the old file or the complete new one, never
/// a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = temp_beside(path)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    if let Ok(d) = std::fs::File::open(folder_of(path)) {
        // Directory fsync makes the rename durable; not supported everywhere.
        let _ = d.sync_all();
    }
    Ok(())
}

/// A temporary file or folder younger than this is never removed: it may
/// be one a writer has created and not yet locked (microseconds).
pub const ORPHAN_AGE: std::time::Duration = std::time::Duration::from_millis(100);

/// Removes the temporary files and folders that killed writers of `path`
/// left beside it (`.<name>.*.tmp`): those no live writer holds locked,
/// older than [`ORPHAN_AGE`]. Best effort: nothing here is an error.
pub fn remove_orphans(path: &Path) {
    let dir = folder_of(path);
    let prefix = temp_prefix(path);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for e in entries.flatten() {
        let n = e.file_name();
        let n = n.to_string_lossy();
        if !(n.starts_with(&prefix) && n.ends_with(".tmp")) {
            continue;
        }
        let old = e
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|m| m.elapsed().ok())
            .is_some_and(|age| age > ORPHAN_AGE);
        // Unlocked: its writer is gone (a lock dies with its process).
        let unlocked = std::fs::File::open(e.path()).is_ok_and(|f| f.try_lock().is_ok());
        if old && unlocked {
            let p = e.path();
            let _ = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
        }
    }
}
