//! `aerograsp ape`: absolute pose error of a TUM estimate against a TUM
//! ground truth, computed the way evo's `evo_ape tum GT EST [-a]` does.

use std::path::PathBuf;

use aerograsp::recording::tum;
use aerograsp::report::{self, Align};
use anyhow::Context;
use clap::ValueEnum;
use serde_json::json;

use crate::output::print_json;
use crate::Outcome;

#[derive(Clone, Copy, ValueEnum)]
enum AlignArg {
    /// Umeyama rigid alignment (no scale), evo's `--align`.
    Se3,
    /// Compare the poses as they are.
    None,
}

#[derive(clap::Args)]
pub struct Args {
    /// Ground-truth TUM file.
    gt: PathBuf,
    /// Estimated TUM file.
    est: PathBuf,
    /// Alignment before measuring.
    #[arg(long, value_enum, default_value = "se3")]
    align: AlignArg,
    /// Largest stamp difference (s) for two poses to be associated.
    #[arg(long, default_value_t = 0.01)]
    max_diff: f64,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    if !(a.max_diff.is_finite() && a.max_diff >= 0.0) {
        anyhow::bail!("--max-diff {}: must be a finite number >= 0", a.max_diff);
    }
    let gt = tum::read(&a.gt)?;
    let est = tum::read(&a.est)?;
    let align = match a.align {
        AlignArg::Se3 => Align::Se3,
        AlignArg::None => Align::None,
    };
    let r = report::ape(&gt, &est, align, a.max_diff)
        .with_context(|| format!("{} vs {}", a.gt.display(), a.est.display()))?;
    let s = r.translation;
    if a.json {
        let t = r.alignment.translation.vector;
        let q = r.alignment.rotation;
        print_json(&json!({
            "reference": a.gt.display().to_string(),
            "estimate": a.est.display().to_string(),
            "reference_poses": gt.len(),
            "estimate_poses": est.len(),
            "matched": r.pairs.len(),
            "max_diff_s": a.max_diff,
            "align": match align { Align::Se3 => "se3", Align::None => "none" },
            "reference_from_estimate": {"t": [t.x, t.y, t.z], "q_xyzw": [q.i, q.j, q.k, q.w]},
            "translation_m": s,
            "rotation_deg": r.rotation_deg,
        }))?;
    } else {
        outln!(
            "APE translation (m), {} of {} estimate poses matched to {} reference poses:",
            r.pairs.len(),
            est.len(),
            gt.len()
        );
        outln!("  rmse   {:.6}", s.rmse);
        outln!("  mean   {:.6}", s.mean);
        outln!("  median {:.6}", s.median);
        outln!("  std    {:.6}", s.std);
        outln!("  min    {:.6}", s.min);
        outln!("  max    {:.6}", s.max);
        outln!("  sse    {:.6}", s.sse);
        outln!("APE rotation (deg): rmse {:.4}", r.rotation_deg.rmse);
    }
    Ok(Outcome::Success)
}
