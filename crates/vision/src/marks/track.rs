//! Frame-to-frame tracking of `n` marks with identity kept: a windowed search around each predicted
//! position, conflicts resolved so that two marks never take the same blob, lost marks predicted from the
//! visible ones and recovered by re-detection.

use super::detect::Detector;
use super::measure::{Blob, Measurer};
use super::{MarkConfig, MarkError};
use crate::image::GrayImage;
use geometry::{Intrinsics, Point2};
use nalgebra::Vector2;

#[derive(Debug, Clone, Copy)]
struct Track {
    /// Last measured (or predicted, when lost) position.
    pos: Point2,
    /// Image velocity, pixels per frame.
    vel: Vector2<f64>,
    /// The last measurement, for the size and contrast gates.
    last: Blob,
    /// Frames since the last measurement.
    lost: u32,
    /// Whether the last prediction was within 0.3 px of the measurement (the fast path then starts
    /// centred on the prediction, [`Measurer::refine_near`]).
    near: bool,
}

/// Follows `n` marks through a sequence; mark `i` keeps index `i`.
#[derive(Debug, Clone)]
pub struct Tracker {
    measurer: Measurer,
    detector: Detector,
    tracks: Vec<Track>,
    /// Positions of the last frame in which every mark was seen (reference for predicting lost ones).
    reference: Vec<Point2>,
    found: Vec<Option<Blob>>,
    out: Vec<Option<Point2>>,
    frame: u64,
    /// The camera whose lens distortion [`Self::update`] removes from its output (none: image pixels).
    camera: Option<Intrinsics>,
    /// The predictions in image pixels and the output in pinhole pixels, when `camera` is set.
    seen_predicted: Vec<Point2>,
    pinhole_out: Vec<Option<Point2>>,
}

impl Tracker {
    /// Starts tracking the given blobs (mark `i` = `initial[i]`, e.g. after labelling).
    pub fn new(initial: &[Blob], cfg: &MarkConfig) -> Result<Self, MarkError> {
        cfg.validate()?;
        if initial.is_empty() {
            return Err(MarkError::TooFew { found: 0, expected: 1 });
        }
        // Thresholds relative to the marks' own size: re-detection looks for marks down to half the smallest
        // first radius; the measurements of tracked marks go down to 0.3 of it (a disk turning from face-on
        // to 75° keeps √cos 75° = 0.51 of its equivalent radius, and the plate may move away too) and to 0.8
        // of the least aspect (beyond 4:1 a tracked mark fades out gracefully rather than at once), gated by
        // each mark's last measurement.
        let smallest = initial.iter().map(|b| b.radius).fold(f64::INFINITY, f64::min);
        let tracked = MarkConfig {
            min_radius: cfg.min_radius.min(0.3 * smallest).max(1.0),
            min_aspect: 0.8 * cfg.min_aspect,
            ..*cfg
        };
        let cfg = &MarkConfig { min_radius: cfg.min_radius.min(0.5 * smallest).max(1.0), ..*cfg };
        let tracks = initial
            .iter()
            .map(|b| Track { pos: b.centre, vel: Vector2::zeros(), last: *b, lost: 0, near: false })
            .collect();
        Ok(Self {
            measurer: Measurer::new(&tracked),
            detector: Detector::new(cfg)?,
            tracks,
            reference: initial.iter().map(|b| b.centre).collect(),
            found: vec![None; initial.len()],
            out: vec![None; initial.len()],
            frame: 0,
            camera: None,
            seen_predicted: Vec::with_capacity(initial.len()),
            pinhole_out: vec![None; initial.len()],
        })
    }

    /// Sets the camera whose lens distortion is removed: from then on [`Self::update`] returns pinhole
    /// pixels (`Intrinsics::undistort_pixel` of each measured centre: the pixel a camera with the same `K`
    /// and no distortion would see; `None` for a centre beyond the lens's usable field) and takes its
    /// predictions in pinhole pixels too (distorted with `Intrinsics::distort_pixel` before the search).
    /// The measurements of [`Self::blobs`] stay in the image's own pixels. `None` (the default): every
    /// position is in image pixels. An error for intrinsics that fail `Intrinsics::validate`.
    pub fn set_camera(&mut self, camera: Option<Intrinsics>) -> Result<(), MarkError> {
        if let Some(k) = &camera {
            k.validate().map_err(|_| MarkError::BadConfig("invalid camera intrinsics"))?;
        }
        self.camera = camera.filter(Intrinsics::is_distorted);
        Ok(())
    }

    /// Number of marks tracked.
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    /// Whether no mark is tracked (never: a tracker starts with at least one).
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// The last measurement of each mark (`None` while it is lost).
    pub fn blobs(&self) -> &[Option<Blob>] {
        &self.found
    }

    /// Tracks one frame. `predicted` (one per mark, pixels) are where the servo loop expects the marks from
    /// its last command; without it a constant-velocity prediction is used. Returns each mark's centre, or
    /// `None` for a mark not seen in this frame (hidden, out of the image, or merged with another blob).
    /// Positions are image pixels, or pinhole pixels once a distorted camera is set ([`Self::set_camera`]).
    ///
    /// Marks seen in the last frame are searched first; a lost mark is then searched around its position
    /// predicted from the marks found in this frame (the affine map or similarity from the last frame in
    /// which all were seen), and taken back only when the blob is near that prediction (within 2 radii or
    /// 0.2 of its distance to the nearest found mark) and alike the found marks in shape.
    pub fn update(&mut self, img: &GrayImage, predicted: Option<&[Point2]>) -> &[Option<Point2>] {
        let Some(k) = self.camera else {
            self.track(img, predicted);
            return &self.out;
        };
        let mut seen = std::mem::take(&mut self.seen_predicted);
        seen.clear();
        seen.extend(predicted.unwrap_or(&[]).iter().map(|p| k.distort_pixel(p)));
        self.track(img, predicted.map(|_| seen.as_slice()));
        self.seen_predicted = seen;
        for (o, p) in self.pinhole_out.iter_mut().zip(&self.out) {
            *o = p.and_then(|p| k.undistort_pixel(&p));
        }
        &self.pinhole_out
    }

    /// [`Self::update`] in image pixels: the measured centres in `self.out`.
    fn track(&mut self, img: &GrayImage, predicted: Option<&[Point2]>) {
        self.frame += 1;
        let n = self.tracks.len();
        let cfg = *self.measurer.config();
        let given = |i: usize| match predicted {
            Some(p) if p.len() == n && p[i].x.is_finite() && p[i].y.is_finite() => Some(p[i]),
            _ => None,
        };
        for i in 0..n {
            let t = self.tracks[i];
            self.found[i] = None;
            if t.lost == 0 {
                let p = given(i).unwrap_or(t.pos + t.vel);
                self.found[i] = search(&mut self.measurer, img, p, cfg.search_radius, &t.last, t.near);
                self.tracks[i].near = self.found[i].is_some_and(|b| (b.centre - p).norm() < 0.3);
            }
        }
        self.resolve_conflicts();
        for i in 0..n {
            let t = self.tracks[i];
            if t.lost == 0 {
                continue;
            }
            self.current();
            let p = given(i).or_else(|| predict_from_visible(&self.reference, &self.out, i)).unwrap_or(t.pos);
            self.found[i] = search(&mut self.measurer, img, p, 2.0 * cfg.search_radius, &t.last, false)
                .filter(|b| plausible(b, p, &self.found, i));
        }
        self.resolve_conflicts();
        // Re-detection over the whole image for marks lost for a while (every 5th frame).
        let long_lost = (0..n).any(|i| self.found[i].is_none() && self.tracks[i].lost >= 2);
        if long_lost && self.frame.is_multiple_of(5) {
            self.redetect(img);
        }
        self.current();
        for i in 0..n {
            let t = &mut self.tracks[i];
            match self.found[i] {
                Some(b) => {
                    t.vel = if t.lost == 0 { b.centre - t.pos } else { Vector2::zeros() };
                    t.pos = b.centre;
                    t.last = b;
                    t.lost = 0;
                }
                None => (t.lost, t.near) = (t.lost + 1, false),
            }
        }
        if self.found.iter().all(|f| f.is_some()) {
            for i in 0..n {
                self.reference[i] = self.tracks[i].pos;
            }
        } else {
            for i in 0..n {
                if self.found[i].is_none()
                    && let Some(p) = predict_from_visible(&self.reference, &self.out, i)
                {
                    self.tracks[i].pos = p;
                }
            }
        }
    }

    /// Copies the found centres into the output slots.
    fn current(&mut self) {
        for (o, f) in self.out.iter_mut().zip(&self.found) {
            *o = f.map(|b| b.centre);
        }
    }

    /// Two marks never share a blob: the one whose last position is farther gives it up.
    fn resolve_conflicts(&mut self) {
        let n = self.tracks.len();
        for i in 0..n {
            for j in i + 1..n {
                if let (Some(a), Some(b)) = (self.found[i], self.found[j])
                    && (a.centre - b.centre).norm() < 0.5 * (a.radius + b.radius)
                {
                    let di = (a.centre - self.tracks[i].pos).norm();
                    let dj = (b.centre - self.tracks[j].pos).norm();
                    if di <= dj {
                        self.found[j] = None;
                    } else {
                        self.found[i] = None;
                    }
                }
            }
        }
    }

    /// Re-detects lost marks over the whole image: each takes the unused mark-like blob nearest to its
    /// predicted position that matches its size and contrast and passes [`plausible`].
    fn redetect(&mut self, img: &GrayImage) {
        let n = self.tracks.len();
        let max_dist = 4.0 * self.measurer.config().search_radius;
        self.current();
        let blobs = self.detector.detect(img);
        for i in 0..n {
            if self.found[i].is_some() {
                continue;
            }
            let p = predict_from_visible(&self.reference, &self.out, i).unwrap_or(self.tracks[i].pos);
            let last = self.tracks[i].last;
            let mut best: Option<(f64, Blob)> = None;
            for b in blobs {
                let used = self.found.iter().flatten().any(|f| (f.centre - b.centre).norm() < f.radius);
                if used || !alike(b, &last) || !plausible(b, p, &self.found, i) {
                    continue;
                }
                let d = (b.centre - p).norm();
                if d < max_dist && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, *b));
                }
            }
            self.found[i] = best.map(|(_, b)| b);
        }
    }
}

/// Whether blob `b` may be lost mark `i` predicted at `p`, given the marks found now: within 2 radii of
/// `p` or 0.2 of the distance from `p` to the nearest found mark (whichever is larger), and, when marks are
/// found, of a shape within 0.35 (relative Frobenius distance of `N`) of their mean shape: the marks lie on
/// one body, so they turn together.
fn plausible(b: &Blob, p: Point2, found: &[Option<Blob>], i: usize) -> bool {
    let others = || found.iter().enumerate().filter(move |(j, _)| *j != i).filter_map(|(_, f)| f.as_ref());
    let nearest = others().map(|f| (f.centre - p).norm()).fold(f64::INFINITY, f64::min);
    let gate = (2.0 * b.radius).max(if nearest.is_finite() { 0.2 * nearest } else { f64::INFINITY });
    if (b.centre - p).norm() > gate {
        return false;
    }
    let count = others().count();
    if count == 0 {
        return true;
    }
    let mut mean = [0.0; 3];
    for f in others() {
        for (m, s) in mean.iter_mut().zip(f.shape) {
            *m += s / count as f64;
        }
    }
    let frob = |s: [f64; 3]| (s[0] * s[0] + 2.0 * s[1] * s[1] + s[2] * s[2]).sqrt();
    frob([b.shape[0] - mean[0], b.shape[1] - mean[1], b.shape[2] - mean[2]]) <= 0.35 * frob(mean)
}

/// Predicts mark `i` from the marks found now (`current`) by the similarity (2 found) or the least-squares
/// affine map (3 or more) taking their `reference` positions to their current ones; `None` with fewer than
/// 2 found or a degenerate set. Allocation-free.
fn predict_from_visible(reference: &[Point2], current: &[Option<Point2>], i: usize) -> Option<Point2> {
    let visible = || (0..current.len()).filter(move |&j| j != i).filter_map(|j| current[j].map(|c| (j, c)));
    let r = reference;
    let count = visible().count();
    if count >= 3 {
        // Least-squares affine map: [u v 1] A = [u' v'].
        let mut ata = nalgebra::Matrix3::zeros();
        let mut atb = nalgebra::Matrix3x2::zeros();
        for (j, b) in visible() {
            let a = nalgebra::Vector3::new(r[j].x, r[j].y, 1.0);
            ata += a * a.transpose();
            atb += a * nalgebra::RowVector2::new(b.x, b.y);
        }
        let m = ata.try_inverse()? * atb;
        let q = nalgebra::RowVector3::new(r[i].x, r[i].y, 1.0) * m;
        return Some(Point2::new(q[0], q[1]));
    }
    if count == 2 {
        let mut it = visible();
        let ((a, ca), (b, cb)) = (it.next()?, it.next()?);
        let (ra, rb) = (r[a], r[b]);
        let (dr, dc) = (rb - ra, cb - ca);
        let den = dr.norm_squared();
        if den < 1e-9 {
            return None;
        }
        // Complex ratio dc / dr = similarity.
        let (s, c) = ((dr.x * dc.y - dr.y * dc.x) / den, (dr.x * dc.x + dr.y * dc.y) / den);
        let q = r[i] - ra;
        return Some(ca + Vector2::new(c * q.x - s * q.y, s * q.x + c * q.y));
    }
    None
}

fn alike(b: &Blob, last: &Blob) -> bool {
    let ar = b.area / last.area;
    let cr = b.contrast / last.contrast;
    (0.5..2.0).contains(&ar) && (0.5..2.0).contains(&cr)
}

/// The tracker's fast path: the blob seen last, re-measured around the prediction `p` without a fit
/// ([`Measurer::refine`], or [`Measurer::refine_near`] when `near`), kept when alike `last` and within half
/// a radius of `p`.
fn fast_path(m: &mut Measurer, img: &GrayImage, p: Point2, last: &Blob, near: bool) -> Option<Blob> {
    let b = if near { m.refine_near(img, p, last) } else { m.refine(img, p, last) }.ok()?;
    (alike(&b, last) && (b.centre - p).norm() < 0.5 * b.radius.max(last.radius)).then_some(b)
}

/// Searches the square of half-width `radius` around `p` for the blob nearest to `p` that is alike `last`.
/// `near`: the prediction is expected within 0.4 px ([`Measurer::refine_near`]).
fn search(
    m: &mut Measurer,
    img: &GrayImage,
    p: Point2,
    radius: f64,
    last: &Blob,
    near: bool,
) -> Option<Blob> {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let thr = (last.background + 0.5 * last.contrast).clamp(0.0, 255.0) as u8;
    let (pu, pv) = (p.x.round() as i64, p.y.round() as i64);
    if pu < -(radius as i64) || pv < -(radius as i64) || pu >= w + radius as i64 || pv >= h + radius as i64 {
        return None;
    }
    let accept = |b: &Blob| alike(b, last);
    if let Some(b) = fast_path(m, img, p, last, near) {
        return Some(b);
    }
    // The pixel nearest to the prediction first: usually inside the mark.
    let (cu, cv) = (pu.clamp(0, w - 1), pv.clamp(0, h - 1));
    if img.get(cu as usize, cv as usize) >= thr
        && let Ok(b) = m.measure(img, (cu as usize, cv as usize), last.background)
        && accept(&b)
        && (b.centre - p).norm() < 0.5 * b.radius
    {
        return Some(b);
    }
    // Sparse scan of the window, seeds ordered by distance to the prediction.
    let stride = ((0.9 * last.radius).floor() as i64).max(1);
    let r = radius.ceil() as i64;
    let mut best: Option<(f64, Blob)> = None;
    let mut ring = 0;
    while ring * stride <= r {
        // Seeds on the square ring at Chebyshev distance `ring * stride`.
        let d = ring * stride;
        let mut visit = |su: i64, sv: i64, best: &mut Option<(f64, Blob)>| {
            if su < 0 || sv < 0 || su >= w || sv >= h || img.get(su as usize, sv as usize) < thr {
                return;
            }
            if let Some((_, b)) = best
                && (b.centre.x - su as f64).powi(2) + (b.centre.y - sv as f64).powi(2)
                    <= (b.radius + 1.0).powi(2)
            {
                return;
            }
            if let Ok(b) = m.measure(img, (su as usize, sv as usize), last.background)
                && accept(&b)
            {
                let dist = (b.centre - p).norm();
                if best.is_none_or(|(bd, _)| dist < bd) {
                    *best = Some((dist, b));
                }
            }
        };
        if d == 0 {
            visit(pu, pv, &mut best);
        } else {
            let mut k = -d;
            while k <= d {
                visit(pu + k, pv - d, &mut best);
                visit(pu + k, pv + d, &mut best);
                if k != -d && k != d {
                    visit(pu - d, pv + k, &mut best);
                    visit(pu + d, pv + k, &mut best);
                }
                k += stride;
            }
        }
        // A blob found closer than the next ring of seeds cannot be beaten by farther seeds' blobs by much.
        if let Some((bd, b)) = best
            && bd < 0.5 * b.radius
        {
            break;
        }
        ring += 1;
    }
    best.map(|(_, b)| b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::marks::Detector;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// A `w`×`h` frame: background 40, disks of radius 8 at 220 (8×8 supersampled), then a dark occluder
    /// (gray 25, box `[u0, u1) × [v0, v1)`) in front, then Gaussian noise.
    fn frame(
        w: usize,
        h: usize,
        disks: &[Point2],
        occluder: Option<(usize, usize, usize, usize)>,
        sigma: f64,
        seed: u64,
    ) -> GrayImage {
        let mut img = GrayImage::filled(w, h, 0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sigma).unwrap();
        for v in 0..h {
            for u in 0..w {
                let mut val = 40.0;
                for d in disks {
                    let (du, dv) = (u as f64 - d.x, v as f64 - d.y);
                    if du.abs() > 10.0 || dv.abs() > 10.0 {
                        continue;
                    }
                    let inside = testkit::disk::subpixels_inside(du, dv, 8.0, 8);
                    val += 180.0 * inside as f64 / 64.0;
                }
                if let Some((u0, u1, v0, v1)) = occluder
                    && (u0..u1).contains(&u)
                    && (v0..v1).contains(&v)
                {
                    val = 25.0;
                }
                img.set(u, v, (val + noise.sample(&mut rng)).round().clamp(0.0, 255.0) as u8);
            }
        }
        img
    }

    /// The 4 marks of frame `f`: a quadrilateral translating 1.5 px and turning 1° a frame.
    fn marks_at(f: usize) -> [Point2; 4] {
        let (a, t) = (f as f64 * 1f64.to_radians(), 1.5 * f as f64);
        let base = [(-30.0, -20.0), (35.0, -25.0), (25.0, 30.0), (-20.0, 28.0)];
        base.map(|(x, y)| {
            Point2::new(90.0 + t + a.cos() * x - a.sin() * y, 80.0 + 0.4 * t + a.sin() * x + a.cos() * y)
        })
    }

    fn start(img: &GrayImage, truth: &[Point2]) -> Tracker {
        let cfg = MarkConfig::default();
        let blobs = Detector::new(&cfg).unwrap().detect(img).to_vec();
        let init: Vec<Blob> = truth
            .iter()
            .map(|t| {
                *blobs.iter().min_by(|a, b| (a.centre - t).norm().total_cmp(&(b.centre - t).norm())).unwrap()
            })
            .collect();
        Tracker::new(&init, &cfg).unwrap()
    }

    #[test]
    fn a_mark_hidden_for_10_frames_is_none_then_recovered_with_identities_kept() {
        let (w, h) = (240, 180);
        let hidden = 10..20;
        let mut tracker = None;
        for f in 0..40 {
            let truth = marks_at(f);
            // A dark occluder over mark 2 in the hidden frames (the mark wholly behind it).
            let occ = hidden.contains(&f).then(|| {
                let p = truth[2];
                (p.x as usize - 12, p.x as usize + 13, p.y as usize - 12, p.y as usize + 13)
            });
            let img = frame(w, h, &truth, occ, 5.0, f as u64);
            let tr = tracker.get_or_insert_with(|| start(&img, &truth));
            let out = tr.update(&img, None).to_vec();
            assert_eq!(out.len(), 4);
            for (i, (o, t)) in out.iter().zip(&truth).enumerate() {
                if i == 2 && hidden.contains(&f) {
                    assert!(o.is_none(), "frame {f}: hidden mark reported at {o:?}");
                    assert!(tr.blobs()[2].is_none());
                    continue;
                }
                let p = o.unwrap_or_else(|| panic!("frame {f}: visible mark {i} lost"));
                assert!((p - t).norm() < 0.1, "frame {f}, mark {i}: {p} vs {t}");
            }
        }
    }

    #[test]
    fn with_a_distorted_camera_the_centres_are_pinhole_pixels_and_round_trip_through_the_distortion() {
        // Strong barrel distortion about the centre of a 240x180 image (f = 150): the marks are up to a few
        // px from where a pinhole camera would see them.
        let d = geometry::Distortion::from_opencv([-0.25, 0.08, 0.001, -0.0015, 0.0]);
        let k = Intrinsics::new(150.0, 150.0, 120.0, 90.0, 240, 180).with_distortion(d);
        let mut tracker = None;
        for f in 0..12 {
            let pinhole = marks_at(f);
            let seen = pinhole.map(|p| k.distort_pixel(&p));
            assert!(pinhole.iter().zip(&seen).any(|(p, s)| (p - s).norm() > 1.0));
            let img = frame(240, 180, &seen, None, 5.0, 300 + f as u64);
            let tr: &mut Tracker = tracker.get_or_insert_with(|| {
                let mut t = start(&img, &seen);
                t.set_camera(Some(k)).unwrap();
                t
            });
            // Predictions in pinhole pixels on odd frames (distorted inside), constant velocity otherwise.
            let out =
                if f % 2 == 1 { tr.update(&img, Some(&pinhole)) } else { tr.update(&img, None) }.to_vec();
            for (i, o) in out.iter().enumerate() {
                let o = o.expect("tracked");
                assert!((o - pinhole[i]).norm() < 0.1, "frame {f}, mark {i}: {o} vs pinhole {}", pinhole[i]);
                // The measured blob is in image pixels; distorting the output gives it back.
                let b = tr.blobs()[i].expect("measured");
                assert!((k.distort_pixel(&o) - b.centre).norm() < 1e-6, "frame {f}, mark {i}");
                assert!((b.centre - seen[i]).norm() < 0.1);
            }
        }
        // Without distortion (or without a camera) the output is the image's pixels.
        let tr = tracker.as_mut().unwrap();
        tr.set_camera(Some(k.pinhole())).unwrap();
        let seen = marks_at(12).map(|p| k.distort_pixel(&p));
        let out = tr.update(&frame(240, 180, &seen, None, 5.0, 400), None).to_vec();
        assert!(out.iter().zip(&seen).all(|(o, s)| (o.expect("tracked") - s).norm() < 0.1));
        let bad = Intrinsics { fx: f64::NAN, ..k };
        assert!(matches!(tr.set_camera(Some(bad)), Err(MarkError::BadConfig(_))));
    }

    #[test]
    fn servo_predictions_are_followed_and_a_wrong_blob_is_never_taken() {
        // Marks jump 6 px a frame (beyond what the last velocity predicts) but the prediction is given.
        let (w, h) = (240, 180);
        let mut tracker = None;
        for f in 0..12 {
            let truth = marks_at(4 * f);
            let img = frame(w, h, &truth, None, 5.0, 100 + f as u64);
            let tr = tracker.get_or_insert_with(|| start(&img, &truth));
            // The servo loop's prediction: off by up to about a pixel.
            let predicted: Vec<Point2> =
                truth.iter().enumerate().map(|(i, t)| t + Vector2::new(0.7 - 0.3 * i as f64, -0.5)).collect();
            let out = tr.update(&img, Some(&predicted)).to_vec();
            for (o, t) in out.iter().zip(&truth) {
                assert!((o.expect("tracked") - t).norm() < 0.1, "frame {f}");
            }
        }
        // A frame with every mark gone: all lost, nothing invented.
        let tr = tracker.as_mut().unwrap();
        let empty = frame(w, h, &[], None, 5.0, 999);
        assert!(tr.update(&empty, None).iter().all(|o| o.is_none()));
    }
}
