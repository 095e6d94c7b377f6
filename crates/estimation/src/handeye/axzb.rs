//! `A_i X = Z B_i` solvers on the stations directly (simultaneous robot-world and hand-eye calibration):
//! Dornaika–Horaud 1998 (quaternions), Shah 2013 and Li 2010 (Kronecker products).

use super::HandEyeError;
use super::quat;
use geometry::{Mat3, Pose, Vec3};
use nalgebra::{Matrix4, SMatrix, SVector, Translation3, UnitQuaternion, Vector4};

type Mat9 = SMatrix<f64, 9, 9>;
type Vec9 = SVector<f64, 9>;

/// The 3×3 matrix of a column-major 9-vector.
fn unvec9(v: &Vec9) -> Mat3 {
    Mat3::from_column_slice(v.as_slice())
}

/// The least-squares translations `(t_X, t_Z)` of `A_i X = Z B_i` given both rotations:
/// `R_{A_i} t_X − t_Z = R_Z t_{B_i} − t_{A_i}` (normal equations, 6×6).
pub fn translations(a: &[Pose], b: &[Pose], rz: &Mat3) -> Result<(Vec3, Vec3), HandEyeError> {
    let n = a.len() as f64;
    // [Σ RᵀR = nI, −Σ Rᵀ; −Σ R, nI] [t_X; t_Z] = [Σ Rᵀ c; −Σ c], c = R_Z t_B − t_A.
    let mut sum_r = Mat3::zeros();
    let mut g1 = Vec3::zeros();
    let mut g2 = Vec3::zeros();
    for (ai, bi) in a.iter().zip(b) {
        let ra = ai.rotation.to_rotation_matrix().into_inner();
        let c = rz * bi.translation.vector - ai.translation.vector;
        sum_r += ra;
        g1 += ra.transpose() * c;
        g2 -= c;
    }
    let mut h = SMatrix::<f64, 6, 6>::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Mat3::identity() * n));
    h.fixed_view_mut::<3, 3>(3, 3).copy_from(&(Mat3::identity() * n));
    h.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-sum_r.transpose()));
    h.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-sum_r));
    let mut g = SVector::<f64, 6>::zeros();
    g.fixed_rows_mut::<3>(0).copy_from(&g1);
    g.fixed_rows_mut::<3>(3).copy_from(&g2);
    let s = h.cholesky().ok_or(HandEyeError::Degenerate("the translation system is singular"))?.solve(&g);
    Ok((Vec3::new(s[0], s[1], s[2]), Vec3::new(s[3], s[4], s[5])))
}

/// Quaternions of `A_i` and `B_i` with signs made consistent, so that `q_{A_i} ⊗ q_X = s q_Z ⊗ q_{B_i}` holds
/// with one sign `s` for all stations. The relative rotations `A_0⁻¹ A_i` and `B_0⁻¹ B_i` are conjugate, so
/// their scalar parts must agree in sign; a reference station far (in angle) from `i` is used.
fn consistent_quaternions(a: &[Pose], b: &[Pose]) -> Vec<(Vector4<f64>, Vector4<f64>)> {
    let mut out: Vec<(Vector4<f64>, Vector4<f64>)> =
        a.iter().zip(b).map(|(ai, bi)| (quat::wxyz(&ai.rotation), quat::wxyz(&bi.rotation))).collect();
    let conj = |q: &Vector4<f64>| Vector4::new(q[0], -q[1], -q[2], -q[3]);
    for i in 1..out.len() {
        // The reference: the already-signed station whose relative rotation is the clearest (|w| largest).
        let mut best = (0usize, -1.0, 0.0, 0.0);
        for j in 0..i {
            let c = quat::mul(&conj(&out[j].0), &out[i].0)[0];
            let d = quat::mul(&conj(&out[j].1), &out[i].1)[0];
            let score = c.abs().min(d.abs());
            if score > best.1 {
                best = (j, score, c, d);
            }
            if score > 0.5 {
                break;
            }
        }
        if best.2 * best.3 < 0.0 {
            out[i].1 = -out[i].1;
        }
    }
    out
}

/// The rms rotation misfit (radians, approximately) of the best `R_A R_X = R_Z R_B` over all stations:
/// `Σ ‖Q(q_A) q_X − W(q_B) q_Z‖² = 2(n − σ_max(N))` for unit `q_X`, `q_Z`, and a quaternion error is half the
/// angle.
pub fn rotation_fit_rms(a: &[Pose], b: &[Pose]) -> f64 {
    let qs = consistent_quaternions(a, b);
    let mut nmat = Matrix4::zeros();
    for (qa, qb) in &qs {
        nmat += quat::left(qa).transpose() * quat::right(qb);
    }
    let n = a.len().max(1) as f64;
    let s = nmat.singular_values().max();
    2.0 * (2.0 * (n - s).max(0.0) / n).sqrt()
}

/// Dornaika–Horaud 1998 closed form: `(q_X, q_Z)` minimises `Σ ‖Q(q_A) q_X − W(q_B) q_Z‖²` over unit
/// 8-vectors: the top singular vectors of `N = Σ Q(q_A)ᵀ W(q_B)` (4×4), since the stacked normal matrix is
/// `[[nI, −N], [−Nᵀ, nI]]`. Translations by [`translations`].
pub fn dornaika_horaud(a: &[Pose], b: &[Pose]) -> Result<(Pose, Pose), HandEyeError> {
    let qs = consistent_quaternions(a, b);
    let mut nmat = Matrix4::zeros();
    for (qa, qb) in &qs {
        nmat += quat::left(qa).transpose() * quat::right(qb);
    }
    let svd = nmat.svd(true, true);
    let k = svd.singular_values.imax();
    let (u, v_t) = (
        svd.u.ok_or(HandEyeError::Degenerate("Dornaika-Horaud: SVD failed"))?,
        svd.v_t.ok_or(HandEyeError::Degenerate("Dornaika-Horaud: SVD failed"))?,
    );
    let qx: Vector4<f64> = u.column(k).into_owned();
    let qz: Vector4<f64> = v_t.row(k).transpose().into_owned();
    let rx = quat::from_wxyz(&qx);
    let rz = quat::from_wxyz(&qz);
    finish(a, b, rx, rz)
}

/// Shah 2013: the null vector of `[I ⊗ R_A, −(R_Bᵀ ⊗ I)]` (Kronecker, column-major `vec`), computed as the
/// top singular vectors of `M = Σ R_Bᵀ ⊗ R_Aᵀ` (9×9); both halves rescaled to `det = +1` and projected on
/// SO(3). Translations by [`translations`].
pub fn shah(a: &[Pose], b: &[Pose]) -> Result<(Pose, Pose), HandEyeError> {
    let mut m = Mat9::zeros();
    for (ai, bi) in a.iter().zip(b) {
        let ra = ai.rotation.to_rotation_matrix().into_inner();
        let rb = bi.rotation.to_rotation_matrix().into_inner();
        add_kron_rbt_rat(&mut m, &ra, &rb, 1.0);
    }
    let svd = m.svd(true, true);
    let k = svd.singular_values.imax();
    let u = svd.u.ok_or(HandEyeError::Degenerate("Shah: SVD failed"))?;
    let v_t = svd.v_t.ok_or(HandEyeError::Degenerate("Shah: SVD failed"))?;
    let vx = unvec9(&u.column(k).into_owned());
    let vz = unvec9(&v_t.row(k).transpose().into_owned());
    let rx = scaled_rotation(&vx)?;
    let rz = scaled_rotation(&vz)?;
    finish(a, b, quat::of_rotation(&rx), quat::of_rotation(&rz))
}

/// `m += w · (R_Bᵀ ⊗ R_Aᵀ)`: block `(i, j)` is `R_B[j, i] R_Aᵀ`.
fn add_kron_rbt_rat(m: &mut Mat9, ra: &Mat3, rb: &Mat3, w: f64) {
    let rat = ra.transpose();
    for i in 0..3 {
        for j in 0..3 {
            let s = w * rb[(j, i)];
            let mut blk = m.fixed_view_mut::<3, 3>(3 * i, 3 * j);
            blk += rat * s;
        }
    }
}

/// `α V` projected on SO(3), with `α = sign(det V) / |det V|^{1/3}` (Shah's normalisation).
fn scaled_rotation(v: &Mat3) -> Result<Mat3, HandEyeError> {
    let det = v.determinant();
    if !det.is_finite() || det.abs() <= 1e-300 {
        return Err(HandEyeError::Degenerate("the rotation null vector is singular"));
    }
    let alpha = det.signum() / det.abs().cbrt();
    Ok(geometry::rotation::nearest_rotation(&(v * alpha)))
}

/// Li 2010: rotations and translations in one linear least-squares system (24 unknowns
/// `vec R_X, vec R_Z, t_X, t_Z`): `(I ⊗ R_A) vec R_X − (R_Bᵀ ⊗ I) vec R_Z = 0` and
/// `R_A t_X − t_Z − (t_Bᵀ ⊗ I) vec R_Z = −t_A`; the rotations are then projected on SO(3).
pub fn li(a: &[Pose], b: &[Pose]) -> Result<(Pose, Pose), HandEyeError> {
    let n = a.len() as f64;
    let mut h = SMatrix::<f64, 24, 24>::zeros();
    let mut g = SVector::<f64, 24>::zeros();
    let mut m = Mat9::zeros();
    let mut zz = Mat3::zeros(); // Σ t_B t_Bᵀ
    let mut z_tx = SMatrix::<f64, 9, 3>::zeros(); // −Σ t_B ⊗ R_A
    let mut z_tz = SMatrix::<f64, 9, 3>::zeros(); // Σ t_B ⊗ I
    let mut tx_tz = Mat3::zeros(); // −Σ R_Aᵀ
    let mut gz = Vec9::zeros(); // Σ t_B ⊗ t_A
    let mut gtx = Vec3::zeros(); // −Σ R_Aᵀ t_A
    let mut gtz = Vec3::zeros(); // Σ t_A
    for (ai, bi) in a.iter().zip(b) {
        let ra = ai.rotation.to_rotation_matrix().into_inner();
        let rb = bi.rotation.to_rotation_matrix().into_inner();
        let (ta, tb) = (ai.translation.vector, bi.translation.vector);
        add_kron_rbt_rat(&mut m, &ra, &rb, 1.0);
        zz += tb * tb.transpose();
        for j in 0..3 {
            let mut blk = z_tx.fixed_view_mut::<3, 3>(3 * j, 0);
            blk -= ra * tb[j];
            let mut blk = z_tz.fixed_view_mut::<3, 3>(3 * j, 0);
            blk += Mat3::identity() * tb[j];
            let mut gb = gz.fixed_rows_mut::<3>(3 * j);
            gb += ta * tb[j];
        }
        tx_tz -= ra.transpose();
        gtx -= ra.transpose() * ta;
        gtz += ta;
    }
    h.fixed_view_mut::<9, 9>(0, 0).copy_from(&(Mat9::identity() * n));
    h.fixed_view_mut::<9, 9>(0, 9).copy_from(&(-m));
    h.fixed_view_mut::<9, 9>(9, 0).copy_from(&(-m.transpose()));
    let mut zzk = Mat9::identity() * n;
    for i in 0..3 {
        for j in 0..3 {
            let mut blk = zzk.fixed_view_mut::<3, 3>(3 * i, 3 * j);
            blk += Mat3::identity() * zz[(i, j)];
        }
    }
    h.fixed_view_mut::<9, 9>(9, 9).copy_from(&zzk);
    h.fixed_view_mut::<9, 3>(9, 18).copy_from(&z_tx);
    h.fixed_view_mut::<3, 9>(18, 9).copy_from(&z_tx.transpose());
    h.fixed_view_mut::<9, 3>(9, 21).copy_from(&z_tz);
    h.fixed_view_mut::<3, 9>(21, 9).copy_from(&z_tz.transpose());
    h.fixed_view_mut::<3, 3>(18, 18).copy_from(&(Mat3::identity() * n));
    h.fixed_view_mut::<3, 3>(21, 21).copy_from(&(Mat3::identity() * n));
    h.fixed_view_mut::<3, 3>(18, 21).copy_from(&tx_tz);
    h.fixed_view_mut::<3, 3>(21, 18).copy_from(&tx_tz.transpose());
    g.fixed_rows_mut::<9>(9).copy_from(&gz);
    g.fixed_rows_mut::<3>(18).copy_from(&gtx);
    g.fixed_rows_mut::<3>(21).copy_from(&gtz);
    let s = h.cholesky().ok_or(HandEyeError::Degenerate("Li: the linear system is singular"))?.solve(&g);
    let vx = unvec9(&s.fixed_rows::<9>(0).into_owned());
    let vz = unvec9(&s.fixed_rows::<9>(9).into_owned());
    let rx = geometry::rotation::nearest_rotation(&vx);
    let rz = geometry::rotation::nearest_rotation(&vz);
    let tx = Vec3::new(s[18], s[19], s[20]);
    let tz = Vec3::new(s[21], s[22], s[23]);
    if !(rx.iter().chain(rz.iter()).chain(tx.iter()).chain(tz.iter()).all(|v| v.is_finite())) {
        return Err(HandEyeError::Degenerate("Li: the linear system is singular"));
    }
    Ok((
        Pose::from_parts(Translation3::from(tx), quat::of_rotation(&rx)),
        Pose::from_parts(Translation3::from(tz), quat::of_rotation(&rz)),
    ))
}

fn finish(
    a: &[Pose],
    b: &[Pose],
    rx: UnitQuaternion<f64>,
    rz: UnitQuaternion<f64>,
) -> Result<(Pose, Pose), HandEyeError> {
    let (tx, tz) = translations(a, b, &rz.to_rotation_matrix().into_inner())?;
    Ok((Pose::from_parts(Translation3::from(tx), rx), Pose::from_parts(Translation3::from(tz), rz)))
}
