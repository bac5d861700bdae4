//! The panorama frame of a tripod spot and each view's direction in it, as the reference
//! computes them (`UniFuse/Matterport3D/parse_para_file.m` and `stitch.m`).
//!
//! * Frame: `m` = mean of the 18 camera centres, `a` = unit vector from `m` to the centre of
//!   camera `_1_0`, `u` = first principal axis of the centres (MATLAB `pca`, whose sign rule
//!   makes the component of largest magnitude positive), `v_y = u × a`, `v_x = v_y × u`; every
//!   pose becomes `P⁻¹ · pose` with `P = [v_x v_y u | m]`. The reference does not normalise
//!   `v_x`, `v_y`; that scales x and y of `P⁻¹ · d` alike, which neither `atan2` below nor the
//!   z component sees, so they are normalised here.
//! * View direction: `v = R · (0, 0, 1)` (the camera's +z, pointing backwards), then
//!   `vx = 5π/6 + atan2(−v_y, v_x)`, `vy = −asin(v_z)`; roll is ignored.
//!
//! (Derived, and checked by the round-trip test: PanoBasic's frame of the stitched panorama is
//! this frame turned by +120° about `u`.)

use std::f64::consts::PI;

use pano_geometry::Vec3;

type V3 = Vec3<f64>;
/// A 3×3 matrix, row-major.
pub type M3 = [[f64; 3]; 3];

/// The rotation block of a 4×4 pose.
pub fn rotation(pose: &[[f64; 4]; 4]) -> M3 {
    std::array::from_fn(|r| std::array::from_fn(|c| pose[r][c]))
}

/// The translation column of a 4×4 pose (the camera centre, for camera-to-world).
pub fn centre(pose: &[[f64; 4]; 4]) -> V3 {
    V3::new(pose[0][3], pose[1][3], pose[2][3])
}

/// Why a 4×4 pose is not a rigid transform (rotation block orthonormal to `tol` with
/// determinant +1, last row `0 0 0 1`), or `None` if it is one.
pub fn rigid_error(pose: &[[f64; 4]; 4], tol: f64) -> Option<String> {
    if pose[3] != [0.0, 0.0, 0.0, 1.0] {
        return Some(format!("its last row is {:?}, not [0, 0, 0, 1]", pose[3]));
    }
    let r = rotation(pose);
    let col = |c: usize| V3::new(r[0][c], r[1][c], r[2][c]);
    let mut worst: f64 = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            let want = if i == j { 1.0 } else { 0.0 };
            worst = worst.max((col(i).dot(col(j)) - want).abs());
        }
    }
    let det = col(0).dot(col(1).cross(col(2)));
    if worst > tol {
        Some(format!(
            "its 3×3 block is not a rotation (RᵀR differs from I by {worst:.3})"
        ))
    } else if det < 0.0 {
        Some("its 3×3 block is a reflection (determinant −1)".into())
    } else {
        None
    }
}

/// Eigenvalues and unit eigenvectors (as columns, in the same order) of a symmetric 3×3
/// matrix, by cyclic Jacobi rotations (Golub & Van Loan, "Matrix Computations", §8.5).
fn symmetric_eigen(mut a: M3) -> ([f64; 3], M3) {
    let mut v: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..50 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        let diag = a[0][0].powi(2) + a[1][1].powi(2) + a[2][2].powi(2);
        if off <= 1e-30 * diag.max(1e-300) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            // The rotation that zeroes a[p][q]: tan(2θ) = 2 a_pq / (a_qq − a_pp).
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // a ← Jᵀ a J, v ← v J, with J the identity except J_pp = J_qq = c, J_pq = s,
            // J_qp = −s.
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

/// The first principal axis of `points` (the unit eigenvector of their covariance with the
/// largest eigenvalue), with MATLAB `pca`'s sign rule: its component of largest magnitude is
/// positive. `None` if the points do not spread (all equal).
pub fn first_principal_axis(points: &[V3]) -> Option<V3> {
    let n = points.len() as f64;
    let mean = points.iter().fold(V3::ZERO, |acc, p| acc + *p) * (1.0 / n);
    let mut cov = [[0.0; 3]; 3];
    for p in points {
        let d = *p - mean;
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += d[i] * d[j];
            }
        }
    }
    let (values, vectors) = symmetric_eigen(cov);
    let best = (0..3).max_by(|&i, &j| values[i].total_cmp(&values[j]))?;
    if values[best] <= 0.0 {
        return None;
    }
    let mut axis = V3::new(vectors[0][best], vectors[1][best], vectors[2][best]);
    // MATLAB's `max` returns the first of tied maxima.
    let mut largest = 0;
    for k in 1..3 {
        if axis[k].abs() > axis[largest].abs() {
            largest = k;
        }
    }
    if axis[largest] < 0.0 {
        axis = -axis;
    }
    Some(axis)
}

/// A panorama frame: its origin and its axes (orthonormal columns `x`, `y`, `z = u`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Mean of the camera centres (world).
    pub origin: V3,
    /// Axes in world coordinates: `axes[k]` is axis k.
    pub axes: [V3; 3],
}

impl Frame {
    /// The frame of the reference's `parse_para_file.m` from the 18 camera centres in the
    /// reference's order (`centres[6]` is camera `_1_0`). `None` if it is degenerate (centres
    /// that coincide, or camera `_1_0` on the principal axis through their mean).
    pub fn from_centres(centres: &[V3]) -> Option<Frame> {
        assert_eq!(centres.len(), 18, "a panorama has 18 views");
        let n = centres.len() as f64;
        let origin = centres.iter().fold(V3::ZERO, |acc, p| acc + *p) * (1.0 / n);
        let to7 = centres[6] - origin;
        let len = to7.norm();
        let u = first_principal_axis(centres)?;
        if len == 0.0 {
            return None;
        }
        let a = to7 * (1.0 / len);
        let vy = u.cross(a);
        let s = vy.norm();
        if s < 1e-9 {
            return None;
        }
        let vy = vy * (1.0 / s);
        let vx = vy.cross(u);
        Some(Frame {
            origin,
            axes: [vx, vy, u],
        })
    }

    /// A world direction in this frame's coordinates (`P⁻¹` applied to a direction).
    pub fn to_local(&self, d: V3) -> V3 {
        V3::new(
            self.axes[0].dot(d),
            self.axes[1].dot(d),
            self.axes[2].dot(d),
        )
    }

    /// `(vx, vy)` of a view with world rotation `r` (camera-to-world), as `stitch.m` computes
    /// them from the camera's +z axis in this frame.
    pub fn view_angles(&self, r: &M3) -> (f64, f64) {
        let v = self.to_local(V3::new(r[0][2], r[1][2], r[2][2]));
        let vx = 5.0 * PI / 6.0 + (-v.y).atan2(v.x);
        let vy = -(v.z / v.norm()).clamp(-1.0, 1.0).asin();
        (vx, vy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: V3, b: [f64; 3], tol: f64) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() < tol)
    }

    /// Points on a line along (1, 2, −3)/√14: the axis is ±that; MATLAB's rule makes the
    /// largest-magnitude component (z) positive, so it is (−1, −2, 3)/√14.
    #[test]
    fn principal_axis_and_matlab_sign_rule() {
        let n = 14f64.sqrt();
        let dir = V3::new(1.0 / n, 2.0 / n, -3.0 / n);
        let pts: Vec<V3> = [-1.7, -0.2, 0.4, 1.1, 2.9]
            .iter()
            .map(|&k| dir * k + V3::new(0.5, -3.0, 1.0))
            .collect();
        let u = first_principal_axis(&pts).unwrap();
        assert!(close(u, [-1.0 / n, -2.0 / n, 3.0 / n], 1e-9), "{u:?}");
        // A spread mostly along −z: the axis is +z.
        let pts = [
            [0.0, 0.0, -1.0],
            [0.1, 0.0, 1.0],
            [0.0, 0.1, 0.0],
            [0.0, 0.0, 0.3],
        ]
        .map(V3::from);
        let u = first_principal_axis(&pts).unwrap();
        assert!(u[2] > 0.99, "{u:?}");
        assert_eq!(first_principal_axis(&[V3::new(1.0, 2.0, 3.0); 4]), None);
    }

    /// The eigen decomposition of a hand-made matrix: diag(3, 1, 2) turned by 30° about z has
    /// eigenvalue 3 along (cos 30°, sin 30°, 0).
    #[test]
    fn jacobi_eigen_of_a_rotated_diagonal() {
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        // R diag(3,1,2) Rᵀ with R the rotation by 30° about z.
        let a = [
            [3.0 * c * c + s * s, 2.0 * c * s, 0.0],
            [2.0 * c * s, 3.0 * s * s + c * c, 0.0],
            [0.0, 0.0, 2.0],
        ];
        let (values, vectors) = symmetric_eigen(a);
        let k = (0..3).find(|&k| (values[k] - 3.0).abs() < 1e-12).unwrap();
        let v = V3::new(vectors[0][k], vectors[1][k], vectors[2][k]);
        assert!(
            close(v, [c, s, 0.0], 1e-12) || close(v, [-c, -s, 0.0], 1e-12),
            "{v:?}"
        );
        let mut sorted = values;
        sorted.sort_by(f64::total_cmp);
        assert!(close(sorted.into(), [1.0, 2.0, 3.0], 1e-12), "{values:?}");
    }

    /// 18 centres on three rings (heights +0.1, 0, −0.1 about (1, 2, 3)), camera `_1_0` at
    /// +x of the middle ring: the frame is the world axes, origin (1, 2, 3). A camera looking
    /// along +x (its +z along −x) has vx = 5π/6 + atan2(0, −1) = 11π/6, vy = 0; one tilted up
    /// by 30° has vy = +30°.
    #[test]
    fn frame_and_view_angles_by_hand() {
        let mut centres = Vec::new();
        for h in [0.1, 0.0, -0.1] {
            for k in 0..6 {
                let b = -(k as f64) * PI / 3.0;
                centres.push(V3::new(1.0 + 0.02 * b.cos(), 2.0 + 0.02 * b.sin(), 3.0 + h));
            }
        }
        let f = Frame::from_centres(&centres).unwrap();
        assert!(close(f.origin, [1.0, 2.0, 3.0], 1e-12));
        assert!(close(f.axes[0], [1.0, 0.0, 0.0], 1e-9), "{:?}", f.axes);
        assert!(close(f.axes[1], [0.0, 1.0, 0.0], 1e-9));
        assert!(close(f.axes[2], [0.0, 0.0, 1.0], 1e-9));
        // Camera axes as columns: x right = (0, −1, 0), y up = (0, 0, 1), z back = (−1, 0, 0).
        let level = [[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let (vx, vy) = f.view_angles(&level);
        // (−v_y is −0 here, so atan2 gives −π and vx = −π/6 ≡ 11π/6.)
        let wrapped = (vx - 11.0 * PI / 6.0).rem_euclid(2.0 * PI);
        assert!(
            wrapped.min(2.0 * PI - wrapped) < 1e-12 && vy.abs() < 1e-12,
            "{vx} {vy}"
        );
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        // Tilted up: look (c, 0, s), so z back = (−c, 0, −s), up = (−s, 0, c).
        let up = [[0.0, -s, -c], [-1.0, 0.0, 0.0], [0.0, c, -s]];
        let (_, vy) = f.view_angles(&up);
        assert!((vy - PI / 6.0).abs() < 1e-12, "{vy}");
    }

    #[test]
    fn rigid_check() {
        let mut pose = [
            [0.0, 0.0, -1.0, 5.0],
            [-1.0, 0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0, 2.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        assert_eq!(rigid_error(&pose, 1e-3), None);
        pose[0][2] = -1.2;
        assert!(rigid_error(&pose, 1e-3).unwrap().contains("not a rotation"));
        pose[0][2] = 1.0;
        assert!(rigid_error(&pose, 1e-3).unwrap().contains("reflection"));
        pose[3][3] = 2.0;
        assert!(rigid_error(&pose, 1e-3).unwrap().contains("last row"));
    }
}
