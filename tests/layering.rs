//! The house's rules that a grep can keep (ARCHITECTURE.md, issue 23):
//! perception never names the simulator (both build on the `camera` room),
//! one atomic write, one pose interpolation, no unwrap/expect/panic in the
//! library. Each reads the source tree, so a change that breaks a rule
//! fails here with the file and line.

use std::path::{Path, PathBuf};

use crate::util::root;

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Lines of code (comments dropped) under `dir` that contain `needle`.
fn code_lines_with(dir: &str, needle: &str) -> Vec<String> {
    let mut hits = Vec::new();
    for f in rust_files(&root().join(dir)) {
        let text = std::fs::read_to_string(&f).unwrap();
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if code.contains(needle) {
                hits.push(format!("{}:{}: {}", f.display(), i + 1, line.trim()));
            }
        }
    }
    hits
}

#[test]
fn perception_never_names_the_simulator() {
    let hits = code_lines_with("src/perception", "crate::sim");
    assert!(hits.is_empty(), "{hits:#?}");
    let hits = code_lines_with("src/camera", "crate::sim");
    assert!(hits.is_empty(), "the camera room is below sim: {hits:#?}");
}

#[test]
fn one_atomic_write_and_one_pose_interpolation() {
    let hits = code_lines_with("src", "fn write_atomic");
    assert_eq!(hits.len(), 1, "{hits:#?}");
    assert!(hits[0].contains("src/fs.rs"), "{hits:#?}");
    let hits = code_lines_with("src", "persist(");
    assert!(
        hits.iter()
            .all(|h| h.contains("src/fs.rs") || h.contains("src/recording/write.rs")),
        "a temp-file rename outside fs::write_atomic and the streaming MCAP writer: {hits:#?}"
    );
    let hits = code_lines_with("src", ".slerp(");
    assert!(
        hits.iter().all(|h| h.contains("src/recording/tum.rs")),
        "SLERP outside recording::tum::interpolate: {hits:#?}"
    );
}

#[test]
fn the_library_has_no_unwrap_expect_or_panic() {
    for needle in [
        ".unwrap()",
        ".expect(",
        "panic!(",
        "unimplemented!(",
        "todo!(",
    ] {
        let hits: Vec<String> = code_lines_with("src", needle)
            .into_iter()
            .filter(|h| !h.contains("src/bin/"))
            .collect();
        assert!(hits.is_empty(), "{needle}: {hits:#?}");
    }
}

#[test]
fn one_camera_model_and_one_ply_reader() {
    // The camera room's CameraInfo is the only struct with a focal length.
    let hits: Vec<String> = code_lines_with("src", "fx: f64,")
        .into_iter()
        .filter(|h| !h.contains("fn "))
        .collect();
    assert_eq!(hits.len(), 1, "{hits:#?}");
    assert!(hits[0].contains("src/camera/mod.rs"), "{hits:#?}");
    // The PLY header is read in one place: the type-name table and the
    // end of the header are named only by src/ply.rs (a writer may write
    // "end_header", none may look for it).
    for needle in ["\"uint8\"", "== \"end_header\""] {
        let hits = code_lines_with("src", needle);
        assert!(
            !hits.is_empty() && hits.iter().all(|h| h.contains("src/ply.rs")),
            "{needle}: {hits:#?}"
        );
    }
}

#[test]
fn no_library_file_over_600_lines() {
    let mut long = Vec::new();
    for f in rust_files(&root().join("src")) {
        if f.components().any(|c| c.as_os_str() == "bin") {
            continue;
        }
        let n = std::fs::read_to_string(&f).unwrap().lines().count();
        if n > 600 {
            long.push(format!("{}: {n} lines", f.display()));
        }
    }
    assert!(long.is_empty(), "{long:#?}");
}

/// Every function of `text` with its name and length in lines: a line
/// whose code starts `fn`, `pub fn`, `pub(...) fn` (with `const`,
/// `async` or `unsafe` before `fn`) and does not end in `;`, to the first
/// line after it that is its indentation and `}` (rustfmt's layout).
fn function_lengths(text: &str) -> Vec<(String, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let code = l.trim_start();
        let indent = &l[..l.len() - code.len()];
        let mut rest = code;
        if let Some(r) = rest.strip_prefix("pub") {
            rest = match r.strip_prefix('(') {
                Some(r) => r.split_once(") ").map_or("", |x| x.1),
                None => r.strip_prefix(' ').unwrap_or(""),
            };
        }
        for q in ["const ", "async ", "unsafe "] {
            rest = rest.strip_prefix(q).unwrap_or(rest);
        }
        let Some(sig) = rest.strip_prefix("fn ") else {
            continue;
        };
        if l.trim_end().ends_with(';') {
            continue;
        }
        let name: String = sig
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let close = format!("{indent}}}");
        if let Some(j) = (i + 1..lines.len()).find(|&j| lines[j] == close) {
            out.push((name, j - i + 1));
        }
    }
    out
}

#[test]
fn no_function_over_120_lines() {
    // The scanner sees the functions it must: a closed form first.
    let sample = "fn a() {\n    x();\n}\n    pub(crate) fn b(\n        y: u8,\n    ) -> u8 {\n        y\n    }\nfn c();\n";
    assert_eq!(
        function_lengths(sample),
        vec![("a".to_string(), 3), ("b".to_string(), 5)]
    );
    let mut long = Vec::new();
    let mut seen = 0;
    for f in rust_files(&root().join("src")) {
        for (name, n) in function_lengths(&std::fs::read_to_string(&f).unwrap()) {
            seen += 1;
            if n > 120 {
                long.push(format!("{}: fn {name}, {n} lines", f.display()));
            }
        }
    }
    assert!(
        seen > 1000,
        "only {seen} functions found: the scanner is broken"
    );
    assert!(long.is_empty(), "{long:#?}");
}

#[test]
fn sim_and_hardware_name_of_the_mission_only_its_traits_and_nothing_names_the_flight_room_from_below(
) {
    let hits: Vec<String> = code_lines_with("src/sim", "crate::mission")
        .into_iter()
        .filter(|h| !h.contains("crate::mission::backend"))
        .collect();
    assert!(hits.is_empty(), "sim beyond mission::backend: {hits:#?}");
    for room in ["src/sim", "src/mission", "src/perception", "src/planner"] {
        let hits = code_lines_with(room, "crate::flight");
        assert!(
            hits.is_empty(),
            "{room} names the flight room above it: {hits:#?}"
        );
    }
    let hits = code_lines_with("src/mission", "crate::sim");
    assert!(hits.is_empty(), "mission names the simulator: {hits:#?}");
    let hits = code_lines_with("src/mission", "crate::hardware");
    assert!(
        hits.is_empty(),
        "mission names the hardware room: {hits:#?}"
    );
    // The hardware room stands beside sim: of the rooms above the ground
    // floor it names only the mission's traits and run loop.
    for room in [
        "crate::sim",
        "crate::flight",
        "crate::perception",
        "crate::planner",
    ] {
        let hits = code_lines_with("src/hardware", room);
        assert!(hits.is_empty(), "hardware names {room}: {hits:#?}");
    }
}
