//! The command line: `graspgen --json` on real meshes (fields and values
//! checked against the peers' counts), the contact CSV, exit code 2 with one
//! line for every bad input, and no panic anywhere.

use crate::util::{aerograsp, json, root, stderr, ycb_mesh};

#[test]
fn graspgen_json_reports_the_documented_fields() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = ycb_mesh("ycb_019_pitcher_base.stl");
    let o = aerograsp(&[
        "graspgen",
        mesh.to_str().unwrap(),
        "--resolution",
        "0.002",
        "--db",
        dir.path().to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    crate::util::assert_json_shape("graspgen", &j);
    for f in [
        "mesh",
        "faces",
        "rays",
        "rays_hit",
        "hits",
        "odd_rays",
        "max_folds",
        "pairs",
        "seconds",
        "rays_per_second",
        "cache",
        "db",
    ] {
        assert!(!j[f].is_null(), "missing {f}: {j}");
    }
    // Embree and Open3D on the same rays: tests/ref/peer_raycast_counts.json
    assert_eq!(j["faces"], 16384);
    assert_eq!(j["rays"], 45988);
    assert_eq!(j["rays_hit"], 37960);
    assert_eq!(j["hits"], 90192);
    assert_eq!(j["odd_rays"], 0);
    assert!(
        j["max_folds"].as_u64().unwrap() >= 2,
        "the handle gives multi-fold rays"
    );
    assert!(std::path::Path::new(j["db"].as_str().unwrap()).exists());
}

#[test]
fn exported_contacts_lie_on_their_rays() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("hits.csv");
    let mesh = ycb_mesh("ycb_050_medium_clamp.ply");
    let o = aerograsp(&[
        "graspgen",
        mesh.to_str().unwrap(),
        "--resolution",
        "0.002",
        "--db",
        dir.path().to_str().unwrap(),
        "--export-contacts",
        csv.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "ray,origin_x,origin_y,origin_z,dir_x,dir_y,dir_z,hit_index,x,y,z,nx,ny,nz,entering"
    );
    let mut rows = 0u64;
    let mut last = (u64::MAX, 0u64, -1.0f64);
    for l in lines {
        let c: Vec<f64> = l.split(',').map(|s| s.parse().unwrap()).collect();
        assert_eq!(c.len(), 15);
        let (o, d, p, n) = (&c[1..4], &c[4..7], &c[8..11], &c[11..14]);
        let t: f64 = (0..3).map(|k| (p[k] - o[k]) * d[k]).sum();
        let off: f64 = (0..3)
            .map(|k| (o[k] + t * d[k] - p[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(off < 1e-12 && t > 0.0, "{l}");
        let nn: f64 = n.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((nn - 1.0).abs() < 1e-6, "{l}");
        let entering = c[14] == 1.0;
        let dn: f64 = (0..3).map(|k| d[k] * n[k]).sum();
        assert_eq!(entering, dn < 0.0, "{l}");
        let (ray, idx) = (c[0] as u64, c[7] as u64);
        if ray == last.0 {
            assert_eq!(idx, last.1 + 1);
            assert!(t >= last.2, "hits sorted along the ray");
        } else {
            assert_eq!(idx, 0);
        }
        last = (ray, idx, t);
        rows += 1;
    }
    assert_eq!(rows, j["hits"].as_u64().unwrap());
}

#[test]
fn every_bad_input_exits_2_with_one_line() {
    let dir = root().join("tests/data/bad");
    let db = tempfile::tempdir().unwrap();
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "py") {
            continue;
        }
        let o = aerograsp(&[
            "graspgen",
            p.to_str().unwrap(),
            "--db",
            db.path().to_str().unwrap(),
        ]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{p:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{p:?}: {err}");
        assert!(err.contains(p.to_str().unwrap()), "{p:?}: {err}");
        assert!(!err.contains("panicked"), "{p:?}: {err}");
        assert!(o.stdout.is_empty());
        n += 1;
    }
    assert!(n >= 19);
    let missing = aerograsp(&["graspgen", "/nonexistent/x.stl"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(stderr(&missing).contains("/nonexistent/x.stl"));
    let bad_res = aerograsp(&[
        "graspgen",
        ycb_mesh("ycb_048_hammer.stl").to_str().unwrap(),
        "--resolution=-1",
        "--db",
        db.path().to_str().unwrap(),
    ]);
    assert_eq!(bad_res.status.code(), Some(2));
    assert!(
        stderr(&bad_res).contains("resolution"),
        "{}",
        stderr(&bad_res)
    );
    let not_db = aerograsp(&[
        "db",
        "check",
        ycb_mesh("ycb_048_hammer.stl").to_str().unwrap(),
    ]);
    assert_eq!(not_db.status.code(), Some(2));
    assert!(stderr(&not_db).contains("not an aerograsp contact database"));
}

#[test]
fn units_flag_and_warnings_reach_the_user() {
    let db = tempfile::tempdir().unwrap();
    let o = aerograsp(&[
        "graspgen",
        ycb_mesh("ycb_048_hammer.stl").to_str().unwrap(),
        "--units",
        "mm",
        "--resolution",
        "0.00005",
        "--db",
        db.path().to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("--units m"), "{}", stderr(&o));
    assert_eq!(json(&o)["units"], "mm");
}

/// The Kubernetes manifests of deploy/k8s (issue 22) cannot run here: their
/// structure is checked instead. Each work Job is Indexed, with as many
/// completions as shards, the shard taken from JOB_COMPLETION_INDEX over
/// that count, and a merge Job over the same files.
#[test]
fn the_kubernetes_indexed_jobs_shard_over_their_completion_count() {
    for (name, merge_glob) in [
        (
            "graspgen-indexed-job.yaml",
            "/data/grasp-db/manifest-*-of-4.json",
        ),
        ("fly-indexed-job.yaml", "/data/fly/part-*.json"),
    ] {
        let text =
            std::fs::read_to_string(crate::util::root().join("deploy/k8s").join(name)).unwrap();
        let docs: Vec<&str> = text.split("\n---\n").collect();
        assert_eq!(docs.len(), 2, "{name}: a work Job and a merge Job");
        let work = docs[0];
        assert!(work.contains("completionMode: Indexed"), "{name}");
        let num = |key: &str| -> u32 {
            work.lines()
                .find_map(|l| l.trim().strip_prefix(key))
                .unwrap_or_else(|| panic!("{name}: no {key}"))
                .trim()
                .parse()
                .unwrap()
        };
        let n = num("completions:");
        assert_eq!(n, num("parallelism:"), "{name}");
        assert!(
            work.contains(&format!("--shard \"${{JOB_COMPLETION_INDEX}}/{n}\"")),
            "{name}: the shard must be JOB_COMPLETION_INDEX/{n}"
        );
        assert!(
            docs[1].contains("aerograsp merge") && docs[1].contains(merge_glob),
            "{name}"
        );
        assert!(
            text.lines().all(|l| !l.contains('\t')),
            "{name}: YAML has no tabs"
        );
    }
}

/// The help of every subcommand and nested subcommand, against the
/// committed snapshots: a flag renamed, added or re-documented shows in
/// the diff of tests/snapshots/.
#[test]
fn the_help_of_every_subcommand_is_its_snapshot() {
    fn commands(help: &str) -> Vec<String> {
        help.split("Commands:")
            .nth(1)
            .map(|rest| {
                rest.lines()
                    .skip(1)
                    .take_while(|l| l.starts_with("  "))
                    .filter_map(|l| l.split_whitespace().next())
                    .filter(|c| *c != "help")
                    .map(str::to_string)
                    .collect()
            })
            .unwrap_or_default()
    }
    let text = |args: &[&str]| {
        let o = aerograsp(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        String::from_utf8(o.stdout).unwrap()
    };
    let top = text(&["--help"]);
    insta::assert_snapshot!("help", top);
    let cmds = commands(&top);
    assert!(cmds.len() >= 14, "{cmds:?}");
    for c in &cmds {
        let h = text(&[c.as_str(), "--help"]);
        insta::assert_snapshot!(format!("help_{c}"), h);
        for s in commands(&h) {
            let hs = text(&[c.as_str(), s.as_str(), "--help"]);
            insta::assert_snapshot!(format!("help_{c}_{s}"), hs);
        }
    }
}
