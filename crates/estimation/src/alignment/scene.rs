//! Synthetic alignment problems on the reference setup of docs/alignment.md, for tests, benchmarks and the accuracy table:
//! a pinhole camera (f = 800 px, 640×480, principal point at the image centre unless offset), object
//! points uniform in a 10 cm cube whose centre is at 0.6 m depth (random orientation, up to 5 cm off the
//! optical axis), a gripper whose origin is 12 cm from the object's centre in a random direction, carrying
//! four tetrahedral marks (6×4 cm base, apex 5 cm), Gaussian pixel noise, and optional wrong
//! correspondences (each moved at least 10 px: half take another point's image, half a uniform position).

use super::AlignInput;
use geometry::{Intrinsics, Point2, Point3, Pose, ProjectiveCamera, Vec3};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Parameters of a synthetic scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneConfig {
    /// Number of object points.
    pub n_points: usize,
    /// Standard deviation of the Gaussian noise on each image coordinate, pixels.
    pub noise_px: f64,
    /// Fraction of the correspondences made wrong (rounded down).
    pub outlier_fraction: f64,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Offset of the true principal point from the image centre, pixels.
    pub principal_offset_px: (f64, f64),
    /// Edge of the cube holding the object points, metres.
    pub object_size_m: f64,
    /// Depth of the object's centre, metres.
    pub depth_m: f64,
    /// Distance of the gripper origin from the object's centre, metres.
    pub mark_offset_m: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            n_points: 12,
            noise_px: 0.5,
            outlier_fraction: 0.0,
            focal_px: 800.0,
            principal_offset_px: (0.0, 0.0),
            object_size_m: 0.1,
            depth_m: 0.6,
            mark_offset_m: 0.12,
        }
    }
}

/// A synthetic problem with its ground truth.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The input to [`super::align`].
    pub input: AlignInput,
    /// The true camera intrinsics.
    pub intrinsics: Intrinsics,
    /// The true `camera_T_object`.
    pub camera_T_object: Pose,
    /// The noise-free projections of the marks `D B_j` (the true goal image), pixels.
    pub true_goal: Vec<Point2>,
    /// Indices of the wrong correspondences.
    pub outliers: Vec<usize>,
}

/// The four gripper marks (gripper frame, metres): a tetrahedron with a 6×4 cm base and a 5 cm apex.
pub fn tetrahedral_marks() -> Vec<Point3> {
    vec![
        Point3::new(-0.03, -0.02, 0.0),
        Point3::new(0.03, -0.02, 0.0),
        Point3::new(0.0, 0.02, 0.0),
        Point3::new(0.0, 0.0, 0.05),
    ]
}

fn gaussian(rng: &mut impl Rng) -> f64 {
    // Box–Muller.
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn random_unit(rng: &mut impl Rng) -> Vec3 {
    Vec3::new(gaussian(rng), gaussian(rng), gaussian(rng)).normalize()
}

fn random_rotation_vector(rng: &mut impl Rng) -> Vec3 {
    // Uniform on SO(3): a uniform unit quaternion.
    let q = nalgebra::Quaternion::new(gaussian(rng), gaussian(rng), gaussian(rng), gaussian(rng));
    nalgebra::UnitQuaternion::from_quaternion(q).scaled_axis()
}

/// A scene drawn from `seed` (the same seed gives the same scene).
pub fn scene(cfg: &SceneConfig, seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, h) = (640u32, 480u32);
    let mut k = Intrinsics::centred(cfg.focal_px, w, h);
    k.cx += cfg.principal_offset_px.0;
    k.cy += cfg.principal_offset_px.1;
    let lateral = Vec3::new(rng.random_range(-0.05..0.05), rng.random_range(-0.05..0.05), cfg.depth_m);
    let camera_T_object = Pose::new(lateral, random_rotation_vector(&mut rng));
    let camera = ProjectiveCamera::from_parts(&k.matrix(), &camera_T_object);
    let half = cfg.object_size_m / 2.0;
    let object_points: Vec<Point3> = (0..cfg.n_points)
        .map(|_| {
            Point3::new(
                rng.random_range(-half..half),
                rng.random_range(-half..half),
                rng.random_range(-half..half),
            )
        })
        .collect();
    let truth: Vec<Point2> = object_points.iter().map(|p| camera.project(p).expect("in front")).collect();
    let mut image_points: Vec<Point2> = truth
        .iter()
        .map(|p| {
            Point2::new(p.x + cfg.noise_px * gaussian(&mut rng), p.y + cfg.noise_px * gaussian(&mut rng))
        })
        .collect();
    // Wrong correspondences.
    let n_out = (cfg.outlier_fraction * cfg.n_points as f64).floor() as usize;
    let mut order: Vec<usize> = (0..cfg.n_points).collect();
    for i in (1..order.len()).rev() {
        let j = rng.random_range(0..=i);
        order.swap(i, j);
    }
    let mut outliers: Vec<usize> = order[..n_out].to_vec();
    outliers.sort_unstable();
    for (k_out, &i) in outliers.iter().enumerate() {
        image_points[i] = loop {
            let cand = if k_out % 2 == 0 {
                // Another point's image (a plausible wrong match), slightly perturbed.
                let j = rng.random_range(0..cfg.n_points);
                Point2::new(
                    truth[j].x + rng.random_range(-2.0..2.0),
                    truth[j].y + rng.random_range(-2.0..2.0),
                )
            } else {
                Point2::new(rng.random_range(0.0..w as f64 - 1.0), rng.random_range(0.0..h as f64 - 1.0))
            };
            if (cand - truth[i]).norm() >= 10.0 {
                break cand;
            }
        };
    }
    // The grasp: gripper origin at `mark_offset_m` from the object centre, random orientation; keep it in
    // front of the camera, at least 0.2 m deep.
    let object_T_gripper = loop {
        let d = random_unit(&mut rng) * cfg.mark_offset_m;
        let g = Pose::new(d, random_rotation_vector(&mut rng));
        let marks_ok = tetrahedral_marks().iter().all(|b| (camera_T_object * (g * b)).z > 0.2);
        if marks_ok {
            break g;
        }
    };
    let gripper_points = tetrahedral_marks();
    let true_goal =
        gripper_points.iter().map(|b| camera.project(&(object_T_gripper * b)).expect("in front")).collect();
    Scene {
        input: AlignInput {
            object_points,
            image_points: image_points.into_iter().map(Some).collect(),
            gripper_points,
            object_T_gripper,
            image_size: (w, h),
        },
        intrinsics: k,
        camera_T_object,
        true_goal,
        outliers,
    }
}
