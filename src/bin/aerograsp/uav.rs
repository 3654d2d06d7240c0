//! `aerograsp uav`: the autopilot over MAVLink on hardware (issue 24).

use clap::Subcommand;
use serde_json::json;

use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Go/no-go list of the link without arming: a heartbeat (autopilot,
    /// mode, armed), the position and attitude streams at >= 10 Hz, and the
    /// vehicle disarmed; exit 1 when one is missing.
    Check {
        /// MAVLink address: udpout:HOST:PORT, udpin:HOST:PORT,
        /// tcpout:HOST:PORT or serial:PATH:BAUD.
        #[arg(long)]
        uav: String,
        /// Seconds to wait for the heartbeat.
        #[arg(long, default_value_t = 5.0)]
        wait: f64,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let Cmd::Check { uav, wait, json } = a.cmd;
    if !(wait.is_finite() && wait > 0.0) {
        anyhow::bail!("--wait {wait}: must be positive");
    }
    let items = aerograsp::hardware::mavlink::check(&uav, wait)?;
    crate::output::print_checks(&items, json, json!({"uav": uav}))?;
    let go = items.iter().all(|i| i.go);
    if go {
        Ok(Outcome::Success)
    } else {
        let bad: Vec<&str> = items
            .iter()
            .filter(|i| !i.go)
            .map(|i| i.check.as_str())
            .collect();
        crate::output::check_failed(format!("autopilot {uav}: no-go: {}", bad.join(", ")));
        Ok(Outcome::CheckFailed)
    }
}
