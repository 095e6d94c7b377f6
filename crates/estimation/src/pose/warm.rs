//! The tracking loop's refinement: Gauss–Newton warm-started from the previous frame's pose, for a fixed
//! number of points, on plain arrays.
//!
//! It takes the steps of [`super::refine::refine`] while those are plain Gauss–Newton steps that each lower
//! the cost (the tracking case: a start one frame away), with the same tests for stopping, and gives up
//! (`None`) wherever that routine would damp a step, so that the caller can run it instead. What differs is
//! the working form, not the method:
//! - the rotation is kept as a quaternion `q` of any non-zero norm, each step composed as `q ← exp(ω/2) ⊗ q`,
//!   and the matrix formed from it by the homogeneous formula `R = I + (2/|q|²)(…)`, a rotation whatever
//!   `|q|`: one normalisation per call (of the result), none per step, and no matrix-to-quaternion
//!   conversion;
//! - the pixel Jacobian of each point in closed form, the interaction matrix scaled by the focal lengths:
//!   for the camera-frame perturbation `δ_c = (v, ω)` and `x = X/Z`, `y = Y/Z`, `m = f_x x + s y`,
//!   `∂u/∂δ_c = (f_x/Z, s/Z, −m/Z, −m y − s, f_x + m x, s x − f_x y)`,
//!   `∂v/∂δ_c = (0, f_y/Z, −f_y y/Z, −f_y (1 + y²), f_y x y, f_y x)`;
//! - the normal matrix accumulated as the upper triangle of an array and factored in place
//!   ([`Ldlt6::from_upper_rows`]).

use geometry::camera::in_front;
use geometry::simd::{Fused, MulAdd, Separate};
use geometry::{Intrinsics, Mat6, Point2, Point3, Pose, Vec3, Vec6};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};

use super::refine::PIVOT_FLOOR;
use crate::linalg::{Ldlt6, symmetric_from_upper};

/// A pose as a quaternion `(w, x, y, z)` of any non-zero norm (the rotation of `q/|q|`) and a translation
/// (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
struct QuatPose {
    q: [f64; 4],
    t: Vec3,
}

impl QuatPose {
    /// The rotation matrix of `q/|q|` (rows), `I + (2/|q|²)(…)`: orthonormal to rounding for any non-zero `q`.
    #[inline]
    fn rotation(&self) -> [[f64; 3]; 3] {
        let [w, x, y, z] = self.q;
        let s = 2.0 / (w * w + x * x + y * y + z * z);
        let (xs, ys, zs) = (x * s, y * s, z * s);
        let (wx, wy, wz) = (w * xs, w * ys, w * zs);
        let (xx, xy, xz) = (x * xs, x * ys, x * zs);
        let (yy, yz, zz) = (y * ys, y * zs, z * zs);
        [
            [1.0 - (yy + zz), xy - wz, xz + wy],
            [xy + wz, 1.0 - (xx + zz), yz - wx],
            [xz - wy, yz + wx, 1.0 - (xx + yy)],
        ]
    }

    /// The pose moved by the camera-frame perturbation `δ_c = (v, ω)`: `(exp(ω/2) ⊗ q, exp([ω]×) t + v)`.
    #[inline]
    fn retract(&self, delta: &Vec6) -> Self {
        let w = Vec3::new(delta[3], delta[4], delta[5]);
        let theta2 = w.norm_squared();
        // cos(θ/2) and sin(θ/2)/θ; below 0.01 rad by their series to θ⁴ (first omitted terms below 3e-17).
        let (c, s) = if theta2 < 1e-4 {
            let t4 = theta2 * theta2;
            (1.0 - theta2 / 8.0 + t4 / 384.0, 0.5 - theta2 / 48.0 + t4 / 3840.0)
        } else {
            let theta = theta2.sqrt();
            ((0.5 * theta).cos(), (0.5 * theta).sin() / theta)
        };
        let u = w * s;
        let [qw, qx, qy, qz] = self.q;
        let qv = Vec3::new(qx, qy, qz);
        // Hamilton product (c, u) ⊗ (qw, qv).
        let pw = c * qw - u.dot(&qv);
        let pv = qv * c + u * qw + u.cross(&qv);
        // exp([ω]×) t = t + 2c (u × t) + 2 u × (u × t), the rotation of the unit quaternion (c, u).
        let ut = u.cross(&self.t);
        let t = self.t + (ut * c + u.cross(&ut)) * 2.0 + Vec3::new(delta[0], delta[1], delta[2]);
        Self { q: [pw, pv.x, pv.y, pv.z], t }
    }

    /// Whether every point of `model` is in front of the camera: the sign of its depth `z = r₃·p + t_z`
    /// (the third row of [`Self::rotation`]), computed as `z |q|²/2` to skip the division.
    #[inline]
    fn all_in_front<const N: usize>(&self, model: &[Point3; N]) -> bool {
        let [w, x, y, z] = self.q;
        let h = 0.5 * (w * w + x * x + y * y + z * z);
        let row = [x * z - w * y, y * z + w * x, h - (x * x + y * y)];
        let tz = self.t.z * h;
        let mut ok = true;
        for p in model {
            ok &= in_front(row[0] * p.x + row[1] * p.y + row[2] * p.z + tz);
        }
        ok
    }

    /// The [`Pose`], with the quaternion normalised.
    fn to_pose(self) -> Pose {
        let [w, x, y, z] = self.q;
        let n = (w * w + x * x + y * y + z * z).sqrt();
        let q = UnitQuaternion::new_unchecked(Quaternion::new(w / n, x / n, y / n, z / n));
        Pose::from_parts(Translation3::from(self.t), q)
    }
}

/// The camera-frame point `R p + t`.
#[inline]
fn apply(r: &[[f64; 3]; 3], t: &Vec3, p: &Point3) -> Vec3 {
    Vec3::new(
        r[0][0] * p.x + r[0][1] * p.y + r[0][2] * p.z + t.x,
        r[1][0] * p.x + r[1][1] * p.y + r[1][2] * p.z + t.y,
        r[2][0] * p.x + r[2][1] * p.y + r[2][2] * p.z + t.z,
    )
}

/// Normal equations of the camera-frame perturbation at a pose: the upper triangle of `JᵀJ` (rows, px²), the
/// gradient `Jᵀr` and the sum of squared residuals; `None` when a point is not in front of the camera or the
/// sum is not finite.
///
/// Two passes: the stacked `2N × 6` Jacobian is written column by column (each column the `N` pixel pairs),
/// then every entry of `JᵀJ` and `Jᵀr` is one dot product of columns. Accumulating rank-one updates point by
/// point instead keeps 28 running sums, more than the registers, and measured twice the instructions.
#[cfg(test)]
fn normal_equations<const N: usize>(
    k: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    pose: &QuatPose,
) -> Option<Normal> {
    let mut out = Normal::EMPTY;
    fill_normal_equations::<N, Separate>(k, model, image, pose, &mut out).then_some(out)
}

/// The normal equations at a pose, filling a buffer in place (no copies of the 6×6 array in the loop);
/// `false` when a point is not in front of the camera or the sum is not finite. The dot products' `a·b + c`
/// is `M`'s (fused in the AVX2 and FMA build, [`geometry::simd`]).
#[inline(always)]
fn fill_normal_equations<const N: usize, M: MulAdd>(
    k: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    pose: &QuatPose,
    out: &mut Normal,
) -> bool {
    let r = pose.rotation();
    let (fx, fy, sk) = (k.fx, k.fy, k.skew);
    let mut cols = [[[0.0f64; 2]; N]; 6];
    let mut res = [[0.0f64; 2]; N];
    for (i, (p, o)) in model.iter().zip(image).enumerate() {
        let c = apply(&r, &pose.t, p);
        if !in_front(c.z) {
            return false;
        }
        let iz = 1.0 / c.z;
        let (x, y) = (c.x * iz, c.y * iz);
        let m = fx * x + sk * y;
        res[i] = [m + k.cx - o.x, fy * y + k.cy - o.y];
        cols[0][i] = [fx * iz, 0.0];
        cols[1][i] = [sk * iz, fy * iz];
        cols[2][i] = [-m * iz, -fy * y * iz];
        cols[3][i] = [-m * y - sk, -fy * (1.0 + y * y)];
        cols[4][i] = [fx + m * x, fy * x * y];
        cols[5][i] = [sk * x - fx * y, fy * x];
    }
    let dot = |a: &[[f64; 2]; N], b: &[[f64; 2]; N]| {
        let (mut s0, mut s1) = (0.0, 0.0);
        for (p, q) in a.iter().zip(b) {
            s0 = M::mul_add(p[0], q[0], s0);
            s1 = M::mul_add(p[1], q[1], s1);
        }
        s0 + s1
    };
    for a in 0..6 {
        for b in a..6 {
            out.h[a][b] = dot(&cols[a], &cols[b]);
        }
        out.g[a] = dot(&cols[a], &res);
    }
    out.sse = dot(&res, &res);
    out.sse.is_finite()
}

/// Normal equations of the camera-frame perturbation: the upper triangle of `JᵀJ` (rows `i`, columns `i..6`,
/// px² per unit²), the gradient `Jᵀr` (px per unit) and the sum of squared residuals (px²).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Normal {
    h: [[f64; 6]; 6],
    g: [f64; 6],
    sse: f64,
}

impl Normal {
    const EMPTY: Self = Self { h: [[0.0; 6]; 6], g: [0.0; 6], sse: 0.0 };

    /// The sum of squares after the Gauss–Newton step `δ = −H⁻¹g` as the linearised model predicts it,
    /// `sse + gᵀδ` (`‖r + Jδ‖²`, clamped at 0); `None` if not finite.
    #[inline]
    fn predicted_sse(&self, delta: &Vec6) -> Option<f64> {
        let sse = (self.sse + Vec6::from(self.g).dot(delta)).max(0.0);
        sse.is_finite().then_some(sse)
    }
}

/// The sum of squared pixel residuals at a pose (px²); infinite when a point is not in front of the camera.
fn sum_squares<const N: usize>(
    k: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    pose: &QuatPose,
) -> f64 {
    let r = pose.rotation();
    let mut sse = 0.0;
    for (p, o) in model.iter().zip(image) {
        let c = apply(&r, &pose.t, p);
        if !in_front(c.z) {
            return f64::INFINITY;
        }
        let iz = 1.0 / c.z;
        let (x, y) = (c.x * iz, c.y * iz);
        let (r0, r1) = (k.fx * x + k.skew * y + k.cx - o.x, k.fy * y + k.cy - o.y);
        sse += r0 * r0 + r1 * r1;
    }
    if sse.is_finite() { sse } else { f64::INFINITY }
}

/// The outcome of [`refine`] (its normal matrix, when asked for, is written where the caller says).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Warm {
    /// The refined `camera_T_model`.
    pub pose: Pose,
    /// Sum of squared pixel residuals at `pose`, px².
    pub sse: f64,
    /// Accepted iterations.
    pub iterations: usize,
}

/// The size of a perturbation: `|ω| + |v| / depth` (radians; metres per metre of distance).
#[inline]
fn scaled_norm(delta: &Vec6, depth: f64) -> f64 {
    delta.fixed_rows::<3>(0).norm() / depth + delta.fixed_rows::<3>(3).norm()
}

/// Gauss–Newton from `start` with the stopping rules of [`super::refine::refine`] (`step_tolerance`, and
/// `fast_tolerance` while the steps shrink tenfold); `None` (the caller then runs that routine) when a point
/// is not in front of the camera, a normal matrix cannot be factored, a step does not lower the cost, the
/// start is not a finite pose, or `max_iterations` pass without convergence. With `predict_final_cost` the
/// cost after the last, small step is the linearised model's ([`Normal::predicted_sse`]) instead of one
/// more evaluation of the reprojection (only the points' depths are computed, to keep them in front).
///
/// Run-time dispatched ([`geometry::simd`]): built for AVX2 with fused multiply-adds where the CPU has them,
/// the baseline build otherwise; the two agree to rounding (tested).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn refine<const N: usize>(
    k: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    start: &Pose,
    max_iterations: usize,
    step_tolerance: f64,
    fast_tolerance: f64,
    predict_final_cost: bool,
    normal: Option<&mut Mat6>,
) -> Option<Warm> {
    let args = (max_iterations, step_tolerance, fast_tolerance, predict_final_cost);
    #[cfg(target_arch = "x86_64")]
    if geometry::simd::avx2_fma() {
        // SAFETY: the CPU has AVX2 and FMA (checked just above).
        return unsafe { refine_avx2_fma(k, model, image, start, args, normal) };
    }
    refine_with::<N, Separate>(k, model, image, start, args, normal)
}

/// [`refine_with`] built for AVX2 and FMA, with fused multiply-adds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn refine_avx2_fma<const N: usize>(
    k: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    start: &Pose,
    args: (usize, f64, f64, bool),
    normal: Option<&mut Mat6>,
) -> Option<Warm> {
    refine_with::<N, Fused>(k, model, image, start, args, normal)
}

/// [`refine`] with the multiply-add `M`; `args` = (max_iterations, step_tolerance, fast_tolerance,
/// predict_final_cost).
#[inline(always)]
fn refine_with<const N: usize, M: MulAdd>(
    k: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
    start: &Pose,
    args: (usize, f64, f64, bool),
    normal: Option<&mut Mat6>,
) -> Option<Warm> {
    let (max_iterations, step_tolerance, fast_tolerance, predict_final_cost) = args;
    let q = start.rotation.quaternion().coords;
    let q2 = q.norm_squared();
    let mut pose = QuatPose { q: [q.w, q.x, q.y, q.z], t: start.translation.vector };
    if !(q2 > 0.0 && q2.is_finite() && pose.t.iter().all(|v| v.is_finite())) {
        return None;
    }
    let depth = pose.t.norm().max(1e-9);
    let mut last_step: Option<f64> = None;
    // Two buffers, the current pose's and the candidate's, swapped by index.
    let mut bufs = [Normal::EMPTY; 2];
    let mut cur = 0;
    if !fill_normal_equations::<N, M>(k, model, image, &pose, &mut bufs[0]) {
        return None;
    }
    for iterations in 0..max_iterations {
        let now = &bufs[cur];
        if now.sse <= 1e-28 {
            return done(pose, &now.h, now.sse, iterations, normal);
        }
        let delta = -Ldlt6::from_upper_rows(&now.h, PIVOT_FLOOR)?.solve(&Vec6::from(now.g));
        let cand = pose.retract(&delta);
        let step = scaled_norm(&delta, depth);
        let fast = step < fast_tolerance && last_step.is_some_and(|p| step < 0.1 * p);
        if step < step_tolerance || fast {
            // The last, small step: only its cost is evaluated or predicted (kept out if it cannot be).
            if predict_final_cost
                && cand.all_in_front(model)
                && let Some(sse) = now.predicted_sse(&delta)
            {
                return done(cand, &now.h, sse, iterations + 1, normal);
            }
            let final_sse = sum_squares(k, model, image, &cand);
            return if final_sse.is_finite() {
                done(cand, &now.h, final_sse, iterations + 1, normal)
            } else {
                done(pose, &now.h, now.sse, iterations, normal)
            };
        }
        let sse = now.sse;
        let (a, b) = bufs.split_at_mut(1);
        let next = if cur == 0 { &mut b[0] } else { &mut a[0] };
        if !fill_normal_equations::<N, M>(k, model, image, &cand, next) || next.sse > sse {
            return None;
        }
        let decrease = sse - next.sse;
        pose = cand;
        cur = 1 - cur;
        last_step = Some(step);
        if step < step_tolerance || decrease <= 1e-12 * bufs[cur].sse {
            return done(pose, &bufs[cur].h, bufs[cur].sse, iterations + 1, normal);
        }
    }
    None
}

/// The outcome at `pose` with the normal matrix `h` (upper rows, mirrored into `normal` when given) and
/// the cost `sse` (`None` unless the diagonal is finite, which for a Gram matrix bounds every entry).
#[inline]
fn done(
    pose: QuatPose,
    h: &[[f64; 6]; 6],
    sse: f64,
    iterations: usize,
    normal: Option<&mut Mat6>,
) -> Option<Warm> {
    if !(0..6).all(|i| h[i][i].is_finite()) {
        return None;
    }
    if let Some(n) = normal {
        *n = symmetric_from_upper(h);
    }
    Some(Warm { pose: pose.to_pose(), sse, iterations })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::refine::{self, RigidPose};
    use proptest::prelude::*;

    fn rigid(p: &QuatPose) -> RigidPose {
        RigidPose { r: geometry::Mat3::from_fn(|i, j| p.rotation()[i][j]), t: p.t }
    }

    proptest! {
        #[test]
        fn the_quaternion_form_is_the_rotation_of_nalgebra_and_its_retraction_refines(
            q in prop::array::uniform4(-2.0..2.0f64),
            d in prop::array::uniform6(-0.3..0.3f64),
            t in prop::array::uniform3(-1.0..1.0f64),
        ) {
            let n2: f64 = q.iter().map(|v| v * v).sum();
            prop_assume!(n2 > 1e-3);
            let pose = QuatPose { q, t: Vec3::from(t) };
            let unit = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
            let r = rigid(&pose).r;
            prop_assert!((r - unit.to_rotation_matrix().into_inner()).norm() < 1e-14);
            // The retraction equals refine's matrix form, for steps above and below the series' range.
            for scale in [1.0, 1e-2, 1e-5] {
                let delta = Vec6::from(d) * scale;
                let expected = rigid(&pose).retract(&delta);
                let moved = rigid(&pose.retract(&delta));
                prop_assert!((moved.r - expected.r).norm() < 1e-14);
                prop_assert!((moved.t - expected.t).norm() < 1e-14);
            }
        }
    }

    proptest! {
        /// The AVX2 and FMA build (fused multiply-adds) and the baseline build track the same pose: poses
        /// equal to 1e-12 (m, and the quaternion), the costs to 1e-9 px², on random frames near a start.
        #[test]
        fn the_fused_build_tracks_the_poses_of_the_baseline_build(
            d in prop::array::uniform6(-0.02..0.02f64),
            noise in prop::array::uniform8(-0.3..0.3f64),
        ) {
            let k = Intrinsics::new(800.0, 790.0, 320.0, 240.0, 640, 480);
            let model = testkit::servo_frame::default_marks();
            let truth = geometry::se3::exp(&Vec6::new(0.01, -0.02, 0.75, 0.2, -0.1, 0.3));
            let image: [Point2; 4] = std::array::from_fn(|i| {
                let p = k.project_pinhole(&(truth * model[i])).unwrap();
                Point2::new(p.x + noise[2 * i], p.y + noise[2 * i + 1])
            });
            let start = truth * geometry::se3::exp(&Vec6::from(d));
            let args = (10, 1e-10, 1e-7, true);
            let (mut base_normal, mut fused_normal) = (Mat6::zeros(), Mat6::zeros());
            let base = refine_with::<4, Separate>(&k, &model, &image, &start, args, Some(&mut base_normal));
            let fused = refine_with::<4, Fused>(&k, &model, &image, &start, args, Some(&mut fused_normal));
            prop_assert!(base.is_some() && fused.is_some());
            if let (Some(b), Some(f)) = (base, fused) {
                prop_assert!((b.pose.translation.vector - f.pose.translation.vector).norm() < 1e-12);
                prop_assert!((b.pose.rotation.coords - f.pose.rotation.coords).norm() < 1e-12);
                prop_assert!((b.sse - f.sse).abs() < 1e-9);
                prop_assert!((base_normal - fused_normal).norm() <= 1e-12 * base_normal.norm());
            }
            #[cfg(target_arch = "x86_64")]
            if geometry::simd::avx2_fma() {
                // SAFETY: the CPU has AVX2 and FMA.
                let built = unsafe { refine_avx2_fma(&k, &model, &image, &start, args, None) };
                prop_assert_eq!(built, fused);
            }
        }
    }

    #[test]
    fn normal_equations_equal_refines_with_and_without_skew() {
        let model = testkit::servo_frame::default_marks();
        let image = [
            Point2::new(300.0, 200.0),
            Point2::new(340.0, 210.0),
            Point2::new(330.0, 260.0),
            Point2::new(290.0, 250.0),
        ];
        let pose = geometry::se3::exp(&Vec6::new(0.01, -0.02, 0.75, 0.2, -0.1, 0.3));
        let q = pose.rotation.quaternion().coords;
        let qp = QuatPose { q: [q.w, q.x, q.y, q.z], t: pose.translation.vector };
        for skew in [0.0, 2.5] {
            let k = Intrinsics { skew, ..Intrinsics::new(800.0, 790.0, 320.0, 240.0, 640, 480) };
            let Normal { h, g, sse: s } = normal_equations(&k, &model, &image, &qp).unwrap();
            let (he, ge, se) =
                refine::normal_equations(&k, &model, &image, &RigidPose::from_pose(&pose)).unwrap();
            let hm = Mat6::from_fn(|a, b| if a <= b { h[a][b] } else { h[b][a] });
            assert!((hm - he).norm() <= 1e-12 * he.norm(), "skew {skew}: {hm} vs {he}");
            assert!((Vec6::from(g) - ge).norm() <= 1e-12 * ge.norm().max(1.0));
            assert!((s - se).abs() <= 1e-12 * se);
            assert!((sum_squares(&k, &model, &image, &qp) - se).abs() <= 1e-12 * se);
        }
    }
}
