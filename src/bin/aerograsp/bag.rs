//! `aerograsp bag`: inspect ROS 2 MCAP recordings.

use std::path::PathBuf;

use aerograsp::recording::{Bag, RecordingProblem};
use clap::Subcommand;
use serde_json::json;

use crate::output::{print_json, warn};
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Topics, types, message counts and time range of a recording.
    Info {
        /// The .mcap file.
        file: PathBuf,
        /// Also decode every message of the types this tool knows.
        #[arg(long)]
        decode: bool,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let Cmd::Info { file, decode, json } = a.cmd;
    let bag = Bag::open(&file)?;
    if let Some(w) = bag.warning() {
        warn(w);
    }
    let topics = bag.topics();
    let mut decoded = Vec::new();
    for t in &topics {
        decoded.push(if decode {
            match bag.check_topic(&t.topic) {
                Ok(n) => Some(Ok(n)),
                // A type without a decoder here is not a broken bag.
                Err(e) if matches!(e.problem, RecordingProblem::UnknownType { .. }) => None,
                Err(e) => Some(Err(e.problem.to_string())),
            }
        } else {
            None
        });
    }
    let range = bag.time_range();
    if json {
        let list: Vec<_> = topics
            .iter()
            .zip(&decoded)
            .map(|(t, d)| {
                let mut v = json!({
                    "topic": t.topic,
                    "type": t.type_name,
                    "message_encoding": t.message_encoding,
                    "schema_encoding": t.schema_encoding,
                    "count": t.count,
                    "first_ns": t.first_ns,
                    "last_ns": t.last_ns,
                });
                match d {
                    Some(Ok(n)) => v["decoded"] = json!(n),
                    Some(Err(e)) => v["decode_error"] = json!(e),
                    None => {}
                }
                v
            })
            .collect();
        print_json(&json!({
            "file": file.display().to_string(),
            "profile": bag.profile(),
            "library": bag.library(),
            "messages": bag.message_count(),
            "start_ns": range.map(|r| r.0),
            "end_ns": range.map(|r| r.1),
            "duration_s": range.map(|r| secs(r.1 - r.0)),
            "truncated": bag.warning().is_some(),
            "warning": bag.warning(),
            "topics": list,
        }))?;
    } else {
        outln!("file       {}", file.display());
        outln!("profile    {} ({})", bag.profile(), bag.library());
        match range {
            Some((s, e)) => outln!(
                "messages   {} over {:.3} s ({:.3} .. {:.3})",
                bag.message_count(),
                secs(e - s),
                secs(s),
                secs(e)
            ),
            None => outln!("messages   0"),
        }
        let width = topics.iter().map(|t| t.topic.len()).max().unwrap_or(5);
        for (t, d) in topics.iter().zip(&decoded) {
            let extra = match d {
                Some(Ok(n)) => format!("  ({n} decoded)"),
                Some(Err(e)) => format!("  (not decoded: {e})"),
                None => String::new(),
            };
            outln!(
                "  {:<width$}  {:>7}  {}{extra}",
                t.topic,
                t.count,
                t.type_name
            );
        }
    }
    let failures: Vec<String> = topics
        .iter()
        .zip(&decoded)
        .filter_map(|(t, d)| match d {
            Some(Err(e)) => Some(format!("{}: {e}", t.topic)),
            _ => None,
        })
        .collect();
    let failed = !failures.is_empty();
    if failed {
        crate::output::check_failed(format!(
            "{}: {} topic(s) did not decode: {}",
            file.display(),
            failures.len(),
            failures.join("; ")
        ));
    }
    Ok(if failed {
        Outcome::CheckFailed
    } else {
        Outcome::Success
    })
}
