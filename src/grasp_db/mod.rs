//! The contact database file: a checked header over a postcard payload,
//! written atomically, reused as a cache keyed by mesh content and grid
//! parameters.
//!
//! Owns: the on-disk format, reading and verifying it, atomic writes, cache
//! file naming, the load-or-generate policy of `graspgen`, the CSV
//! exports of rays and contacts, and the bookkeeping of batches over
//! object sets ([`batch`]: which meshes, which shard, the manifest). Does
//! not own: the geometry (see `mesh`, `contact`).
//!
//! # Format, version 1 (all integers little-endian)
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `AGRASPDB` |
//! | 8 | 4 | format version (`1`) |
//! | 12 | 4 | reserved, zero |
//! | 16 | 32 | mesh content hash (SHA-256 of the canonical geometry) |
//! | 48 | 8 | resolution, f64 metres |
//! | 56 | 8 | margin fraction, f64 |
//! | 64 | 1 | box kind (0 aabb, 1 pca) |
//! | 65 | 7 | reserved, zero |
//! | 72 | 8 | payload length in bytes |
//! | 80 | 4 | CRC-32 (IEEE) of bytes 0..80 followed by the payload |
//! | 84 | n | payload: [`DbPayload`] in postcard (mesh summary, canonical mesh, contacts) |
//!
//! The checksum covers the header and the payload. A CRC detects every
//! single-bit error and every burst of up to 32 bits, so any single flipped
//! bit of a valid file is detected. (CRC-32 rather than SHA-256: it runs
//! at memory speed, and a cache file needs protection against damage, not
//! against forgery; the mesh identity in the header is SHA-256.) A file is never
//! migrated: another version is an error, and `graspgen` regenerates it.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub mod batch;

pub use crate::fs::{remove_orphans, write_atomic, ORPHAN_AGE};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::contact::{self, BoxKind, ContactSet, GridParams};
use crate::mesh::{ContentHash, Mesh};

/// First eight bytes of every database file.
pub const MAGIC: [u8; 8] = *b"AGRASPDB";
/// The only format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;
/// Bytes before the payload.
pub const HEADER_LEN: usize = 84;
/// File extension of database files.
pub const EXTENSION: &str = "agdb";

/// What identifies a database: the mesh and the grid parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DbKey {
    /// Content hash of the canonical mesh.
    pub mesh_hash: ContentHash,
    /// Grid parameters.
    pub params: GridParams,
}

/// Summary of the mesh a database was generated from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshSummary {
    /// Canonical vertices.
    pub vertices: u32,
    /// Canonical faces.
    pub faces: u32,
    /// Whether the mesh was watertight.
    pub watertight: bool,
    /// Extent of the mesh's axis-aligned box (m).
    pub extent: [f64; 3],
    /// Signed volume (m^3).
    pub volume: f64,
}

impl MeshSummary {
    /// The summary of a loaded mesh and its load report.
    pub fn of(mesh: &Mesh, report: &crate::mesh::MeshReport) -> MeshSummary {
        MeshSummary {
            vertices: mesh.vertices.len() as u32,
            faces: mesh.faces.len() as u32,
            watertight: report.watertight,
            extent: report.extent,
            volume: report.volume,
        }
    }
}

/// Everything after the header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DbPayload {
    /// The mesh the contacts belong to.
    pub mesh: MeshSummary,
    /// The canonical mesh itself (vertices in metres), so that a database
    /// alone is enough to plan (collision, centre of mass); its content hash
    /// is the header's mesh hash.
    pub vertices: Vec<[f64; 3]>,
    /// Faces of the canonical mesh.
    pub faces: Vec<[u32; 3]>,
    /// The contacts, untransformed (mesh frame).
    pub contacts: ContactSet,
}

impl DbPayload {
    /// The canonical mesh stored in the payload.
    pub fn mesh(&self) -> Mesh {
        Mesh {
            vertices: self
                .vertices
                .iter()
                .map(|v| nalgebra::Point3::new(v[0], v[1], v[2]))
                .collect(),
            faces: self.faces.clone(),
        }
    }
}

/// Why a database file is unusable. Every variant says how to fix it.
#[derive(Debug, thiserror::Error)]
pub enum DbProblem {
    /// The file could not be read or written.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// Shorter than a header.
    #[error("truncated: {len} bytes is shorter than the {HEADER_LEN}-byte header; regenerate it with graspgen")]
    TooShort {
        /// File length.
        len: usize,
    },
    /// Not a database file.
    #[error("not an aerograsp contact database (bad magic)")]
    BadMagic,
    /// Written by another format version.
    #[error(
        "format version {found}, this build reads version {expected}; regenerate it with graspgen"
    )]
    WrongVersion {
        /// Version in the file.
        found: u32,
        /// Version of this build.
        expected: u32,
    },
    /// The payload length disagrees with the file size.
    #[error("truncated or padded: header announces a {header}-byte payload, the file has {actual}; regenerate it with graspgen")]
    LengthMismatch {
        /// Length in the header.
        header: u64,
        /// Bytes actually after the header.
        actual: u64,
    },
    /// The checksum does not match: the file is corrupt.
    #[error("corrupt: checksum mismatch; regenerate it with graspgen")]
    ChecksumMismatch,
    /// The header carries values no writer produces.
    #[error("corrupt header: {0}")]
    BadHeader(String),
    /// The payload does not decode.
    #[error("corrupt payload: {0}")]
    Decode(String),
    /// The payload decodes but its contacts are not the mesh's (a changed
    /// payload under a recomputed checksum).
    #[error("corrupt contacts: {0}; regenerate it with graspgen")]
    BadContacts(String),
    /// The stored mesh does not hash to the header's mesh hash.
    #[error("corrupt: the stored mesh does not match the header's mesh hash; regenerate it with graspgen")]
    MeshHashMismatch,
}

/// A database file that could not be used.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct DbError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: DbProblem,
}

/// Serialise a database to bytes.
pub fn encode(key: &DbKey, payload: &DbPayload) -> Vec<u8> {
    let body = postcard::to_stdvec(payload).unwrap_or_default(); // ok: serialising plain data to a Vec cannot fail
    let mut out = Vec::with_capacity(HEADER_LEN + body.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&key.mesh_hash.0);
    out.extend_from_slice(&key.params.resolution.to_le_bytes());
    out.extend_from_slice(&key.params.margin_fraction.to_le_bytes());
    out.push(key.params.box_kind.code());
    out.extend_from_slice(&[0u8; 7]);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    let sum = checksum(&out, &body);
    out.extend_from_slice(&sum);
    out.extend_from_slice(&body);
    out
}

fn checksum(header: &[u8], body: &[u8]) -> [u8; 4] {
    let mut h = crc32fast::Hasher::new();
    h.update(header);
    h.update(body);
    h.finalize().to_le_bytes()
}

fn le_u32(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], b[3]])
}
fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

/// Verify and decode a database from bytes.
pub fn decode(bytes: &[u8]) -> Result<(DbKey, DbPayload), DbProblem> {
    if bytes.len() >= 8 && bytes[..8] != MAGIC {
        return Err(DbProblem::BadMagic);
    }
    if bytes.len() < HEADER_LEN {
        return Err(DbProblem::TooShort { len: bytes.len() });
    }
    let version = le_u32(&bytes[8..12]);
    if version != FORMAT_VERSION {
        return Err(DbProblem::WrongVersion {
            found: version,
            expected: FORMAT_VERSION,
        });
    }
    let payload_len = le_u64(&bytes[72..80]);
    let actual = (bytes.len() - HEADER_LEN) as u64;
    if payload_len != actual {
        return Err(DbProblem::LengthMismatch {
            header: payload_len,
            actual,
        });
    }
    let body = &bytes[HEADER_LEN..];
    if checksum(&bytes[..80], body) != bytes[80..84] {
        return Err(DbProblem::ChecksumMismatch);
    }
    if le_u32(&bytes[12..16]) != 0 || bytes[65..72].iter().any(|&b| b != 0) {
        return Err(DbProblem::BadHeader("reserved bytes are not zero".into()));
    }
    let mut hash = [0u8; 32];
    hash.copy_from_slice(&bytes[16..48]);
    let resolution = f64::from_le_bytes(bytes[48..56].try_into().unwrap_or([0; 8]));
    let margin_fraction = f64::from_le_bytes(bytes[56..64].try_into().unwrap_or([0; 8]));
    let box_kind = BoxKind::from_code(bytes[64])
        .ok_or_else(|| DbProblem::BadHeader(format!("unknown box kind {}", bytes[64])))?;
    let payload: DbPayload =
        postcard::from_bytes(body).map_err(|e| DbProblem::Decode(e.to_string()))?;
    let key = DbKey {
        mesh_hash: ContentHash(hash),
        params: GridParams {
            resolution,
            box_kind,
            margin_fraction,
        },
    };
    if payload.contacts.resolution != resolution || payload.contacts.box_kind != box_kind {
        return Err(DbProblem::BadHeader(
            "header and payload disagree on the grid".into(),
        ));
    }
    let mesh = payload.mesh();
    if mesh.content_hash() != key.mesh_hash {
        return Err(DbProblem::MeshHashMismatch);
    }
    payload
        .contacts
        .validate(&mesh)
        .map_err(DbProblem::BadContacts)?;
    Ok((key, payload))
}

/// Read and verify a database file.
pub fn read(path: &Path) -> Result<(DbKey, DbPayload), DbError> {
    let err = |problem| DbError {
        path: path.to_path_buf(),
        problem,
    };
    let bytes = std::fs::read(path).map_err(|e| err(DbProblem::Io(e)))?;
    decode(&bytes).map_err(err)
}

/// File name of the cached database for `key`: the mesh file's stem and the
/// first 16 hex digits of SHA-256(mesh hash, parameters).
pub fn cache_file_name(stem: &str, key: &DbKey) -> String {
    let mut h = Sha256::new();
    h.update(key.mesh_hash.0);
    h.update(key.params.resolution.to_le_bytes());
    h.update(key.params.margin_fraction.to_le_bytes());
    h.update([key.params.box_kind.code(), FORMAT_VERSION as u8]);
    let d: [u8; 32] = h.finalize().into();
    let hex: String = d[..8].iter().map(|b| format!("{b:02x}")).collect();
    let stem: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{stem}-{hex}.{EXTENSION}")
}

/// Whether `load_or_generate` reused a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CacheStatus {
    /// A valid file for this key was loaded; no ray was cast.
    Hit,
    /// Contacts were generated and written.
    Miss,
}

impl CacheStatus {
    /// `"hit"` or `"miss"`.
    pub fn name(self) -> &'static str {
        match self {
            CacheStatus::Hit => "hit",
            CacheStatus::Miss => "miss",
        }
    }
}

/// Result of [`load_or_generate`].
#[derive(Debug)]
pub struct Generated {
    /// The database contents.
    pub payload: DbPayload,
    /// Hit or miss.
    pub cache: CacheStatus,
    /// The database file.
    pub path: PathBuf,
    /// Why an existing file was not used (corrupt, other version...).
    pub replaced: Option<String>,
    /// Seconds spent casting rays and pairing their hits (zero on a hit).
    pub cast_seconds: f64,
    /// Seconds spent encoding and writing the file (fsync and rename
    /// included; zero on a hit).
    pub write_seconds: f64,
}

/// Why `load_or_generate` failed.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// Bad grid parameters.
    #[error(transparent)]
    Contact(#[from] contact::ContactError),
    /// The database could not be written.
    #[error(transparent)]
    Db(#[from] DbError),
}

/// The `graspgen` policy: load the cached database of this mesh and these
/// parameters from `dir` when it is valid, otherwise cast the rays and write
/// it atomically. A file that fails verification or belongs to another key
/// is reported in [`Generated::replaced`] and regenerated, never used.
pub fn load_or_generate(
    mesh: &Mesh,
    summary: MeshSummary,
    params: &GridParams,
    dir: &Path,
    stem: &str,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Generated, GenerateError> {
    let key = DbKey {
        mesh_hash: mesh.content_hash(),
        params: *params,
    };
    let path = dir.join(cache_file_name(stem, &key));
    let mut replaced = None;
    if path.exists() {
        match read(&path) {
            Ok((k, payload)) if k == key => {
                // A hit writes nothing, so it clears a killed writer's
                // leftovers here (a miss does it in write_atomic).
                remove_orphans(&path);
                return Ok(Generated {
                    payload,
                    cache: CacheStatus::Hit,
                    path,
                    replaced: None,
                    cast_seconds: 0.0,
                    write_seconds: 0.0,
                });
            }
            Ok(_) => {
                replaced = Some(format!(
                    "{}: belongs to another mesh or grid",
                    path.display()
                ))
            }
            Err(e) => replaced = Some(e.to_string()),
        }
    }
    let t0 = Instant::now();
    let contacts = contact::generate(mesh, params, progress)?;
    let cast_seconds = t0.elapsed().as_secs_f64();
    let payload = DbPayload {
        mesh: summary,
        vertices: mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect(),
        faces: mesh.faces.clone(),
        contacts,
    };
    let t1 = Instant::now();
    let bytes = encode(&key, &payload);
    write_atomic(&path, &bytes).map_err(|e| DbError {
        path: path.clone(),
        problem: DbProblem::Io(e),
    })?;
    Ok(Generated {
        payload,
        cache: CacheStatus::Miss,
        path,
        replaced,
        cast_seconds,
        write_seconds: t1.elapsed().as_secs_f64(),
    })
}

fn write_csv_atomic(
    path: &Path,
    fill: &dyn Fn(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), DbError> {
    let mut buf = Vec::new();
    fill(&mut buf)
        .and_then(|_| write_atomic(path, &buf))
        .map_err(|e| DbError {
            path: path.to_path_buf(),
            problem: DbProblem::Io(e),
        })
}

/// Write one row per hit per ray:
/// `ray,origin_x,origin_y,origin_z,dir_x,dir_y,dir_z,hit_index,x,y,z,nx,ny,nz,entering`.
pub fn export_contacts_csv(set: &ContactSet, path: &Path) -> Result<(), DbError> {
    write_csv_atomic(path, &|w| {
        writeln!(
            w,
            "ray,origin_x,origin_y,origin_z,dir_x,dir_y,dir_z,hit_index,x,y,z,nx,ny,nz,entering"
        )?;
        for ray in set.rays() {
            let (o, d) = (ray.origin, ray.direction);
            for (i, (c, entering)) in set.ray_hits(&ray).iter().enumerate() {
                writeln!(
                    w,
                    "{},{:?},{:?},{:?},{:?},{:?},{:?},{},{:?},{:?},{:?},{:?},{:?},{:?},{}",
                    ray.id,
                    o.x,
                    o.y,
                    o.z,
                    d.x,
                    d.y,
                    d.z,
                    i,
                    c.point[0],
                    c.point[1],
                    c.point[2],
                    c.normal[0],
                    c.normal[1],
                    c.normal[2],
                    u8::from(*entering)
                )?;
            }
        }
        Ok(())
    })
}

/// Write every ray as `ox,oy,oz,dx,dy,dz` (the format of
/// `shared/peers/raycast.py --rays`), in ray-id order.
pub fn export_rays_csv(set: &ContactSet, path: &Path) -> Result<(), DbError> {
    write_csv_atomic(path, &|w| {
        writeln!(w, "ox,oy,oz,dx,dy,dz")?;
        for r in set.rays() {
            writeln!(
                w,
                "{:?},{:?},{:?},{:?},{:?},{:?}",
                r.origin.x, r.origin.y, r.origin.z, r.direction.x, r.direction.y, r.direction.z
            )?;
        }
        Ok(())
    })
}
