//! Contact databases for whole object sets: which meshes a batch holds
//! ([`collect_meshes`]: a folder, recursively, or a list file), which of
//! them a shard takes ([`shard_of`]: by the SHA-256 of the file's bytes, so
//! adding a mesh moves no other), and the manifest a batch writes and
//! [`merge`] joins ([`Manifest`]: one entry per mesh, its error if it
//! failed).
//!
//! Owns the batch's bookkeeping. Does not own generating one database
//! (`load_or_generate` in the parent module), scheduling (Slurm job
//! arrays, Kubernetes indexed Jobs: `deploy/`), or the CLI's progress and
//! exit codes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Mesh file extensions a folder is searched for (case-insensitive).
pub const MESH_EXTENSIONS: &[&str] = &["obj", "stl", "ply"];

/// What is wrong with a batch's input or manifests.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// A folder, list or mesh could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// `--shard I/N` that is not `0 <= I < N`.
    #[error("shard {0}: expected I/N with 0 <= I < N")]
    Shard(String),
    /// A manifest that does not parse.
    #[error("{}: not a graspgen manifest: {problem}", path.display())]
    Manifest {
        /// The file.
        path: PathBuf,
        /// Why.
        problem: String,
    },
    /// Manifests of different grids, or two entries of one mesh that
    /// disagree.
    #[error("{0}")]
    Mismatch(String),
}

/// The meshes of `input`: a folder (recursively, files with a
/// [`MESH_EXTENSIONS`] extension, in sorted order) or a list file (one path
/// per line, relative to the list's folder; blank lines and `#` comments
/// skipped). Paths come back as found, the folder's or the list's prefix
/// kept, so that every shard names a mesh the same way.
pub fn collect_meshes(input: &Path) -> Result<Vec<PathBuf>, BatchError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| BatchError::Io { path, source }
    };
    if input.is_dir() {
        let mut out = Vec::new();
        let mut stack = vec![input.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).map_err(io(&d))? {
                let p = e.map_err(io(&d))?.path();
                if p.is_dir() {
                    stack.push(p);
                } else if p
                    .extension()
                    .and_then(|x| x.to_str())
                    .is_some_and(|x| MESH_EXTENSIONS.contains(&x.to_ascii_lowercase().as_str()))
                {
                    out.push(p);
                }
            }
        }
        out.sort();
        return Ok(out);
    }
    let text = std::fs::read_to_string(input).map_err(io(input))?;
    let base = input.parent().unwrap_or(Path::new(""));
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let p = Path::new(l);
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        })
        .collect())
}

/// `I/N` to `(I, N)`.
pub fn parse_shard(s: &str) -> Result<(usize, usize), BatchError> {
    let bad = || BatchError::Shard(s.to_string());
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n) = (
        i.trim().parse::<usize>().map_err(|_| bad())?,
        n.trim().parse::<usize>().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The SHA-256 of a file's bytes, hex.
pub fn file_hash(path: &Path) -> Result<String, BatchError> {
    let bytes = std::fs::read(path).map_err(|source| BatchError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let d: [u8; 32] = Sha256::digest(&bytes).into();
    Ok(d.iter().map(|b| format!("{b:02x}")).collect())
}

/// The shard of `n` a file with this [`file_hash`] belongs to: its first 16
/// hex digits as a number, modulo `n`. Content, not position: adding or
/// removing a mesh moves no other one.
pub fn shard_of(file_hash: &str, n: usize) -> usize {
    let v = u64::from_str_radix(file_hash.get(..16).unwrap_or("0"), 16).unwrap_or(0);
    (v % n.max(1) as u64) as usize
}

/// One mesh of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// The mesh, as the batch named it.
    pub mesh: String,
    /// SHA-256 of the mesh file's bytes.
    pub file_hash: String,
    /// The database file, relative to the database folder (none on error).
    pub db: Option<String>,
    /// Content hash of the canonical mesh.
    pub mesh_hash: Option<String>,
    /// Faces of the mesh as loaded.
    pub faces: usize,
    /// Rays cast.
    pub rays: u64,
    /// Hits found.
    pub hits: u64,
    /// Antipodal pairs.
    pub pairs: u64,
    /// Why the mesh failed, if it did.
    pub error: Option<String>,
    /// Why an existing database file for it was not used (corrupt, another
    /// version) and was generated again (run-dependent, left out when
    /// compared).
    pub replaced: Option<String>,
    /// Wall-clock seconds (left out when manifests are compared).
    pub seconds: f64,
    /// `hit` or `miss` (run-dependent, left out when compared).
    pub cache: Option<String>,
}

/// A batch's manifest: the grid and one entry per mesh, sorted by mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Format version (1).
    pub version: u32,
    /// Grid spacing (m).
    pub resolution: f64,
    /// `aabb` or `pca`.
    #[serde(rename = "box")]
    pub box_kind: String,
    /// `I/N` for one shard's manifest; none for a whole batch or a merge.
    pub shard: Option<String>,
    /// Meshes in the batch (all shards).
    pub meshes: usize,
    /// Entries with an error.
    pub failed: usize,
    /// The entries.
    pub entries: Vec<Entry>,
}

impl Manifest {
    /// Sorts the entries and counts the failures.
    pub fn finish(mut self) -> Manifest {
        self.entries.sort_by(|a, b| a.mesh.cmp(&b.mesh));
        self.failed = self.entries.iter().filter(|e| e.error.is_some()).count();
        self
    }

    /// The manifest without its run-dependent fields (seconds, cache,
    /// replaced):
    /// what two runs of the same batch must agree on.
    pub fn comparable(&self) -> Manifest {
        let mut m = self.clone();
        for e in &mut m.entries {
            e.seconds = 0.0;
            e.cache = None;
            e.replaced = None;
        }
        m
    }

    /// Reads a manifest file.
    pub fn read(path: &Path) -> Result<Manifest, BatchError> {
        let text = std::fs::read_to_string(path).map_err(|source| BatchError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|e| BatchError::Manifest {
            path: path.to_path_buf(),
            problem: e.to_string(),
        })
    }
}

/// Joins shard manifests into the whole batch's: the same grid, every
/// entry once (a mesh in two shards must agree but for its run-dependent
/// fields), sorted by mesh, `shard` none.
pub fn merge(parts: &[Manifest]) -> Result<Manifest, BatchError> {
    let Some(first) = parts.first() else {
        return Err(BatchError::Mismatch("no manifest to merge".into()));
    };
    let mut entries: Vec<Entry> = Vec::new();
    for p in parts {
        if p.resolution != first.resolution || p.box_kind != first.box_kind {
            return Err(BatchError::Mismatch(format!(
                "manifests of different grids: {} m {} and {} m {}",
                first.resolution, first.box_kind, p.resolution, p.box_kind
            )));
        }
        for e in &p.entries {
            match entries.iter().find(|x| x.mesh == e.mesh) {
                Some(x) => {
                    let strip = |e: &Entry| Entry {
                        seconds: 0.0,
                        cache: None,
                        replaced: None,
                        ..e.clone()
                    };
                    if strip(x) != strip(e) {
                        return Err(BatchError::Mismatch(format!(
                            "{}: two manifests disagree about it",
                            e.mesh
                        )));
                    }
                }
                None => entries.push(e.clone()),
            }
        }
    }
    Ok(Manifest {
        version: 1,
        resolution: first.resolution,
        box_kind: first.box_kind.clone(),
        shard: None,
        meshes: parts.iter().map(|p| p.meshes).max().unwrap_or(0),
        failed: 0,
        entries,
    }
    .finish())
}
