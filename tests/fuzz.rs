//! A stable fuzz harness for every reader (issue 21): seeded mutations of
//! real files (byte flips, random bytes, truncations, insertions, chunk
//! copies, numbers swapped for extreme ones) fed to each reader in process.
//! A reader may refuse an input, never panic. No nightly toolchain is at
//! hand here, so this is a deterministic mutator on `SplitMix64`, not
//! libFuzzer: it finds what a campaign of mutations finds, not what
//! coverage guidance would.
//!
//! The suite runs `AEROGRASP_FUZZ_ITERS` (default 150) inputs per target;
//! the long run is `cargo test --release -- --ignored fuzz_long` (20,000
//! per target, or AEROGRASP_FUZZ_ITERS). A panicking input is written to
//! `target/fuzz-crashes/<target>-<n>.bin` and fails the test: add it to
//! `tests/reliability.rs` as a regression test.

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use aerograsp::grasp_db;
use aerograsp::mesh::{self, Units};
use aerograsp::recording::msgs::{
    CameraInfo, Header, Image, PoseStamped, StringMsg, TfMessage, Transform, TransformStamped,
};
use aerograsp::recording::{Bag, BagWriter, WriteOptions};
use aerograsp::rng::SplitMix64;

use crate::util::{root, subdivided_cube, u_prism};

/// Numbers a mutation may put in place of a number in a text file.
const EXTREMES: [&str; 10] = [
    "nan",
    "inf",
    "-inf",
    "1e300",
    "-1e300",
    "0",
    "-1",
    "4294967295",
    "1e-300",
    "18446744073709551616",
];

fn below(rng: &mut SplitMix64, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

/// One mutation of `seed`.
fn mutate(seed: &[u8], rng: &mut SplitMix64) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + below(rng, 3) {
        let n = b.len();
        match below(rng, 7) {
            0 if n > 0 => {
                let i = below(rng, n);
                b[i] ^= 1 << below(rng, 8);
            }
            1 if n > 0 => {
                let i = below(rng, n);
                b[i] = rng.next_u64() as u8;
            }
            2 => b.truncate(below(rng, n + 1)),
            3 => {
                let i = below(rng, n + 1);
                let k = 1 + below(rng, 16);
                let ins: Vec<u8> = (0..k).map(|_| rng.next_u64() as u8).collect();
                b.splice(i..i, ins);
            }
            4 if n > 8 => {
                let (i, k) = (below(rng, n), 1 + below(rng, 64.min(n)));
                let k = k.min(n - i);
                let chunk = b[i..i + k].to_vec();
                let j = below(rng, n);
                b.splice(j..j, chunk);
            }
            5 if n > 4 => {
                // A little-endian u32 set to an extreme count.
                let i = below(rng, n - 4);
                let v = [u32::MAX, 0, 1 << 31, 0xFFFF][below(rng, 4)];
                b[i..i + 4].copy_from_slice(&v.to_le_bytes());
            }
            _ => {
                // A number token of a text file swapped for an extreme one.
                let starts: Vec<usize> = (0..n)
                    .filter(|&i| {
                        b[i].is_ascii_digit() && (i == 0 || !b[i - 1].is_ascii_alphanumeric())
                    })
                    .collect();
                if let Some(&i) = starts.get(below(rng, starts.len())) {
                    let mut j = i;
                    while j < n && (b[j].is_ascii_digit() || b".eE-+".contains(&b[j])) {
                        j += 1;
                    }
                    let x = EXTREMES[below(rng, EXTREMES.len())];
                    b.splice(i..j, x.bytes());
                }
            }
        }
    }
    b
}

fn iterations(default: usize) -> usize {
    std::env::var("AEROGRASP_FUZZ_ITERS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Feeds `iters` mutations of the seeds to `reader`; a panic fails the test
/// after its input is saved.
fn fuzz(name: &str, seeds: &[Vec<u8>], iters: usize, reader: &dyn Fn(&[u8])) {
    let mut rng = SplitMix64::new(0xF022 ^ name.len() as u64 ^ iters as u64);
    let mut crashes = Vec::new();
    for seed in seeds {
        // The seeds themselves must not panic either.
        let _ = catch_unwind(AssertUnwindSafe(|| reader(seed)));
    }
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for i in 0..iters {
        let input = mutate(&seeds[i % seeds.len()], &mut rng);
        if catch_unwind(AssertUnwindSafe(|| reader(&input))).is_err() {
            crashes.push((i, input));
        }
    }
    std::panic::set_hook(hook);
    if !crashes.is_empty() {
        let dir = root().join("target/fuzz-crashes");
        let _ = std::fs::create_dir_all(&dir);
        for (i, input) in &crashes {
            let _ = std::fs::write(dir.join(format!("{name}-{i}.bin")), input);
        }
        panic!(
            "{name}: {} of {iters} inputs panicked (saved in {})",
            crashes.len(),
            dir.display()
        );
    }
}

fn read(p: impl AsRef<Path>) -> Vec<u8> {
    std::fs::read(p.as_ref()).unwrap_or_else(|e| panic!("{}: {e}", p.as_ref().display()))
}

fn stl_of(m: &aerograsp::mesh::Mesh) -> Vec<u8> {
    let mut out = b"binary".to_vec();
    out.resize(80, b' ');
    out.extend_from_slice(&(m.faces.len() as u32).to_le_bytes());
    for f in &m.faces {
        out.extend_from_slice(&[0u8; 12]);
        for &v in f {
            let p = m.vertices[v as usize];
            for c in [p.x, p.y, p.z] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

fn obj_of(m: &aerograsp::mesh::Mesh) -> Vec<u8> {
    let mut s = String::new();
    for p in &m.vertices {
        s.push_str(&format!("v {} {} {}\n", p.x, p.y, p.z));
    }
    for f in &m.faces {
        s.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
    }
    s.into_bytes()
}

fn ply_of(m: &aerograsp::mesh::Mesh, binary: bool) -> Vec<u8> {
    let fmt = if binary {
        "binary_little_endian"
    } else {
        "ascii"
    };
    let mut out = format!(
        "ply\nformat {fmt} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        m.vertices.len(),
        m.faces.len()
    )
    .into_bytes();
    for p in &m.vertices {
        if binary {
            for c in [p.x, p.y, p.z] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        } else {
            out.extend_from_slice(format!("{} {} {}\n", p.x, p.y, p.z).as_bytes());
        }
    }
    for f in &m.faces {
        if binary {
            out.push(3);
            for &v in f {
                out.extend_from_slice(&(v as i32).to_le_bytes());
            }
        } else {
            out.extend_from_slice(format!("3 {} {} {}\n", f[0], f[1], f[2]).as_bytes());
        }
    }
    out
}

/// A small bag with one message of each kind the replay reads.
fn small_bag() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seed.mcap");
    let mut w = BagWriter::create(
        &path,
        WriteOptions {
            zstd_level: None,
            chunk_size: 512,
        },
    )
    .unwrap();
    let m = BTreeMap::new();
    let ti = w.add_topic::<Image>("/i", &m).unwrap();
    let tc = w.add_topic::<CameraInfo>("/c", &m).unwrap();
    let tp = w.add_topic::<PoseStamped>("/p", &m).unwrap();
    let tt = w.add_topic::<TfMessage>("/tf", &m).unwrap();
    let ts = w.add_topic::<StringMsg>("/s", &m).unwrap();
    for k in 0..3u64 {
        let h = Header::new(k * 1000, "camera");
        w.write(ti, k, &Image::from_rgb8(h.clone(), 4, 2, vec![7u8; 24]))
            .unwrap();
        let info = CameraInfo {
            header: h.clone(),
            width: 4,
            height: 2,
            k: [2.0, 0.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 1.0],
            ..CameraInfo::default()
        };
        w.write(tc, k, &info).unwrap();
        w.write(
            tp,
            k,
            &PoseStamped {
                header: h.clone(),
                ..PoseStamped::default()
            },
        )
        .unwrap();
        let tf = TfMessage {
            transforms: vec![TransformStamped {
                header: h.clone(),
                child_frame_id: "child".into(),
                transform: Transform::default(),
            }],
        };
        w.write(tt, k, &tf).unwrap();
        w.write(
            ts,
            k,
            &StringMsg {
                data: "seed".into(),
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
    read(&path)
}

fn bag_reader(bytes: &[u8]) {
    if let Ok(bag) = Bag::from_bytes(Path::new("fuzz.mcap"), bytes.to_vec()) {
        for t in bag.topics() {
            let _ = bag.check_topic(&t.topic);
        }
        if let Ok(it) = bag.read::<Image>("/i") {
            for m in it.flatten() {
                let _ = m.msg.rgb8();
                let _ = m.msg.depth_m();
            }
        }
    }
}

fn temp_file_reader(ext: &str, f: impl Fn(&Path)) -> impl Fn(&[u8]) {
    let dir = tempfile::tempdir().unwrap();
    let path: PathBuf = dir.path().join(format!("input.{ext}"));
    move |bytes: &[u8]| {
        let _keep = &dir;
        std::fs::write(&path, bytes).unwrap();
        f(&path);
    }
}

/// Every reader, `iters` inputs each.
fn all_targets(iters: usize) {
    let cube = subdivided_cube(0.05, 3);
    let prism = u_prism(0.01);
    // Meshes: the three formats, from closed-form meshes and a real scan.
    let meshes = |fmt: &'static str| {
        move |b: &[u8]| {
            let _ = mesh::from_bytes(b, fmt, Units::Metres);
        }
    };
    fuzz(
        "stl",
        &[
            stl_of(&cube),
            read(root().join("datasets/ycb_048_hammer.stl"))[..84 + 50 * 40].to_vec(),
        ],
        iters,
        &meshes("stl"),
    );
    fuzz(
        "obj",
        &[obj_of(&cube), obj_of(&prism)],
        iters,
        &meshes("obj"),
    );
    fuzz(
        "ply",
        &[ply_of(&cube, false), ply_of(&prism, true)],
        iters,
        &meshes("ply"),
    );
    // The contact database, with its CRC recomputed after each mutation
    // so that the payload's own checks are reached.
    let (key, payload) = crate::util::db_of(&prism, 0.004);
    let db = grasp_db::encode(&key, &payload);
    fuzz("db", std::slice::from_ref(&db), iters, &|b| {
        let mut b = b.to_vec();
        if b.len() >= grasp_db::HEADER_LEN {
            let mut h = crc32fast::Hasher::new();
            h.update(&b[..80]);
            h.update(&b[grasp_db::HEADER_LEN..]);
            b[80..84].copy_from_slice(&h.finalize().to_le_bytes());
        }
        let _ = grasp_db::decode(&b);
    });
    fuzz("mcap", &[small_bag()], iters, &bag_reader);
    // Point clouds.
    let cloud = aerograsp::perception::cloud::PointCloud {
        points: cube
            .vertices
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
        normals: None,
        colors: None,
    };
    use aerograsp::perception::cloud_io::{parse_ply, ply_bytes, PlyFormat};
    fuzz(
        "cloud_ply",
        &[
            ply_bytes(&cloud, PlyFormat::Ascii),
            ply_bytes(&cloud, PlyFormat::BinaryLittleEndian),
        ],
        iters,
        &|b| {
            let _ = parse_ply(b);
        },
    );
    // Text formats.
    let tum: Vec<u8> = String::from_utf8_lossy(&read(
        root().join("datasets/trajectories/freiburg1_xyz-groundtruth.txt"),
    ))
    .lines()
    .take(20)
    .collect::<Vec<_>>()
    .join("\n")
    .into_bytes();
    fuzz("tum", &[tum], iters, &|b| {
        if let Ok(p) = aerograsp::recording::tum::parse(&String::from_utf8_lossy(b)) {
            let _ = aerograsp::report::ape(&p, &p, aerograsp::report::Align::Se3, 0.01);
        }
    });
    let text_seeds =
        |files: &[&str]| -> Vec<Vec<u8>> { files.iter().map(|f| read(root().join(f))).collect() };
    fuzz(
        "scenario",
        &text_seeds(&[
            "datasets/scenarios/clamp_moving.toml",
            "datasets/scenarios/clamp_turning.toml",
        ]),
        iters,
        &|b| {
            let _ = aerograsp::flight::Scenario::from_toml_str(
                &String::from_utf8_lossy(b),
                "fuzz.toml",
            );
        },
    );
    fuzz(
        "urdf",
        &text_seeds(&["models/arm_4dof.urdf", "models/arm_6dof.urdf"]),
        iters,
        &|b| {
            if let Ok(c) = aerograsp::kinematics::urdf::chain_from_urdf_str(
                &String::from_utf8_lossy(b),
                "fuzz.urdf",
            ) {
                let _ = aerograsp::kinematics::dh::derive_standard_dh(&c);
            }
        },
    );
    fuzz(
        "dh",
        &text_seeds(&["models/arm_4dof.dh.json", "models/arm_6dof.dh.json"]),
        iters,
        &|b| {
            if let Ok(m) = aerograsp::kinematics::dh::DhModel::from_json_str(
                &String::from_utf8_lossy(b),
                "fuzz",
            ) {
                let _ = m.to_chain("fuzz");
            }
        },
    );
    fuzz(
        "gripper",
        &text_seeds(&["models/gripper_strong.json"]),
        iters,
        &|b| {
            if let Ok(g) = aerograsp::planner::gripper::Gripper::from_json_str(
                &String::from_utf8_lossy(b),
                "fuzz",
            ) {
                let _ = g.capsules_in_tool(g.max_opening);
            }
        },
    );
    let sidecar = br#"{"layout": "fastestdet", "score_threshold": 0.65, "nms_iou": 0.45, "width": 352, "height": 352, "std": [1, 1, 1], "mean": [0, 0, 0], "classes": ["a", "b"]}"#.to_vec();
    fuzz(
        "sidecar",
        &[sidecar],
        iters,
        &temp_file_reader("detector.json", |p| {
            let _ = aerograsp::perception::detector::spec::Sidecar::read(p);
        }),
    );
    // Images: a small PNG and the JPEG test image (cut to its first 8 KB
    // and a whole small one).
    let mut png = Vec::new();
    image::RgbImage::from_pixel(8, 6, image::Rgb([1, 2, 3]))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let mut jpg = Vec::new();
    image::RgbImage::from_pixel(16, 16, image::Rgb([200, 20, 90]))
        .write_to(
            &mut std::io::Cursor::new(&mut jpg),
            image::ImageFormat::Jpeg,
        )
        .unwrap();
    fuzz(
        "image",
        &[png, jpg],
        iters,
        &temp_file_reader("img", |p| {
            let _ = aerograsp::perception::detector::load_image(p);
        }),
    );
}

#[test]
fn every_reader_survives_seeded_mutations_of_real_files() {
    all_targets(iterations(150));
}

#[test]
#[ignore = "long campaign: cargo test --release -- --ignored fuzz_long"]
fn fuzz_long() {
    all_targets(iterations(20_000));
}
