//! Grasp quality: the Ferrari–Canny epsilon metric with patch contacts and friction pyramids.
//!
//! Each contact is a planar patch (a convex polygon on a face, object frame) with the face's inward normal
//! `n`. Every patch vertex `p` carries a friction pyramid of `m` edges
//! `f_k = n + μ (cos θ_k t₁ + sin θ_k t₂)`, `θ_k = 2πk/m` (unit normal force, edges on the Coulomb cone);
//! its wrench is `w = (f, (p − c) × f / λ)` with `c` the centre of mass and `λ` the largest distance from `c`
//! to a vertex of the object (so forces and torques are comparable). The grasp wrench space is the convex hull
//! of all those wrenches (the L1 bound: total normal force ≤ 1) and
//! `ε = min_{‖u‖=1} max_i u·w_i` = the distance from the origin to the hull's boundary, or 0 when the origin is
//! not strictly inside (no force closure). The hull is exact ([`crate::hull`]). Two hard point contacts give
//! ε = 0 (no resistance to torsion about the grasp axis); patches give torsional friction.

use crate::hull::{Hull, HullError};
use geometry::{Point3, Vec3};

/// One contact: a convex patch and the face's inward unit normal (object frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// The patch's vertices (object frame, metres), in order around the patch.
    pub patch: Vec<Point3>,
    /// Inward unit normal of the contacted face (the direction of the normal force on the object).
    pub normal: Vec3,
    /// Index of the contacted face.
    pub face: usize,
}

/// The primitive wrenches `(f, (p − c) × f / λ)` of a set of contacts: `edges` friction-pyramid edges per
/// patch vertex, friction coefficient `mu`, centre of mass `com`, torque scale `lambda` (metres).
pub fn primitive_wrenches(
    contacts: &[Contact],
    mu: f64,
    edges: usize,
    com: &Point3,
    lambda: f64,
) -> Vec<[f64; 6]> {
    let mut out = Vec::with_capacity(contacts.iter().map(|c| c.patch.len()).sum::<usize>() * edges);
    for c in contacts {
        let n = c.normal.normalize();
        let (t1, t2) = geometry::polyhedron::plane_basis(&n);
        for p in &c.patch {
            let r = p - com;
            for k in 0..edges {
                let th = std::f64::consts::TAU * k as f64 / edges as f64;
                let f = n + (t1 * th.cos() + t2 * th.sin()) * mu;
                let t = r.cross(&f) / lambda;
                out.push([f.x, f.y, f.z, t.x, t.y, t.z]);
            }
        }
    }
    out
}

/// The Ferrari–Canny ε of a wrench set: the depth of the origin inside the wrench hull, 0 when the hull is
/// flat (rank < 6) or does not contain the origin strictly.
pub fn epsilon_of_wrenches(wrenches: &[[f64; 6]]) -> f64 {
    match Hull::new(wrenches, 0.0) {
        Ok(h) => h.depth(&[0.0; 6]).max(0.0),
        Err(HullError::Flat { .. }) => 0.0,
        Err(HullError::NonFinite) => 0.0,
    }
}

/// The ε of a grasp given its contacts (see the module documentation).
pub fn epsilon(contacts: &[Contact], mu: f64, edges: usize, com: &Point3, lambda: f64) -> f64 {
    epsilon_of_wrenches(&primitive_wrenches(contacts, mu, edges, com, lambda))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Unit cube of half side `a` centred on the origin, squeezed along x at the face centres by square
    /// pads of half size `p`.
    fn cube_contacts(a: f64, p: f64) -> Vec<Contact> {
        let patch = |x: f64| {
            if p == 0.0 {
                vec![Point3::new(x, 0.0, 0.0)]
            } else {
                vec![
                    Point3::new(x, -p, -p),
                    Point3::new(x, p, -p),
                    Point3::new(x, p, p),
                    Point3::new(x, -p, p),
                ]
            }
        };
        vec![
            Contact { patch: patch(a), normal: -Vec3::x(), face: 0 },
            Contact { patch: patch(-a), normal: Vec3::x(), face: 1 },
        ]
    }

    /// Support value of the wrench set in direction u.
    fn support(w: &[[f64; 6]], u: &[f64; 6]) -> f64 {
        w.iter().map(|x| (0..6).map(|i| x[i] * u[i]).sum::<f64>()).fold(f64::NEG_INFINITY, f64::max)
    }

    #[test]
    fn hard_point_contacts_and_frictionless_patches_give_zero() {
        let (a, com) = (0.05, Point3::origin());
        let lambda = a * 3f64.sqrt();
        // Two point contacts: every torque about x is (p × f)_x with p on the x axis: zero. Flat hull.
        assert_eq!(epsilon(&cube_contacts(a, 0.0), 0.5, 8, &com, lambda), 0.0);
        // Patches without friction: all forces along ±x, no force along y or z can be resisted.
        assert_eq!(epsilon(&cube_contacts(a, 0.01), 0.0, 8, &com, lambda), 0.0);
    }

    #[test]
    fn cube_squeezed_at_face_centres_matches_the_hand_derivation() {
        // Hand derivation. Contact at x = +a pushes f = (−1, μ cos θ, μ sin θ) at r = (a, σ₁p, σ₂p), so
        // τ_x = (r × f)_x = r_y f_z − r_z f_y = pμ(σ₁ sin θ − σ₂ cos θ). Its largest value over the 8 pyramid
        // edges (θ = kπ/4) and the 4 patch corners is pμ·max|sin θ ± cos θ| = √2 pμ, and the same holds at
        // x = −a. The hyperplane u = e_τx therefore supports the wrench set at √2 pμ/λ, so ε ≤ √2 pμ/λ.
        // For small pads torsion is the weakest direction: every other axis direction has a larger support
        // (force along x: 1; along y, z: μ; torque about y, z: (p + aμ)/λ), and the exact hull finds no closer
        // facet, so ε = √2 pμ/λ.
        let (a, p, mu) = (0.05, 0.01, 0.5);
        let com = Point3::origin();
        let lambda = a * 3f64.sqrt();
        let contacts = cube_contacts(a, p);
        let w = primitive_wrenches(&contacts, mu, 8, &com, lambda);
        let hand = 2f64.sqrt() * p * mu / lambda;
        let tx = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        assert!((support(&w, &tx) - hand).abs() < 1e-14);
        for (u, expected) in [
            ([1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0),
            ([0.0, 1.0, 0.0, 0.0, 0.0, 0.0], mu),
            ([0.0, 0.0, 0.0, 0.0, 1.0, 0.0], (p + a * mu) / lambda),
        ] {
            assert!((support(&w, &u) - expected).abs() < 1e-12, "{u:?}");
        }
        let eps = epsilon_of_wrenches(&w);
        assert!((eps - hand).abs() < 1e-12, "hull {eps} vs hand {hand}");
        // Wider pads resist torsion better: ε grows with p while torsion limits it.
        let eps2 = epsilon(&cube_contacts(a, 0.005), mu, 8, &com, lambda);
        assert!((eps2 - 2f64.sqrt() * 0.005 * mu / lambda).abs() < 1e-12);
    }

    #[test]
    fn epsilon_equals_the_minimum_support_over_sampled_directions() {
        // Independent check of the hull: ε ≤ support(u) for every unit u (exact inequality), and pattern
        // search on the sphere from 300 random starts comes down to ε (to 0.1 %; it stalls on kinks of the
        // piecewise-linear support function, so it approaches ε from above without reaching it exactly).
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for trial in 0..4 {
            let a = 0.04;
            let s = 0.3 + 0.4 * trial as f64 / 3.0;
            let off = rng.random_range(-0.02..0.02);
            let contacts = vec![
                Contact {
                    patch: vec![
                        Point3::new(a, off - 0.01, -0.008),
                        Point3::new(a, off + 0.01, -0.008),
                        Point3::new(a, off, 0.012),
                    ],
                    normal: -Vec3::x(),
                    face: 0,
                },
                Contact {
                    patch: vec![
                        Point3::new(-a, off - 0.01, -0.01),
                        Point3::new(-a, off + 0.01, -0.01),
                        Point3::new(-a, off + 0.01, 0.01),
                        Point3::new(-a, off - 0.01, 0.01),
                    ],
                    normal: Vec3::new(1.0, 0.1 * s, 0.0).normalize(),
                    face: 1,
                },
            ];
            let com = Point3::new(0.0, 0.003, -0.002);
            let w = primitive_wrenches(&contacts, s, 8, &com, 0.08);
            let eps = epsilon_of_wrenches(&w);
            assert!(eps > 0.0);
            let mut best = f64::INFINITY;
            for _ in 0..300 {
                let mut u: [f64; 6] = std::array::from_fn(|_| rng.random_range(-1.0..1.0f64));
                let mut step = 0.2;
                let norm = |u: &mut [f64; 6]| {
                    let n = u.iter().map(|v| v * v).sum::<f64>().sqrt();
                    u.iter_mut().for_each(|v| *v /= n);
                };
                norm(&mut u);
                let mut h = support(&w, &u);
                while step > 1e-9 {
                    let mut improved = false;
                    for i in 0..6 {
                        for sign in [-1.0, 1.0] {
                            let mut v = u;
                            v[i] += sign * step;
                            norm(&mut v);
                            let hv = support(&w, &v);
                            if hv < h {
                                (u, h, improved) = (v, hv, true);
                            }
                        }
                    }
                    if !improved {
                        step *= 0.5;
                    }
                }
                assert!(h >= eps - 1e-12, "a direction below the hull's epsilon: {h} < {eps}");
                best = best.min(h);
            }
            assert!((best - eps).abs() <= 1e-3 * eps, "sampled {best} vs hull {eps}");
        }
    }
}
