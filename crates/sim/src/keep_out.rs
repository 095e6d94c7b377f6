//! The cell's keep-out as the simulated cell hands it to the controller (`cell::KeepOutGuard`): the table
//! top, the object's bounding box and the planned approach corridor, all placed from the grasp's goal pose
//! as the controller estimates it (`camera_T_grasp`, with its own intrinsics) and the planned grasp `D`:
//! the object at `camera_T_grasp · D⁻¹`, the table the horizontal plane (in W) under its lowest vertex.
//! The gripper's pose estimates carry the same intrinsics' errors (a depth scale of a few per cent, a few
//! centimetres at the cell's distances), so the keep-out sits where the controller believes the object is,
//! not where it truly is: a guard against driving into the table or the object, not a mm-exact check.

use crate::world::World;
use cell::KeepOutGuard;
use geometry::{Pose, Vec3};
use servo::{Corridor, KeepOut, OrientedBox, Plane};

/// How far the gripper's origin may be from the approach axis inside the corridor (m).
const CORRIDOR_RADIUS_M: f64 = 0.015;
/// How far its rotation may be from the grasp's inside the corridor (deg).
const CORRIDOR_ANGLE_DEG: f64 = 8.0;
/// How far it may pass the grasp along the approach (m): beyond the per-frame noise of the estimated
/// depth (up to 12 mm at 0.5 px pixel noise in the standard scenarios), and up to the 2 cm between the
/// fingertips and the table and between the palm and the object's top of the default cell: a guard
/// against running through the object, not a test of the grasp's accuracy.
const OVERSHOOT_M: f64 = 0.02;
/// Outside the corridor the object's box also grows by this many RMS errors of the estimated gripper's
/// outline (`cell::KeepOutGuard::object_sigmas`; docs/experiments.md, "Are the keep-out stops real?", for
/// 0 to 3).
const OBJECT_SIGMAS: f64 = 2.0;
/// Outside the corridor the keep-out also grows by this fraction of the gripper's distance from the grasp
/// (`cell::KeepOutGuard::scale_error`): the part of the intrinsics' error (the batch draws focal errors
/// up to ±10%) that the pixel noise's margin does not hold; docs/experiments.md, "The stop that brakes",
/// for 0, 0.03 and 0.05.
const SCALE_ERROR: f64 = 0.03;
/// The object's box grown by this on every side (m).
const OBJECT_MARGIN_M: f64 = 0.002;

/// The keep-out of a world, with the corridor along `camera_T_grasp` (the grasp's goal pose as the
/// controller estimates it).
pub fn keep_out_guard(world: &World, camera_T_grasp: &Pose) -> KeepOutGuard {
    let base_T_grasp = world.base_T_camera * camera_T_grasp;
    let base_T_object = base_T_grasp * world.object_T_grasp.inverse();
    let table_height =
        world.object.vertices().iter().map(|v| (base_T_object * v).z).fold(f64::INFINITY, f64::min);
    let (lo, hi) = world
        .object
        .vertices()
        .iter()
        .fold((Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)), |(lo, hi), v| {
            (lo.inf(&v.coords), hi.sup(&v.coords))
        });
    let centre = (lo + hi) / 2.0;
    let object = OrientedBox {
        world_T_box: base_T_object * Pose::translation(centre.x, centre.y, centre.z),
        half_extents: (hi - lo) / 2.0,
    };
    let keep_out = KeepOut {
        table: Plane { normal: Vec3::z(), offset_m: table_height },
        table_margin_m: 0.0,
        object,
        object_margin_m: OBJECT_MARGIN_M,
        corridor: Corridor {
            world_T_grasp: base_T_grasp,
            radius_m: CORRIDOR_RADIUS_M,
            max_angle_rad: CORRIDOR_ANGLE_DEG.to_radians(),
            length_m: world.scenario.grasp.pre_grasp_distance_m + 0.05,
            overshoot_m: OVERSHOOT_M,
        },
    };
    let boxes = world.gripper_boxes(&Pose::identity(), world.scenario.gripper.opening_m).to_vec();
    KeepOutGuard {
        keep_out,
        base_T_camera: world.base_T_camera,
        boxes,
        object_sigmas: OBJECT_SIGMAS,
        scale_error: SCALE_ERROR,
    }
}
