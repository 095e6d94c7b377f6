//! Seeded fixtures shared by the workspace's tests, benchmarks and examples (a dev-dependency only; no
//! library crate depends on it): the pose reference setup of docs/pose.md and the random draws built on it,
//! the servo step's reference frame, and plates of printed marks.
//!
//! ```
//! use rand::SeedableRng;
//! use rand_chacha::ChaCha8Rng;
//! use testkit::pose_setup::{camera, noisy, random_pose, tetrahedron};
//!
//! let mut rng = ChaCha8Rng::seed_from_u64(1);
//! let camera_T_model = random_pose(&mut rng);
//! let pixels = noisy(&camera(), &camera_T_model, &tetrahedron(), 0.5, &mut rng);
//! assert_eq!(pixels.len(), 4);
//! ```

pub mod allocations;
pub mod coverage;
pub mod disk;
pub mod disks;
pub mod plates;
pub mod pose_setup;
pub mod servo_frame;
