//! `aerograsp uav`: the autopilot over MAVLink on hardware (issue 24).

use std::time::{Duration, Instant};

use aerograsp::hardware::mavlink::{Link, MavlinkError, MavlinkOptions, MavlinkUav};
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
    let mut items: Vec<(String, bool, String)> = Vec::new();
    match MavlinkUav::connect(&uav, MavlinkOptions::default(), wait) {
        Err(e @ MavlinkError::NoHeartbeat { .. }) => {
            items.push(("heartbeat".into(), false, e.to_string()));
        }
        Err(e) => return Err(e.into()),
        Ok(link) => {
            let (p0, a0) = link.streams();
            let t0 = Instant::now();
            std::thread::sleep(Duration::from_secs(1));
            let (p1, a1) = link.streams();
            let dt = t0.elapsed().as_secs_f64();
            let up = link.link() == Link::Up;
            items.push((
                "heartbeat".into(),
                up,
                format!(
                    "{:?} autopilot, custom mode {}, {}",
                    link.autopilot(),
                    link.custom_mode(),
                    if link.armed() { "armed" } else { "disarmed" }
                ),
            ));
            for (name, n) in [
                ("LOCAL_POSITION_NED", p1 - p0),
                ("ATTITUDE_QUATERNION", a1 - a0),
            ] {
                let hz = n as f64 / dt;
                items.push((name.into(), hz >= 10.0, format!("{hz:.1} Hz")));
            }
            items.push((
                "disarmed".into(),
                !link.armed(),
                "a mission arms the vehicle itself".into(),
            ));
        }
    }
    let go = items.iter().all(|i| i.1);
    if json {
        let list: Vec<_> = items
            .iter()
            .map(|(n, ok, d)| json!({"check": n, "go": ok, "detail": d}))
            .collect();
        print_json(&json!({"uav": uav, "go": go, "checks": list}))?;
    } else {
        for (n, ok, d) in &items {
            outln!("{:<6} {n:<20} {d}", if *ok { "go" } else { "no-go" });
        }
    }
    if go {
        Ok(Outcome::Success)
    } else {
        let bad: Vec<&str> = items
            .iter()
            .filter(|i| !i.1)
            .map(|i| i.0.as_str())
            .collect();
        crate::output::check_failed(format!("autopilot {uav}: no-go: {}", bad.join(", ")));
        Ok(Outcome::CheckFailed)
    }
}
