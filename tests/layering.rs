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
