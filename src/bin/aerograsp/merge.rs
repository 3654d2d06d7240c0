//! `aerograsp merge`: joins the manifests of `graspgen --shard` runs into
//! the whole batch's (`grasp_db::batch::merge`), the one a run without
//! shards writes, minus its wall-clock and cache fields.

use std::path::PathBuf;

use aerograsp::grasp_db::{self, batch};
use anyhow::Context;

use crate::output::print_json;
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    /// The shards' manifests (graspgen --shard I/N writes
    /// DB/manifest-I-of-N.json).
    #[arg(required = true)]
    reports: Vec<PathBuf>,
    /// Write the merged manifest here (atomically).
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
    /// Print the merged manifest as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let parts = a
        .reports
        .iter()
        .map(|p| batch::Manifest::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    let merged = batch::merge(&parts)?;
    let text = serde_json::to_string_pretty(&merged)? + "\n";
    if let Some(p) = &a.out {
        grasp_db::write_atomic(p, text.as_bytes()).with_context(|| format!("{}", p.display()))?;
    }
    if a.json {
        print_json(&serde_json::to_value(&merged)?)?;
    } else {
        outln!(
            "merged     {} manifests: {} of {} meshes, {} failed",
            parts.len(),
            merged.entries.len(),
            merged.meshes,
            merged.failed
        );
    }
    if merged.entries.len() < merged.meshes {
        crate::output::check_failed(format!(
            "{} of {} meshes are in no manifest: a shard is missing",
            merged.meshes - merged.entries.len(),
            merged.meshes
        ));
        return Ok(Outcome::CheckFailed);
    }
    Ok(Outcome::Success)
}
