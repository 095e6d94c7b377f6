//! Localization test cases: a built-in polyhedron rendered by `scene.rs` in a random pose, with the rough
//! camera guess of the localization benchmark (focal length +10%, pose rotated 10 degrees about a random axis and moved 5 cm in
//! a random direction). Shared by the `locate_rate` example, the `locate` bench and the tests.
//! Needs `mod scene;` (tests/support/scene.rs) declared next to it.
#![allow(dead_code)]

use super::scene;
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::se3::pose_from_parts;
use geometry::{Point2, Point3, Pose, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One rendered localization case.
pub struct Case {
    /// The model (the built-in, in its own object frame).
    pub model: Polyhedron,
    /// The rendered scene.
    pub scene: scene::Scene,
    /// True `camera_T_object` of `model`.
    pub truth: Pose,
    /// True intrinsics.
    pub k_true: Intrinsics,
    /// The rough guess.
    pub guess: Pose,
    /// Guessed intrinsics.
    pub k_guess: Intrinsics,
}

impl Case {
    /// True image of an object point.
    pub fn project(&self, p: &Point3) -> Point2 {
        let q = self.truth * p;
        self.k_true.denormalize(q.x / q.z, q.y / q.z)
    }
}

/// A random unit vector.
fn unit(rng: &mut ChaCha8Rng) -> Vec3 {
    loop {
        let v =
            Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

/// The built-in `name` in scene `seed` (9000 + seed of the renderer), noise sigma 3, 12 clutter shapes.
pub fn case(name: &str, seed: u64) -> Case {
    let model = Polyhedron::builtin(name).unwrap();
    let c = model.centre_of_mass();
    // The renderer's random poses turn about the origin: centre the model on it.
    let shift = Pose::translation(-c.x, -c.y, -c.z);
    let solid = scene::Solid {
        vertices: model.vertices().iter().map(|p| [p.x - c.x, p.y - c.y, p.z - c.z]).collect(),
        faces: model.faces().to_vec(),
        convex: model.is_convex(),
    };
    let sc = scene::render(&solid, 9000 + seed, scene::SceneOptions { noise_sigma: 3.0, clutter: 12 });
    let r = nalgebra::Matrix3::from_fn(|i, j| sc.rotation[i][j]);
    let t = Vec3::new(sc.translation[0], sc.translation[1], sc.translation[2]);
    let truth = pose_from_parts(&r, &t) * shift;
    let mut rng = ChaCha8Rng::seed_from_u64(seed * 7 + 1);
    let dr = nalgebra::UnitQuaternion::from_scaled_axis(unit(&mut rng) * 10f64.to_radians());
    let guess = Pose::from_parts(
        nalgebra::Translation3::from(truth.translation.vector + unit(&mut rng) * 0.05),
        dr * truth.rotation,
    );
    let k_true = Intrinsics::centred(scene::F, scene::W as u32, scene::H as u32);
    let k_guess = Intrinsics::centred(scene::F * 1.1, scene::W as u32, scene::H as u32);
    Case { model, scene: sc, truth, k_true, guess, k_guess }
}
