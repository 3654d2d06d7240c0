//! `grasp_db`: the file format (golden size + digest, header layout), every
//! single-bit flip and every truncation detected, atomic writes that
//! survive being killed, and the cache policy.

use aerograsp::grasp_db::{self, DbKey, DbPayload, HEADER_LEN};
use sha2::{Digest, Sha256};

use crate::util::{aerograsp, stderr, u_prism, ycb_mesh};

fn small_db() -> (DbKey, DbPayload, Vec<u8>) {
    let (key, payload) = crate::util::db_of(&u_prism(0.01), 0.004);
    let bytes = grasp_db::encode(&key, &payload);
    (key, payload, bytes)
}

/// Pins the on-disk format: if this fails, the format changed, and
/// FORMAT_VERSION must be bumped (old files then fail loudly, never silently).
#[test]
fn golden_size_and_digest_of_a_small_db() {
    let (_, _, bytes) = small_db();
    let digest: String = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(
        (bytes.len(), digest.as_str()),
        (GOLDEN_SIZE, GOLDEN_DIGEST),
        "the database format changed"
    );
}
const GOLDEN_SIZE: usize = 6374;
const GOLDEN_DIGEST: &str = "e122321b2ad2ed6fe2b1eb057c06e52fe33b0876482dedf2d2aa9220860b3766";

#[test]
fn header_layout_is_as_documented() {
    let (key, _, b) = small_db();
    assert_eq!(&b[..8], b"AGRASPDB");
    assert_eq!(u32::from_le_bytes(b[8..12].try_into().unwrap()), 1);
    assert_eq!(&b[16..48], &key.mesh_hash.0);
    assert_eq!(f64::from_le_bytes(b[48..56].try_into().unwrap()), 0.004);
    assert_eq!(b[64], 0);
    let len = u64::from_le_bytes(b[72..80].try_into().unwrap()) as usize;
    assert_eq!(len + HEADER_LEN, b.len());
    let mut crc = crc32fast::Hasher::new();
    crc.update(&b[..80]);
    crc.update(&b[HEADER_LEN..]);
    assert_eq!(crc.finalize().to_le_bytes(), b[80..84]);
}

#[test]
fn round_trip_is_lossless() {
    let (key, payload, bytes) = small_db();
    let (k2, p2) = grasp_db::decode(&bytes).unwrap();
    assert_eq!(k2, key);
    assert_eq!(p2, payload);
}

#[test]
fn every_single_bit_flip_is_detected() {
    let (_, _, bytes) = small_db();
    assert!(
        bytes.len() > 1000,
        "a DB with real content ({} bytes)",
        bytes.len()
    );
    let mut b = bytes.clone();
    for i in 0..b.len() {
        for bit in 0..8 {
            b[i] ^= 1 << bit;
            assert!(
                grasp_db::decode(&b).is_err(),
                "flip of byte {i} bit {bit} not detected"
            );
            b[i] ^= 1 << bit;
        }
    }
    assert!(grasp_db::decode(&b).is_ok());
}

#[test]
fn every_truncation_and_padding_is_detected() {
    let (_, _, bytes) = small_db();
    for n in 0..bytes.len() {
        assert!(
            grasp_db::decode(&bytes[..n]).is_err(),
            "prefix of {n} bytes accepted"
        );
    }
    let mut padded = bytes.clone();
    padded.push(0);
    assert!(grasp_db::decode(&padded).is_err());
}

#[test]
fn another_format_version_is_refused_by_name() {
    let (_, _, mut bytes) = small_db();
    bytes[8] = 2;
    let e = grasp_db::decode(&bytes).unwrap_err().to_string();
    assert!(e.contains("format version 2"), "{e}");
}

fn db_file(dir: &std::path::Path) -> std::path::PathBuf {
    let files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "agdb"))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    files[0].clone()
}

#[test]
fn cache_hit_then_corruption_is_reported_and_regenerated() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = ycb_mesh("ycb_052_extra_large_clamp.stl");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "graspgen",
            mesh.to_str().unwrap(),
            "--db",
            dir.path().to_str().unwrap(),
            "--json",
        ];
        a.extend_from_slice(extra);
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let run = |extra: &[&str]| {
        let a = args(extra);
        aerograsp(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let first = run(&[]);
    assert!(first.status.success(), "{}", stderr(&first));
    let j1 = crate::util::json(&first);
    assert_eq!(j1["cache"], "miss");
    let second = crate::util::json(&run(&[]));
    assert_eq!(second["cache"], "hit");
    assert_eq!(second["hits"], j1["hits"]);
    assert_eq!(second["pairs"], j1["pairs"]);
    // another resolution is another key
    assert_eq!(
        crate::util::json(&run(&["--resolution", "0.01"]))["cache"],
        "miss"
    );
    // corrupt the 5 mm file
    let path = std::path::PathBuf::from(j1["db"].as_str().unwrap());
    let mut b = std::fs::read(&path).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x10;
    std::fs::write(&path, &b).unwrap();
    let check = aerograsp(&["db", "check", path.to_str().unwrap()]);
    assert_eq!(check.status.code(), Some(2));
    let msg = stderr(&check);
    assert!(
        msg.contains("checksum") && msg.contains(path.to_str().unwrap()),
        "{msg}"
    );
    assert_eq!(msg.trim().lines().count(), 1);
    let third = run(&[]);
    assert!(stderr(&third).contains("regenerated"), "{}", stderr(&third));
    let j3 = crate::util::json(&third);
    assert_eq!(j3["cache"], "miss");
    assert_eq!(j3["hits"], j1["hits"]);
    assert!(aerograsp(&["db", "check", path.to_str().unwrap()])
        .status
        .success());
}

/// Kill `graspgen` at many moments while it writes a large database: the
/// file at the final path is either absent or complete and valid.
#[test]
fn killing_graspgen_never_leaves_a_valid_looking_wrong_file() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = ycb_mesh("ycb_019_pitcher_base.stl");
    let reference = tempfile::tempdir().unwrap();
    let ok = aerograsp(&[
        "graspgen",
        mesh.to_str().unwrap(),
        "--resolution",
        "0.001",
        "--db",
        reference.path().to_str().unwrap(),
    ]);
    assert!(ok.status.success());
    let good = std::fs::read(db_file(reference.path())).unwrap();
    for i in 0..12u64 {
        let _ = std::fs::remove_dir_all(dir.path());
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_aerograsp"))
            .args([
                "graspgen",
                mesh.to_str().unwrap(),
                "--resolution",
                "0.001",
                "--db",
                dir.path().to_str().unwrap(),
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(15 * i));
        let _ = child.kill();
        let _ = child.wait();
        if let Ok(rd) = std::fs::read_dir(dir.path()) {
            for p in rd.map(|e| e.unwrap().path()) {
                if p.extension().is_some_and(|e| e == "agdb") {
                    let b = std::fs::read(&p).unwrap();
                    assert_eq!(b, good, "after a kill at {} ms the file differs", 15 * i);
                } else {
                    // a leftover temporary file never loads as a database name
                    assert!(p.to_string_lossy().ends_with(".tmp"), "{p:?}");
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------
// Batches over object sets (issue 22): the datasets/ meshes.

fn sha_of_dir(dir: &std::path::Path) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == grasp_db::EXTENSION))
        .map(|p| {
            let d = Sha256::digest(std::fs::read(&p).unwrap());
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                d.iter().map(|b| format!("{b:02x}")).collect::<String>(),
            )
        })
        .collect();
    v.sort();
    v
}

fn batch(args: &[&str]) -> std::process::Output {
    let root = crate::util::root().join("datasets");
    let mut a = vec!["graspgen", root.to_str().unwrap(), "--resolution", "0.004"];
    a.extend_from_slice(args);
    aerograsp(&a)
}

#[test]
fn four_shards_and_a_merge_give_the_unsharded_batch_byte_for_byte() {
    use aerograsp::grasp_db::batch::Manifest;
    let dir = tempfile::tempdir().unwrap();
    let (whole, shards) = (dir.path().join("whole"), dir.path().join("shards"));
    let o = batch(&["--db", whole.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Four processes into one folder.
    let kids: Vec<_> = (0..4)
        .map(|i| {
            let root = crate::util::root().join("datasets");
            std::process::Command::new(env!("CARGO_BIN_EXE_aerograsp"))
                .args([
                    "graspgen",
                    root.to_str().unwrap(),
                    "--resolution",
                    "0.004",
                    "--db",
                    shards.to_str().unwrap(),
                    "--shard",
                    &format!("{i}/4"),
                ])
                .stdout(std::process::Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for mut k in kids {
        assert!(k.wait().unwrap().success());
    }
    let parts: Vec<String> = (0..4)
        .map(|i| {
            shards
                .join(format!("manifest-{i}-of-4.json"))
                .display()
                .to_string()
        })
        .collect();
    let merged = dir.path().join("merged.json");
    let mut args = vec!["merge", "--out", merged.to_str().unwrap()];
    args.extend(parts.iter().map(String::as_str));
    let o = aerograsp(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    // The same database files, byte for byte, and the same manifest but
    // for its wall-clock and cache fields.
    let (a, b) = (sha_of_dir(&whole), sha_of_dir(&shards));
    let meshes = crate::util::root().join("datasets");
    let count = aerograsp::grasp_db::batch::collect_meshes(&meshes)
        .unwrap()
        .len();
    assert_eq!(a.len(), count);
    assert_eq!(a, b);
    let w = Manifest::read(&whole.join("manifest.json")).unwrap();
    let m = Manifest::read(&merged).unwrap();
    assert_eq!(w.comparable(), m.comparable());
    assert_eq!(m.entries.len(), count);
    assert_eq!(m.failed, 0);
    // Each shard took the meshes whose file hash falls to it, and only those.
    for (i, p) in parts.iter().enumerate() {
        let part = Manifest::read(std::path::Path::new(p)).unwrap();
        assert!(part
            .entries
            .iter()
            .all(|e| aerograsp::grasp_db::batch::shard_of(&e.file_hash, 4) == i));
    }
    // A missing shard: exit 1, one line.
    let o = aerograsp(&["merge", &parts[0], &parts[1], &parts[2]]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("a shard is missing"), "{}", stderr(&o));
}

#[test]
fn a_bad_mesh_is_an_entry_a_corrupt_database_is_regenerated_and_the_batch_goes_on() {
    use aerograsp::grasp_db::batch::Manifest;
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    std::fs::create_dir_all(set.join("sub")).unwrap();
    std::fs::copy(ycb_mesh("ycb_025_mug.stl"), set.join("mug.stl")).unwrap();
    std::fs::copy(ycb_mesh("ycb_048_hammer.stl"), set.join("sub/hammer.stl")).unwrap();
    std::fs::write(set.join("sub/broken.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
    let db = dir.path().join("db");
    let run = || {
        aerograsp(&[
            "graspgen",
            set.to_str().unwrap(),
            "--resolution",
            "0.004",
            "--db",
            db.to_str().unwrap(),
        ])
    };
    let o = run();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("1 of 3 meshes failed"), "{e}");
    let m = Manifest::read(&db.join("manifest.json")).unwrap();
    assert_eq!(m.entries.len(), 3);
    let broken = m
        .entries
        .iter()
        .find(|e| e.mesh.ends_with("broken.obj"))
        .unwrap();
    assert!(
        broken
            .error
            .as_deref()
            .is_some_and(|x| x.contains("broken.obj")),
        "{broken:?}"
    );
    assert!(m
        .entries
        .iter()
        .filter(|e| e.error.is_none())
        .all(|e| e.db.is_some() && e.rays > 0));
    // Flip a byte of the mug's database: the next batch reports and
    // regenerates it, byte for byte the same.
    let mug = m
        .entries
        .iter()
        .find(|e| e.mesh.ends_with("mug.stl"))
        .unwrap();
    let path = db.join(mug.db.as_ref().unwrap());
    let good = std::fs::read(&path).unwrap();
    let mut bad = good.clone();
    let k = bad.len() / 2;
    bad[k] ^= 0x10;
    std::fs::write(&path, &bad).unwrap();
    let o = run();
    assert_eq!(o.status.code(), Some(1));
    let m2 = Manifest::read(&db.join("manifest.json")).unwrap();
    let mug2 = m2
        .entries
        .iter()
        .find(|e| e.mesh.ends_with("mug.stl"))
        .unwrap();
    assert!(mug2.replaced.is_some(), "{mug2:?}");
    assert_eq!(mug2.cache.as_deref(), Some("miss"));
    assert_eq!(std::fs::read(&path).unwrap(), good);
    let hammer = m2
        .entries
        .iter()
        .find(|e| e.mesh.ends_with("hammer.stl"))
        .unwrap();
    assert_eq!(hammer.cache.as_deref(), Some("hit"));
    assert_eq!(m.comparable(), m2.comparable());
    // --shard on one mesh, or a bad shard: exit 2.
    let o = aerograsp(&[
        "graspgen",
        ycb_mesh("ycb_025_mug.stl").to_str().unwrap(),
        "--shard",
        "0/2",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = aerograsp(&["graspgen", set.to_str().unwrap(), "--shard", "2/2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("shard 2/2"), "{}", stderr(&o));
}

#[test]
fn a_shard_killed_midway_and_rerun_leaves_the_folder_the_unsharded_batch_would() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, db) = (dir.path().join("whole"), dir.path().join("db"));
    let root = crate::util::root().join("datasets");
    let args = |db: &std::path::Path, shard: &str| {
        vec![
            "graspgen".to_string(),
            root.display().to_string(),
            "--resolution".into(),
            "0.0015".into(),
            "--db".into(),
            db.display().to_string(),
            "--shard".into(),
            shard.into(),
        ]
    };
    // Killed (SIGKILL) part-way through its meshes.
    let mut kid = std::process::Command::new(env!("CARGO_BIN_EXE_aerograsp"))
        .args(args(&db, "0/1"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));
    kid.kill().unwrap();
    kid.wait().unwrap();
    let o = aerograsp(
        &args(&db, "0/1")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = aerograsp(
        &args(&whole, "0/1")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(sha_of_dir(&db), sha_of_dir(&whole));
    // No half-written database: every .agdb verifies; what the killed
    // writer left is a hidden `.<name>.XXXXXX.tmp` (unlocked, swept by the
    // next writer once older than grasp_db::ORPHAN_AGE).
    for e in std::fs::read_dir(&db).unwrap() {
        let p = e.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        if n.ends_with(".agdb") {
            assert!(grasp_db::read(&p).is_ok(), "{n}");
        } else {
            assert!(
                n.starts_with("manifest") || (n.starts_with('.') && n.ends_with(".tmp")),
                "{n}"
            );
        }
    }
}

#[test]
fn a_list_file_names_a_batch_relative_to_itself() {
    use aerograsp::grasp_db::batch::Manifest;
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("m")).unwrap();
    std::fs::copy(ycb_mesh("ycb_025_mug.stl"), dir.path().join("m/mug.stl")).unwrap();
    let list = dir.path().join("set.txt");
    std::fs::write(&list, "# the set\nm/mug.stl\n\n").unwrap();
    let db = dir.path().join("db");
    let o = aerograsp(&[
        "graspgen",
        list.to_str().unwrap(),
        "--resolution",
        "0.004",
        "--db",
        db.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = Manifest::read(&db.join("manifest.json")).unwrap();
    assert_eq!(m.entries.len(), 1);
    assert!(m.entries[0].mesh.ends_with("m/mug.stl"));
    assert!(m.entries[0].rays > 0);
}
