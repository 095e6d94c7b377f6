//! The choice of pose tracker behind the servo step.

use geometry::{Point2, Point3, Pose};
use servo::{CheckedIntrinsics, GaussNewtonTracker, ParaperspectiveTracker, PoseTracker, TrackError};

/// Which pose tracker the servo step uses (names as in scenario files).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseTrackerKind {
    /// `estimation::pose::track`: warm-started, restarting from paraperspective (the paper's method).
    #[default]
    Paraperspective,
    /// `servo::GaussNewtonTracker`: warm-started Gauss–Newton only.
    GaussNewton,
}

/// A pose tracker of either kind.
#[derive(Debug, Clone)]
pub enum AnyPoseTracker {
    /// See [`PoseTrackerKind::Paraperspective`].
    Paraperspective(ParaperspectiveTracker),
    /// See [`PoseTrackerKind::GaussNewton`].
    GaussNewton(GaussNewtonTracker),
}

impl AnyPoseTracker {
    /// A fresh tracker of the given kind for 4 marks with pixel noise `sigma_px` (per coordinate; the
    /// paraperspective tracker's restart test follows it, `ParaperspectiveTracker::for_noise`).
    pub fn new(kind: PoseTrackerKind, sigma_px: f64) -> Self {
        match kind {
            PoseTrackerKind::Paraperspective => {
                Self::Paraperspective(ParaperspectiveTracker::for_noise(sigma_px, 4))
            }
            PoseTrackerKind::GaussNewton => Self::GaussNewton(GaussNewtonTracker::default()),
        }
    }
}

impl PoseTracker<4> for AnyPoseTracker {
    #[inline]
    fn track(
        &mut self,
        k: &CheckedIntrinsics,
        model: &[Point3; 4],
        image: &[Point2; 4],
        previous: &Pose,
    ) -> Result<Pose, TrackError> {
        match self {
            Self::Paraperspective(t) => t.track(k, model, image, previous),
            Self::GaussNewton(t) => t.track(k, model, image, previous),
        }
    }
}
