//! `aerograsp graspgen`: a mesh to its cached contact database.

use std::path::PathBuf;
use std::time::Instant;

use aerograsp::contact::{self, BoxKind, GridParams};
use aerograsp::grasp_db::{self, MeshSummary};
use aerograsp::mesh::{self, Units};
use anyhow::Context;
use clap::ValueEnum;
use serde_json::json;

use crate::output::{print_json, progress_bar, warn};
use crate::Outcome;

/// Units of the mesh file's coordinates.
#[derive(Clone, Copy, ValueEnum)]
pub enum UnitsArg {
    /// Metres.
    M,
    /// Millimetres.
    Mm,
}

impl From<UnitsArg> for Units {
    fn from(u: UnitsArg) -> Units {
        match u {
            UnitsArg::M => Units::Metres,
            UnitsArg::Mm => Units::Millimetres,
        }
    }
}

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
    /// Mesh file (.obj, .stl, .ply).
    mesh: PathBuf,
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

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let t0 = Instant::now();
    let (m, report) = mesh::load(&a.mesh, a.units.into())?;
    for w in &report.warnings {
        warn(&format!("{}: {w}", a.mesh.display()));
    }
    let params = GridParams {
        resolution: a.resolution,
        box_kind: match a.box_kind {
            BoxArg::Aabb => BoxKind::Aabb,
            BoxArg::Pca => BoxKind::Pca,
        },
        ..GridParams::default()
    };
    if !(a.max_memory.is_finite() && a.max_memory > 0.0) {
        anyhow::bail!(
            "--max-memory {}: must be a positive number of GB",
            a.max_memory
        );
    }
    // A resolution that is not a positive number is the library's to refuse.
    let hits = contact::expected_hits(&m, a.resolution);
    let gb = hits * contact::BYTES_PER_HIT as f64 / 1e9;
    if a.resolution > 0.0 && gb > a.max_memory {
        anyhow::bail!(
            "{}: --resolution {} m would find about {:.1} M hits and need about {gb:.1} GB, over --max-memory {} GB: use a coarser resolution or raise --max-memory",
            a.mesh.display(),
            a.resolution,
            hits / 1e6,
            a.max_memory
        );
    }
    let stem = a
        .mesh
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "mesh".into());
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
            "rays_per_second": rays_per_second,
            "threads": rayon::current_num_threads(),
            "cache": g.cache.name(),
            "db": g.path.display().to_string(),
        }))?;
    } else {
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
    }
    Ok(Outcome::Success)
}
