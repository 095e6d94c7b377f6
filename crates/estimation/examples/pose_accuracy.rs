//! Monte-Carlo accuracy of `estimation::pose` on the reference setup of docs/pose.md, against Levenberg–Marquardt
//! started at the true pose on the same data. Run by hand, in release:
//!
//! ```text
//! cargo run --release -p servograsp-estimation --example pose_accuracy -- [trials] [seed] [scenario]
//! ```
//!
//! Reference setup: 4 points on a regular tetrahedron with 10 cm edges, depth 0.6–1.2 m, rotation up to 45°
//! about a random axis, f = 800 px, 640×480, Gaussian pixel noise σ = 0.5 px. Also: n = 6, 10, 20 points in a
//! 10 cm cube, a 10 cm square of marks, and the robust estimator on 20 points with 30% outliers.

use estimation::pose::{self, PoseMethod, PoseOptions, RobustOptions};
use geometry::{Intrinsics, Point2, Point3, Pose, Vec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;
use testkit::pose_setup::{gaussian, random_pose};

fn sse(k: &Intrinsics, pose: &Pose, model: &[Point3], image: &[Point2]) -> f64 {
    model
        .iter()
        .zip(image)
        .map(|(p, q)| k.project(&(pose * p)).map_or(f64::INFINITY, |r| (r - q).norm_squared()))
        .sum()
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[derive(Default)]
struct Stats {
    rot_deg: Vec<f64>,
    trans_mm: Vec<f64>,
}

impl Stats {
    fn push(&mut self, est: &Pose, truth: &Pose) {
        let (dr, dt) = geometry::se3::distance(est, truth);
        self.rot_deg.push(dr.to_degrees());
        self.trans_mm.push(dt * 1000.0);
    }
    fn row(&mut self) -> (f64, f64, f64, f64) {
        let (r50, r95) = (percentile(&mut self.rot_deg, 0.5), percentile(&mut self.rot_deg, 0.95));
        let (t50, t95) = (percentile(&mut self.trans_mm, 0.5), percentile(&mut self.trans_mm, 0.95));
        (r50, r95, t50, t95)
    }
}

static ONLY: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Whether the scenario `name` is selected by the optional third argument.
fn selected(name: &str) -> bool {
    ONLY.get().is_none_or(|o| name.contains(o.as_str()))
}

/// One scenario: our estimate against LM from the truth; prints one table row per method.
fn scenario(
    name: &str,
    trials: usize,
    seed: u64,
    make_model: &mut dyn FnMut(&mut ChaCha8Rng) -> Vec<Point3>,
    methods: &[(&str, PoseOptions)],
) {
    let k = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
    if !selected(name) {
        return;
    }
    let lm_from_truth = reference_options();
    for (mname, options) in methods {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut ours, mut reference) = (Stats::default(), Stats::default());
        let (mut gross, mut gross_unique, mut errors, mut ambiguous, mut gross_alt, mut missed) =
            (0, 0, 0, 0, 0, 0);
        let mut noise_free_worst: f64 = 0.0;
        let mut iterations = 0usize;
        let start = Instant::now();
        let mut solve_time = 0.0;
        for _ in 0..trials {
            let model = make_model(&mut rng);
            let truth = random_pose(&mut rng);
            let clean: Vec<Point2> = model.iter().map(|p| k.project(&(truth * p)).unwrap()).collect();
            let image: Vec<Point2> = clean
                .iter()
                .map(|p| Point2::new(p.x + 0.5 * gaussian(&mut rng), p.y + 0.5 * gaussian(&mut rng)))
                .collect();
            // Noise-free exactness.
            if let Ok(s) = pose::estimate(&k, &model, &clean, options) {
                let (dr, dt) = geometry::se3::distance(&s.camera_T_model, &truth);
                noise_free_worst = noise_free_worst.max(dr).max(dt / truth.translation.vector.norm());
            } else {
                noise_free_worst = f64::INFINITY;
            }
            let t0 = Instant::now();
            let result = pose::estimate(&k, &model, &image, options);
            solve_time += t0.elapsed().as_secs_f64();
            // Levenberg–Marquardt from the true pose on the same data (track = warm-started LM).
            let reference_pose = match pose::track_with_options(
                &k,
                &<[Point3; 4]>::try_from(&model[..4]).unwrap(),
                &<[Point2; 4]>::try_from(&image[..4]).unwrap(),
                &truth,
                &lm_from_truth,
            ) {
                Ok(t) if model.len() == 4 => t.camera_T_model,
                _ => {
                    // n > 4: the LM refinement of estimate started at the truth.
                    lm_from_truth_n(&k, &model, &image, &truth)
                }
            };
            reference.push(&reference_pose, &truth);
            match result {
                Ok(s) => {
                    iterations += s.iterations;
                    ambiguous += (!s.alternatives.is_empty()) as usize;
                    let (dr, _) = geometry::se3::distance(&s.camera_T_model, &truth);
                    if dr.to_degrees() > 10.0 {
                        gross += 1;
                        if sse(&k, &s.camera_T_model, &model, &image) > sse(&k, &truth, &model, &image) {
                            gross_unique += 1;
                        }
                        if s.alternatives
                            .iter()
                            .any(|a| geometry::se3::distance(&a.camera_T_model, &truth).0.to_degrees() < 10.0)
                        {
                            gross_alt += 1;
                        } else {
                            // The minimum near the truth fits within the ambiguity margin but was not returned?
                            let n = model.len() as f64;
                            let rms_ref = (sse(&k, &reference_pose, &model, &image) / n).sqrt();
                            let near = |p: &Pose| geometry::se3::distance(p, &reference_pose).0 < 1e-3;
                            let found = near(&s.camera_T_model)
                                || s.alternatives.iter().any(|a| near(&a.camera_T_model));
                            if rms_ref <= s.reprojection_rms_px + options.ambiguity_rms_px && !found {
                                missed += 1;
                            }
                        }
                    }
                    ours.push(&s.camera_T_model, &truth);
                }
                Err(_) => errors += 1,
            }
        }
        let (r50, r95, t50, t95) = ours.row();
        let (q50, q95, u50, u95) = reference.row();
        println!(
            "| {name} | {mname} | {r50:.3} / {r95:.3} | {t50:.2} / {t95:.2} | {q50:.3} / {q95:.3} | {u50:.2} / {u95:.2} | \
             {gross} ({gross_unique}) | {errors} | {ambiguous} | {:.1e} | {:.1} | {:.2} |",
            noise_free_worst,
            iterations as f64 / trials as f64,
            solve_time / trials as f64 * 1e6,
        );
        let _ = start;
        if gross > 0 {
            println!(
                "  ({name}, {mname}: of the {gross} views > 10 deg off, {gross_alt} have an alternative within 10 deg; \
                 {missed} others have the minimum that LM from the truth reaches within the ambiguity margin but not returned)"
            );
        }
    }
}

/// Levenberg–Marquardt from the true pose, iterated to a 1e-12 step, never restarted: the maximum-likelihood
/// reference.
fn reference_options() -> PoseOptions {
    PoseOptions {
        fallback_rms_px: f64::INFINITY,
        track_step_tolerance: 1e-12,
        step_tolerance: 1e-12,
        max_refine_iterations: 100,
        ..PoseOptions::default()
    }
}

/// `track` warm-started from the previous frame (the truth moved by a servo step of 2–3 mm and 0.6–0.9°),
/// with the default tolerance, against the maximum-likelihood reference.
fn track_scenario(trials: usize, seed: u64) {
    if !selected("track") {
        return;
    }
    let k = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
    let model = testkit::pose_setup::tetrahedron();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut ours, mut reference) = (Stats::default(), Stats::default());
    let (mut restarts, mut worst_rot, mut worst_rel) = (0usize, 0.0f64, 0.0f64);
    let mut noise_free_worst: f64 = 0.0;
    let step = geometry::se3::exp(&geometry::Vec6::new(0.002, -0.001, 0.003, 0.01, -0.008, 0.012));
    let mut iterations = 0;
    for _ in 0..trials {
        let truth = random_pose(&mut rng);
        let clean: [Point2; 4] = std::array::from_fn(|i| k.project(&(truth * model[i])).unwrap());
        let image: [Point2; 4] = std::array::from_fn(|i| {
            Point2::new(clean[i].x + 0.5 * gaussian(&mut rng), clean[i].y + 0.5 * gaussian(&mut rng))
        });
        let previous = truth * step;
        if let Ok(t) = pose::track(&k, &model, &clean, &previous) {
            let (dr, dt) = geometry::se3::distance(&t.camera_T_model, &truth);
            noise_free_worst = noise_free_worst.max(dr).max(dt / truth.translation.vector.norm());
        }
        let t = pose::track(&k, &model, &image, &previous).expect("track");
        let r =
            pose::track_with_options(&k, &model, &image, &truth, &reference_options()).expect("reference");
        iterations += t.iterations;
        restarts += t.restarted as usize;
        let (dr, dt) = geometry::se3::distance(&t.camera_T_model, &r.camera_T_model);
        worst_rot = worst_rot.max(dr);
        worst_rel = worst_rel.max(dt / truth.translation.vector.norm());
        ours.push(&t.camera_T_model, &truth);
        reference.push(&r.camera_T_model, &truth);
    }
    let (r50, r95, t50, t95) = ours.row();
    let (q50, q95, u50, u95) = reference.row();
    println!(
        "| tetrahedron, 4 | track (warm, default tolerance) | {r50:.3} / {r95:.3} | {t50:.2} / {t95:.2} | {q50:.3} / {q95:.3} | \
         {u50:.2} / {u95:.2} | restarts {restarts} | 0 | worst distance to the ML pose {worst_rot:.1e} rad, {worst_rel:.1e} rel. | \
         {noise_free_worst:.1e} | {:.1} | |",
        iterations as f64 / trials as f64
    );
}

/// Levenberg–Marquardt on all points started at the true pose (the maximum-likelihood reference).
fn lm_from_truth_n(k: &Intrinsics, model: &[Point3], image: &[Point2], truth: &Pose) -> Pose {
    // `robust` refines from its best sample; here we need a start at the truth, which `track` gives for
    // fixed N. Dispatch on the sizes used below.
    macro_rules! fixed {
        ($($n:literal),*) => {
            match model.len() {
                $($n => {
                    let m: [Point3; $n] = model.try_into().unwrap();
                    let q: [Point2; $n] = image.try_into().unwrap();
                    pose::track_with_options(k, &m, &q, truth, &reference_options()).map(|t| t.camera_T_model).unwrap_or(*truth)
                })*
                _ => *truth,
            }
        };
    }
    fixed!(4, 6, 10, 20)
}

fn robust_scenario(trials: usize, seed: u64) {
    if !selected("robust") {
        return;
    }
    let k = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut inl_total, mut inl_found, mut out_accepted, mut out_total) = (0usize, 0usize, 0usize, 0usize);
    let mut stats = Stats::default();
    let mut reference = Stats::default();
    let mut samples = 0usize;
    let mut time = 0.0;
    let mut failures = 0;
    for trial in 0..trials {
        let (model, image, outlier, truth) = testkit::pose_setup::outlier_problem(&k, &mut rng, 20, 6);
        let options = RobustOptions { seed: trial as u64, ..RobustOptions::default() };
        let t0 = Instant::now();
        let r = pose::robust(&k, &model, &image, &options);
        time += t0.elapsed().as_secs_f64();
        let inl_model: Vec<Point3> =
            model.iter().zip(&outlier).filter(|(_, o)| !**o).map(|(p, _)| *p).collect();
        let inl_image: Vec<Point2> =
            image.iter().zip(&outlier).filter(|(_, o)| !**o).map(|(p, _)| *p).collect();
        let m: [Point3; 14] = inl_model.try_into().unwrap();
        let q: [Point2; 14] = inl_image.try_into().unwrap();
        if let Ok(t) = pose::track_with_options(&k, &m, &q, &truth, &reference_options()) {
            reference.push(&t.camera_T_model, &truth);
        }
        match r {
            Ok(r) => {
                samples += r.samples;
                for (&i, &o) in r.inliers.iter().zip(&outlier) {
                    if o {
                        out_total += 1;
                        out_accepted += i as usize;
                    } else {
                        inl_total += 1;
                        inl_found += i as usize;
                    }
                }
                stats.push(&r.solution.camera_T_model, &truth);
            }
            Err(_) => failures += 1,
        }
    }
    let (r50, r95, t50, t95) = stats.row();
    let (q50, q95, u50, u95) = reference.row();
    println!(
        "| robust, 20 points, 30% outliers | P3P RANSAC + LM | {r50:.3} / {r95:.3} | {t50:.2} / {t95:.2} | \
         {q50:.3} / {q95:.3} | {u50:.2} / {u95:.2} | recall {:.4}, outliers accepted {:.4} | {failures} | \
         samples {:.1} | | | {:.2} |",
        inl_found as f64 / inl_total as f64,
        out_accepted as f64 / out_total.max(1) as f64,
        samples as f64 / trials as f64,
        time / trials as f64 * 1e6,
    );
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    let mut args = std::env::args().skip(1);
    let trials: usize = args.next().map_or(20_000, |s| s.parse().expect("trials: a number"));
    let seed: u64 = args.next().map_or(1, |s| s.parse().expect("seed: a number"));
    // Optional: only the rows whose scenario name contains this text.
    tables(trials, seed, args.next().unwrap_or_default());
}

/// The table for `trials` trials per row from `seed`, only the rows whose name contains `only`.
fn tables(trials: usize, seed: u64, only: String) {
    ONLY.set(only).unwrap();
    println!("trials per row: {trials}, seed {seed}");
    println!(
        "| points | method | rotation error median / 95% (deg) | translation error median / 95% (mm) | \
         LM from truth: rotation | LM from truth: translation | > 10 deg (fitting worse than the truth) | \
         errors | with alternatives | noise-free worst relative error | iterations | wall us/solve |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let para = PoseOptions::default();
    let posit = PoseOptions { method: PoseMethod::Posit, ..PoseOptions::default() };
    let raw = PoseOptions { refine: false, ..PoseOptions::default() };
    let raw_posit = PoseOptions { refine: false, method: PoseMethod::Posit, ..PoseOptions::default() };
    scenario(
        "tetrahedron, 4",
        trials,
        seed,
        &mut |_| testkit::pose_setup::tetrahedron().to_vec(),
        &[
            ("paraperspective + LM", para),
            ("POSIT + LM", posit),
            ("paraperspective only", raw),
            ("POSIT only", raw_posit),
        ],
    );
    track_scenario(trials, seed + 50);
    for n in [6usize, 10, 20] {
        scenario(
            &format!("cube, {n}"),
            trials / 4,
            seed + n as u64,
            &mut |rng| loop {
                let m = testkit::pose_setup::cube_points(rng, n, 0.05);
                // Skip the rare nearly-flat random draws (they would take the coplanar path).
                let c = m.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / n as f64;
                let s = m
                    .iter()
                    .fold(geometry::Mat3::zeros(), |a, p| a + (p.coords - c) * (p.coords - c).transpose());
                let e = s.symmetric_eigenvalues();
                if e.min() / e.max() > 0.05 {
                    break m;
                }
            },
            &[("paraperspective + LM", para)],
        );
    }
    scenario(
        "square (coplanar), 4",
        trials,
        seed + 100,
        &mut |_| testkit::pose_setup::square().to_vec(),
        &[("coplanar POSIT + LM", para)],
    );
    // Nearly coplanar marks: the square with one corner raised by 1.5 cm.
    scenario(
        "near-planar square (one corner +1.5 cm), 4",
        trials,
        seed + 150,
        &mut |_| {
            let mut m = testkit::pose_setup::square().to_vec();
            m[2].z = 0.015;
            m
        },
        &[("paraperspective + LM", para)],
    );
    robust_scenario(trials / 4, seed + 200);
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (8 trials per row; the figures come from `cargo run --release`).
    #[test]
    fn the_table_runs() {
        super::tables(8, 1, String::new());
    }
}
