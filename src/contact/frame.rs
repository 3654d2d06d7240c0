//! The frame the lattice is laid in: axis-aligned or along the mesh's
//! principal axes (area-weighted covariance of its surface).

use super::*;

/// The box frame: rotation (mesh from box) and origin, and the mesh's
/// vertices expressed in it.
pub(super) struct BoxFrame {
    pub(super) rotation: Matrix3<f64>,
    pub(super) origin: Vector3<f64>,
    pub(super) vertices: Vec<[f64; 3]>,
}

pub(super) fn box_frame(mesh: &Mesh, kind: BoxKind) -> BoxFrame {
    match kind {
        BoxKind::Aabb => BoxFrame {
            rotation: Matrix3::identity(),
            origin: Vector3::zeros(),
            vertices: mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect(),
        },
        BoxKind::Pca => {
            let (rotation, origin) = principal_axes(mesh);
            let box_from_mesh = rotation.transpose();
            let vertices = mesh
                .vertices
                .iter()
                .map(|p| {
                    let q = box_from_mesh * (p.coords - origin);
                    [q.x, q.y, q.z]
                })
                .collect();
            BoxFrame {
                rotation,
                origin,
                vertices,
            }
        }
    }
}

/// Principal axes of the surface (area-weighted second moments), as the
/// columns of a right-handed rotation sorted by decreasing variance, and the
/// area centroid. Each axis is signed so that its largest component is
/// positive, which makes the frame deterministic.
pub fn principal_axes(mesh: &Mesh) -> (Matrix3<f64>, Vector3<f64>) {
    let mut area = 0.0;
    let mut first = Vector3::zeros();
    let mut second = Matrix3::zeros();
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.triangle(f).map(|p| p.coords);
        let ar = (b - a).cross(&(c - a)).norm() * 0.5;
        let s = a + b + c;
        area += ar;
        first += s * (ar / 3.0);
        second += (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose())
            * (ar / 12.0);
    }
    if area <= 0.0 {
        return (Matrix3::identity(), Vector3::zeros());
    }
    let mean = first / area;
    let cov = second / area - mean * mean.transpose();
    let eig = nalgebra::SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let mut axes: Vec<Vector3<f64>> = order
        .iter()
        .map(|&i| {
            let v: Vector3<f64> = eig.eigenvectors.column(i).into();
            let big = (0..3)
                .max_by(|&p, &q| v[p].abs().total_cmp(&v[q].abs()))
                .unwrap_or(0);
            if v[big] < 0.0 {
                -v
            } else {
                v
            }
        })
        .collect();
    axes[2] = axes[0].cross(&axes[1]);
    (Matrix3::from_columns(&axes), mean)
}
