//! The emergency stop from outside the process (issue 24, item 5): each
//! channel of `fly --estop-from` stops a running, paced mission in the
//! tick after the stop arrived, from the state the test chose by reading the
//! live transitions on stderr; a second signal ends the process.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use crate::util::{json, root};

struct Fly {
    child: Child,
    lines: mpsc::Receiver<String>,
    stderr: Vec<String>,
}

fn spawn(pace: &str, channels: &[&str], db: &str) -> Fly {
    let scen = root().join("datasets/scenarios/clamp_hover.toml");
    let mut args = vec![
        "fly".to_string(),
        "--scenario".into(),
        scen.display().to_string(),
        "--seed".into(),
        "2".into(),
        "--vision".into(),
        "model".into(),
        "--realtime".into(),
        pace.into(),
        "--db-dir".into(),
        db.into(),
        "--json".into(),
    ];
    for c in channels {
        args.push("--estop-from".into());
        args.push(c.to_string());
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_aerograsp"))
        .args(&args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run aerograsp fly");
    let err = child.stderr.take().unwrap();
    let (tx, lines) = mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(err).lines() {
            let Ok(l) = l else { break };
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    Fly {
        child,
        lines,
        stderr: Vec::new(),
    }
}

impl Fly {
    /// Wait for a stderr line that `pred` accepts (at most 120 s).
    fn wait_for(&mut self, what: &str, pred: impl Fn(&str) -> bool) -> String {
        loop {
            match self.lines.recv_timeout(Duration::from_secs(120)) {
                Ok(l) => {
                    self.stderr.push(l.clone());
                    if pred(&l) {
                        return l;
                    }
                }
                Err(_) => panic!("no {what} on stderr: {:#?}", self.stderr),
            }
        }
    }

    /// Wait for the transition of `machine` into `to`, printed live.
    fn wait_state(&mut self, machine: &str, to: &str) {
        let what = format!("{machine} -> {to}");
        self.wait_for(&what, |l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            w.len() >= 6 && w[1] == "s" && w[2] == machine && w[4] == "->" && w[5] == to
        });
    }

    fn finish(mut self) -> (Option<i32>, serde_json::Value, Vec<String>) {
        let mut out = String::new();
        use std::io::Read;
        self.child
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut out)
            .unwrap();
        let status = self.child.wait().unwrap();
        while let Ok(l) = self.lines.recv_timeout(Duration::from_secs(5)) {
            self.stderr.push(l);
        }
        let o = std::process::Output {
            status,
            stdout: out.into_bytes(),
            stderr: Vec::new(),
        };
        let v = if o.stdout.is_empty() {
            serde_json::Value::Null
        } else {
            json(&o)
        };
        (status.code(), v, self.stderr)
    }
}

fn kill(pid: u32, sig: &str) {
    let s = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap();
    assert!(s.success());
}

#[test]
fn every_external_channel_stops_a_running_fly_in_the_tick_after_it_arrives() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("db").display().to_string();
    // Build the contact database once, so that the five runs below share it.
    let o = crate::util::fly_hover(&db, &["--seed", "2", "--estop-at", "0.5", "--json"]);
    assert!(o.status.success(), "{}", crate::util::stderr(&o));
    let stop_file = dir.path().join("stop");
    let file_spec = format!("file:{}", stop_file.display());
    // (channel, machine and state to stop in, expected global / planner state)
    // (pace: the short states run slower, so that the stop lands in them
    // on a loaded machine: Servo lasts about 0.7 s, Grasp about 0.2 s of
    // mission time)
    let cases: Vec<(&str, &str, &str, &str, &str, &str)> = vec![
        ("SIGINT", "global", "Approach", "Approach", "Idle", "4"),
        ("udp", "planner", "Servo", "Grasp", "Servo", "2"),
        ("stdin", "planner", "Grasp", "Grasp", "Grasp", "1"),
        ("file", "global", "Homing", "Homing", "", "4"),
        ("SIGTERM", "planner", "Servo", "Grasp", "Servo", "2"),
    ];
    std::thread::scope(|sc| {
        let hs: Vec<_> = cases
            .iter()
            .map(|&(channel, machine, state, global, planner, pace)| {
                let (db, file_spec, stop_file) = (&db, &file_spec, &stop_file);
                sc.spawn(move || {
                    let spec: String = match channel {
                        "SIGINT" | "SIGTERM" => "signals".into(),
                        "udp" => "udp:127.0.0.1:0".into(),
                        "stdin" => "stdin".into(),
                        _ => file_spec.clone(),
                    };
                    let mut f = spawn(pace, &[&spec], db);
                    let port = if channel == "udp" {
                        let l = f.wait_for("the UDP address", |l| l.contains("listening on udp"));
                        l.rsplit(' ').next().unwrap().to_string()
                    } else {
                        String::new()
                    };
                    f.wait_state(machine, state);
                    match channel {
                        "SIGINT" => kill(f.child.id(), "-INT"),
                        "SIGTERM" => kill(f.child.id(), "-TERM"),
                        "udp" => {
                            let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
                            s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
                            s.send_to(b"hello", &port).unwrap();
                            let mut buf = [0u8; 64];
                            let (n, _) = s.recv_from(&mut buf).unwrap();
                            assert_eq!(&buf[..n], b"ignored\n");
                            s.send_to(b"ESTOP\n", &port).unwrap();
                            let (n, _) = s.recv_from(&mut buf).unwrap();
                            assert_eq!(&buf[..n], b"ok estop\n");
                        }
                        "stdin" => {
                            let mut i = f.child.stdin.take().unwrap();
                            i.write_all(b"status\nestop\n").unwrap();
                            i.flush().unwrap();
                        }
                        _ => std::fs::write(stop_file, b"").unwrap(),
                    }
                    let (code, v, err) = f.finish();
                    let last = err.last().cloned().unwrap_or_default();
                    assert_eq!(code, Some(1), "{channel}: {err:#?}");
                    assert!(
                        last.contains("emergency stop from outside") && last.contains(channel),
                        "{channel}: {last}"
                    );
                    let r = &v["first_run"];
                    assert_eq!(r["outcome"], "e_stopped", "{channel}");
                    assert_eq!(v["safety_events"], 0, "{channel}");
                    let x = &r["external_stop"];
                    assert_eq!(x["channel"], channel);
                    assert_eq!(x["global"], global, "{channel}: {x}");
                    if !planner.is_empty() {
                        assert_eq!(x["planner"], planner, "{channel}: {x}");
                    }
                    assert!(x["tick_period_ms"].as_f64().unwrap() > 0.0);
                    assert!(x["latency_ms"].as_f64().unwrap() >= 0.0);
                    let tr = r["transitions"].as_array().unwrap();
                    let stop = tr.iter().find(|t| t["to"] == "EStop").expect("EStop");
                    assert_eq!(stop["t"], x["t_s"], "{channel}");
                    // The live lines on stderr are the report's transitions.
                    let live = err.iter().filter(|l| l.contains(" -> ")).count();
                    assert_eq!(live, tr.len(), "{channel}");
                    eprintln!(
                        "estop from outside: {channel} in {global}/{}: latency {:.2} ms (tick {:.2} ms)",
                        x["planner"], x["latency_ms"].as_f64().unwrap(), x["tick_period_ms"].as_f64().unwrap()
                    );
                })
            })
            .collect();
        for h in hs {
            h.join().unwrap();
        }
    });
}

#[test]
fn a_second_signal_ends_fly_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().display().to_string();
    // Real time: the mission ends 1 s after its E-stop, far later than the
    // second signal's exit.
    let mut f = spawn("1", &["signals"], &db);
    f.wait_state("global", "Approach");
    kill(f.child.id(), "-INT");
    f.wait_state("arm", "EStop");
    kill(f.child.id(), "-INT");
    let (code, v, err) = f.finish();
    assert_eq!(code, Some(130), "{err:#?}");
    assert!(v.is_null(), "{v}");
}

#[test]
fn bad_stop_channels_are_one_line_errors_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().display().to_string();
    let exists = dir.path().join("already");
    std::fs::write(&exists, b"").unwrap();
    let held = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let held = format!("udp:{}", held.local_addr().unwrap());
    for (spec, code, needle) in [
        ("morse", 2, "morse"),
        ("udp:localhost", 2, "udp:localhost"),
        (&*format!("file:{}", exists.display()), 2, "already exists"),
        (&*held, 2, "cannot listen"),
    ] {
        let o = crate::util::fly_hover(&d, &["--estop-from", spec]);
        let e = crate::util::stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{spec}: {e}");
        assert!(e.contains(needle), "{spec}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{spec}: {e}");
        assert!(o.stdout.is_empty(), "{spec}");
    }
    // A stop from outside stops one mission, not a campaign.
    let o = crate::util::fly_hover(&d, &["--runs", "2", "--estop-from", "stdin"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(crate::util::stderr(&o).contains("--runs 1"));
}
