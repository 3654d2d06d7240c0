//! `aerograsp db`: inspect contact database files.

use std::path::PathBuf;

use aerograsp::grasp_db;
use clap::Subcommand;
use serde_json::json;

use crate::output::print_json;
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Verify a database file (header, version, checksum, payload); exit 2 when it is bad.
    Check {
        /// The .agdb file.
        file: PathBuf,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    match a.cmd {
        Cmd::Check { file, json } => {
            let (key, payload) = grasp_db::read(&file)?;
            let s = payload.contacts.stats();
            if json {
                print_json(&json!({
                    "db": file.display().to_string(),
                    "valid": true,
                    "format_version": grasp_db::FORMAT_VERSION,
                    "mesh_hash": key.mesh_hash.to_hex(),
                    "resolution": key.params.resolution,
                    "box": key.params.box_kind.name(),
                    "faces": payload.mesh.faces,
                    "rays": s.rays,
                    "hits": s.hits,
                    "pairs": s.pairs,
                }))?;
            } else {
                outln!(
                    "{}: valid (format {}, mesh {}, {} m {} grid, {} hits, {} pairs)",
                    file.display(),
                    grasp_db::FORMAT_VERSION,
                    &key.mesh_hash.to_hex()[..16],
                    key.params.resolution,
                    key.params.box_kind.name(),
                    s.hits,
                    s.pairs
                );
            }
            Ok(Outcome::Success)
        }
    }
}
