//! The pose reference setup: 4 points on a regular tetrahedron with 10 cm edges (or a 10 cm square, or `n`
//! points in a 10 cm cube), `camera_T_model` at depth 0.6–1.2 m anywhere in a 640×480 view at f = 800 px,
//! rotated up to 45° about a uniformly random axis, Gaussian pixel noise. Seeded, so a figure reproduces from
//! its seed.

use geometry::{Intrinsics, Point2, Point3, Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;

/// The reference camera: f = 800 px, 640×480, principal point at the image centre.
pub fn camera() -> Intrinsics {
    Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480)
}

/// A regular tetrahedron with 10 cm edges, centred on the origin.
pub fn tetrahedron() -> [Point3; 4] {
    let s = 0.1 / (2.0 * 2f64.sqrt());
    [Point3::new(s, s, s), Point3::new(s, -s, -s), Point3::new(-s, s, -s), Point3::new(-s, -s, s)]
}

/// A 10 cm square of marks in the plane `z = 0`, centred on the origin.
pub fn square() -> [Point3; 4] {
    [
        Point3::new(-0.05, -0.05, 0.0),
        Point3::new(0.05, -0.05, 0.0),
        Point3::new(0.05, 0.05, 0.0),
        Point3::new(-0.05, 0.05, 0.0),
    ]
}

/// `n` points drawn uniformly in the cube `[−h, h]³`.
pub fn cube_points(rng: &mut ChaCha8Rng, n: usize, h: f64) -> Vec<Point3> {
    (0..n)
        .map(|_| Point3::new(rng.random_range(-h..h), rng.random_range(-h..h), rng.random_range(-h..h)))
        .collect()
}

/// A standard normal sample (`rand_distr::StandardNormal`, the unit `rand_distr::Normal`), unitless.
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    rand_distr::StandardNormal.sample(rng)
}

/// A uniformly random unit vector (rejection sampling in the unit ball).
pub fn unit_vector(rng: &mut ChaCha8Rng) -> Vec3 {
    loop {
        let a =
            Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        if a.norm() > 0.1 && a.norm() <= 1.0 {
            return a.normalize();
        }
    }
}

/// A random `camera_T_model` of the reference setup, rotated up to 45°.
pub fn random_pose(rng: &mut ChaCha8Rng) -> Pose {
    random_pose_within(rng, 45f64.to_radians())
}

/// A random `camera_T_model` of the reference setup with a rotation of up to `max_angle` (radians): depth
/// 0.6–1.2 m, the origin within ±240 × ±160 px of the image centre at f = 800 px.
pub fn random_pose_within(rng: &mut ChaCha8Rng, max_angle: f64) -> Pose {
    let axis = unit_vector(rng);
    let z = rng.random_range(0.6..1.2);
    let (u, v) = (rng.random_range(-240.0..240.0), rng.random_range(-160.0..160.0));
    Pose::from_parts(
        Translation3::new(u * z / 800.0, v * z / 800.0, z),
        UnitQuaternion::from_scaled_axis(axis * rng.random_range(0.0..max_angle)),
    )
}

/// The pixels of `camera_T_model · P` for every model point (every point must be in front of the camera).
pub fn project(k: &Intrinsics, camera_T_model: &Pose, model: &[Point3]) -> Vec<Point2> {
    model
        .iter()
        .map(|p| k.project(&(camera_T_model * p)).expect("a model point in front of the camera"))
        .collect()
}

/// The pixels of `camera_T_model · P` with Gaussian noise of `sigma` px per coordinate.
pub fn noisy(
    k: &Intrinsics,
    camera_T_model: &Pose,
    model: &[Point3],
    sigma: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<Point2> {
    project(k, camera_T_model, model)
        .into_iter()
        .map(|q| Point2::new(q.x + sigma * gaussian(rng), q.y + sigma * gaussian(rng)))
        .collect()
}

/// `count` warm-start tracking problems of the 4-point `model`: for each a random reference pose, its pixels
/// with 0.5 px noise, and the previous frame's pose, the truth moved by a small servo step (a few mm and
/// under a degree).
pub fn tracking_problems(
    k: &Intrinsics,
    model: &[Point3; 4],
    rng: &mut ChaCha8Rng,
    count: usize,
) -> Vec<([Point2; 4], Pose)> {
    let step = geometry::se3::exp(&geometry::Vec6::new(0.002, -0.001, 0.003, 0.01, -0.008, 0.012));
    (0..count)
        .map(|_| {
            let truth = random_pose(rng);
            (noisy(k, &truth, model, 0.5, rng).try_into().expect("4 pixels"), truth * step)
        })
        .collect()
}

/// A robust-estimation problem: `n` points in a 10 cm cube seen from a random reference pose, the first
/// `outliers` pixels drawn uniformly over the 640×480 image at least 10 px from their true projection, the
/// others with 0.5 px noise: `(model, pixels, is_outlier, camera_T_model)`.
pub fn outlier_problem(
    k: &Intrinsics,
    rng: &mut ChaCha8Rng,
    n: usize,
    outliers: usize,
) -> (Vec<Point3>, Vec<Point2>, Vec<bool>, Pose) {
    let model = cube_points(rng, n, 0.05);
    let truth = random_pose(rng);
    let is_outlier: Vec<bool> = (0..n).map(|i| i < outliers).collect();
    let image = model
        .iter()
        .zip(&is_outlier)
        .map(|(p, &out)| {
            let q = k.project(&(truth * p)).expect("a model point in front of the camera");
            if out {
                loop {
                    let r = Point2::new(rng.random_range(-0.5..639.5), rng.random_range(-0.5..479.5));
                    if (r - q).norm() > 10.0 {
                        break r;
                    }
                }
            } else {
                Point2::new(q.x + 0.5 * gaussian(rng), q.y + 0.5 * gaussian(rng))
            }
        })
        .collect();
    (model, image, is_outlier, truth)
}

/// `count` problems of `n` points in a 10 cm cube seen from random reference poses with 0.5 px noise, the first
/// `outliers` pixels of each replaced by uniform draws over the 640×480 image: `(model, pixels)` pairs.
pub fn cube_problems(
    k: &Intrinsics,
    rng: &mut ChaCha8Rng,
    count: usize,
    n: usize,
    outliers: usize,
) -> Vec<(Vec<Point3>, Vec<Point2>)> {
    (0..count)
        .map(|_| {
            let model = cube_points(rng, n, 0.05);
            let truth = random_pose(rng);
            let mut image = noisy(k, &truth, &model, 0.5, rng);
            for q in image.iter_mut().take(outliers) {
                *q = Point2::new(rng.random_range(-0.5..639.5), rng.random_range(-0.5..479.5));
            }
            (model, image)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn random_poses_keep_the_model_in_view_and_in_range() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let k = camera();
        for _ in 0..500 {
            let pose = random_pose(&mut rng);
            let z = pose.translation.vector.z;
            assert!((0.6..1.2).contains(&z));
            assert!(pose.rotation.angle() <= 45f64.to_radians() + 1e-12);
            for q in project(&k, &pose, &tetrahedron()) {
                assert!(q.x > -0.5 && q.x < 639.5 && q.y > -0.5 && q.y < 479.5, "{q:?}");
            }
        }
    }

    #[test]
    fn gaussian_has_zero_mean_and_unit_variance() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 20_000;
        let s: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        let mean = s.iter().sum::<f64>() / n as f64;
        let var = s.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.04, "mean {mean}, variance {var}");
    }
}
