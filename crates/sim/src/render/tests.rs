//! Renderer tests against analytic references, and mark detection and tracking on rendered frames.

use super::*;
use geometry::{Intrinsics, Point2, Pose};
use nalgebra::{Translation3, UnitQuaternion};
use vision::marks::{Detector, MarkConfig, Tracker, select_alike};

/// A camera at the world origin looking along +z; disks of radius 8 px at depth 1 m (f = 800 px).
fn disk_scene(w: u32, h: u32, centres: &[Point2]) -> Scene {
    let k = Intrinsics::centred(800.0, w, h);
    let mut s = Scene::empty(k, Pose::identity(), 40.0);
    for p in centres {
        let (x, y) = k.normalize(p);
        s.disks.push(Disk {
            centre: Point3::new(x, y, 1.0),
            normal: -Vec3::z(),
            radius: 0.01,
            intensity: 220.0,
        });
    }
    s
}

/// The (I − b)-weighted centroid over a circle of radius `r` around `p` (independent of vision's tracker).
fn plain_centroid(img: &GrayImage, p: Point2, r: f64, b: f64) -> (Point2, f64) {
    let (mut m, mut su, mut sv) = (0.0, 0.0, 0.0);
    for v in 0..img.height() {
        for u in 0..img.width() {
            let (du, dv) = (u as f64 - p.x, v as f64 - p.y);
            if du * du + dv * dv <= r * r {
                let wgt = img.get(u, v) as f64 - b;
                m += wgt;
                su += wgt * u as f64;
                sv += wgt * v as f64;
            }
        }
    }
    (Point2::new(su / m, sv / m), m)
}

#[test]
fn cuboid_and_prism_faces_point_outwards() {
    let c = Mesh::cuboid(Pose::identity(), Vec3::new(1.0, 2.0, 3.0), [1.0; 3]);
    let hex: Vec<[f64; 2]> = (0..6).map(|i| [(i as f64).cos(), (i as f64).sin()]).collect();
    let p = Mesh::prism(Pose::identity(), &hex, 1.0, [1.0; 3]);
    for (mesh, centre) in [(&c, Point3::origin()), (&p, Point3::new(0.0, 0.0, 0.5))] {
        for f in &mesh.faces {
            let n = polygon_normal(f);
            let mid = f.iter().fold(Vec3::zeros(), |a, q| a + q.coords) / f.len() as f64;
            assert!(n.dot(&(mid - centre.coords)) > 0.0, "inward face {f:?}");
        }
    }
}

#[test]
fn rendered_disk_centroid_and_area_match_the_analytic_disk() {
    let mut r = Renderer::new();
    for (i, c) in
        [Point2::new(80.0, 60.0), Point2::new(80.37, 59.21), Point2::new(81.5, 60.5)].iter().enumerate()
    {
        let img = r.render_gray(&disk_scene(160, 120, &[*c]), &RenderOptions::default()).unwrap();
        let (got, mass) = plain_centroid(&img, *c, 11.0, 40.0);
        assert!((got - c).norm() < 0.01, "case {i}: centroid {got} vs {c}");
        let area = mass / 180.0;
        assert!((area - std::f64::consts::PI * 64.0).abs() < 1.5, "case {i}: area {area}");
    }
    // A tilted disk: the centroid is the analytic ellipse centre, not the projected disk centre.
    let k = Intrinsics::centred(800.0, 160, 120);
    let mut s = Scene::empty(k, Pose::identity(), 40.0);
    let (c, n) = (Point3::new(0.01, -0.005, 0.5), Vec3::new(0.6, 0.3, -1.0));
    s.disks.push(Disk { centre: c, normal: n, radius: 0.006, intensity: 220.0 });
    let img = r.render_gray(&s, &RenderOptions::default()).unwrap();
    let analytic = disk_image_centre(&k, &c, &n, 0.006).unwrap();
    let (got, _) = plain_centroid(&img, analytic, 13.0, 40.0);
    assert!((got - analytic).norm() < 0.01, "tilted: {got} vs {analytic}");
    let projected = k.project(&c).unwrap();
    assert!((projected - analytic).norm() > 0.01, "the reference must be the ellipse centre");
}

#[test]
fn occlusion_shading_determinism_and_options() {
    let k = Intrinsics::centred(800.0, 160, 120);
    let mut s = disk_scene(160, 120, &[Point2::new(79.5, 59.5)]);
    s.light = Light { direction: -Vec3::z(), intensity: 100.0, ambient: 20.0 };
    // A box 0.5 m from the camera, in front of the disk, facing the camera.
    let at = Pose::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::identity());
    s.meshes.push(Mesh::cuboid(at, Vec3::new(0.006, 0.006, 0.006), [0.5, 0.5, 0.5]));
    let mut r = Renderer::new();
    let img = r.render_gray(&s, &RenderOptions::default()).unwrap();
    // The front face (normal −z) is lit head-on: 0.5 (20 + 100) = 60; it hides the disk's centre.
    assert_eq!(img.get(80, 60), 60);
    // Beside the box (9.6 px wide) the disk shows.
    assert_eq!(img.get(86, 60), 220);
    assert_eq!(img.get(5, 5), 40);
    let opts = RenderOptions { noise_sigma: 5.0, seed: 7, ..Default::default() };
    let a = r.render_gray(&s, &opts).unwrap();
    assert_eq!(a, r.render_gray(&s, &opts).unwrap());
    assert_ne!(a, r.render_gray(&s, &RenderOptions { seed: 8, ..opts }).unwrap());
    let blur = r.render_gray(&s, &RenderOptions { blur_sigma: 1.5, ..Default::default() }).unwrap();
    assert!(blur.get(85, 60) < 215 && blur.get(85, 60) > 65, "{}", blur.get(85, 60));
    let rgb = r.render_rgb(&default_scene().scene, &RenderOptions::default()).unwrap();
    assert_eq!((rgb.width(), rgb.height()), (640, 480));
    // Barrel distortion pulls an off-centre disk towards the image centre.
    let off = disk_scene(160, 120, &[Point2::new(130.0, 60.0)]);
    let dist = r.render_gray(&off, &RenderOptions { distortion: [-0.3, 0.0], ..Default::default() }).unwrap();
    let (moved, _) = plain_centroid(&dist, Point2::new(129.0, 60.0), 11.0, 40.0);
    let rd = (130.0 - k.cx) / 800.0;
    let expect = k.cx + 800.0 * rd * (1.0 - 0.3 * rd * rd);
    assert!((moved.x - expect).abs() < 0.1, "distorted {moved} vs {expect}");
    assert!(r.render_gray(&s, &RenderOptions { noise_sigma: f32::NAN, ..Default::default() }).is_err());
    let mut bad = s.clone();
    bad.intrinsics.width = 0;
    assert!(matches!(r.render_gray(&bad, &RenderOptions::default()), Err(RenderError::BadCamera(_))));
}

#[test]
fn default_scene_marks_are_detected_at_their_analytic_centres() {
    let d = default_scene();
    let mut r = Renderer::new();
    let img =
        r.render_gray(&d.scene, &RenderOptions { noise_sigma: 2.0, seed: 1, ..Default::default() }).unwrap();
    let mut det = Detector::new(&MarkConfig::default()).unwrap();
    let blobs = det.detect(&img).to_vec();
    let four = select_alike(&blobs, 4).unwrap();
    let cam = &d.scene.camera_T_world;
    for disk in &d.scene.disks {
        let c = cam * disk.centre;
        let n = cam.rotation * disk.normal;
        let truth = disk_image_centre(&d.scene.intrinsics, &c, &n, disk.radius).unwrap();
        let best = four.iter().map(|b| (b.centre - truth).norm()).fold(f64::INFINITY, f64::min);
        assert!(best < 0.1, "mark at {truth} found {best} px off; blobs {blobs:?}");
    }
}

/// Error statistics of mark centres over `frames` frames of a moving gripper (4 marks each).
pub(crate) fn moving_gripper_errors(frames: usize, sigma: f32, seed: u64) -> (Vec<f64>, usize) {
    let k = Intrinsics::centred(800.0, 640, 480);
    let marks = DEFAULT_MARKS.map(|m| Point3::new(m[0], m[1], m[2]));
    let mut r = Renderer::new();
    let cfg = MarkConfig::default();
    let mut errors = Vec::with_capacity(4 * frames);
    let mut lost = 0;
    let mut tracker: Option<Tracker> = None;
    for f in 0..frames {
        let t = f as f64 / frames as f64;
        // Gripper 0.7 m in front of the camera, back (−z_g) towards it, sweeping and turning.
        let pose = Pose::from_parts(
            Translation3::new(0.08 * (6.0 * t).sin(), 0.05 * (4.0 * t).cos(), 0.7 + 0.05 * (3.0 * t).sin()),
            UnitQuaternion::from_euler_angles(0.25 * (5.0 * t).sin(), 0.2 * (7.0 * t).cos(), 3.0 * t),
        );
        // Marks face −z_g, towards the camera.
        let camera_T_gripper = pose;
        let mut s = Scene::empty(k, Pose::identity(), 40.0);
        let normal = camera_T_gripper.rotation * -Vec3::z();
        for b in &marks {
            s.disks.push(Disk {
                centre: camera_T_gripper * b,
                normal,
                radius: 0.7 * 8.0 / 800.0,
                intensity: 220.0,
            });
        }
        let opts = RenderOptions { noise_sigma: sigma, seed: seed + f as u64, ..Default::default() };
        let img = r.render_gray(&s, &opts).unwrap();
        let truth: Vec<Point2> =
            s.disks.iter().map(|d| disk_image_centre(&k, &d.centre, &d.normal, d.radius).unwrap()).collect();
        let tr = match tracker.as_mut() {
            Some(tr) => tr,
            None => {
                let mut det = Detector::new(&cfg).unwrap();
                let blobs = select_alike(det.detect(&img), 4).unwrap();
                // Order the initial blobs as the truth (identity is what the test checks afterwards).
                let init: Vec<_> = truth
                    .iter()
                    .map(|t| {
                        *blobs
                            .iter()
                            .min_by(|a, b| (a.centre - t).norm().total_cmp(&(b.centre - t).norm()))
                            .unwrap()
                    })
                    .collect();
                tracker.insert(Tracker::new(&init, &cfg).unwrap())
            }
        };
        let out = tr.update(&img, None);
        for (o, t) in out.iter().zip(&truth) {
            match o {
                Some(p) => errors.push((p - t).norm()),
                None => lost += 1,
            }
        }
    }
    (errors, lost)
}

pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn moving_gripper_centroid_accuracy_short_run() {
    for (sigma, bound) in [(5.0, 0.03), (20.0, 0.06)] {
        let (mut e, lost) = moving_gripper_errors(40, sigma, 100);
        let m = median(&mut e);
        let max = e.iter().cloned().fold(0.0, f64::max);
        assert_eq!(lost, 0, "sigma {sigma}");
        assert!(m <= bound && max < 0.5, "sigma {sigma}: median {m}, max {max} (identity swap if large)");
    }
}

/// The figures: 2,000 frames at sigma 5 and 20 (run by hand: `cargo test -p servograsp-sim
/// --release -- --ignored --nocapture centroid_accuracy_2000`).
#[test]
#[ignore]
fn centroid_accuracy_2000_frames() {
    for sigma in [5.0, 20.0] {
        let (mut e, lost) = moving_gripper_errors(2000, sigma, 1000);
        let n = e.len();
        let m = median(&mut e);
        let p90 = e[n * 9 / 10];
        let max = e[n - 1];
        println!("sigma {sigma}: {n} centres, median {m:.4} px, 90th {p90:.4}, max {max:.4}, lost {lost}");
    }
}

#[test]
fn noise_is_gaussian_with_the_requested_sigma() {
    assert!((post::inverse_normal_cdf(0.975) - 1.959964).abs() < 1e-6);
    assert!((post::inverse_normal_cdf(0.001) + 3.090232).abs() < 1e-6);
    let s = Scene::empty(Intrinsics::centred(800.0, 320, 240), Pose::identity(), 100.0);
    let img = Renderer::new()
        .render_gray(&s, &RenderOptions { noise_sigma: 10.0, seed: 3, ..Default::default() })
        .unwrap();
    let n = img.data().len() as f64;
    let mean = img.data().iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = img.data().iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
    let kurt = img.data().iter().map(|&v| (v as f64 - mean).powi(4)).sum::<f64>() / n / (var * var);
    // Rounding adds 1/12 to the variance.
    assert!((mean - 100.0).abs() < 0.1, "mean {mean}");
    assert!((var - 100.0 - 1.0 / 12.0).abs() < 1.5, "variance {var}");
    assert!((kurt - 3.0).abs() < 0.1, "kurtosis {kurt}");
    // Neighbouring pixels are uncorrelated.
    let d = img.data();
    let cov = d.windows(2).map(|p| (p[0] as f64 - mean) * (p[1] as f64 - mean)).sum::<f64>() / (n - 1.0);
    assert!(cov.abs() < 1.0, "covariance of neighbours {cov}");
}

/// Tracks `frames` frames of `scene_at(f) -> (scene, truth)`, where `truth[i]` is mark `i`'s analytic
/// centre or `None` when it is hidden; checks that every visible mark keeps its identity (within 0.3 px)
/// and that no hidden mark is reported; returns how many visible mark-frames were reported lost.
fn track_sequence(
    frames: usize,
    sigma: f32,
    scene_at: impl Fn(usize) -> (Scene, Vec<Option<Point2>>),
) -> usize {
    let cfg = MarkConfig::default();
    let mut r = Renderer::new();
    let mut tracker: Option<Tracker> = None;
    let mut lost = 0;
    for f in 0..frames {
        let (s, truth) = scene_at(f);
        let img = r
            .render_gray(&s, &RenderOptions { noise_sigma: sigma, seed: f as u64, ..Default::default() })
            .unwrap();
        let tr = tracker.get_or_insert_with(|| {
            let mut det = Detector::new(&cfg).unwrap();
            let blobs = det.detect(&img).to_vec();
            let init: Vec<_> = truth
                .iter()
                .map(|t| {
                    let t = t.expect("all marks visible in the first frame");
                    *blobs
                        .iter()
                        .min_by(|a, b| (a.centre - t).norm().total_cmp(&(b.centre - t).norm()))
                        .unwrap()
                })
                .collect();
            Tracker::new(&init, &cfg).unwrap()
        });
        let out = tr.update(&img, None).to_vec();
        for (i, (o, t)) in out.iter().zip(&truth).enumerate() {
            match (o, t) {
                (Some(p), Some(t)) => assert!((p - t).norm() < 0.3, "frame {f}, mark {i}: {p} vs {t}"),
                (None, Some(_)) => lost += 1,
                (Some(p), None) => panic!("frame {f}: hidden mark {i} reported at {p}"),
                (None, None) => {}
            }
        }
    }
    lost
}

fn flat_disks(k: Intrinsics, disks: &[(Point2, f64)], bg: f32) -> (Scene, Vec<Option<Point2>>) {
    let mut s = Scene::empty(k, Pose::identity(), bg);
    for (p, r_px) in disks {
        let (x, y) = k.normalize(p);
        s.disks.push(Disk {
            centre: Point3::new(x, y, 1.0),
            normal: -Vec3::z(),
            radius: r_px / k.fx,
            intensity: 220.0,
        });
    }
    let truth = disks.iter().map(|(p, _)| Some(*p)).collect();
    (s, truth)
}

#[test]
fn identity_is_kept_when_the_gripper_turns_180_degrees() {
    let k = Intrinsics::centred(800.0, 320, 240);
    let marks = DEFAULT_MARKS.map(|m| Point3::new(m[0], m[1], m[2]));
    let lost = track_sequence(60, 5.0, |f| {
        // A turn by 180 degrees about the optical axis (3 degrees a frame) while drifting sideways.
        let angle = std::f64::consts::PI * f as f64 / 59.0;
        let pose = Pose::from_parts(
            Translation3::new(0.01 * f as f64 / 59.0, 0.0, 0.7),
            UnitQuaternion::from_euler_angles(0.15, -0.1, angle),
        );
        let mut s = Scene::empty(k, Pose::identity(), 40.0);
        let normal = pose.rotation * -Vec3::z();
        for b in &marks {
            s.disks.push(Disk { centre: pose * b, normal, radius: 0.0056, intensity: 220.0 });
        }
        let truth = s.disks.iter().map(|d| disk_image_centre(&k, &d.centre, &d.normal, d.radius)).collect();
        (s, truth)
    });
    assert_eq!(lost, 0);
}

#[test]
fn identity_is_kept_when_marks_pass_close() {
    let k = Intrinsics::centred(800.0, 240, 160);
    // Two marks of radius 8 px cross on parallel tracks 20 px apart (4 px between edges), 2 px a frame;
    // a third stands still next to the crossing point.
    let lost = track_sequence(50, 5.0, |f| {
        let x = 2.0 * f as f64;
        flat_disks(
            k,
            &[
                (Point2::new(50.0 + x, 70.0), 8.0),
                (Point2::new(190.0 - x, 90.0), 8.0),
                (Point2::new(120.0, 110.5), 8.0),
            ],
            40.0,
        )
    });
    assert_eq!(lost, 0);
}

#[test]
fn a_hidden_mark_is_reported_lost_then_recovered() {
    let k = Intrinsics::centred(800.0, 240, 160);
    // Three marks translate together; mark 1 is hidden (behind an occluder) in frames 10..20.
    let lost = track_sequence(40, 5.0, |f| {
        let d = Vector2d(1.5 * f as f64, 0.5 * f as f64);
        let marks = [Point2::new(40.0, 40.0), Point2::new(90.0, 55.0), Point2::new(60.0, 95.0)];
        let (mut s, mut truth) =
            flat_disks(k, &marks.map(|m| (Point2::new(m.x + d.0, m.y + d.1), 8.0)), 40.0);
        if (10..20).contains(&f) {
            // An occluding box 0.5 m from the camera over mark 1.
            let (x, y) = k.normalize(&truth[1].unwrap());
            let at = Pose::from_parts(Translation3::new(x * 0.5, y * 0.5, 0.5), UnitQuaternion::identity());
            s.meshes.push(Mesh::cuboid(at, Vec3::new(0.02, 0.02, 0.01), [0.2, 0.2, 0.2]));
            truth[1] = None;
        }
        (s, truth)
    });
    // Recovered on the first frames after it reappears (at most 1 frame late).
    assert!(lost <= 1, "lost {lost} visible mark-frames");
}

#[derive(Clone, Copy)]
struct Vector2d(f64, f64);

#[test]
fn distractors_next_to_the_marks_are_not_taken() {
    let k = Intrinsics::centred(800.0, 240, 160);
    // Marks of radius 8 px moving 1.5 px a frame; a specular spot (radius 2.5 px), a larger bright disk
    // (radius 16 px) and a faint disk pass close by.
    let mut r = Renderer::new();
    let cfg = MarkConfig::default();
    let mut tracker: Option<Tracker> = None;
    for f in 0..40 {
        let x = 1.5 * f as f64;
        let marks = [(Point2::new(40.0 + x, 40.0), 8.0), (Point2::new(40.0 + x, 110.0), 8.0)];
        let (mut s, truth) = flat_disks(k, &marks, 40.0);
        let (extra, _) = flat_disks(
            k,
            &[
                (Point2::new(200.0 - x, 60.0), 2.5),
                (Point2::new(200.0 - 1.2 * x, 118.0), 16.0),
                (Point2::new(120.0, 75.0), 8.0),
            ],
            40.0,
        );
        s.disks.extend(extra.disks);
        s.disks[4].intensity = 80.0; // faint
        let img =
            r.render_gray(&s, &RenderOptions { noise_sigma: 5.0, seed: f, ..Default::default() }).unwrap();
        if f == 0 {
            let mut det = Detector::new(&cfg).unwrap();
            let blobs = det.detect(&img).to_vec();
            let two = select_alike(&blobs, 2).unwrap();
            let mut init = two.clone();
            init.sort_by(|a, b| a.centre.y.total_cmp(&b.centre.y));
            for (b, t) in init.iter().zip(&truth) {
                assert!((b.centre - t.unwrap()).norm() < 0.1, "selected {b:?}");
            }
            tracker = Some(Tracker::new(&init, &cfg).unwrap());
        }
        let out = tracker.as_mut().unwrap().update(&img, None);
        for (o, t) in out.iter().zip(&truth) {
            let p = o.unwrap_or_else(|| panic!("frame {f}: mark lost"));
            assert!((p - t.unwrap()).norm() < 0.3, "frame {f}: {p} vs {t:?}");
        }
    }
}
