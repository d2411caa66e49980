//! Small rigid-body helpers. Quaternions are MuJoCo's (w, x, y, z); matrices are row-major 3×3
//! rotation matrices mapping body-frame vectors to the world frame.

/// 3-D vector.
pub type Vec3 = [f64; 3];
/// Unit quaternion (w, x, y, z).
pub type Quat = [f64; 4];
/// Row-major rotation matrix.
pub type Mat3 = [f64; 9];

/// The quaternion of a rotation by `yaw_rad` about the world z axis.
pub fn yaw_quat(yaw_rad: f64) -> Quat {
    let h = 0.5 * yaw_rad;
    [h.cos(), 0.0, 0.0, h.sin()]
}

/// Rotation matrix of a unit quaternion.
pub fn quat_to_mat(q: Quat) -> Mat3 {
    let [w, x, y, z] = q;
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// `m · v`: a body-frame vector in the world frame.
pub fn mat_mul_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    ]
}

/// `mᵀ · v`: a world-frame vector in the body frame.
pub fn mat_t_mul_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [
        m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
        m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
        m[2] * v[0] + m[5] * v[1] + m[8] * v[2],
    ]
}

/// `a · b` of row-major rotation matrices (apply `b`, then `a`).
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut m = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            m[3 * r + c] = (0..3).map(|k| a[3 * r + k] * b[3 * k + c]).sum();
        }
    }
    m
}

/// `mᵀ`: the inverse of a rotation matrix.
pub fn transpose(m: &Mat3) -> Mat3 {
    [m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]]
}

/// `a + b`.
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a + s·b`.
pub fn add_scaled(a: Vec3, s: f64, b: Vec3) -> Vec3 {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

/// `a − b`.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// A world point in the frame of a body at `pos` with orientation `mat`.
pub fn world_to_local(pos: Vec3, mat: &Mat3, world: Vec3) -> Vec3 {
    mat_t_mul_vec(mat, sub(world, pos))
}

/// Hamilton product `a ⊗ b` (apply `b`, then `a`).
pub fn quat_mul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Quaternion of a rotation matrix (Shepperd's method), w ≥ 0.
pub fn mat_to_quat(m: &Mat3) -> Quat {
    let tr = m[0] + m[4] + m[8];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [0.25 * s, (m[7] - m[5]) / s, (m[2] - m[6]) / s, (m[3] - m[1]) / s]
    } else if m[0] > m[4] && m[0] > m[8] {
        let s = (1.0 + m[0] - m[4] - m[8]).sqrt() * 2.0;
        [(m[7] - m[5]) / s, 0.25 * s, (m[1] + m[3]) / s, (m[2] + m[6]) / s]
    } else if m[4] > m[8] {
        let s = (1.0 + m[4] - m[0] - m[8]).sqrt() * 2.0;
        [(m[2] - m[6]) / s, (m[1] + m[3]) / s, 0.25 * s, (m[5] + m[7]) / s]
    } else {
        let s = (1.0 + m[8] - m[0] - m[4]).sqrt() * 2.0;
        [(m[3] - m[1]) / s, (m[2] + m[6]) / s, (m[5] + m[7]) / s, 0.25 * s]
    };
    if q[0] < 0.0 {
        [-q[0], -q[1], -q[2], -q[3]]
    } else {
        q
    }
}

/// Spherical linear interpolation between unit quaternions, `t` in 0..=1 (shortest arc).
pub fn slerp(a: Quat, b: Quat, t: f64) -> Quat {
    let mut dot: f64 = (0..4).map(|i| a[i] * b[i]).sum();
    let b = if dot < 0.0 {
        dot = -dot;
        [-b[0], -b[1], -b[2], -b[3]]
    } else {
        b
    };
    let (wa, wb) = if dot > 0.9995 {
        (1.0 - t, t)
    } else {
        let theta = dot.acos();
        (((1.0 - t) * theta).sin() / theta.sin(), (t * theta).sin() / theta.sin())
    };
    let q = [wa * a[0] + wb * b[0], wa * a[1] + wb * b[1], wa * a[2] + wb * b[2], wa * a[3] + wb * b[3]];
    let n = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// Smooth 0..=1 ramp with zero velocity and acceleration at both ends (minimum jerk).
pub fn min_jerk(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// `a + t (b − a)`.
pub fn lerp3(a: Vec3, b: Vec3, t: f64) -> Vec3 {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn slerp_halfway_between_two_yaws_is_the_middle_yaw() {
        assert!(close(&slerp(yaw_quat(0.2), yaw_quat(1.0), 0.5), &yaw_quat(0.6)));
        assert!(close(&slerp(yaw_quat(0.2), yaw_quat(1.0), 0.0), &yaw_quat(0.2)));
        assert_eq!(min_jerk(0.5), 0.5);
        assert_eq!((min_jerk(-1.0), min_jerk(2.0)), (0.0, 1.0));
    }

    #[test]
    fn yaw_of_a_quarter_turn_maps_x_to_y() {
        let m = quat_to_mat(yaw_quat(std::f64::consts::FRAC_PI_2));
        assert!(close(&mat_mul_vec(&m, [1.0, 0.0, 0.0]), &[0.0, 1.0, 0.0]));
        assert!(close(&mat_t_mul_vec(&m, [0.0, 1.0, 0.0]), &[1.0, 0.0, 0.0]));
    }

    #[test]
    fn composing_two_quarter_yaws_is_a_half_turn_and_the_transpose_undoes_it() {
        let q = quat_to_mat(yaw_quat(std::f64::consts::FRAC_PI_2));
        let half = mat_mul(&q, &q);
        assert!(close(&half, &quat_to_mat(yaw_quat(std::f64::consts::PI))));
        assert!(close(&mat_mul(&q, &transpose(&q)), &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]));
    }

    #[test]
    fn world_to_local_undoes_the_body_pose() {
        let m = quat_to_mat(yaw_quat(std::f64::consts::PI));
        // A body at (1, 0, 0) turned half a turn: the world origin is 1 m along its +x.
        assert!(close(&world_to_local([1.0, 0.0, 0.0], &m, [0.0, 0.0, 0.0]), &[1.0, 0.0, 0.0]));
    }

    #[test]
    fn quaternion_matrix_round_trip_and_product() {
        let q = quat_mul(yaw_quat(0.3), [0.0f64.cos(), 0.0, 0.0, 0.0]);
        let q2 = [0.8775825618903728, 0.479425538604203, 0.0, 0.0]; // 1 rad about x
        for q in [q, q2, quat_mul(q, q2)] {
            assert!(close(&mat_to_quat(&quat_to_mat(q)), &q));
        }
        assert!(close(&quat_mul(yaw_quat(0.25), yaw_quat(0.5)), &yaw_quat(0.75)));
    }
}
