//! What watches the vehicle: the go/no-go [`check`] before a flight, and
//! [`LinkWatch`], the `mission::StopSource` that stops a mission when the
//! link falls silent, the take-off fails or the vehicle leaves the fence.
//! Owns: those two. Does not own the link (`mavlink`).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::Point3;

use super::frames::swap;
use super::{
    link_of, lock, Autopilot, Fence, Link, MavlinkError, MavlinkOptions, MavlinkUav, Seen,
};
use crate::mission::{StopRequest, StopSource};

/// The go/no-go list of the vehicle at `url`, without commanding anything:
/// a heartbeat within `wait_s` (autopilot, custom mode, armed), the
/// position and attitude streams at >= 10 Hz over one second, and the
/// vehicle disarmed. Fails only when the address cannot be opened.
pub fn check(url: &str, wait_s: f64) -> Result<Vec<crate::hardware::Check>, MavlinkError> {
    use crate::hardware::Check;
    let item = |check: &str, go: bool, detail: String| Check {
        check: check.to_string(),
        go,
        detail,
    };
    let link = match MavlinkUav::connect(url, MavlinkOptions::default(), wait_s) {
        Err(e @ MavlinkError::NoHeartbeat { .. }) => {
            return Ok(vec![item("heartbeat", false, e.to_string())])
        }
        Err(e) => return Err(e),
        Ok(l) => l,
    };
    let (p0, a0) = link.streams();
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(1));
    let (p1, a1) = link.streams();
    let dt = t0.elapsed().as_secs_f64();
    let mut out = vec![item(
        "heartbeat",
        link.link() == Link::Up,
        format!(
            "{:?} autopilot, custom mode {}, {}",
            link.autopilot(),
            link.custom_mode(),
            if link.armed() { "armed" } else { "disarmed" }
        ),
    )];
    let ap = link.autopilot();
    out.push(item(
        "autopilot",
        ap != Autopilot::Other,
        match ap {
            Autopilot::Px4 => "PX4: offboard set points".into(),
            Autopilot::ArduPilot => "ArduPilot: GUIDED set points".into(),
            Autopilot::Other => "neither PX4 nor ArduPilot: its modes are unknown to us".into(),
        },
    ));
    for (name, n) in [
        ("LOCAL_POSITION_NED", p1 - p0),
        ("ATTITUDE_QUATERNION", a1 - a0),
    ] {
        let hz = n as f64 / dt;
        out.push(item(name, hz >= 10.0, format!("{hz:.1} Hz")));
    }
    out.push(item(
        "disarmed",
        !link.armed(),
        "a mission arms the vehicle itself".into(),
    ));
    Ok(out)
}

/// Fires once when the vehicle has been silent longer than the link
/// timeout, or when its take-off failed (arming refused, a mode not
/// acknowledged): the mission then holds (its E-stop), as the autopilot's
/// own offboard-loss failsafe takes over on the vehicle.
pub struct LinkWatch {
    pub(super) seen: Arc<Mutex<Seen>>,
    pub(super) fence: Option<Fence>,
    pub(super) timeout_s: f64,
    pub(super) fired: bool,
}

impl StopSource for LinkWatch {
    fn poll_stop(&mut self) -> Option<StopRequest> {
        if self.fired {
            return None;
        }
        let s = lock(&self.seen);
        if let (Some(f), Some((p, _))) = (self.fence, s.position_ned) {
            let enu = Point3::from(swap(p));
            let out = f.outside_by(enu);
            if out > f.breach_margin {
                self.fired = true;
                return Some(StopRequest {
                    received: Instant::now(),
                    channel: "mavlink".into(),
                    detail: format!(
                        "geofence breached: the vehicle at ({:.2}, {:.2}, {:.2}) m is {out:.2} m outside the fence",
                        enu.x, enu.y, enu.z
                    ),
                });
            }
        }
        if let Some((at, why)) = &s.estop {
            self.fired = true;
            return Some(StopRequest {
                received: *at,
                channel: "mavlink".into(),
                detail: format!("emergency stop over the link: {why}"),
            });
        }
        if let Some((at, why)) = &s.failure {
            self.fired = true;
            return Some(StopRequest {
                received: *at,
                channel: "mavlink".into(),
                detail: why.clone(),
            });
        }
        let Link::Lost { silent_s } = link_of(&s, self.timeout_s) else {
            return None;
        };
        self.fired = true;
        let last = s.last_heartbeat?;
        Some(StopRequest {
            received: last + Duration::from_secs_f64(self.timeout_s),
            channel: "mavlink".into(),
            detail: format!("link lost: no heartbeat for {silent_s:.2} s"),
        })
    }
}
