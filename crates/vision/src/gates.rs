//! Sanity gates on a fitted camera: whatever the image evidence says, a localization is returned only with a
//! camera that a rough guess of it makes plausible.
//!
//! A camera `K [R | t]` passes when (all of):
//! - its focal length is within `[1/max_focal_ratio, max_focal_ratio]` (default 0.5x–2x) of the guess's;
//! - its principal point lies inside the image;
//! - every model vertex is in front of it, at least `min_depth_m` (1 mm) from its centre;
//! - the images of the model's vertices span at most [`MAX_OBJECT_DIAGONALS`] image diagonals;
//! - the depth of the model's centre of mass is within `[1/max_depth_ratio, max_depth_ratio]` (default 1/3–3)
//!   of the guess's;
//! - the viewing direction of the model's centre of mass is within `max_lateral_m` of the guess's, measured at
//!   the guess's depth (normalized coordinates, so a focal length off does not count as a displacement) (default 8 cm: a look-alike elsewhere in the scene, such as another box, is not the object);
//! - its rotation differs from the guess's by at most `max_turn_deg` (default 40 degrees: the guess is rough,
//!   not wrong; a symmetric object's other correct poses, turned by 90 or 180 degrees, are the guess's
//!   symmetric twins and are not returned).
//!
//! A symmetric object has several correct poses, any of which may pass; a camera millions of pixels long, or
//! an object kilometres away (a symmetric view fitted through a degenerate configuration), never does.

use crate::camfit::PinholeView;
use geometry::polyhedron::Polyhedron;

/// Limits of [`check`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateParams {
    /// Largest ratio between the fitted and the guessed focal length (either way).
    pub max_focal_ratio: f64,
    /// Largest ratio between the fitted and the guessed depth of the object's centre of mass (either way).
    pub max_depth_ratio: f64,
    /// Smallest depth of any model vertex, metres.
    pub min_depth_m: f64,
    /// Largest distance between the fitted and the guessed images of the object's centre of mass, in metres at
    /// the guess's depth (pixels times depth over focal length).
    pub max_lateral_m: f64,
    /// Largest rotation between the fitted and the guessed `camera_T_object`, degrees.
    pub max_turn_deg: f64,
}

impl Default for GateParams {
    fn default() -> Self {
        Self {
            max_focal_ratio: 2.0,
            max_depth_ratio: 3.0,
            min_depth_m: 1e-3,
            max_lateral_m: 0.1,
            max_turn_deg: 40.0,
        }
    }
}

/// Largest extent of the model's image (the images of its vertices, either axis) a camera may give, in
/// image diagonals: an object's image many times the image's size is no view of an object in it.
pub const MAX_OBJECT_DIAGONALS: f64 = 4.0;

/// Why a camera was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum GateError {
    /// The focal length is out of range of the guess's.
    #[error("focal length {focal:.1} px is not within {ratio}x of the guess's {guess:.1} px")]
    Focal {
        /// Fitted focal length (fx), pixels.
        focal: f64,
        /// Guessed focal length (fx), pixels.
        guess: f64,
        /// The allowed ratio.
        ratio: f64,
    },
    /// The principal point is outside the image.
    #[error("principal point ({0:.1}, {1:.1}) outside the image")]
    PrincipalPoint(f64, f64),
    /// A model vertex is behind the camera (or too close).
    #[error("a model vertex is at depth {0:.4} m (behind or at the camera)")]
    Behind(f64),
    /// The model's image is far larger than the image.
    #[error("the model's image spans {0:.0} px, more than {MAX_OBJECT_DIAGONALS} image diagonals")]
    TooLarge(f64),
    /// The object's depth is out of range of the guess's.
    #[error("object at depth {depth:.3} m, not within {ratio}x of the guess's {guess:.3} m")]
    Depth {
        /// Fitted depth of the centre of mass, metres.
        depth: f64,
        /// Guessed depth, metres.
        guess: f64,
        /// The allowed ratio.
        ratio: f64,
    },
    /// The object's image is too far from the guess's.
    #[error("the object's image is {0:.3} m (at the guess's depth) from the guess's")]
    Lateral(f64),
    /// The pose is turned too far from the guess's.
    #[error("the pose is turned {0:.1} degrees from the guess's")]
    Turned(f64),
    /// A parameter is not finite.
    #[error("the camera is not finite")]
    NotFinite,
}

impl GateError {
    /// The view itself is absurd, whatever the image shows (not finite, behind or too near, a focal length,
    /// principal point or depth out of range, an image far larger than the image): such a camera is refused
    /// before its view is scored. A pose turned or moved too far from the guess's is a plausible view of
    /// something else, scored as any other.
    pub fn absurd(&self) -> bool {
        !matches!(self, GateError::Lateral(_) | GateError::Turned(_))
    }
}

/// Checks `camera` against the `guess` (module documentation) for `model` seen in a `width x height` image.
pub fn check(
    camera: &PinholeView,
    guess: &PinholeView,
    model: &Polyhedron,
    image_size: (u32, u32),
    params: &GateParams,
) -> Result<(), GateError> {
    let k = &camera.intrinsics;
    let m = camera.camera_matrix();
    if m.iter().any(|v| !v.is_finite()) || k.validate().is_err() {
        return Err(GateError::NotFinite);
    }
    let (f, fg) = (k.fx, guess.intrinsics.fx);
    let ratio = params.max_focal_ratio;
    if f < fg / ratio || f > fg * ratio {
        return Err(GateError::Focal { focal: f, guess: fg, ratio });
    }
    let (w, h) = (image_size.0 as f64, image_size.1 as f64);
    if k.cx < -0.5 || k.cx > w - 0.5 || k.cy < -0.5 || k.cy > h - 0.5 {
        return Err(GateError::PrincipalPoint(k.cx, k.cy));
    }
    in_range(camera, model, image_size, params)?;
    let c = model.centre_of_mass();
    let (depth, dg) = ((camera.camera_T_object * c).z, (guess.camera_T_object * c).z);
    let ratio = params.max_depth_ratio;
    if dg > 0.0 && (depth.is_nan() || depth < dg / ratio || depth > dg * ratio) {
        return Err(GateError::Depth { depth, guess: dg, ratio });
    }
    // The centre's viewing direction (normalized coordinates: independent of the focal length) at the
    // guess's depth.
    let (a, b) = (camera.camera_T_object * c, guess.camera_T_object * c);
    let lateral = (a.x / a.z - b.x / b.z).hypot(a.y / a.z - b.y / b.z) * dg;
    if lateral.is_nan() || lateral > params.max_lateral_m {
        return Err(GateError::Lateral(lateral));
    }
    let turn =
        (camera.camera_T_object.rotation.inverse() * guess.camera_T_object.rotation).angle().to_degrees();
    if turn.is_nan() || turn > params.max_turn_deg {
        return Err(GateError::Turned(turn));
    }
    Ok(())
}

/// The tests of [`check`] that need no guess, for a camera before its view is scored: every model vertex at
/// least `min_depth_m` in front of it, and the model's image at most [`MAX_OBJECT_DIAGONALS`] diagonals of
/// the `width x height` image.
pub fn in_range(
    camera: &PinholeView,
    model: &Polyhedron,
    image_size: (u32, u32),
    params: &GateParams,
) -> Result<(), GateError> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for v in model.vertices() {
        let z = (camera.camera_T_object * v).z;
        if z.is_nan() || z < params.min_depth_m {
            return Err(GateError::Behind(z));
        }
        let Some(q) = camera.project(v) else { return Err(GateError::NotFinite) };
        for (i, c) in [q.x, q.y].into_iter().enumerate() {
            (lo[i], hi[i]) = (lo[i].min(c), hi[i].max(c));
        }
    }
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(0.0);
    let diagonal = (image_size.0 as f64).hypot(image_size.1 as f64);
    if extent.is_nan() || extent > MAX_OBJECT_DIAGONALS * diagonal {
        return Err(GateError::TooLarge(extent));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Pose;
    use geometry::camera::Intrinsics;

    fn view(f: f64, z: f64) -> PinholeView {
        PinholeView {
            intrinsics: Intrinsics::centred(f, 640, 480),
            camera_T_object: Pose::translation(0.0, 0.0, z),
        }
    }

    #[test]
    fn plausible_cameras_pass_and_absurd_ones_are_refused() {
        let model = Polyhedron::builtin("box").unwrap();
        let (size, p) = ((640, 480), GateParams::default());
        let guess = view(800.0, 0.8);
        assert_eq!(check(&view(900.0, 0.9), &guess, &model, size, &p), Ok(()));
        assert_eq!(check(&view(1599.0, 2.3), &guess, &model, size, &p), Ok(()));
        // The symmetric-view failure: f = 5.6e9 px at 5,558 km.
        assert!(matches!(
            check(&view(5.6e9, 5.558e6), &guess, &model, size, &p),
            Err(GateError::Focal { .. })
        ));
        assert!(matches!(check(&view(390.0, 0.8), &guess, &model, size, &p), Err(GateError::Focal { .. })));
        assert!(matches!(check(&view(800.0, 2.5), &guess, &model, size, &p), Err(GateError::Depth { .. })));
        assert!(matches!(check(&view(800.0, -0.02), &guess, &model, size, &p), Err(GateError::Behind(_))));
        let mut off = view(800.0, 0.8);
        off.intrinsics.cx = 700.0;
        assert!(matches!(check(&off, &guess, &model, size, &p), Err(GateError::PrincipalPoint(..))));
        assert_eq!(check(&view(f64::NAN, 0.8), &guess, &model, size, &p), Err(GateError::NotFinite));
        // A symmetric twin: the box turned 180 degrees about its axis.
        let mut twin = view(800.0, 0.8);
        twin.camera_T_object.rotation =
            nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI);
        assert!(
            matches!(check(&twin, &guess, &model, size, &p), Err(GateError::Turned(t)) if (t - 180.0).abs() < 1e-6)
        );
        // A look-alike 12 cm to the side (100 px at 0.8 m and 800 px).
        let aside = PinholeView { camera_T_object: Pose::translation(0.12, 0.0, 0.8), ..guess };
        assert!(
            matches!(check(&aside, &guess, &model, size, &p), Err(GateError::Lateral(l)) if (l - 0.12).abs() < 1e-3)
        );
        let mut near = view(800.0, 0.8);
        near.camera_T_object.rotation = nalgebra::UnitQuaternion::from_euler_angles(0.3, 0.0, 0.0);
        assert_eq!(check(&near, &guess, &model, size, &p), Ok(()));
        // The guess-free tests: a view 100 times the guess's focal length spans 10,000 px (15 image
        // diagonals are 12,000 px at 4 diagonals: 3,200 px); a vertex 1 nm in front is behind.
        assert_eq!(in_range(&view(800.0, 0.8), &model, size, &p), Ok(()));
        assert!(
            matches!(in_range(&view(1e5, 0.8), &model, size, &p), Err(GateError::TooLarge(x)) if x > 3200.0)
        );
        assert!(matches!(in_range(&view(800.0, 1e-9), &model, size, &p), Err(GateError::Behind(_))));
    }
}
