//! `aerograsp merge`: joins the manifests of `graspgen --shard` runs into
//! the whole batch's (`grasp_db::batch::merge`), or the partial reports of
//! `fly --shard` runs into the campaign's (`fly::summarize` over every
//! run, by seed): what one run without shards gives, minus its wall-clock
//! fields.

use std::path::PathBuf;

use aerograsp::grasp_db::{self, batch};
use anyhow::Context;

use crate::output::print_json;
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    /// The shards' manifests (graspgen --shard I/N writes
    /// DB/manifest-I-of-N.json), or fly --shard's partial reports.
    #[arg(required = true)]
    reports: Vec<PathBuf>,
    /// Write the merged manifest or report here (atomically).
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
    /// Print the merged manifest as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Whether a report is a fly partial report (else a graspgen manifest).
fn is_fly(path: &std::path::Path) -> anyhow::Result<bool> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: not JSON: {e}", path.display()))?;
    Ok(v.get("kind").and_then(|k| k.as_str()) == Some("fly-partial"))
}

fn merge_fly(a: &Args) -> anyhow::Result<Outcome> {
    use aerograsp::flight::campaign::{summarize, Partial};
    let mut parts: Vec<Partial> = Vec::new();
    for p in &a.reports {
        let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
        parts.push(
            serde_json::from_str(&text)
                .map_err(|e| anyhow::anyhow!("{}: not a fly partial report: {e}", p.display()))?,
        );
    }
    let ctx = parts[0].context.clone();
    for (p, path) in parts.iter().zip(&a.reports) {
        let c = &p.context;
        if (
            c.scenario.as_str(),
            c.mesh.as_str(),
            c.seed,
            c.runs,
            c.vision_mode.as_str(),
        ) != (
            ctx.scenario.as_str(),
            ctx.mesh.as_str(),
            ctx.seed,
            ctx.runs,
            ctx.vision_mode.as_str(),
        ) {
            anyhow::bail!(
                "{}: another campaign's shard (scenario, mesh, seeds or vision differ from {})",
                path.display(),
                a.reports[0].display()
            );
        }
    }
    let mut records: Vec<_> = parts
        .iter()
        .flat_map(|p| p.records.iter().cloned())
        .collect();
    records.sort_by_key(|r| r.seed);
    records.dedup_by_key(|r| r.seed);
    if records.len() as u64 != ctx.runs {
        crate::output::check_failed(format!(
            "{} of {} runs are in no report: a shard is missing",
            ctx.runs - records.len() as u64,
            ctx.runs
        ));
        return Ok(Outcome::CheckFailed);
    }
    let first = parts.iter().find_map(|p| p.first.clone());
    let wall_s = parts.iter().map(|p| p.wall_s).fold(0.0, f64::max);
    let setup_s = parts.iter().map(|p| p.setup_s).fold(0.0, f64::max);
    let threads = parts.iter().map(|p| p.threads).sum();
    let out = summarize(&ctx, &records, first.as_ref(), wall_s, setup_s, threads);
    let text = serde_json::to_string_pretty(&out)? + "\n";
    if let Some(p) = &a.out {
        grasp_db::write_atomic(p, text.as_bytes()).with_context(|| format!("{}", p.display()))?;
    }
    if a.json {
        print_json(&out)?;
    } else {
        outln!(
            "merged     {} partial reports: {} runs, {} succeeded",
            parts.len(),
            records.len(),
            out["successes"]
        );
    }
    let safety = out["safety_events"].as_u64().unwrap_or(0);
    Ok(if safety > 0 {
        Outcome::CheckFailed
    } else {
        Outcome::Success
    })
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    if is_fly(&a.reports[0])? {
        return merge_fly(&a);
    }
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
