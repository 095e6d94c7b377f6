//! Random draws of issue 3's reference setup, shared by the pose benchmarks and accuracy examples: poses at
//! depth 0.6–1.2 m, anywhere in a 640×480 view at f = 800 px, rotated up to 45° about a random axis, and
//! Gaussian pixel noise. Seeded, so a figure reproduces from its seed.

use geometry::{Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// A standard normal sample (Box–Muller), unitless.
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A random `camera_T_model` of the reference setup: depth 0.6–1.2 m, the origin within ±240 × ±160 px of the
/// image centre at f = 800 px, a rotation of up to 45° about a uniformly random axis.
pub fn random_pose(rng: &mut ChaCha8Rng) -> Pose {
    let axis = loop {
        let a =
            Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        if a.norm() > 0.1 && a.norm() <= 1.0 {
            break a.normalize();
        }
    };
    let z = rng.random_range(0.6..1.2);
    let (u, v) = (rng.random_range(-240.0..240.0), rng.random_range(-160.0..160.0));
    Pose::from_parts(
        Translation3::new(u * z / 800.0, v * z / 800.0, z),
        UnitQuaternion::from_scaled_axis(axis * rng.random_range(0.0..45f64.to_radians())),
    )
}
