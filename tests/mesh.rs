//! `mesh`: the six real YCB meshes load with the expected counts, formats
//! agree with each other, welding restores shared topology, and every file
//! of the bad-input corpus is rejected with a one-line error.

use aerograsp::mesh::{self, Mesh, MeshProblem, Units};

use crate::util::{root, ycb_mesh, YCB};

#[test]
fn all_six_ycb_meshes_load_and_weld() {
    for name in YCB {
        let (m, r) = mesh::load(&ycb_mesh(name), Units::Metres).expect(name);
        // Every YCB scan has 16,384 triangles in the file.
        assert_eq!(r.file_faces, 16_384, "{name}");
        assert_eq!(r.faces + r.degenerate_faces, 16_384, "{name}");
        if name.ends_with(".stl") {
            // STL repeats each corner once per face.
            assert_eq!(r.file_vertices, 3 * 16_384, "{name}");
        }
        // A closed genus-g triangle mesh has V = F/2 + 2 - 2g; welding must
        // bring the STL's 49,152 corners down to about F/2.
        assert!(
            (m.vertices.len() as f64) < 0.51 * m.faces.len() as f64 + 10.0,
            "{name}: {} vertices for {} faces",
            m.vertices.len(),
            m.faces.len()
        );
        let ext = r.extent;
        assert!(
            ext.iter().all(|&e| e > 0.02 && e < 0.4),
            "{name}: extent {ext:?}"
        );
    }
}

#[test]
fn watertight_meshes_are_closed_and_the_dirty_ones_are_reported() {
    for name in [
        "ycb_019_pitcher_base.stl",
        "ycb_052_extra_large_clamp.stl",
        "ycb_048_hammer.stl",
    ] {
        let (m, r) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
        assert!(r.watertight, "{name}: {r:?}");
        assert!(r.warnings.is_empty(), "{name}: {:?}", r.warnings);
        // Euler characteristic of a closed surface: V - E + F = 2 - 2g.
        let e = 3 * m.faces.len() / 2;
        let chi = m.vertices.len() as i64 - e as i64 + m.faces.len() as i64;
        assert!(chi % 2 == 0 && chi <= 2, "{name}: chi {chi}");
        if name.contains("pitcher") {
            assert_eq!(chi, 0, "the pitcher has one handle (genus 1)");
        }
        assert!(r.volume > 0.0, "{name}: outward orientation");
    }
    let (_, mug) = mesh::load(&ycb_mesh("ycb_025_mug.stl"), Units::Metres).unwrap();
    assert!(
        mug.degenerate_faces > 0 && !mug.warnings.is_empty(),
        "{mug:?}"
    );
    let (_, drill) = mesh::load(&ycb_mesh("ycb_035_power_drill.stl"), Units::Metres).unwrap();
    assert!(!drill.watertight && drill.degenerate_faces > 0, "{drill:?}");
}

#[test]
fn pitcher_volume_matches_its_extent() {
    // Independent sanity: the pitcher base (0.15 x 0.14 x 0.24 m box) is a
    // hollow-ish jug: its volume must lie between 20 % and 80 % of the box.
    let (_, r) = mesh::load(&ycb_mesh("ycb_019_pitcher_base.stl"), Units::Metres).unwrap();
    let boxv = r.extent[0] * r.extent[1] * r.extent[2];
    assert!(
        r.volume > 0.2 * boxv && r.volume < 0.8 * boxv,
        "{} vs {boxv}",
        r.volume
    );
}

/// Write `m` as OBJ, ASCII STL, binary STL, ASCII PLY and binary PLY; all
/// five must load to the same canonical mesh and the same content hash.
#[test]
fn every_format_gives_the_same_canonical_mesh() {
    let (m, _) = mesh::load(&ycb_mesh("ycb_052_extra_large_clamp.stl"), Units::Metres).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let f32s = |p: &nalgebra::Point3<f64>| [p.x as f32, p.y as f32, p.z as f32];
    // OBJ
    let mut obj = String::new();
    for v in &m.vertices {
        let c = f32s(v);
        // OBJ has no type: write the f32 values exactly, as f64 text.
        obj += &format!("v {:?} {:?} {:?}\n", c[0] as f64, c[1] as f64, c[2] as f64);
    }
    for f in &m.faces {
        obj += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    std::fs::write(dir.path().join("m.obj"), obj).unwrap();
    // ASCII STL
    let mut stl = String::from("solid m\n");
    for fi in 0..m.faces.len() {
        stl += " facet normal 0 0 0\n  outer loop\n";
        for v in m.triangle(fi) {
            let c = f32s(&v);
            stl += &format!("   vertex {:?} {:?} {:?}\n", c[0], c[1], c[2]);
        }
        stl += "  endloop\n endfacet\n";
    }
    stl += "endsolid m\n";
    std::fs::write(dir.path().join("a.stl"), stl).unwrap();
    // ASCII and binary PLY
    let header = |fmt: &str| {
        format!(
            "ply\nformat {fmt} 1.0\ncomment test\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
            m.vertices.len(),
            m.faces.len()
        )
    };
    let mut ascii = header("ascii");
    let mut bin = header("binary_little_endian").into_bytes();
    for v in &m.vertices {
        let c = f32s(v);
        ascii += &format!("{:?} {:?} {:?} 7\n", c[0], c[1], c[2]);
        for x in c {
            bin.extend_from_slice(&x.to_le_bytes());
        }
        bin.push(7);
    }
    for f in &m.faces {
        ascii += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
        bin.push(3);
        for i in f {
            bin.extend_from_slice(&(*i as i32).to_le_bytes());
        }
    }
    std::fs::write(dir.path().join("a.ply"), ascii).unwrap();
    std::fs::write(dir.path().join("b.ply"), bin).unwrap();
    let reference = mesh::load(&ycb_mesh("ycb_052_extra_large_clamp.stl"), Units::Metres)
        .unwrap()
        .0;
    for f in ["m.obj", "a.stl", "a.ply", "b.ply"] {
        let (other, _) = mesh::load(&dir.path().join(f), Units::Metres).expect(f);
        assert_eq!(other.faces, reference.faces, "{f}");
        assert_eq!(other.content_hash(), reference.content_hash(), "{f}");
    }
}

#[test]
fn millimetre_files_convert_and_wrong_units_warn() {
    let dir = tempfile::tempdir().unwrap();
    let (m, _) = mesh::load(&ycb_mesh("ycb_048_hammer.stl"), Units::Metres).unwrap();
    let mut obj = String::new();
    for v in &m.vertices {
        obj += &format!("v {} {} {}\n", v.x * 1000.0, v.y * 1000.0, v.z * 1000.0);
    }
    for f in &m.faces {
        obj += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    let p = dir.path().join("hammer_mm.obj");
    std::fs::write(&p, obj).unwrap();
    let (mm, r) = mesh::load(&p, Units::Millimetres).unwrap();
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    for (a, b) in mm.vertices.iter().zip(&m.vertices) {
        assert!((a - b).norm() < 1e-9);
    }
    let (_, as_m) = mesh::load(&p, Units::Metres).unwrap();
    assert!(
        as_m.warnings.iter().any(|w| w.contains("--units mm")),
        "{:?}",
        as_m.warnings
    );
    let (_, as_mm) = mesh::load(&ycb_mesh("ycb_048_hammer.stl"), Units::Millimetres).unwrap();
    assert!(
        as_mm.warnings.iter().any(|w| w.contains("--units m")),
        "{:?}",
        as_mm.warnings
    );
}

#[test]
fn inward_closed_meshes_are_flipped_outward() {
    let cube = crate::util::subdivided_cube(1.0, 1);
    let flipped: Vec<[u32; 3]> = cube.faces.iter().map(|f| [f[0], f[2], f[1]]).collect();
    let pos: Vec<[f64; 3]> = cube.vertices.iter().map(|p| [p.x, p.y, p.z]).collect();
    let (m2, r2) = Mesh::from_triangles(pos, flipped).unwrap();
    assert!(r2.flipped && r2.volume > 0.0);
    assert!((r2.volume - 8.0).abs() < 1e-12);
    for f in 0..m2.faces.len() {
        let [a, b, c] = m2.triangle(f);
        let centre = (a.coords + b.coords + c.coords) / 3.0;
        assert!(
            m2.face_normal(f).dot(&centre) > 0.0,
            "face {f} points inward"
        );
    }
}

/// Every file of tests/data/bad is rejected, the message names the file,
/// and the problem is the one the file was made for.
#[test]
fn bad_input_corpus_is_rejected_with_the_right_problem() {
    let dir = root().join("tests/data/bad");
    let expect: &[(&str, &str)] = &[
        ("empty.stl", "empty file"),
        ("empty.obj", "empty file"),
        ("truncated.stl", "truncated"),
        ("short.stl", "truncated"),
        ("nan_vertex.stl", "non-finite"),
        ("truncated_ascii.stl", "truncated"),
        ("nan_vertex.obj", "non-finite"),
        ("inf_vertex.ply", "non-finite"),
        ("index_out_of_range.obj", "vertex"),
        ("index_out_of_range.ply", "refers to vertex 9"),
        ("bad_header.ply", "line 3"),
        ("no_end_header.ply", "end_header"),
        ("truncated_binary.ply", "truncated"),
        ("no_faces.obj", "no faces"),
        ("degenerate_only.obj", "degenerate"),
        ("garbage.stl", "truncated"),
        ("garbage.ply", "not a PLY"),
        ("garbage.obj", "not text"),
        ("unknown_format.xyz", "unknown mesh format"),
    ];
    for (file, needle) in expect {
        let p = dir.join(file);
        let e = mesh::load(&p, Units::Metres).expect_err(file);
        let msg = e.to_string();
        assert!(msg.starts_with(&p.display().to_string()), "{file}: {msg}");
        assert!(msg.contains(needle), "{file}: '{msg}' lacks '{needle}'");
        assert!(!msg.contains('\n'), "{file}: {msg}");
    }
    // and the mesh corpus is complete: no mesh file without an expectation
    // (the detector's bad inputs live in the same folder).
    let n = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            let name = e
                .as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .into_owned();
            [".stl", ".obj", ".ply", ".xyz"]
                .iter()
                .any(|x| name.ends_with(x))
        })
        .count();
    assert_eq!(n, expect.len());
}

#[test]
fn out_of_range_index_is_caught_before_welding() {
    let e = Mesh::from_triangles(vec![[0.0; 3], [1.0, 0.0, 0.0]], vec![[0, 1, 2]]).unwrap_err();
    assert!(
        matches!(e, MeshProblem::IndexOutOfRange { index: 2, .. }),
        "{e}"
    );
}

/// The textured clamp's OBJ parsed by hand here: `v`, `vt` and `f v/vt`
/// lines, one triangle per `f` line (the YCB files are triangles).
/// Positions, texture coordinates, and per face its corners' `(v, vt)` indices.
type ObjTables = (Vec<[f64; 3]>, Vec<[f32; 2]>, Vec<[(usize, usize); 3]>);

fn hand_parsed_obj(text: &str) -> ObjTables {
    let (mut v, mut vt, mut f) = (Vec::new(), Vec::new(), Vec::new());
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.first() {
            Some(&"v") => v.push([1, 2, 3].map(|k| t[k].parse::<f64>().unwrap())),
            Some(&"vt") => vt.push([1, 2].map(|k| t[k].parse::<f32>().unwrap())),
            Some(&"f") => {
                assert_eq!(t.len(), 4, "a triangle per f line: {line}");
                f.push([1, 2, 3].map(|k| {
                    let mut s = t[k].split('/');
                    let a: usize = s.next().unwrap().parse().unwrap();
                    let b: usize = s.next().unwrap().parse().unwrap();
                    (a - 1, b - 1)
                }));
            }
            _ => {}
        }
    }
    (v, vt, f)
}

#[test]
fn a_textured_obj_gives_each_welded_face_its_file_uvs_and_texture_colour() {
    use aerograsp::mesh::appearance::load_with_appearance;
    let dir = root().join("datasets/textured/ycb_051_large_clamp");
    let obj = dir.join("textured.obj");
    let (m, _, look) = load_with_appearance(&obj, Units::Metres).unwrap();
    let look = look.expect("an OBJ with a material library has an appearance");
    assert!(look.is_textured());
    assert_eq!(look.corner_uv.len(), m.faces.len());
    assert_eq!(look.face_material.len(), m.faces.len());
    // The same geometry as the plain loader.
    let (plain, _) = mesh::load(&obj, Units::Metres).unwrap();
    assert_eq!(plain.faces, m.faces);
    // Every welded face against the file, matched by its corner positions.
    let (v, vt, f) = hand_parsed_obj(&std::fs::read_to_string(&obj).unwrap());
    let key = |p: [f64; 3]| p.map(f64::to_bits);
    let mut by_corners = std::collections::HashMap::new();
    for (i, tri) in f.iter().enumerate() {
        let mut k = tri.map(|(a, _)| key(v[a]));
        k.sort();
        by_corners.entry(k).or_insert_with(Vec::new).push(i);
    }
    let tex = image::open(dir.join("texture_map.png"))
        .unwrap()
        .into_rgb8();
    let mut checked = 0;
    for (fi, face) in m.faces.iter().enumerate() {
        let corners = face.map(|i| {
            let p = m.vertices[i as usize];
            [p.x, p.y, p.z]
        });
        let mut k = corners.map(key);
        k.sort();
        // (Two faces of this scan repeat the same three corners: either
        // file face may be the one kept.)
        let fits = by_corners[&k].iter().any(|&s| {
            corners.iter().enumerate().all(|(c, p)| {
                let (_, ti) = f[s]
                    .iter()
                    .copied()
                    .find(|&(a, _)| key(v[a]) == key(*p))
                    .unwrap();
                look.corner_uv[fi][c] == vt[ti]
            })
        });
        assert!(
            fits,
            "face {fi}: UVs {:?} are no file face's",
            look.corner_uv[fi]
        );
        // At a corner, the colour is the texture's at that UV (the texel
        // under it, read by the image crate; bilinear within 1/255 of a
        // neighbour's spread on this smooth scan, so compare loosely).
        if fi % 97 == 0 {
            let uv = look.corner_uv[fi][0];
            let (w, h) = (tex.width() as f32, tex.height() as f32);
            let x = ((uv[0].rem_euclid(1.0) * w) as u32).min(tex.width() - 1);
            let y = (((1.0 - uv[1].rem_euclid(1.0)) * h) as u32).min(tex.height() - 1);
            let want = tex.get_pixel(x, y).0;
            let got = look.colour(fi, [1.0, 0.0, 0.0]);
            let near = (-1i64..=1).any(|dy| {
                (-1i64..=1).any(|dx| {
                    let q = tex
                        .get_pixel(
                            (x as i64 + dx).clamp(0, w as i64 - 1) as u32,
                            (y as i64 + dy).clamp(0, h as i64 - 1) as u32,
                        )
                        .0;
                    (0..3).all(|k| (got[k] * 255.0 - f32::from(q[k])).abs() <= 40.0)
                })
            });
            assert!(near, "face {fi}: colour {got:?} vs texel {want:?}");
            checked += 1;
        }
    }
    assert!(checked > 100);
    // A missing texture is an error that names it.
    let tmp = tempfile::tempdir().unwrap();
    std::fs::copy(&obj, tmp.path().join("textured.obj")).unwrap();
    std::fs::copy(dir.join("textured.mtl"), tmp.path().join("textured.mtl")).unwrap();
    let e = load_with_appearance(&tmp.path().join("textured.obj"), Units::Metres).unwrap_err();
    assert!(e.to_string().contains("texture_map.png"), "{e}");
}

#[test]
fn barycentric_at_a_pixel_is_the_projected_point_s_weights() {
    use aerograsp::camera::{render::barycentric_at, CameraInfo as Camera};
    use nalgebra::Point3;
    let intr = Camera::d435();
    let vs = [
        Point3::new(-0.1, -0.05, 0.8),
        Point3::new(0.12, -0.02, 1.1),
        Point3::new(0.0, 0.15, 0.9),
    ];
    for w in [[0.2, 0.3, 0.5], [0.9, 0.05, 0.05], [1.0 / 3.0; 3]] {
        let p = Point3::from(vs[0].coords * w[0] + vs[1].coords * w[1] + vs[2].coords * w[2]);
        let (u, v) = intr.project_pinhole(&p).unwrap();
        let b = barycentric_at(&vs, &[0, 1, 2], &intr, u, v).unwrap();
        for k in 0..3 {
            assert!((b[k] - w[k]).abs() < 1e-9, "{b:?} vs {w:?}");
        }
    }
}
