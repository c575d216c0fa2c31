//! Unit quaternions `(w, x, y, z)`: Hamilton product, active rotations of
//! column vectors (`v' = q v q*`), composition `parent * local`, Euler angles
//! in any axis order, slerp and sign continuity along time.
//!
//! Euler convention (the BVH one): a joint whose channels list the rotation
//! axes `a, b, c` in that order has the rotation `R = R_a(alpha) R_b(beta)
//! R_c(gamma)`, each `R_axis` a right-handed rotation about a fixed axis of the
//! parent frame; the last-listed axis is applied to a vector first.

use std::ops::Mul;

/// A rotation axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// The x axis.
    X,
    /// The y axis.
    Y,
    /// The z axis.
    Z,
}

impl Axis {
    /// 0, 1 or 2.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// The unit vector.
    pub fn unit(self) -> [f64; 3] {
        let mut v = [0.0; 3];
        v[self.index()] = 1.0;
        v
    }

    /// The upper-case letter.
    pub fn letter(self) -> char {
        match self {
            Axis::X => 'X',
            Axis::Y => 'Y',
            Axis::Z => 'Z',
        }
    }
}

/// A quaternion `w + xi + yj + zk`; rotations use unit ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quat {
    /// Real part.
    pub w: f64,
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
}

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat { w: 1.0, x: 0.0, y: 0.0, z: 0.0 };

    /// From components.
    pub const fn new(w: f64, x: f64, y: f64, z: f64) -> Self {
        Quat { w, x, y, z }
    }

    /// From `[w, x, y, z]` in f32 (the pose layout of MODEL.md).
    pub fn from_f32(q: &[f32; 4]) -> Self {
        Quat::new(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64)
    }

    /// As `[w, x, y, z]` in f32.
    pub fn to_f32(self) -> [f32; 4] {
        [self.w as f32, self.x as f32, self.y as f32, self.z as f32]
    }

    /// Rotation by `angle` radians about the unit vector `axis`.
    pub fn from_axis_angle(axis: [f64; 3], angle: f64) -> Self {
        let (s, c) = (0.5 * angle).sin_cos();
        Quat::new(c, axis[0] * s, axis[1] * s, axis[2] * s)
    }

    /// Rotation about a coordinate axis.
    pub fn about(axis: Axis, angle: f64) -> Self {
        Quat::from_axis_angle(axis.unit(), angle)
    }

    /// The exponential map: rotation by `|v|` radians about `v / |v|`.
    pub fn from_rotvec(v: [f64; 3]) -> Self {
        let angle = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if angle < 1e-12 {
            // First-order expansion, then renormalise.
            return Quat::new(1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]).normalized().unwrap_or(Quat::IDENTITY);
        }
        let k = 1.0 / angle;
        Quat::from_axis_angle([v[0] * k, v[1] * k, v[2] * k], angle)
    }

    /// The logarithm map of a unit quaternion: the rotation vector in radians
    /// (angle in `[0, pi]`).
    pub fn to_rotvec(self) -> [f64; 3] {
        let q = if self.w < 0.0 { -self } else { self };
        let s = (q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
        if s < 1e-12 {
            return [2.0 * q.x, 2.0 * q.y, 2.0 * q.z];
        }
        let angle = 2.0 * s.atan2(q.w);
        let k = angle / s;
        [q.x * k, q.y * k, q.z * k]
    }

    /// The conjugate (the inverse of a unit quaternion).
    pub fn conj(self) -> Self {
        Quat::new(self.w, -self.x, -self.y, -self.z)
    }

    /// The 4-D dot product.
    pub fn dot(self, o: Quat) -> f64 {
        self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// The Euclidean norm.
    pub fn norm(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// Scaled to unit length; `None` when the norm is not finite or below
    /// `1e-12` (no direction to keep).
    pub fn normalized(self) -> Option<Self> {
        let n = self.norm();
        if !n.is_finite() || n < 1e-12 {
            return None;
        }
        Some(Quat::new(self.w / n, self.x / n, self.y / n, self.z / n))
    }

    /// Whether all four components are finite.
    pub fn is_finite(self) -> bool {
        self.w.is_finite() && self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }

    /// Rotates the vector `v` (for a unit quaternion).
    pub fn rotate(self, v: [f64; 3]) -> [f64; 3] {
        // v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z).
        let u = [self.x, self.y, self.z];
        let t = cross(u, v);
        let t = [2.0 * t[0], 2.0 * t[1], 2.0 * t[2]];
        let ut = cross(u, t);
        [v[0] + self.w * t[0] + ut[0], v[1] + self.w * t[1] + ut[1], v[2] + self.w * t[2] + ut[2]]
    }

    /// The rotation matrix (row-major, acting on column vectors).
    pub fn to_matrix(self) -> [[f64; 3]; 3] {
        let Quat { w, x, y, z } = self;
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }

    /// The rotation angle between two unit quaternions, in `[0, pi]` radians.
    pub fn angle_to(self, o: Quat) -> f64 {
        // 2 atan2(|v|, |w|) of the relative rotation: accurate for tiny angles.
        let r = self.conj() * o;
        let v = (r.x * r.x + r.y * r.y + r.z * r.z).sqrt();
        2.0 * v.atan2(r.w.abs())
    }

    /// Spherical linear interpolation along the shorter arc: `t = 0` gives
    /// `a`, `t = 1` gives `b` (or `-b`, the same rotation).
    pub fn slerp(a: Quat, b: Quat, t: f64) -> Quat {
        let mut d = a.dot(b);
        let b = if d < 0.0 {
            d = -d;
            -b
        } else {
            b
        };
        if d > 0.9995 {
            // Nearly parallel: normalised lerp is exact to rounding here.
            let q =
                Quat::new(a.w + t * (b.w - a.w), a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), a.z + t * (b.z - a.z));
            return q.normalized().unwrap_or(a);
        }
        let theta = d.min(1.0).acos();
        let s = theta.sin();
        let wa = ((1.0 - t) * theta).sin() / s;
        let wb = (t * theta).sin() / s;
        Quat::new(wa * a.w + wb * b.w, wa * a.x + wb * b.x, wa * a.y + wb * b.y, wa * a.z + wb * b.z)
    }
}

impl Mul for Quat {
    type Output = Quat;
    /// The Hamilton product: `(a * b)` rotates by `b` first, then by `a`.
    fn mul(self, b: Quat) -> Quat {
        let a = self;
        Quat::new(
            a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
            a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        )
    }
}

impl std::ops::Neg for Quat {
    type Output = Quat;
    fn neg(self) -> Quat {
        Quat::new(-self.w, -self.x, -self.y, -self.z)
    }
}

/// The cross product.
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// `a + b`.
pub fn add3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
pub fn sub3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `|a|`.
pub fn norm3(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The rotation `R_{axes[0]}(angles[0]) R_{axes[1]}(angles[1]) ...` (radians),
/// the BVH reading of a channel list; any number of axes.
pub fn from_euler(axes: &[Axis], angles: &[f64]) -> Quat {
    let mut q = Quat::IDENTITY;
    for (axis, &angle) in axes.iter().zip(angles) {
        q = q * Quat::about(*axis, angle);
    }
    q
}

/// Whether three axes are a permutation of X, Y, Z (a Tait-Bryan order).
pub fn is_tait_bryan(order: [Axis; 3]) -> bool {
    order[0] != order[1] && order[1] != order[2] && order[0] != order[2]
}

/// The angles `(a, b, c)` in radians with `q = R_i(a) R_j(b) R_k(c)` for the
/// Tait-Bryan order `[i, j, k]` (a permutation of X, Y, Z); the middle angle is
/// in `[-pi/2, pi/2]`. At gimbal lock (`|b| = pi/2`) `c` is set to 0.
/// Returns `None` for an order that repeats an axis.
pub fn to_euler(q: Quat, order: [Axis; 3]) -> Option<[f64; 3]> {
    if !is_tait_bryan(order) {
        return None;
    }
    let q = q.normalized().unwrap_or(Quat::IDENTITY);
    let m = q.to_matrix();
    let (i, j, k) = (order[0].index(), order[1].index(), order[2].index());
    // +1 for the cyclic orders XYZ, YZX, ZXY; -1 for the others.
    let s = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
    let sb = (s * m[i][k]).clamp(-1.0, 1.0);
    let b = sb.asin();
    let cb = (1.0 - sb * sb).sqrt();
    if cb > 1e-9 {
        let a = (-s * m[j][k]).atan2(m[k][k]);
        let c = (-s * m[i][j]).atan2(m[i][i]);
        Some([a, b, c])
    } else {
        // Gimbal lock: only a +- c is determined; put it all in a.
        let a = (s * m[k][j]).atan2(m[j][j]);
        Some([a, b, 0.0])
    }
}

/// Makes a pose sequence sign-continuous in place: `poses` is `[T, 4J]`
/// (`(w, x, y, z)` per joint); the first frame of each joint is put in the
/// hemisphere `w >= 0`, then every later quaternion is negated where
/// `dot(q_t, q_{t-1}) < 0`. Rotations are unchanged.
pub fn make_continuous(poses: &mut [f32], joints: usize) {
    let p = 4 * joints;
    if p == 0 {
        return;
    }
    let frames = poses.len() / p;
    for j in 0..joints {
        let o = 4 * j;
        if frames > 0 && poses[o] < 0.0 {
            for v in &mut poses[o..o + 4] {
                *v = -*v;
            }
        }
        for t in 1..frames {
            let (prev, cur) = poses.split_at_mut(t * p);
            let a = &prev[(t - 1) * p + o..(t - 1) * p + o + 4];
            let b = &mut cur[o..o + 4];
            let d: f32 = a.iter().zip(b.iter()).map(|(x, y)| x * y).sum();
            if d < 0.0 {
                for v in b.iter_mut() {
                    *v = -*v;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    const ORDERS: [[Axis; 3]; 6] = [
        [Axis::X, Axis::Y, Axis::Z],
        [Axis::X, Axis::Z, Axis::Y],
        [Axis::Y, Axis::X, Axis::Z],
        [Axis::Y, Axis::Z, Axis::X],
        [Axis::Z, Axis::X, Axis::Y],
        [Axis::Z, Axis::Y, Axis::X],
    ];

    fn close3(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < tol)
    }

    #[test]
    fn rotations_about_axes_are_right_handed() {
        let q = Quat::about(Axis::Z, FRAC_PI_2);
        assert!(close3(q.rotate([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], 1e-12));
        let q = Quat::about(Axis::X, FRAC_PI_2);
        assert!(close3(q.rotate([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0], 1e-12));
        let q = Quat::about(Axis::Y, FRAC_PI_2);
        assert!(close3(q.rotate([0.0, 0.0, 1.0]), [1.0, 0.0, 0.0], 1e-12));
    }

    #[test]
    fn product_applies_right_factor_first() {
        let a = Quat::about(Axis::Z, FRAC_PI_2);
        let b = Quat::about(Axis::X, FRAC_PI_2);
        let v = [0.0, 1.0, 0.0];
        // b takes y to z; a leaves z alone.
        assert!(close3((a * b).rotate(v), [0.0, 0.0, 1.0], 1e-12));
        assert!(close3((a * b).rotate(v), a.rotate(b.rotate(v)), 1e-12));
    }

    #[test]
    fn matrix_matches_rotate() {
        let q = Quat::new(0.3, -0.5, 0.7, 0.2).normalized().unwrap();
        let m = q.to_matrix();
        let v = [0.3, -1.2, 2.0];
        let mv = [
            m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
        ];
        assert!(close3(mv, q.rotate(v), 1e-12));
    }

    #[test]
    fn euler_known_case_zxy() {
        // ZXY with (90, 0, 0) degrees is a pure Z rotation.
        let q = from_euler(&[Axis::Z, Axis::X, Axis::Y], &[FRAC_PI_2, 0.0, 0.0]);
        assert!(q.angle_to(Quat::about(Axis::Z, FRAC_PI_2)) < 1e-12);
        let e = to_euler(q, [Axis::Z, Axis::X, Axis::Y]).unwrap();
        assert!(close3(e, [FRAC_PI_2, 0.0, 0.0], 1e-12));
        assert!(to_euler(q, [Axis::Z, Axis::Z, Axis::Y]).is_none());
    }

    #[test]
    fn euler_gimbal_lock_reproduces_rotation() {
        for order in ORDERS {
            let q = from_euler(&order, &[0.4, FRAC_PI_2, -0.3]);
            let e = to_euler(q, order).unwrap();
            let back = from_euler(&order, &e);
            assert!(q.angle_to(back) < 1e-6, "{order:?} {e:?}");
        }
    }

    #[test]
    fn slerp_endpoints_and_midpoint() {
        let a = Quat::IDENTITY;
        let b = Quat::about(Axis::Y, 1.2);
        assert!(Quat::slerp(a, b, 0.0).angle_to(a) < 1e-12);
        assert!(Quat::slerp(a, b, 1.0).angle_to(b) < 1e-12);
        let m = Quat::slerp(a, b, 0.5);
        assert!(m.angle_to(Quat::about(Axis::Y, 0.6)) < 1e-12);
        // The other sign of b gives the same result.
        assert!(Quat::slerp(a, -b, 0.25).angle_to(Quat::about(Axis::Y, 0.3)) < 1e-12);
    }

    #[test]
    fn continuity_flips_signs_only() {
        let q = Quat::about(Axis::X, 0.5).to_f32();
        let mut poses: Vec<f32> = Vec::new();
        for t in 0..4 {
            let s = if t % 2 == 0 { -1.0 } else { 1.0 };
            poses.extend(q.iter().map(|v| v * s));
        }
        make_continuous(&mut poses, 1);
        for t in 0..4 {
            assert!(poses[4 * t] > 0.0);
            assert_eq!(&poses[4 * t..4 * t + 4], &q[..]);
        }
    }

    #[test]
    fn rotvec_round_trip() {
        let v = [0.3, -0.2, 1.1];
        let back = Quat::from_rotvec(v).to_rotvec();
        assert!(close3(v, back, 1e-12));
        assert!(close3(Quat::from_rotvec([0.0; 3]).to_rotvec(), [0.0; 3], 1e-15));
    }

    proptest! {
        #[test]
        fn euler_round_trip_all_orders(
            a in -3.1f64..3.1, b in -1.5f64..1.5, c in -3.1f64..3.1, oi in 0usize..6
        ) {
            let order = ORDERS[oi];
            let q = from_euler(&order, &[a, b, c]);
            let e = to_euler(q, order).unwrap();
            prop_assert!((e[0] - a).abs() < 1e-9 && (e[1] - b).abs() < 1e-9 && (e[2] - c).abs() < 1e-9,
                "{:?} {:?} {:?}", order, [a, b, c], e);
        }

        #[test]
        fn euler_of_any_rotation_reproduces_it(
            w in -1.0f64..1.0, x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0, oi in 0usize..6
        ) {
            prop_assume!(Quat::new(w, x, y, z).norm() > 0.1);
            let q = Quat::new(w, x, y, z).normalized().unwrap();
            let order = ORDERS[oi];
            let e = to_euler(q, order).unwrap();
            prop_assert!(from_euler(&order, &e).angle_to(q) < 1e-7);
        }
    }
}
