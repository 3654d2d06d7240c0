//! `aerograsp servo`: the arms' Feetech servo bus on hardware (issue 24).

use std::path::PathBuf;

use aerograsp::hardware::servo::{self, ServoCalibration};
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
    /// Go/no-go list of the bus: ping and read every servo of the
    /// calibration (position, joint angle, load, voltage, temperature)
    /// without switching torque on or moving anything; exit 1 when one is
    /// missing or answers wrong.
    Check {
        /// Serial port of the bus (e.g. /dev/ttyUSB0).
        #[arg(long)]
        port: String,
        /// Calibration file (JSON; e.g. models/arm_4dof.servos.json).
        #[arg(long, default_value = "models/arm_4dof.servos.json")]
        calibration: PathBuf,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    match a.cmd {
        Cmd::Check {
            port,
            calibration,
            json,
        } => {
            let cal = ServoCalibration::load(&calibration)?;
            let list = servo::check(&port, &cal)?;
            let bad: Vec<u8> = list
                .iter()
                .filter(|c| c.error.is_some())
                .map(|c| c.id)
                .collect();
            if json {
                print_json(&json!({
                    "port": port,
                    "calibration": calibration.display().to_string(),
                    "go": bad.is_empty(),
                    "servos": list,
                }))?;
            } else {
                for c in &list {
                    let what = match c.joint {
                        Some(j) => format!("arm {} joint {j}", c.arm),
                        None => format!("arm {} gripper", c.arm),
                    };
                    match (&c.reading, &c.error) {
                        (Some(r), _) => outln!(
                            "go     servo {:>3}  {what:<18} tick {:>4}{}  load {:>5}  {:.1} V  {} C",
                            c.id,
                            r.position,
                            c.angle_rad.map_or(String::new(), |q| format!(" ({q:+.3} rad)")),
                            r.load,
                            r.voltage_dv as f64 / 10.0,
                            r.temperature_c
                        ),
                        (None, e) => outln!(
                            "no-go  servo {:>3}  {what:<18} {}",
                            c.id,
                            e.as_deref().unwrap_or("")
                        ),
                    }
                }
            }
            if bad.is_empty() {
                Ok(Outcome::Success)
            } else {
                crate::output::check_failed(format!(
                    "servo bus {port}: no-go, servo(s) {bad:?} missing or answering wrong"
                ));
                Ok(Outcome::CheckFailed)
            }
        }
    }
}
