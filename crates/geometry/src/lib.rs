//! Frames, rigid transforms, twists and cameras for servograsp.
//!
//! Conventions (see `docs/CONVENTIONS.md`):
//! - `a_T_b` maps coordinates of frame `b` into frame `a`: `X_a = a_T_b * X_b`.
//! - A twist `T = (V, Ω)` is a *body* twist of the moving frame, expressed in that frame:
//!   `ṫ = R V`, `Ṙ = R [Ω]×`; one step is `a_T_b ← a_T_b · exp(T Δt)`.
//! - Pixels: `u = fx x/z + s y/z + cx`, `v = fy y/z + cy`; the centre of the pixel in column `j`,
//!   row `i` is `(u, v) = (j, i)`, so a `w × h` image spans `u ∈ [−0.5, w − 0.5]`.
//!
//! Lengths are in metres, angles in radians, image coordinates in pixels unless a name says otherwise.

pub mod camera;
pub mod distortion;
pub mod polyhedron;
pub mod projective;
pub mod rotation;
pub mod scatter;
pub mod se3;
pub mod simd;
pub mod twist;
pub mod union_find;

pub use camera::{CameraError, Intrinsics, ProjectiveCamera};
pub use distortion::Distortion;
pub use projective::{ProjectiveBasis, ProjectiveError};
pub use se3::{Pose, skew};
pub use twist::Twist;

/// A 3-vector of `f64` (a point or a direction, frame given by context).
pub type Vec3 = nalgebra::Vector3<f64>;
/// A 3-D point of `f64`.
pub type Point3 = nalgebra::Point3<f64>;
/// A 2-D image point of `f64` (pixels unless stated otherwise).
pub type Point2 = nalgebra::Point2<f64>;
/// A 3×3 matrix of `f64`.
pub type Mat3 = nalgebra::Matrix3<f64>;
/// A 6×6 matrix of `f64` (twist transforms, pose covariances).
pub type Mat6 = nalgebra::Matrix6<f64>;
/// A 6-vector of `f64`, ordered `(v, ω)` when it holds a twist.
pub type Vec6 = nalgebra::Vector6<f64>;
