//! The emergency stop from outside (issue 24, item 5): SIGINT/SIGTERM on the
//! process, a UDP datagram, a line on stdin, or a file that appears. Each
//! channel is opened once by [`ExternalStops::open`]; signals, datagrams
//! and lines are received on their own threads (a signal wakes its thread
//! through signal-hook's self-pipe), stamped with the instant they arrived,
//! and queued; the file is looked for at every poll. The mission's run loop
//! polls the queue before every tick, so a stop is handled in the first
//! tick that starts after it arrived.
//!
//! A second SIGINT or SIGTERM, once the first one has been received, ends
//! the process at once (exit 130 or 143, the shells' codes for a death by
//! that signal): if the first stop did not end the mission, the second one
//! still lands.
//!
//! Owns: the channels and their wire forms (below). Does not own the stop
//! itself (`mission`).
//!
//! Wire forms: a UDP datagram whose text, trimmed, is `estop` (any case)
//! stops; the sender gets `ok estop` back, other datagrams get `ignored`
//! and change nothing. On stdin, a line `estop` (any case) stops; other
//! lines are ignored. A file channel stops once its path exists; its
//! arrival is the file's modification time, which Linux stamps from a
//! coarse clock (up to a scheduler tick, a few ms, early), so a file's
//! measured latency reads up to that much long.

use std::io::BufRead;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::Arc;
use std::time::Instant;

use crate::mission::{StopRequest, StopSource};

/// Which channels to open.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StopChannels {
    /// SIGINT and SIGTERM (a second one ends the process).
    pub signals: bool,
    /// Listen for datagrams on this address.
    pub udp: Option<SocketAddr>,
    /// Read lines from stdin.
    pub stdin: bool,
    /// Stop once this path exists.
    pub file: Option<PathBuf>,
}

impl StopChannels {
    /// Add the channel `spec` names: `signals`, `stdin`, `udp:ADDR:PORT`
    /// or `file:PATH`.
    pub fn add(&mut self, spec: &str) -> Result<(), StopChannelError> {
        let bad = || StopChannelError::Spec(spec.to_string());
        match spec {
            "signals" => self.signals = true,
            "stdin" => self.stdin = true,
            _ => match spec.split_once(':') {
                Some(("udp", a)) => self.udp = Some(a.parse().map_err(|_| bad())?),
                Some(("file", f)) if !f.is_empty() => self.file = Some(PathBuf::from(f)),
                _ => return Err(bad()),
            },
        }
        Ok(())
    }

    /// Whether any channel is asked for.
    pub fn any(&self) -> bool {
        self.signals || self.udp.is_some() || self.stdin || self.file.is_some()
    }
}

/// A channel that could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum StopChannelError {
    /// A channel that is not one of the four.
    #[error("emergency stop channel `{0}`: expected signals, stdin, udp:ADDR:PORT (e.g. udp:127.0.0.1:14600) or file:PATH")]
    Spec(String),
    /// The UDP address could not be bound.
    #[error("emergency stop on UDP {addr}: cannot listen: {source}")]
    Udp {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The signal handlers could not be installed.
    #[error("emergency stop on SIGINT/SIGTERM: cannot install the handlers: {0}")]
    Signals(std::io::Error),
    /// The stop file exists before the mission starts.
    #[error(
        "emergency stop file {0}: already exists (remove it, or the mission would stop at once)"
    )]
    FileExists(PathBuf),
}

/// The open channels: a [`StopSource`] for `mission::run_live`.
pub struct ExternalStops {
    rx: Receiver<StopRequest>,
    file: Option<PathBuf>,
    file_fired: bool,
    udp_addr: Option<SocketAddr>,
}

fn request(channel: &str, detail: String) -> StopRequest {
    StopRequest {
        received: Instant::now(),
        channel: channel.to_string(),
        detail,
    }
}

fn is_estop(text: &str) -> bool {
    text.trim().eq_ignore_ascii_case("estop")
}

fn open_signals(tx: Sender<StopRequest>) -> Result<(), StopChannelError> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let armed = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        // The shutdown first: on the first signal `armed` is still false.
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&armed))
            .map_err(StopChannelError::Signals)?;
        signal_hook::flag::register(sig, Arc::clone(&armed)).map_err(StopChannelError::Signals)?;
    }
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])
        .map_err(StopChannelError::Signals)?;
    std::thread::spawn(move || {
        for sig in signals.forever() {
            let name = if sig == SIGINT { "SIGINT" } else { "SIGTERM" };
            if tx.send(request(name, format!("{name} received"))).is_err() {
                break;
            }
        }
    });
    Ok(())
}

fn open_udp(addr: SocketAddr, tx: Sender<StopRequest>) -> Result<SocketAddr, StopChannelError> {
    let sock = UdpSocket::bind(addr).map_err(|source| StopChannelError::Udp { addr, source })?;
    let bound = sock
        .local_addr()
        .map_err(|source| StopChannelError::Udp { addr, source })?;
    std::thread::spawn(move || {
        let mut buf = [0u8; 512];
        while let Ok((n, peer)) = sock.recv_from(&mut buf) {
            let text = String::from_utf8_lossy(&buf[..n]);
            if is_estop(&text) {
                let sent = tx.send(request("udp", format!("datagram from {peer}")));
                let _ = sock.send_to(b"ok estop\n", peer);
                if sent.is_err() {
                    break;
                }
            } else {
                let _ = sock.send_to(b"ignored\n", peer);
            }
        }
    });
    Ok(bound)
}

fn open_stdin(tx: Sender<StopRequest>) {
    std::thread::spawn(move || {
        let stdin = std::io::stdin();
        for line in stdin.lock().lines() {
            let Ok(line) = line else { break };
            if is_estop(&line) && tx.send(request("stdin", "line \"estop\"".into())).is_err() {
                break;
            }
        }
    });
}

impl ExternalStops {
    /// Open the channels of `c`. Fails, before anything runs, when one
    /// cannot be opened.
    pub fn open(c: &StopChannels) -> Result<ExternalStops, StopChannelError> {
        if let Some(f) = &c.file {
            if f.exists() {
                return Err(StopChannelError::FileExists(f.clone()));
            }
        }
        let (tx, rx) = mpsc::channel();
        let udp_addr = match c.udp {
            Some(a) => Some(open_udp(a, tx.clone())?),
            None => None,
        };
        if c.signals {
            open_signals(tx.clone())?;
        }
        if c.stdin {
            open_stdin(tx.clone());
        }
        Ok(ExternalStops {
            rx,
            file: c.file.clone(),
            file_fired: false,
            udp_addr,
        })
    }

    /// The address the UDP channel listens on (port 0 picks a free one).
    pub fn udp_addr(&self) -> Option<SocketAddr> {
        self.udp_addr
    }
}

impl StopSource for ExternalStops {
    fn poll_stop(&mut self) -> Option<StopRequest> {
        if let Ok(r) = self.rx.try_recv() {
            return Some(r);
        }
        match &self.file {
            Some(f) if !self.file_fired => {
                let meta = std::fs::metadata(f).ok()?;
                self.file_fired = true;
                let mut r = request("file", format!("{} appeared", f.display()));
                // Arrived when it was written, as far as the file system says.
                let age = meta.modified().ok().and_then(|m| m.elapsed().ok());
                if let Some(earlier) = age.and_then(|a| r.received.checked_sub(a)) {
                    r.received = earlier;
                }
                Some(r)
            }
            _ => None,
        }
    }
}
