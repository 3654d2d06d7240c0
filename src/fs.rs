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

/// Write `bytes` to `path` atomically: a temporary file in the same
/// folder, fsync, rename over `path`, fsync of the folder. A reader sees
/// either the old file or the complete new one, never a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".tmp")
        .tempfile_in(&dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    if let Ok(d) = std::fs::File::open(&dir) {
        // Directory fsync makes the rename durable; not supported everywhere.
        let _ = d.sync_all();
    }
    Ok(())
}

/// A temporary file of [`write_atomic`] lives for one write (seconds); one
/// older than this was left by a killed writer.
pub const ORPHAN_AGE: std::time::Duration = std::time::Duration::from_secs(600);

/// Removes the temporary files that killed writers of `path` left beside
/// it (`.<name>.*.tmp`, older than [`ORPHAN_AGE`]); a live writer's
/// younger file is left alone. Best effort: nothing here is an error.
pub fn remove_orphans(path: &Path) {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else {
        return;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let prefix = format!(".{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else {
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
        if old {
            let _ = std::fs::remove_file(e.path());
        }
    }
}
