//! Rotations: Euler angles in all six orders, unit quaternions (w-first), 3×3 matrices and the
//! continuous 6-D representation.
//!
//! An Euler order names the axes as a BVH channel list does: `Zrotation Xrotation Yrotation` is
//! [`RotationOrder::Zxy`] and means `R = Rz(z)·Rx(x)·Ry(y)` acting on column vectors, so the
//! last-named axis is applied first. Angles are in degrees at this API, radians inside.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Matrix3, Quaternion, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A 3-vector in centimetres (positions, offsets) or a direction.
pub type Vec3 = Vector3<f64>;
/// A 3×3 rotation matrix acting on column vectors.
pub type Mat3 = Matrix3<f64>;
/// A unit quaternion; Hamilton product, `a * b` applies `b` first.
pub type Quat = UnitQuaternion<f64>;

/// One of the three coordinate axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// The x axis (the character's left after unification).
    X,
    /// The y axis (up).
    Y,
    /// The z axis (forward after unification).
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

    /// The unit vector along this axis.
    pub fn unit(self) -> Unit<Vec3> {
        match self {
            Axis::X => Vec3::x_axis(),
            Axis::Y => Vec3::y_axis(),
            Axis::Z => Vec3::z_axis(),
        }
    }

    /// The rotation by `degrees` about this axis (right-handed).
    pub fn rotation(self, degrees: f64) -> Quat {
        Quat::from_axis_angle(&self.unit(), degrees.to_radians())
    }

    /// The rotation whose half angle has sine `s` and cosine `c` (see [`half_angle_sin_cos`]).
    pub fn rotation_from_half(self, s: f64, c: f64) -> Quat {
        let mut v = [0.0; 3];
        v[self.index()] = s;
        Quat::new_unchecked(nalgebra::Quaternion::new(c, v[0], v[1], v[2]))
    }

    /// `q · r`, with `r` the rotation [`Axis::rotation_from_half`] gives for `s` and `c`: the
    /// Hamilton product without the terms of r's two zero components (8 multiplications, not
    /// 16; the same value as the full product, tested).
    #[inline(always)]
    pub fn then_rotate_by_half(self, q: Quat, s: f64, c: f64) -> Quat {
        let (w, x, y, z) = (q.w, q.i, q.j, q.k);
        let r = match self {
            Axis::X => nalgebra::Quaternion::new(w * c - x * s, w * s + x * c, y * c + z * s, z * c - y * s),
            Axis::Y => nalgebra::Quaternion::new(w * c - y * s, x * c - z * s, w * s + y * c, z * c + x * s),
            Axis::Z => nalgebra::Quaternion::new(w * c - z * s, x * c + y * s, y * c - x * s, w * s + z * c),
        };
        Quat::new_unchecked(r)
    }

    /// Upper-case letter, as in channel names.
    pub fn letter(self) -> char {
        match self {
            Axis::X => 'X',
            Axis::Y => 'Y',
            Axis::Z => 'Z',
        }
    }
}

/// The order in which three Euler angles are composed, named as a BVH channel list names them.
/// Written as `"ZYX"` in profiles and JSON.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum RotationOrder {
    /// `R = Rx·Ry·Rz`.
    Xyz,
    /// `R = Rx·Rz·Ry`.
    Xzy,
    /// `R = Ry·Rx·Rz`.
    Yxz,
    /// `R = Ry·Rz·Rx`.
    Yzx,
    /// `R = Rz·Rx·Ry` (Trinity).
    Zxy,
    /// `R = Rz·Ry·Rx` (ZEGGS).
    Zyx,
}

impl RotationOrder {
    /// All six orders.
    pub const ALL: [RotationOrder; 6] = [
        RotationOrder::Xyz,
        RotationOrder::Xzy,
        RotationOrder::Yxz,
        RotationOrder::Yzx,
        RotationOrder::Zxy,
        RotationOrder::Zyx,
    ];

    /// The axes in composition order (outermost first).
    pub fn axes(self) -> [Axis; 3] {
        use Axis::*;
        match self {
            RotationOrder::Xyz => [X, Y, Z],
            RotationOrder::Xzy => [X, Z, Y],
            RotationOrder::Yxz => [Y, X, Z],
            RotationOrder::Yzx => [Y, Z, X],
            RotationOrder::Zxy => [Z, X, Y],
            RotationOrder::Zyx => [Z, Y, X],
        }
    }

    /// The order with these three distinct axes, or `None` if an axis repeats.
    pub fn from_axes(axes: [Axis; 3]) -> Option<RotationOrder> {
        RotationOrder::ALL.into_iter().find(|o| o.axes() == axes)
    }

    /// Completes a partial list of distinct axes (as in a BVH joint with fewer than three rotation
    /// channels) by appending the missing axes in x, y, z order.
    pub fn completing(listed: &[Axis]) -> Option<RotationOrder> {
        let mut axes: Vec<Axis> = Vec::with_capacity(3);
        for &a in listed {
            if axes.contains(&a) {
                return None;
            }
            axes.push(a);
        }
        for a in [Axis::X, Axis::Y, Axis::Z] {
            if !axes.contains(&a) {
                axes.push(a);
            }
        }
        match axes.as_slice() {
            &[a, b, c] => RotationOrder::from_axes([a, b, c]),
            _ => None,
        }
    }

    /// +1 when the axes are a cyclic permutation of x, y, z, −1 otherwise.
    fn parity(self) -> f64 {
        match self {
            RotationOrder::Xyz | RotationOrder::Yzx | RotationOrder::Zxy => 1.0,
            _ => -1.0,
        }
    }
}

impl fmt::Display for RotationOrder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for a in self.axes() {
            write!(f, "{}", a.letter())?;
        }
        Ok(())
    }
}

impl TryFrom<String> for RotationOrder {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<RotationOrder> for String {
    fn from(o: RotationOrder) -> String {
        o.to_string()
    }
}

impl FromStr for RotationOrder {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let upper = s.to_ascii_uppercase();
        RotationOrder::ALL
            .into_iter()
            .find(|o| o.to_string() == upper)
            .ok_or_else(|| format!("unknown rotation order '{s}' (use one of XYZ, XZY, YXZ, YZX, ZXY, ZYX)"))
    }
}

/// The rotation `R_a(e0)·R_b(e1)·R_c(e2)` for order `abc`; angles in degrees, in the order's axis
/// order (so `[z, x, y]` for [`RotationOrder::Zxy`]).
pub fn euler_to_quat(order: RotationOrder, degrees: [f64; 3]) -> Quat {
    let [a, b, c] = order.axes();
    a.rotation(degrees[0]) * b.rotation(degrees[1]) * c.rotation(degrees[2])
}

/// The rotation matrix of [`euler_to_quat`].
pub fn euler_to_matrix(order: RotationOrder, degrees: [f64; 3]) -> Mat3 {
    euler_to_quat(order, degrees).to_rotation_matrix().into_inner()
}

/// Decomposes a rotation matrix into Euler angles (degrees) of the given order.
///
/// The middle angle lies in [−90°, 90°], the outer ones in (−180°, 180°]. At gimbal lock (middle
/// angle ±90°) the last angle is set to 0.
pub fn matrix_to_euler(order: RotationOrder, m: &Mat3) -> [f64; 3] {
    let [ax, bx, cx] = order.axes();
    let [a, b, c] = [ax, bx, cx].map(Axis::index);
    let s = order.parity();
    // |cos(mid)| from the first row keeps the middle angle accurate right up to gimbal lock.
    let cos_mid = m[(a, a)].hypot(m[(a, b)]);
    let mid = (s * m[(a, c)]).atan2(cos_mid);
    let first = if cos_mid > 1e-12 {
        (-s * m[(b, c)]).atan2(m[(c, c)])
    } else {
        // cos(mid) = 0: only first ± last is determined; choose last = 0, where column b of R
        // is R_a(first)·e_b = cos(first)·e_b + s·sin(first)·e_c.
        (s * m[(c, b)]).atan2(m[(b, b)])
    };
    // The last angle from R_a(first)ᵀ·R = R_b(mid)·R_c(last), whose row b is row b of
    // R_c(last): well conditioned even where the entries used for `first` are tiny.
    let p = ax.rotation(first.to_degrees()).to_rotation_matrix().into_inner().transpose() * m;
    let last = (s * p[(b, a)]).atan2(p[(b, b)]);
    [first.to_degrees(), mid.to_degrees(), last.to_degrees()]
}

/// Decomposes a quaternion into Euler angles (degrees) of the given order.
pub fn quat_to_euler(order: RotationOrder, q: &Quat) -> [f64; 3] {
    matrix_to_euler(order, &q.to_rotation_matrix().into_inner())
}

/// Adds multiples of 360° to each angle so that it is as close as possible to `previous`
/// (keeps animation curves free of ±180° jumps).
pub fn unwrap_degrees(angles: [f64; 3], previous: [f64; 3]) -> [f64; 3] {
    let mut out = angles;
    for (a, p) in out.iter_mut().zip(previous) {
        *a -= 360.0 * ((*a - p) / 360.0).round();
    }
    out
}

/// A quaternion from (w, x, y, z) components, normalised. `None` for a zero or non-finite input.
pub fn quat_from_wxyz(wxyz: [f64; 4]) -> Option<Quat> {
    let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    let n = q.norm();
    (n.is_finite() && n > 1e-12).then(|| Quat::new_unchecked(q / n))
}

/// The (w, x, y, z) components of a quaternion.
pub fn quat_to_wxyz(q: &Quat) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// The continuous 6-D representation (Zhou et al. 2019): the first two columns of the rotation
/// matrix, column-major `[m00, m10, m20, m01, m11, m21]`.
pub fn matrix_to_6d(m: &Mat3) -> [f64; 6] {
    [m[(0, 0)], m[(1, 0)], m[(2, 0)], m[(0, 1)], m[(1, 1)], m[(2, 1)]]
}

/// The rotation matrix nearest to a 6-D vector, by Gram–Schmidt on its two columns.
/// `None` when the columns are (nearly) parallel or zero.
pub fn matrix_from_6d(v: [f64; 6]) -> Option<Mat3> {
    let a1 = Vec3::new(v[0], v[1], v[2]);
    let a2 = Vec3::new(v[3], v[4], v[5]);
    let b1 = a1.try_normalize(1e-12)?;
    let b2 = (a2 - b1 * b1.dot(&a2)).try_normalize(1e-12)?;
    let b3 = b1.cross(&b2);
    Some(Mat3::from_columns(&[b1, b2, b3]))
}

/// The XYZ Euler angles (degrees) of a quaternion by the closed-form component formulas of the
/// reference implementation (SPEC §2.1, step 2); the quaternion is normalised first.
pub fn network_xyz_euler(wxyz: [f64; 4]) -> [f64; 3] {
    let n = wxyz.iter().map(|c| c * c).sum::<f64>().sqrt();
    let [q0, q1, q2, q3] = wxyz.map(|c| c / n);
    let ez = (2.0 * (q0 * q3 - q1 * q2)).atan2(q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3);
    let ey = (2.0 * (q1 * q3 + q0 * q2)).clamp(-1.0, 1.0).asin();
    let ex = (2.0 * (q0 * q1 - q2 * q3)).atan2(q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3);
    [ex.to_degrees(), ey.to_degrees(), ez.to_degrees()]
}

/// The "network quaternion" of SPEC §2.1: the file rotation converted to XYZ Euler angles and
/// rebuilt as `q_x ⊗ q_y ⊗ q_z`. It is the same rotation as the input, possibly with the opposite
/// sign; no hemisphere canonicalisation is applied (this sign behaviour is what released
/// checkpoints were trained on). Returned as (w, x, y, z).
pub fn network_quaternion(wxyz: [f64; 4]) -> [f64; 4] {
    let [ex, ey, ez] = network_xyz_euler(wxyz);
    let half = |d: f64| (d.to_radians() / 2.0).sin_cos();
    let (sx, cx) = half(ex);
    let (sy, cy) = half(ey);
    let (sz, cz) = half(ez);
    // (cx + sx i)(cy + sy j)(cz + sz k), written out so the sign follows the angles exactly.
    let qx = Quaternion::new(cx, sx, 0.0, 0.0);
    let qy = Quaternion::new(cy, 0.0, sy, 0.0);
    let qz = Quaternion::new(cz, 0.0, 0.0, sz);
    let q = qx * qy * qz;
    [q.w, q.i, q.j, q.k]
}

/// Spherical linear interpolation along the shorter arc; `t` in [0, 1].
pub fn slerp(a: &Quat, b: &Quat, t: f64) -> Quat {
    let (qa, mut qb) = (a.into_inner(), b.into_inner());
    let mut dot = qa.coords.dot(&qb.coords);
    if dot < 0.0 {
        qb = -qb;
        dot = -dot;
    }
    if dot > 1.0 - 1e-10 {
        // Nearly identical: normalised lerp is exact to rounding here.
        return Quat::new_normalize(qa * (1.0 - t) + qb * t);
    }
    let theta = dot.clamp(-1.0, 1.0).acos();
    let sin = theta.sin();
    let wa = ((1.0 - t) * theta).sin() / sin;
    let wb = (t * theta).sin() / sin;
    Quat::new_normalize(qa * wa + qb * wb)
}

/// The rotation that best maps each `from[i]` onto `to[i]` (least squares over unit directions).
///
/// One pair gives the shortest-arc rotation; two or more non-parallel pairs give the Kabsch
/// solution; no pairs give the identity.
pub fn best_rotation(from: &[Vec3], to: &[Vec3]) -> Quat {
    let pairs: Vec<(Vec3, Vec3)> =
        from.iter().zip(to).filter_map(|(a, b)| Some((a.try_normalize(1e-9)?, b.try_normalize(1e-9)?))).collect();
    let Some(&(a0, b0)) = pairs.first() else {
        return Quat::identity();
    };
    if pairs.iter().all(|(a, b)| (a - b).norm() < 1e-12) {
        // Already aligned: exact, where the SVD below is only accurate to ~1e-8 rad.
        return Quat::identity();
    }
    let mut h = Mat3::zeros();
    for (a, b) in &pairs {
        h += b * a.transpose();
    }
    let svd = h.svd(true, true);
    let rank = svd.singular_values.iter().filter(|s| **s > 1e-6).count();
    if rank >= 2
        && let (Some(u), Some(v_t)) = (svd.u, svd.v_t)
    {
        // A reflection is undone along the weakest singular direction (nalgebra does not sort
        // singular values, so find it).
        let weakest = svd.singular_values.imin();
        let mut signs = Vec3::repeat(1.0);
        signs[weakest] = (u * v_t).determinant().signum();
        let r = u * Mat3::from_diagonal(&signs) * v_t;
        return Quat::from_matrix(&r);
    }
    shortest_arc(&a0, &b0)
}

/// The smallest rotation taking direction `a` to direction `b` (both non-zero).
pub fn shortest_arc(a: &Vec3, b: &Vec3) -> Quat {
    Quat::rotation_between(a, b).unwrap_or_else(|| {
        // Opposite directions: half a turn about any axis perpendicular to `a`.
        let helper = if a.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
        let axis = Unit::new_normalize(a.cross(&helper));
        Quat::from_axis_angle(&axis, std::f64::consts::PI)
    })
}

/// sin and cos of half of `degrees` — a rotation quaternion's components — without a call into
/// libm and without branches, so that a loop over many angles vectorises (BVH reading computes
/// one per rotation channel value).
///
/// The angle is reduced exactly in degrees (to a quadrant and a remainder within ±45°), the
/// remainder turned to radians with one rounding, then Cephes' minimax polynomials for sin and
/// cos on [−π/4, π/4]: within 5e-16 of libm's `sin_cos` for angles within one turn (tested).
/// Valid for |degrees| < 2⁵⁰; [`half_angle_sin_cos_all`] falls back to libm from 10¹⁵ on.
#[inline(always)]
pub fn half_angle_sin_cos(degrees: f64) -> (f64, f64) {
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5·2⁵²: adding and subtracting it rounds to an integer.
    const S: [f64; 6] = [
        1.5896230157654656e-10,
        -2.5050747762857807e-08,
        2.7557313621385722e-06,
        -0.0001984126982958954,
        0.008333333333322118,
        -0.1666666666666663,
    ];
    const C: [f64; 6] = [
        -1.1358536521387682e-11,
        2.087570084197473e-09,
        -2.755731417929674e-07,
        2.4801587288851704e-05,
        -0.0013888888888873056,
        0.041666666666666595,
    ];
    let half = degrees * 0.5;
    let q = (half * (1.0 / 90.0) + ROUND) - ROUND;
    // Exact: q·90 is, and half lies within 45 of it (Sterbenz).
    let r = (half - q * 90.0) * (std::f64::consts::PI / 180.0);
    let z = r * r;
    let poly = |c: &[f64; 6]| c.iter().fold(0.0, |acc, k| acc * z + k);
    let sin = r + r * z * poly(&S);
    let cos = 1.0 - 0.5 * z + z * z * poly(&C);
    // The quadrant q mod 4, as m ∈ {−2, −1, 0, 1, 2}.
    let m = q - 4.0 * ((q * 0.25 + ROUND) - ROUND);
    let odd = m.abs() == 1.0;
    let (s, c) = if odd { (cos, sin) } else { (sin, cos) };
    let s = if (0.0..=1.5).contains(&m) { s } else { -s };
    let c = if (-1.5..=0.5).contains(&m) { c } else { -c };
    (s, c)
}

/// [`half_angle_sin_cos`] of every value of `degrees` into `sin` and `cos`.
pub fn half_angle_sin_cos_all(degrees: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    // Compiled for the CPU's widest vector extension (pulp's run-time dispatch), so that the
    // branch-free polynomial runs on eight (AVX-512) or four (AVX2) angles at once.
    struct All<'a> {
        degrees: &'a [f64],
        sin: &'a mut [f64],
        cos: &'a mut [f64],
    }
    impl pulp::WithSimd for All<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _: S) {
            for ((d, s), c) in self.degrees.iter().zip(self.sin.iter_mut()).zip(self.cos.iter_mut()) {
                (*s, *c) = half_angle_sin_cos(*d);
            }
        }
    }
    pulp::Arch::new().dispatch(All { degrees, sin: &mut *sin, cos: &mut *cos });
    for ((d, s), c) in degrees.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        if d.abs() >= 1e15 {
            (*s, *c) = (d.to_radians() / 2.0).sin_cos();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sparse product against nalgebra's full Hamilton product, on random quaternions and
    /// angles about every axis.
    #[test]
    fn sparse_axis_product_is_the_full_product() {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..20_000 {
            let q = Quat::new_normalize(nalgebra::Quaternion::new(next(), next(), next(), next()));
            for axis in [Axis::X, Axis::Y, Axis::Z] {
                let (s, c) = half_angle_sin_cos(next() * 720.0);
                let want = q * axis.rotation_from_half(s, c);
                let got = axis.then_rotate_by_half(q, s, c);
                assert_eq!(got.coords, want.coords, "{axis:?}");
            }
        }
    }

    #[test]
    fn half_angle_sin_cos_matches_libm() {
        let mut worst = 0.0f64;
        let mut angles: Vec<f64> = (-200_000..200_000).map(|i| f64::from(i) * 0.0137).collect();
        angles.extend([0.0, -0.0, 90.0, 180.0, -180.0, 270.0, 360.0, 720.0, -45.0, 1e6 + 0.3, 3e15, -1e300]);
        let (mut s, mut c) = (vec![0.0; angles.len()], vec![0.0; angles.len()]);
        half_angle_sin_cos_all(&angles, &mut s, &mut c);
        // The vectorised pass gives the scalar function's values exactly (same operations).
        for ((d, s), c) in angles.iter().zip(&s).zip(&c) {
            if d.abs() < 1e15 {
                assert_eq!((s.to_bits(), c.to_bits()), {
                    let (ws, wc) = half_angle_sin_cos(*d);
                    (ws.to_bits(), wc.to_bits())
                });
            }
        }
        for ((d, s), c) in angles.iter().zip(&s).zip(&c) {
            let (ws, wc) = (d.to_radians() / 2.0).sin_cos();
            // libm's own reduction of d·π/180 errs by about |d|·1e-18.
            let bound = 3e-16 + d.abs() * 4e-18;
            let e = (s - ws).abs().max((c - wc).abs());
            assert!(e <= bound, "{d}°: ({s}, {c}) vs ({ws}, {wc})");
            if d.abs() <= 360.0 {
                worst = worst.max(e);
            }
        }
        assert!(worst < 5e-16, "{worst}");
        // Quadrant boundaries exactly.
        assert_eq!(half_angle_sin_cos(180.0), (1.0, 0.0));
        assert_eq!(half_angle_sin_cos(-180.0), (-1.0, 0.0));
        assert_eq!(half_angle_sin_cos(360.0).1, -1.0);
        assert_eq!(half_angle_sin_cos(0.0), (0.0, 1.0));
    }

    #[test]
    fn order_names_round_trip() {
        for o in RotationOrder::ALL {
            assert_eq!(o.to_string().parse::<RotationOrder>(), Ok(o));
        }
        assert!("XXY".parse::<RotationOrder>().is_err());
        assert_eq!(RotationOrder::completing(&[Axis::Z]), Some(RotationOrder::Zxy));
        assert_eq!(RotationOrder::completing(&[Axis::Y, Axis::Y]), None);
    }

    #[test]
    fn gimbal_lock_decomposes_to_same_rotation() {
        for o in RotationOrder::ALL {
            for mid in [90.0, -90.0] {
                let q = euler_to_quat(o, [30.0, mid, 40.0]);
                let e = quat_to_euler(o, &q);
                let back = euler_to_quat(o, e);
                assert!(q.angle_to(&back) < 1e-6, "{o} {mid}: {e:?}");
                assert!(e[2].abs() < 1e-9);
            }
        }
    }

    #[test]
    fn six_d_round_trip_and_degenerate() {
        let m = euler_to_matrix(RotationOrder::Zyx, [30.0, -45.0, 60.0]);
        let back = matrix_from_6d(matrix_to_6d(&m)).unwrap();
        assert!((m - back).abs().max() < 1e-12);
        assert!(matrix_from_6d([1.0, 0.0, 0.0, 2.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn best_rotation_recovers_known_rotation() {
        let r = euler_to_quat(RotationOrder::Xyz, [10.0, 20.0, 30.0]);
        let from = [Vec3::new(1.0, 0.2, 0.0), Vec3::new(0.0, 1.0, 0.3), Vec3::new(0.1, 0.0, 1.0)];
        let to: Vec<Vec3> = from.iter().map(|v| r * v).collect();
        assert!(best_rotation(&from, &to).angle_to(&r) < 1e-9);
        // One pair: the shortest arc.
        let one = best_rotation(&from[..1], &to[..1]);
        assert!(((one * from[0].normalize()) - to[0].normalize()).norm() < 1e-9);
        assert_eq!(best_rotation(&[], &[]), Quat::identity());
        let opposite = shortest_arc(&Vec3::x(), &-Vec3::x());
        assert!((opposite * Vec3::x() + Vec3::x()).norm() < 1e-12);
    }

    #[test]
    fn slerp_takes_short_arc_and_hits_ends() {
        let a = Axis::Z.rotation(10.0);
        let b = Quat::new_unchecked(-Axis::Z.rotation(50.0).into_inner());
        assert!(slerp(&a, &b, 0.0).angle_to(&a) < 1e-12);
        assert!(slerp(&a, &b, 1.0).angle_to(&b) < 1e-12);
        assert!(slerp(&a, &b, 0.5).angle_to(&Axis::Z.rotation(30.0)) < 1e-12);
    }
}
