//! `fly` on hardware: `--backend mavlink` (the vehicle, and with `--arms`
//! the servo bus, and with `--camera` the live camera, in the loop;
//! `flight::hil`) and `--dry-run` (the go/no-go list of all of it, moving
//! nothing).

use std::path::Path;

use aerograsp::flight::campaign::FirstFlight;
use aerograsp::flight::live::LiveVision;
use aerograsp::flight::{Flight, Scenario};
use aerograsp::hardware::live::{LiveTopics, McapTail};
use aerograsp::hardware::mavlink::{MavlinkOptions, MavlinkUav};
use aerograsp::hardware::servo::{ServoArms, ServoCalibration};
use aerograsp::mission::{AnyStop, Live, StopSource, Transition};
use aerograsp::planner::Planner;
use anyhow::bail;
use serde_json::json;

use super::Args;
use crate::Outcome;

/// `--estop-rc CH:US`.
pub(super) fn parse_estop_rc(spec: Option<&str>) -> anyhow::Result<Option<(u8, u16)>> {
    let Some(spec) = spec else { return Ok(None) };
    let parsed = spec
        .split_once(':')
        .and_then(|(c, u)| Some((c.parse::<u8>().ok()?, u.parse::<u16>().ok()?)));
    match parsed {
        Some((c, u)) if (1..=18).contains(&c) => Ok(Some((c, u))),
        _ => bail!("--estop-rc {spec}: expected CH:US with CH in 1..18, e.g. 7:1800"),
    }
}

/// The live camera of `--camera`, if given: the recording tailed on the
/// `--camera-topics`, perceived as the flight's pipeline vision perceives,
/// mounted as the scenario's camera.
fn open_camera(a: &Args, flight: &Flight<'_>) -> anyhow::Result<Option<LiveVision>> {
    let Some(path) = &a.camera else {
        return Ok(None);
    };
    let (t, _) = crate::common::parse_topics("--camera-topics", a.camera_topics.as_deref())?;
    let topics = LiveTopics {
        depth: t.depth,
        color: Some(t.color).filter(|c| c != "none"),
        camera_info: t.camera_info,
    };
    let tail = McapTail::open(path, topics, a.camera_wait)?;
    let Some(make) = flight.live_perceiver() else {
        bail!("--camera: the flight has no object mesh to perceive");
    };
    let mount =
        aerograsp::sim::world::body_from_camera(flight.scenario.sim_spec().camera.pitch_deg);
    Ok(Some(LiveVision::new(tail, make, mount)))
}

/// Joints calibrated against joints of the arm model, per arm.
fn joint_counts(cal: &ServoCalibration, planner: &Planner) -> [(usize, usize); 2] {
    [0, 1].map(|k| {
        (
            cal.arms[k].joints.len(),
            planner.platform.arms[k].q_home.len(),
        )
    })
}

/// The first (only) run on the vehicle at `url`, with the servo bus of
/// `--arms` if given; the stop channels of `stops` plus the link's and the
/// bus's own.
#[allow(clippy::too_many_arguments)]
pub(super) fn fly(
    a: &Args,
    url: &str,
    scenario: &Scenario,
    planner: &Planner,
    flight: &Flight<'_>,
    estop_rc: Option<(u8, u16)>,
    stops: &mut dyn StopSource,
    print: &mut dyn FnMut(&Transition),
) -> anyhow::Result<FirstFlight> {
    let opts = MavlinkOptions {
        fence: Some(scenario.fence.fence()),
        estop_rc,
        ..MavlinkOptions::default()
    };
    let uav = MavlinkUav::connect(url, opts, a.uav_wait)?;
    eprintln!("autopilot: {:?} at {url}", uav.autopilot());
    let mut watch = uav.link_watch();
    let mut all = AnyStop(vec![stops, &mut watch]);
    let run = Live {
        pace: Some(a.realtime.unwrap_or(1.0)),
        stops: &mut all,
        on_transition: Some(print),
    };
    let servos = match (&a.arms, &a.servo_calibration) {
        (Some(port), Some(file)) => {
            let cal = ServoCalibration::load(file)?;
            for (k, (calibrated, model)) in joint_counts(&cal, planner).into_iter().enumerate() {
                if calibrated != model {
                    bail!(
                        "{}: arm {k} has {calibrated} joints calibrated, the arm model {model}",
                        file.display()
                    );
                }
            }
            let mut s = ServoArms::open(port, cal)?;
            s.limit_speed(scenario.arms.max_joint_speed);
            Some(s)
        }
        _ => None,
    };
    let camera = open_camera(a, flight)?;
    let hil = flight.fly_hil(a.seed, uav, servos, camera, run)?;
    if let Some(c) = &hil.camera {
        eprintln!(
            "camera: {} frames landed, {} perceived ({} with the object), {} dropped for newer ones{}",
            c.tail.frames,
            c.perceived,
            c.measured,
            c.dropped,
            c.tail.ended.as_deref().map_or(String::new(), |e| format!("; {e}"))
        );
    }
    Ok(FirstFlight {
        report: hil.report,
        camera: hil.camera,
        series: Vec::new(),
        pipeline_s: None,
        cold_starts: None,
        scores: None,
        log_messages: None,
    })
}

/// `--dry-run`: the go/no-go list of what this flight would use.
pub(super) fn dry_run(
    a: &Args,
    scenario: &Scenario,
    flight: &Flight<'_>,
    mesh: &Path,
    db: &Path,
) -> anyhow::Result<Outcome> {
    let (planner, object) = (flight.planner, flight.object);
    use aerograsp::hardware::{mavlink, servo, Check};
    let item = |check: &str, go: bool, detail: String| Check {
        check: check.to_string(),
        go,
        detail,
    };
    let mut items = vec![item(
        "scenario",
        true,
        format!(
            "{}: {} ({} grasp candidates, database {})",
            scenario.name,
            mesh.display(),
            object.candidates.len(),
            db.display()
        ),
    )];
    match a.uav.as_deref() {
        Some(url) => items.extend(mavlink::check(url, a.uav_wait)?.into_iter().map(|mut c| {
            c.check = format!("uav {}", c.check);
            c
        })),
        None => items.push(item("uav", true, "simulated".into())),
    }
    if let (Some(port), Some(file)) = (&a.arms, &a.servo_calibration) {
        let cal = servo::ServoCalibration::load(file)?;
        for (k, (calibrated, model)) in joint_counts(&cal, planner).into_iter().enumerate() {
            items.push(item(
                &format!("servo calibration arm {k}"),
                calibrated == model,
                format!("{calibrated} joints calibrated, the arm model has {model}"),
            ));
        }
        for c in servo::check(port, &cal)? {
            let what = match c.joint {
                Some(j) => format!("servo {} (arm {} joint {j})", c.id, c.arm),
                None => format!("servo {} (arm {} gripper)", c.id, c.arm),
            };
            let detail = match (&c.reading, &c.error) {
                (Some(r), _) => format!(
                    "tick {}, load {}, {:.1} V",
                    r.position,
                    r.load,
                    r.voltage_dv as f64 / 10.0
                ),
                (None, e) => e.clone().unwrap_or_default(),
            };
            items.push(item(&what, c.error.is_none(), detail));
        }
    } else {
        items.push(item("arms", true, "simulated".into()));
    }
    match open_camera(a, flight)? {
        Some(live) => {
            let mut c = live.check(a.camera_wait);
            if let Some(p) = &a.camera {
                c.detail = format!("{}: {}", p.display(), c.detail);
            }
            items.push(c);
        }
        None => items.push(item(
            "camera",
            true,
            format!(
                "simulated ({} Hz, vision {})",
                scenario.camera.rate_hz,
                scenario.vision.mode.as_str()
            ),
        )),
    }
    crate::output::print_checks(&items, a.json, json!({"dry_run": true}))?;
    let bad: Vec<&str> = items
        .iter()
        .filter(|i| !i.go)
        .map(|i| i.check.as_str())
        .collect();
    if bad.is_empty() {
        return Ok(Outcome::Success);
    }
    crate::output::check_failed(format!("dry run: no-go: {}", bad.join(", ")));
    Ok(Outcome::CheckFailed)
}
