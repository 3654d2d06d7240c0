//! Shared output helpers: JSON on stdout, warnings and progress on stderr.
//! Warnings are held until the command ends: printed when it succeeds, and
//! folded into the one error line when it fails (exit 2 prints one line).

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::Mutex;

use anyhow::Context;

static WARNINGS: Mutex<Vec<String>> = Mutex::new(Vec::new());
static FAILED_CHECK: Mutex<Option<String>> = Mutex::new(None);

use indicatif::{ProgressBar, ProgressStyle};

/// Print one JSON object on stdout, followed by a newline.
pub fn print_json(v: &serde_json::Value) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, v)?;
    writeln!(out)?;
    out.flush()?;
    Ok(())
}

/// Write an RGB image (`w x h`, 3 bytes a pixel, rows top to bottom) as a
/// PNG, atomically: encoded in memory, then a temporary file, fsync and
/// rename, so that a full disk or a kill leaves no partial PNG at `path`.
pub fn save_png(path: &Path, w: u32, h: u32, rgb: Vec<u8>) -> anyhow::Result<()> {
    let img = image::RgbImage::from_raw(w, h, rgb)
        .with_context(|| format!("{}: plot buffer is not {w}x{h}", path.display()))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot encode PNG", path.display()))?;
    aerograsp::fs::write_atomic(path, &png)
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// A clap parser for a number in [0, 1] (a score or IoU threshold).
pub fn unit_interval(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        Ok(v) => Err(format!("{v} is not in [0, 1]")),
        Err(e) => Err(format!("{s:?}: {e}")),
    }
}

/// A warning, printed as one `warning:` line on stderr when the command ends.
pub fn warn(msg: &str) {
    let mut w = WARNINGS.lock().unwrap_or_else(|p| p.into_inner());
    w.push(msg.replace('\n', " "));
}

/// The warnings held so far, emptied.
pub fn take_warnings() -> Vec<String> {
    std::mem::take(&mut *WARNINGS.lock().unwrap_or_else(|p| p.into_inner()))
}

/// Why a requested check failed (exit 1): printed by `main` as the one
/// stderr line, with the held warnings folded into it.
pub fn check_failed(reason: String) {
    *FAILED_CHECK.lock().unwrap_or_else(|p| p.into_inner()) = Some(reason.replace('\n', " "));
}

/// The reason given to [`check_failed`], taken.
pub fn take_check_failed() -> Option<String> {
    FAILED_CHECK
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .take()
}

/// One line: `line`, with the held warnings folded in (taken).
pub fn with_warnings(line: &str) -> String {
    let warnings = take_warnings();
    match warnings.as_slice() {
        [] => line.to_string(),
        [w] => format!("{line} (after a warning: {w})"),
        [w, rest @ ..] => format!("{line} (after {} warnings, the first: {w})", rest.len() + 1),
    }
}

/// Print the held warnings, one line each.
pub fn flush_warnings() {
    for w in take_warnings() {
        eprintln!("warning: {w}");
    }
}

/// A progress bar on stderr, hidden unless stderr is a terminal.
pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} {elapsed} (ETA {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// A go/no-go list: one line per check, or with `json` one object (`head`'s
/// keys, then `go` and `checks`).
pub fn print_checks(
    items: &[aerograsp::hardware::Check],
    json: bool,
    mut head: serde_json::Value,
) -> anyhow::Result<()> {
    if json {
        head["go"] = serde_json::json!(items.iter().all(|i| i.go));
        head["checks"] = serde_json::json!(items);
        print_json(&head)
    } else {
        for c in items {
            outln!(
                "{:<6} {:<28} {}",
                if c.go { "go" } else { "no-go" },
                c.check,
                c.detail
            );
        }
        Ok(())
    }
}
