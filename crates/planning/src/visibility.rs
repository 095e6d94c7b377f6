//! The mark-visibility filter: the gripper's 4 marks seen by the fixed camera at the grasp and the pre-grasp.

use crate::collision::ObjectCollider;
use crate::gripper::Gripper;
use geometry::{Intrinsics, Point3, Pose};

/// The fixed camera for the mark-visibility filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraView {
    /// Pinhole intrinsics and image size.
    pub intrinsics: Intrinsics,
    /// The object's pose in the camera frame.
    pub camera_T_object: Pose,
    /// Smallest distance between two marks' images, pixels.
    pub min_mark_separation: f64,
    /// Smallest distance of a mark's image to the image border, pixels.
    pub border_margin: f64,
}

impl CameraView {
    /// The view of a camera placed at `base_T_camera` in the arm's base frame, the object at `base_T_object`.
    pub fn from_base(
        intrinsics: Intrinsics,
        base_T_camera: &Pose,
        base_T_object: &Pose,
        min_mark_separation: f64,
        border_margin: f64,
    ) -> Self {
        Self {
            intrinsics,
            camera_T_object: base_T_camera.inverse() * base_T_object,
            min_mark_separation,
            border_margin,
        }
    }
}

/// Whether all 4 marks are visible at grasp pose `object_T_gripper`: in front of the camera, inside the image
/// by the border margin, pairwise at least the minimum separation apart, and not hidden by the object.
pub fn marks_visible(
    gripper: &Gripper,
    object_T_gripper: &Pose,
    cam: &CameraView,
    collider: &ObjectCollider,
) -> bool {
    let object_T_camera = cam.camera_T_object.inverse();
    let eye = Point3::from(object_T_camera.translation.vector);
    let mut pixels = [geometry::Point2::origin(); 4];
    for (j, b) in gripper.mark_points().iter().enumerate() {
        let p_object = object_T_gripper * b;
        let Ok(px) = cam.intrinsics.project(&(cam.camera_T_object * p_object)) else {
            return false;
        };
        if !cam.intrinsics.contains(&px, cam.border_margin) || collider.segment_blocked(&eye, &p_object) {
            return false;
        }
        pixels[j] = px;
    }
    (0..4).all(|a| (a + 1..4).all(|b| (pixels[a] - pixels[b]).norm() >= cam.min_mark_separation))
}
