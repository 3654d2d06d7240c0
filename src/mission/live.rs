//! The run loop of a mission that can be stopped from outside and paced to
//! the wall clock: before every tick it polls a [`StopSource`] (the
//! channels of `hardware::estop`, or none) and hands a request to
//! [`Mission::request_estop`], which the same tick honours; after every
//! tick it can sleep so that mission time runs at a set multiple of wall
//! time (1 = real time, as on hardware).
//!
//! Owns: [`StopRequest`], [`StopSource`], [`ExternalStop`] (what the report
//! says about a stop from outside) and [`run_live`]. Does not own the
//! channels (`hardware::estop`) nor what the stop does (`global`).

use std::time::{Duration, Instant};

use super::*;

/// A request to stop that came from outside the mission.
#[derive(Debug, Clone, PartialEq)]
pub struct StopRequest {
    /// When it arrived (wall clock).
    pub received: Instant,
    /// The channel: `SIGINT`, `SIGTERM`, `udp`, `stdin`, `file`.
    pub channel: String,
    /// What arrived.
    pub detail: String,
}

/// Where stop requests come from; polled before every tick.
pub trait StopSource {
    /// The next request that arrived, if any.
    fn poll_stop(&mut self) -> Option<StopRequest>;
}

/// No channel: nothing ever asks to stop.
pub struct NoStops;

impl StopSource for NoStops {
    fn poll_stop(&mut self) -> Option<StopRequest> {
        None
    }
}

/// Several channels polled in turn (the first with a request wins).
pub struct AnyStop<'s>(pub Vec<&'s mut dyn StopSource>);

impl StopSource for AnyStop<'_> {
    fn poll_stop(&mut self) -> Option<StopRequest> {
        self.0.iter_mut().find_map(|s| s.poll_stop())
    }
}

/// How a mission runs besides its backend.
pub struct Live<'s> {
    /// Mission seconds per wall second (1 = real time); `None` runs as fast
    /// as the machine can.
    pub pace: Option<f64>,
    /// The stop channels.
    pub stops: &'s mut dyn StopSource,
    /// Called with every transition as it happens (an operator's console).
    pub on_transition: Option<&'s mut dyn FnMut(&Transition)>,
}

/// What the report says of a stop from outside.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExternalStop {
    /// The channel it came on.
    pub channel: String,
    /// What arrived.
    pub detail: String,
    /// Mission time of the tick that handled it (s).
    pub t_s: f64,
    /// Index of that tick (0 is the first).
    pub tick: u64,
    /// Global state when it arrived.
    pub global: String,
    /// Planner state when it arrived.
    pub planner: String,
    /// Wall time from its arrival to the end of the tick that froze the
    /// arms and told the UAV to hold (ms).
    pub latency_ms: f64,
    /// Wall time of one control tick at the pace (ms), when paced.
    pub tick_period_ms: Option<f64>,
}

/// [`run`] with stop channels and a pace: every tick first takes the next
/// stop request, if one arrived, and the tick itself enters the E-stop.
pub fn run_live<B: Backend>(
    mission: &mut Mission<'_>,
    backend: &mut B,
    live: Live<'_>,
    mut observe: impl FnMut(&Mission<'_>, &B),
) -> MissionReport {
    let mut monitor = SafetyMonitor::default();
    let dt = mission.p.dt;
    let (wall0, t0) = (Instant::now(), backend.now());
    let pace = live.pace.filter(|f| f.is_finite() && *f > 0.0);
    let mut external: Option<ExternalStop> = None;
    let mut on_transition = live.on_transition;
    let mut told = 0;
    while !mission.finished(backend.now()) {
        let pending = match external {
            None => live.stops.poll_stop(),
            Some(_) => None,
        };
        let before = pending.as_ref().map(|_| {
            (
                format!("{:?}", mission.global),
                format!("{:?}", mission.planner_state),
                backend.now(),
                mission.ticks,
            )
        });
        if let Some(r) = &pending {
            mission.request_estop(&format!(
                "emergency stop from outside ({}: {})",
                r.channel, r.detail
            ));
        }
        mission.tick(backend);
        if let (Some(r), Some((global, planner, t_s, tick))) = (pending, before) {
            external = Some(ExternalStop {
                channel: r.channel,
                detail: r.detail,
                t_s,
                tick,
                global,
                planner,
                latency_ms: r.received.elapsed().as_secs_f64() * 1e3,
                tick_period_ms: pace.map(|f| dt / f * 1e3),
            });
        }
        if let Some(f) = on_transition.as_mut() {
            for t in &mission.log[told..] {
                f(t);
            }
        }
        told = mission.log.len();
        observe(mission, backend);
        backend.advance(dt);
        monitor.check(backend, mission);
        if let Some(f) = pace {
            let due = wall0 + Duration::from_secs_f64(((backend.now() - t0) / f).max(0.0));
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
    }
    let mut report = mission.report(backend, monitor.events);
    report.external_stop = external;
    report
}
