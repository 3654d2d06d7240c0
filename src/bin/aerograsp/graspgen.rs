//! `aerograsp graspgen`: a mesh to its cached contact database, or a
//! folder or list of meshes (optionally one shard of it) to theirs and a
//! manifest (`grasp_db::batch`).

use std::path::PathBuf;
use std::time::Instant;

use aerograsp::contact::{self, BoxKind, GridParams};
use aerograsp::grasp_db::{self, batch, MeshSummary};

use aerograsp::mesh;
use anyhow::Context;
use clap::ValueEnum;
use serde_json::json;

use crate::common::UnitsArg;
use crate::output::{print_json, progress_bar, warn};
use crate::Outcome;

/// Box the grid rays start from.
#[derive(Clone, Copy, ValueEnum)]
pub enum BoxArg {
    /// Axis-aligned in the mesh frame.
    Aabb,
    /// Aligned with the surface's principal axes.
    Pca,
}

#[derive(clap::Args)]
pub struct Args {
    /// Mesh file (.obj, .stl, .ply); or a folder of them (searched
    /// recursively) or a list file (.txt, .list, .lst: one mesh per line,
    /// relative to the list), for a batch with a manifest.
    mesh: PathBuf,
    /// With a folder or list: take shard I of N (0-based), the meshes
    /// whose file's SHA-256 is I modulo N (adding a mesh moves no other).
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// With a folder or list: the manifest to write (default:
    /// `DB/manifest.json`, or `DB/manifest-I-of-N.json` for a shard).
    #[arg(long, value_name = "FILE.json")]
    manifest: Option<PathBuf>,
    /// Grid spacing in metres.
    #[arg(long, default_value_t = 0.005)]
    resolution: f64,
    /// Bounding box the rays start from.
    #[arg(long = "box", value_enum, default_value_t = BoxArg::Aabb)]
    box_kind: BoxArg,
    /// Folder of the contact databases.
    #[arg(long, default_value = "grasp-db")]
    db: PathBuf,
    /// Units of the mesh coordinates.
    #[arg(long, value_enum, default_value_t = UnitsArg::M)]
    units: UnitsArg,
    /// Write every hit of every ray to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    export_contacts: Option<PathBuf>,
    /// Write every ray (ox,oy,oz,dx,dy,dz) to this CSV file, for peer ray casters.
    #[arg(long, value_name = "FILE.csv")]
    export_rays: Option<PathBuf>,
    /// Refuse a generation expected to need more memory than this (GB);
    /// the estimate is the mesh's projected area over the grid cell.
    #[arg(long, value_name = "GB", default_value_t = 2.0)]
    max_memory: f64,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

/// Whether `path` names a batch (a folder, or a list file: `.txt`,
/// `.list`, `.lst`) rather than one mesh (any other file, whose format the
/// mesh reader judges).
fn is_batch(path: &std::path::Path) -> bool {
    path.is_dir()
        || path
            .extension()
            .and_then(|x| x.to_str())
            .is_some_and(|x| ["txt", "list", "lst"].contains(&x.to_ascii_lowercase().as_str()))
}

/// A folder or list of meshes, or one shard of it: each mesh's database
/// into `--db` (one failing is an entry with its error, not a stopped
/// batch), then the manifest, written atomically. Exit 1 with one line
/// when any mesh failed.
fn run_batch(a: &Args, params: &GridParams) -> anyhow::Result<Outcome> {
    let t0 = Instant::now();
    let shard = a.shard.as_deref().map(batch::parse_shard).transpose()?;
    let all = batch::collect_meshes(&a.mesh)?;
    if all.is_empty() {
        anyhow::bail!("{}: no mesh (.obj, .stl, .ply) in it", a.mesh.display());
    }
    // The shard's meshes: by content hash, so every process agrees.
    let mut mine: Vec<(PathBuf, Result<String, String>)> = Vec::new();
    for p in &all {
        let h = batch::file_hash(p).map_err(|e| e.to_string());
        let take = match (&h, shard) {
            (_, None) => true,
            (Ok(h), Some((i, n))) => batch::shard_of(h, n) == i,
            // An unreadable file is the first shard's to report.
            (Err(_), Some((i, _))) => i == 0,
        };
        if take {
            mine.push((p.clone(), h));
        }
    }
    std::fs::create_dir_all(&a.db).with_context(|| format!("{}", a.db.display()))?;
    let pb = progress_bar(mine.len() as u64, "meshes");
    let mut entries = Vec::new();
    for (p, h) in &mine {
        entries.push(batch_entry(a, params, p, h));
        pb.inc(1);
    }
    pb.finish_and_clear();
    let manifest = batch::Manifest {
        version: 1,
        resolution: params.resolution,
        box_kind: params.box_kind.name().to_string(),
        shard: shard.map(|(i, n)| format!("{i}/{n}")),
        meshes: all.len(),
        failed: 0,
        entries,
    }
    .finish();
    let path = a.manifest.clone().unwrap_or_else(|| match shard {
        Some((i, n)) => a.db.join(format!("manifest-{i}-of-{n}.json")),
        None => a.db.join("manifest.json"),
    });
    let text = serde_json::to_string_pretty(&manifest)? + "\n";
    grasp_db::write_atomic(&path, text.as_bytes())
        .with_context(|| format!("{}", path.display()))?;
    let seconds = t0.elapsed().as_secs_f64();
    let (rays, meshes) = (
        manifest.entries.iter().map(|e| e.rays).sum::<u64>(),
        manifest.entries.len(),
    );
    if a.json {
        print_json(&json!({
            "input": a.mesh.display().to_string(),
            "shard": manifest.shard,
            "meshes_in_batch": all.len(),
            "meshes": meshes,
            "failed": manifest.failed,
            "rays": rays,
            "seconds": seconds,
            "meshes_per_second": meshes as f64 / seconds.max(1e-9),
            "manifest": path.display().to_string(),
            "db": a.db.display().to_string(),
        }))?;
    } else {
        outln!(
            "batch      {meshes} of {} meshes{} in {seconds:.1} s ({:.1} meshes/s), {} failed",
            all.len(),
            manifest
                .shard
                .as_ref()
                .map_or(String::new(), |s| format!(" (shard {s})")),
            meshes as f64 / seconds.max(1e-9),
            manifest.failed
        );
        outln!("manifest   {}", path.display());
    }
    if manifest.failed > 0 {
        crate::output::check_failed(format!(
            "{}: {} of {meshes} meshes failed (their errors are in {})",
            a.mesh.display(),
            manifest.failed,
            path.display()
        ));
        return Ok(Outcome::CheckFailed);
    }
    Ok(Outcome::Success)
}

/// One mesh of a batch: its database (loaded or generated) and counts, or
/// its error; `h` is its file's hash or why it could not be read.
fn batch_entry(
    a: &Args,
    params: &GridParams,
    p: &std::path::Path,
    h: &Result<String, String>,
) -> batch::Entry {
    let t = Instant::now();
    let mut e = batch::Entry {
        mesh: p.display().to_string(),
        file_hash: h.clone().unwrap_or_default(),
        db: None,
        mesh_hash: None,
        faces: 0,
        rays: 0,
        hits: 0,
        pairs: 0,
        error: None,
        replaced: None,
        seconds: 0.0,
        cache: None,
    };
    let r = h.clone().map_err(anyhow::Error::msg).and_then(|_| {
        let (m, report) = mesh::load(p, a.units.into())?;
        check_memory(&m, a, p)?;
        let summary = MeshSummary::of(&m, &report);
        let g = grasp_db::load_or_generate(&m, summary, params, &a.db, &stem_of(p), &|_, _| {})
            .with_context(|| format!("{}", p.display()))?;
        Ok((m.content_hash().to_hex(), report.faces, g))
    });
    match r {
        Ok((mh, faces, g)) => {
            let s = g.payload.contacts.stats();
            e.db = g.path.file_name().map(|f| f.to_string_lossy().into_owned());
            e.mesh_hash = Some(mh);
            (e.faces, e.rays, e.hits, e.pairs) = (faces, s.rays, s.hits, s.pairs);
            e.cache = Some(g.cache.name().to_string());
            if let Some(why) = &g.replaced {
                warn(&format!("regenerated the database: {why}"));
                e.replaced = Some(why.clone());
            }
        }
        Err(err) => e.error = Some(format!("{err:#}")),
    }
    e.seconds = t.elapsed().as_secs_f64();
    e
}

/// The database file's stem: the mesh file's, as `rank` and `fly` name
/// the same database (the content hash in the name keeps two
/// `textured.obj` of different folders apart).
fn stem_of(p: &std::path::Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "mesh".into())
}

/// Refuses a generation expected to need more than `--max-memory`.
fn check_memory(m: &aerograsp::mesh::Mesh, a: &Args, path: &std::path::Path) -> anyhow::Result<()> {
    let hits = contact::expected_hits(m, a.resolution);
    let gb = hits * contact::BYTES_PER_HIT as f64 / 1e9;
    if a.resolution > 0.0 && gb > a.max_memory {
        anyhow::bail!(
            "{}: --resolution {} m would find about {:.1} M hits and need about {gb:.1} GB, over --max-memory {} GB: use a coarser resolution or raise --max-memory",
            path.display(),
            a.resolution,
            hits / 1e6,
            a.max_memory
        );
    }
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let t0 = Instant::now();
    let batch_mode = is_batch(&a.mesh);
    if a.shard.is_some() && !batch_mode {
        anyhow::bail!("--shard: needs a folder or a list of meshes, not one mesh");
    }
    if !(a.max_memory.is_finite() && a.max_memory > 0.0) {
        anyhow::bail!(
            "--max-memory {}: must be a positive number of GB",
            a.max_memory
        );
    }
    let params = GridParams {
        resolution: a.resolution,
        box_kind: match a.box_kind {
            BoxArg::Aabb => BoxKind::Aabb,
            BoxArg::Pca => BoxKind::Pca,
        },
        ..GridParams::default()
    };
    if batch_mode {
        if a.export_contacts.is_some() || a.export_rays.is_some() {
            anyhow::bail!("--export-contacts and --export-rays take one mesh, not a batch");
        }
        return run_batch(&a, &params);
    }
    let (m, report) = mesh::load(&a.mesh, a.units.into())?;
    let load_seconds = t0.elapsed().as_secs_f64();
    for w in &report.warnings {
        warn(&format!("{}: {w}", a.mesh.display()));
    }
    // A resolution that is not a positive number is the library's to refuse.
    check_memory(&m, &a, &a.mesh)?;
    let stem = stem_of(&a.mesh);
    let summary = MeshSummary::of(&m, &report);
    let pb = progress_bar(1, "casting");
    let progress = |done: usize, total: usize| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    };
    let g = grasp_db::load_or_generate(&m, summary, &params, &a.db, &stem, &progress)
        .with_context(|| format!("{}", a.mesh.display()))?;
    pb.finish_and_clear();
    if let Some(why) = &g.replaced {
        warn(&format!("regenerated the database: {why}"));
    }
    let set = &g.payload.contacts;
    if let Some(p) = &a.export_contacts {
        grasp_db::export_contacts_csv(set, p)?;
    }
    if let Some(p) = &a.export_rays {
        grasp_db::export_rays_csv(set, p)?;
    }
    let s = set.stats();
    if s.odd_rays > 0 {
        warn(&format!(
            "{}: {} of {} rays have an odd number of hits (the mesh is not closed there)",
            a.mesh.display(),
            s.odd_rays,
            s.rays
        ));
    }
    let seconds = t0.elapsed().as_secs_f64();
    let rays_per_second = if g.cast_seconds > 0.0 {
        s.rays as f64 / g.cast_seconds
    } else {
        0.0
    };
    if a.json {
        print_json(&json!({
            "mesh": a.mesh.display().to_string(),
            "mesh_hash": m.content_hash().to_hex(),
            "units": report.units,
            "vertices": report.vertices,
            "faces": report.faces,
            "degenerate_faces": report.degenerate_faces,
            "watertight": report.watertight,
            "box": params.box_kind.name(),
            "resolution": params.resolution,
            "rays": s.rays,
            "rays_hit": s.rays_hit,
            "hits": s.hits,
            "odd_rays": s.odd_rays,
            "max_folds": s.max_folds,
            "pairs": s.pairs,
            "seconds": seconds,
            "cast_seconds": g.cast_seconds,
            "seconds_by_stage": {
                "load_and_weld": load_seconds,
                "cast_and_pair": g.cast_seconds,
                "write": g.write_seconds,
                "other": seconds - load_seconds - g.cast_seconds - g.write_seconds,
            },
            "rays_per_second": rays_per_second,
            "threads": rayon::current_num_threads(),
            "cache": g.cache.name(),
            "db": g.path.display().to_string(),
        }))?;
    } else {
        print_generated(&a, &report, &params, &s, &g, rays_per_second)?;
    }
    Ok(Outcome::Success)
}

/// The text form of one mesh's generation.
fn print_generated(
    a: &Args,
    report: &mesh::MeshReport,
    params: &GridParams,
    s: &contact::ContactStats,
    g: &grasp_db::Generated,
    rays_per_second: f64,
) -> std::io::Result<()> {
    outln!("mesh       {}", a.mesh.display());
    outln!(
        "faces      {} ({} degenerate dropped, {})",
        report.faces,
        report.degenerate_faces,
        if report.watertight {
            "watertight"
        } else {
            "NOT watertight"
        }
    );
    outln!(
        "grid       {} m, {} box, {} rays, {} hit",
        params.resolution,
        params.box_kind.name(),
        s.rays,
        s.rays_hit
    );
    outln!(
        "hits       {} ({} odd rays, up to {} folds)",
        s.hits,
        s.odd_rays,
        s.max_folds
    );
    outln!("pairs      {} (eq. 4, one per grid line)", s.pairs);
    if g.cache == grasp_db::CacheStatus::Miss {
        outln!(
            "cast       {:.4} s, {:.0} rays/s on {} threads",
            g.cast_seconds,
            rays_per_second,
            rayon::current_num_threads()
        );
    }
    outln!("db         {} (cache {})", g.path.display(), g.cache.name());
    Ok(())
}
