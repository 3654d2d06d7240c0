//! The model's visible part: faces hidden by the view or by another part.

#[allow(unused_imports)]
use super::*;

#[test]
fn only_the_front_face_of_a_cube_is_visible_head_on() {
    let cube = subdivided_cube(0.05, 4);
    let model = sample_surface(&cube, 6000, 1, |_| [1.0; 3]).unwrap();
    // Camera 0.5 m in front of the +z face, looking at it: camera z = -object z.
    let cam = CameraInfo::pinhole(640, 480, 600.0, 600.0, 320.0, 240.0);
    let camera_from_object = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let vis = visible_part(&model, &cam, &camera_from_object, 0.003);
    let normals = vis.normals.as_ref().unwrap();
    assert!(normals.iter().all(|n| n[2] > 0.999), "only +z face samples");
    let on_face = model
        .cloud
        .normals
        .as_ref()
        .unwrap()
        .iter()
        .filter(|n| n[2] > 0.999)
        .count();
    assert_eq!(vis.len(), on_face);
}

#[test]
fn a_front_plate_hides_the_plate_behind_it() {
    // Two one-sided squares facing the camera (+z toward it): the front one
    // (z = 0.02, 4 cm wide) hides the centre of the back one (z = 0, 8 cm).
    let sq = |z: f64, h: f64, base: u32| -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        (
            vec![[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]],
            vec![[base, base + 1, base + 2], [base, base + 2, base + 3]],
        )
    };
    let (mut pos, mut faces) = sq(0.0, 0.04, 0);
    let (p2, f2) = sq(0.02, 0.02, 4);
    pos.extend(p2);
    faces.extend(f2);
    let (plates, _) = aerograsp::mesh::Mesh::from_triangles(pos, faces).unwrap();
    let model = sample_surface(&plates, 20000, 5, |_| [1.0; 3]).unwrap();
    let cam = CameraInfo::pinhole(640, 480, 600.0, 600.0, 320.0, 240.0);
    let camera_from_object = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let idx = visible_indices(&model, &cam, &camera_from_object, 0.003);
    let pts = &model.cloud.points;
    let hidden_back = idx
        .iter()
        .filter(|&&i| pts[i][2] < 0.01 && pts[i][0].abs() < 0.018 && pts[i][1].abs() < 0.018)
        .count();
    assert_eq!(
        hidden_back, 0,
        "back-plate samples behind the front plate are hidden"
    );
    let front = idx.iter().filter(|&&i| pts[i][2] > 0.01).count();
    let front_all = pts.iter().filter(|p| p[2] > 0.01).count();
    assert_eq!(front, front_all, "the front plate is fully visible");
    // The back plate's ring outside the front plate is visible (most of it).
    let ring = |p: &[f32; 3]| p[2] < 0.01 && (p[0].abs() > 0.022 || p[1].abs() > 0.022);
    let ring_vis = idx.iter().filter(|&&i| ring(&pts[i])).count();
    let ring_all = pts.iter().filter(|p| ring(p)).count();
    assert!(
        ring_vis as f64 > 0.97 * ring_all as f64,
        "{ring_vis} / {ring_all}"
    );
}
