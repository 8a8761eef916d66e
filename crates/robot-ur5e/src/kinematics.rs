//! UR5e kinematics for the emulator (and the safety envelope's orientation check): forward
//! kinematics from the published DH parameters, a damped least-squares inverse that tracks a
//! Cartesian path from the previous joint solution, and the axis-angle pose convention of RTDE
//! (`[x, y, z, rx, ry, rz]`).
//!
//! The emulator reports `actual_TCP_pose = fk(actual_q)` at every cycle, so poses and joint
//! values are consistent by construction; the inverse only decides which joint values a
//! Cartesian motion passes through.

/// Standard DH parameters of the UR5e (Universal Robots' published values): `d` and `a` in
/// metres, `alpha` in radians.
pub const UR5E_D: [f64; 6] = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996];
/// Link lengths `a` of the UR5e.
pub const UR5E_A: [f64; 6] = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0];
/// Link twists `alpha` of the UR5e.
pub const UR5E_ALPHA: [f64; 6] =
    [std::f64::consts::FRAC_PI_2, 0.0, 0.0, std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2, 0.0];

/// A rotation matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// A TCP pose: position in metres and the rotation as a matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Position of the TCP in the base frame.
    pub pos: [f64; 3],
    /// Orientation of the TCP in the base frame.
    pub rot: Mat3,
}

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn mat_vec(a: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

fn transpose(a: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

/// The rotation of an axis-angle vector (Rodrigues' formula).
pub fn rotvec_to_mat(r: [f64; 3]) -> Mat3 {
    let theta = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if theta < 1e-12 {
        return [[1.0, -r[2], r[1]], [r[2], 1.0, -r[0]], [-r[1], r[0], 1.0]];
    }
    let (x, y, z) = (r[0] / theta, r[1] / theta, r[2] / theta);
    let (s, c) = theta.sin_cos();
    let t = 1.0 - c;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

/// The axis-angle vector of a rotation, with the angle in `[0, π]`.
pub fn mat_to_rotvec(m: &Mat3) -> [f64; 3] {
    let trace = m[0][0] + m[1][1] + m[2][2];
    let cos = ((trace - 1.0) / 2.0).clamp(-1.0, 1.0);
    let theta = cos.acos();
    if theta < 1e-9 {
        return [(m[2][1] - m[1][2]) / 2.0, (m[0][2] - m[2][0]) / 2.0, (m[1][0] - m[0][1]) / 2.0];
    }
    if std::f64::consts::PI - theta < 1e-6 {
        // Near π the antisymmetric part vanishes: read the axis off the diagonal.
        let xx = ((m[0][0] + 1.0) / 2.0).max(0.0).sqrt();
        let yy = ((m[1][1] + 1.0) / 2.0).max(0.0).sqrt();
        let zz = ((m[2][2] + 1.0) / 2.0).max(0.0).sqrt();
        let (x, y, z) = if xx >= yy && xx >= zz {
            (xx, (m[0][1] + m[1][0]) / (4.0 * xx), (m[0][2] + m[2][0]) / (4.0 * xx))
        } else if yy >= zz {
            ((m[0][1] + m[1][0]) / (4.0 * yy), yy, (m[1][2] + m[2][1]) / (4.0 * yy))
        } else {
            ((m[0][2] + m[2][0]) / (4.0 * zz), (m[1][2] + m[2][1]) / (4.0 * zz), zz)
        };
        let n = (x * x + y * y + z * z).sqrt();
        return [theta * x / n, theta * y / n, theta * z / n];
    }
    let k = theta / (2.0 * theta.sin());
    [k * (m[2][1] - m[1][2]), k * (m[0][2] - m[2][0]), k * (m[1][0] - m[0][1])]
}

impl Frame {
    /// The frame of an RTDE pose `[x, y, z, rx, ry, rz]`.
    pub fn from_pose(p: [f64; 6]) -> Frame {
        Frame { pos: [p[0], p[1], p[2]], rot: rotvec_to_mat([p[3], p[4], p[5]]) }
    }

    /// The RTDE pose of this frame.
    pub fn to_pose(&self) -> [f64; 6] {
        let r = mat_to_rotvec(&self.rot);
        [self.pos[0], self.pos[1], self.pos[2], r[0], r[1], r[2]]
    }

    /// The 6-vector from `self` to `target`: position difference, then the rotation that
    /// takes `self`'s orientation to `target`'s, as an axis-angle vector in the base frame.
    pub fn error_to(&self, target: &Frame) -> [f64; 6] {
        let dr = mat_to_rotvec(&mat_mul(&target.rot, &transpose(&self.rot)));
        [
            target.pos[0] - self.pos[0],
            target.pos[1] - self.pos[1],
            target.pos[2] - self.pos[2],
            dr[0],
            dr[1],
            dr[2],
        ]
    }

    /// The frame a fraction `s` (0..=1) of the way from `self` to `target`: linear in
    /// position, along the geodesic in orientation.
    pub fn interpolate(&self, target: &Frame, s: f64) -> Frame {
        let e = self.error_to(target);
        let pos = std::array::from_fn(|i| self.pos[i] + s * e[i]);
        let rot = mat_mul(&rotvec_to_mat([s * e[3], s * e[4], s * e[5]]), &self.rot);
        Frame { pos, rot }
    }
}

/// Forward kinematics of the UR5e: the TCP frame (flange, no tool offset) of joint values `q`.
pub fn fk(q: &[f64; 6]) -> Frame {
    let mut rot: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut pos = [0.0; 3];
    for i in 0..6 {
        let (st, ct) = q[i].sin_cos();
        let (sa, ca) = UR5E_ALPHA[i].sin_cos();
        // Rz(θ) Tz(d) Tx(a) Rx(α).
        let r: Mat3 = [[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]];
        let t = [UR5E_A[i] * ct, UR5E_A[i] * st, UR5E_D[i]];
        let dt = mat_vec(&rot, &t);
        pos = [pos[0] + dt[0], pos[1] + dt[1], pos[2] + dt[2]];
        rot = mat_mul(&rot, &r);
    }
    Frame { pos, rot }
}

/// Solves `A x = b` for a 6×6 system by Gaussian elimination with partial pivoting; `None`
/// when the matrix is singular.
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for col in 0..6 {
        let pivot = (col..6).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-14 {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..6 {
            let f = a[row][col] / a[col][col];
            let pivot_row = a[col];
            for (x, p) in a[row][col..].iter_mut().zip(&pivot_row[col..]) {
                *x -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 6];
    for row in (0..6).rev() {
        let s: f64 = (row + 1..6).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    Some(x)
}

/// Joint values near `seed` whose TCP frame is `target`, by damped least squares on a
/// numerical Jacobian. Returns `None` when it does not converge to 1e-7 m / 1e-7 rad (out of
/// reach, or through a singularity); the caller then keeps its old joint values.
pub fn ik(target: &Frame, seed: &[f64; 6]) -> Option<[f64; 6]> {
    let mut q = *seed;
    for _ in 0..50 {
        let here = fk(&q);
        let e = here.error_to(target);
        let norm = e.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm < 1e-7 {
            return Some(q);
        }
        let h = 1e-7;
        let mut jac = [[0.0; 6]; 6];
        for j in 0..6 {
            let mut qh = q;
            qh[j] += h;
            let d = here.error_to(&fk(&qh));
            for i in 0..6 {
                jac[i][j] = d[i] / h;
            }
        }
        // (JᵀJ + λ²I) Δq = Jᵀ e.
        let lambda2 = 1e-6;
        let mut jtj = [[0.0; 6]; 6];
        let mut jte = [0.0; 6];
        for r in 0..6 {
            for c in 0..6 {
                jtj[r][c] = (0..6).map(|k| jac[k][r] * jac[k][c]).sum();
            }
            jtj[r][r] += lambda2;
            jte[r] = (0..6).map(|k| jac[k][r] * e[k]).sum();
        }
        let dq = solve6(jtj, jte)?;
        // Limit each step so a far target cannot throw the arm into another configuration.
        let biggest = dq.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let scale = if biggest > 0.2 { 0.2 / biggest } else { 1.0 };
        for j in 0..6 {
            q[j] += scale * dq[j];
        }
    }
    let e = fk(&q).error_to(target);
    (e.iter().map(|x| x * x).sum::<f64>().sqrt() < 1e-7).then_some(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn zero_pose_matches_the_dh_table() {
        // At q = 0 the UR5e lies stretched along -x: x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
        let f = fk(&[0.0; 6]);
        assert!((f.pos[0] - (-0.425 - 0.3922)).abs() < 1e-12, "{:?}", f.pos);
        assert!((f.pos[1] - (-0.1333 - 0.0996)).abs() < 1e-12, "{:?}", f.pos);
        assert!((f.pos[2] - (0.1625 - 0.0997)).abs() < 1e-12, "{:?}", f.pos);
    }

    proptest! {
        #[test]
        fn rotvec_round_trips(x in -3.0f64..3.0, y in -3.0f64..3.0, z in -3.0f64..3.0) {
            let n = (x * x + y * y + z * z).sqrt();
            prop_assume!(n < 3.1);
            let back = mat_to_rotvec(&rotvec_to_mat([x, y, z]));
            for (a, b) in back.iter().zip([x, y, z]) {
                prop_assert!((a - b).abs() < 1e-6, "{back:?} vs {:?}", [x, y, z]);
            }
        }

        #[test]
        fn ik_recovers_a_nearby_configuration(d in proptest::array::uniform6(-0.2f64..0.2)) {
            let home = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
            let q: [f64; 6] = std::array::from_fn(|i| home[i] + d[i]);
            let target = fk(&q);
            let sol = ik(&target, &home).expect("converges");
            let e = fk(&sol).error_to(&target);
            prop_assert!(e.iter().all(|x| x.abs() < 1e-6), "{e:?}");
        }
    }
}
