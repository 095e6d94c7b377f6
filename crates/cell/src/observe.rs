//! The marks of one frame and the lost-mark policy.
//!
//! In images, the marks are acquired in the first frame ([`crate::acquire`]) and tracked after
//! (`vision::marks::Tracker`) at the pixels the loop predicts from its last command; the tracker predicts a
//! missing mark from the visible ones and re-detects it over the whole image every 5th frame. While a mark
//! is missing the loop holds its twist; after `max_lost_frames` frames in a row it stops with
//! `marks_lost`, and at once with `mark_left_image` when the missing mark's predicted position is outside
//! the image.

use crate::acquire::{AcquireError, Acquirer};
use crate::stop::StopReason;
use geometry::{Intrinsics, Point2, Point3, Pose};
use nalgebra::Vector2;
use std::time::Instant;
use vision::GrayImage;
use vision::marks::{MarkConfig, MarkError, Tracker};

/// What a frame brings.
#[derive(Debug, Clone, Copy)]
pub enum Observation<'a> {
    /// A gray image: the controller finds (first frame) or tracks the marks in it.
    Image(&'a GrayImage),
    /// The marks `B_1..B_4` already measured (px); `None` for a mark not seen.
    Marks([Option<Point2>; 4]),
    /// No frame this period (dropped): the loop holds its twist.
    Missing,
}

/// Seconds spent on one frame's marks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MarkTiming {
    /// Whole-image detection, selection and labelling (first image).
    pub detect_s: Option<f64>,
    /// Tracking (later images).
    pub track_s: Option<f64>,
}

/// Marks of the current frame, the tracker and the loss policy's memory.
#[derive(Debug, Clone)]
pub(crate) struct Observer {
    acquirer: Acquirer,
    mark_config: MarkConfig,
    tracker: Option<Tracker>,
    max_lost_frames: u32,
    lost_run: u32,
    /// Frames with a mark missing, over the run.
    pub frames_with_lost_mark: u32,
    /// The marks predicted for the next frame (images only).
    pub predicted: Option<[Point2; 4]>,
    /// The measured marks minus their reprojection at the tracked pose, in the last measured frame.
    offsets: [Vector2<f64>; 4],
    /// Camera-only cells: the prior is the goal pose, labelled within this angle (rad).
    pub near_goal: Option<f64>,
}

impl Observer {
    pub(crate) fn new(mark_config: &MarkConfig, max_lost_frames: u32) -> Result<Self, MarkError> {
        Ok(Self {
            acquirer: Acquirer::new(mark_config)?,
            mark_config: *mark_config,
            tracker: None,
            max_lost_frames,
            lost_run: 0,
            frames_with_lost_mark: 0,
            predicted: None,
            offsets: [Vector2::zeros(); 4],
            near_goal: None,
        })
    }

    /// Whether the marks come from the controller's own tracking in images.
    pub(crate) fn tracks_images(&self) -> bool {
        self.tracker.is_some()
    }

    /// The marks of a frame (`found`, per mark; `prior`: the arm's rough `camera_T_gripper` for the
    /// labelling, asked for only when acquiring), then the loss policy: `Ok(Some)` with all 4, `Ok(None)`
    /// to hold, or the stop.
    pub(crate) fn observe(
        &mut self,
        observation: &Observation<'_>,
        found: &mut [Option<Point2>; 4],
        timing: &mut MarkTiming,
        prior: impl FnOnce() -> Option<Pose>,
        k: &Intrinsics,
        model: &[Point3; 4],
    ) -> Result<Option<[Point2; 4]>, StopReason> {
        *found = match observation {
            Observation::Missing => return Ok(None),
            Observation::Marks(m) => *m,
            Observation::Image(image) => self.in_image(image, timing, prior, k, model)?,
        };
        if let [Some(a), Some(b), Some(c), Some(d)] = *found {
            self.lost_run = 0;
            return Ok(Some([a, b, c, d]));
        }
        self.lost_run += 1;
        self.frames_with_lost_mark += 1;
        // A missing mark predicted out of the image has left it: stop as the servo would.
        if let Some(p) = &self.predicted
            && let Some(mark) = (0..4).find(|&j| found[j].is_none() && k.border_margin(&p[j]) < 0.0)
        {
            return Err(StopReason::MarkPredictedOutside { mark });
        }
        if self.lost_run > self.max_lost_frames {
            return Err(StopReason::MarksLost { frames: self.lost_run });
        }
        Ok(None)
    }

    fn in_image(
        &mut self,
        image: &GrayImage,
        timing: &mut MarkTiming,
        prior: impl FnOnce() -> Option<Pose>,
        k: &Intrinsics,
        model: &[Point3; 4],
    ) -> Result<[Option<Point2>; 4], StopReason> {
        let t0 = Instant::now();
        if let Some(tr) = &mut self.tracker {
            let out = tr.update(image, self.predicted.as_ref().map(|p| p.as_slice()));
            timing.track_s = Some(t0.elapsed().as_secs_f64());
            return Ok(std::array::from_fn(|j| out[j]));
        }
        let acquired = match (self.near_goal, prior()) {
            (Some(angle), Some(goal)) => self.acquirer.acquire_near_goal(image, model, k, &goal, angle),
            (_, prior) => self.acquirer.acquire(image, model, k, prior.as_ref()),
        };
        timing.detect_s = Some(t0.elapsed().as_secs_f64());
        let blobs = acquired.map_err(|e| match e {
            AcquireError::NotFound(_) => StopReason::MarksNotFound,
            AcquireError::NotLabelled(_) => StopReason::MarksNotLabelled,
        })?;
        self.tracker = Some(Tracker::new(&blobs, &self.mark_config).map_err(|_| StopReason::MarksNotFound)?);
        Ok(blobs.map(|b| Some(b.centre)))
    }

    /// Records the offsets of the measured marks `s` from their reprojection at the tracked pose.
    pub(crate) fn set_offsets(
        &mut self,
        s: &[Point2; 4],
        k: &Intrinsics,
        camera_T_gripper: &Pose,
        model: &[Point3; 4],
    ) {
        if let Ok(r) = servo::project_marks(k, camera_T_gripper, model) {
            for j in 0..4 {
                self.offsets[j] = s[j] - r[j];
            }
        }
    }

    /// Predicts the next frame's marks: their projection at `camera_T_gripper` plus the last offsets.
    pub(crate) fn predict(&mut self, k: &Intrinsics, camera_T_gripper: &Pose, model: &[Point3; 4]) {
        let offsets = self.offsets;
        self.predicted = servo::project_marks(k, camera_T_gripper, model)
            .ok()
            .map(|r| std::array::from_fn(|j| r[j] + offsets[j]));
    }
}
