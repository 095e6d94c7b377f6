//! Localization rate on scenes of the independent generator (`bench/imagegen/scenes.py`), by the definition
//! of docs/localization.md: localized %, wrong successes, goal error (the largest error of `M` over every
//! model vertex, hidden ones too), thread CPU time per `locate` call. One row per directory.
//!
//! `cargo run --release -p servograsp-vision --example locate_independent -- DIR [DIR ...]`
//! (`LOCATE_DEBUG=1` prints every failure; `LOCATE_SCENES=1` prints one line per scene: its verdict with the
//! reason of a failure and the goal error to 1e-4 px, to compare two builds' outcomes; `FINAL_EDGE_FIT=0` turns off `MatchParams::final_edge_fit`, `FINAL_FIT_PASSES=n` sets its passes, `FINAL_FIT_CONTRAST=x` its contrast floor,
//! `FOCAL_PRIOR_SIGMA=x` and `VERIFY_FOCAL_PRIOR_SIGMA=x` set `MatchParams::focal_prior_sigma` and
//! `verify_focal_prior_sigma`;
//! `EVIDENCE_MIN_SUPPORT=x`, `EVIDENCE_SUPPORT_SD=x`, `EVIDENCE_NULL_SUPPORT=x`, `EVIDENCE_EDGE_SIGNIFICANCE=x`, `EVIDENCE_NULL_VERTEX_MATCHES=n`, `EVIDENCE_MIN_RATIO=x`, `EVIDENCE_MIN_GRADIENT=x`, `EVIDENCE_MIN_GRADIENT_COMPLETE=x`, `EVIDENCE_PEAK_FRACTION=x`,
//! `EVIDENCE_CONTRADICTION_CONTRAST=x`, `EVIDENCE_CONTRADICT_SILHOUETTES=1`, `RESIDUAL_GATE=x` (the residual
//! gate's false-refusal rate, 0: off; `LOCATE_SCENES=1` lines end with the residual test's figures),
//! `EVIDENCE_MAX_CONTINUED=n`,
//! `EVIDENCE_MAX_UNEXPLAINED=n`, `EVIDENCE_MAX_LEAVING=n` set
//! `MatchParams::evidence`'s acceptance limits; `LOCATE_DIAG=1` classifies every failure by the guess search's
//! hypotheses: none within 3 px of the truth, or the tests that refused the nearest one); `EDGE_LINES=0` turns
//! off the line matches from edge points (`MatchParams::edge_lines`), `EDGE_ENDS=0` the edge ends
//! (`MatchParams::edge_ends`: the vertex matches alone under the support floor); `LOCATE_RECALL=1` adds the guess
//! search's recall per set: the scenes (undistorted guesses) where one of its refined hypotheses puts every
//! visible vertex within 3 px of its true image, before any verification (`RECALL_HYPOTHESES=n`, `RECALL_STARTS=n`,
//! `RECALL_ROTATION_DEG=x`, `RECALL_ENERGY_RADIUS=n`, `RECALL_ENERGY_FACTOR=x` set the search's tuning for
//! this count only; factor 0: the fixed cap of the maps before contrast-relative scoring); `CROSS=1` instead
//! searches each scene for every other built-in model, with the scene's guess: every success is wrong (one
//! row per directory: searches, wrong successes).

#[path = "support/hypotheses.rs"]
mod hypotheses;
#[path = "../tests/support/independent.rs"]
#[allow(missing_docs)]
mod independent;

use hypotheses::{FrontEnd, verdict};
use independent::{Verdict, judge, load_dir};
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    let dirs: Vec<String> = std::env::args().skip(1).collect();
    if std::env::var("LOCATE_HYPS").is_ok_and(|v| v == "1") {
        hypotheses(&dirs);
    } else if std::env::var("CROSS").is_ok_and(|v| v == "1") {
        cross(&dirs);
    } else {
        table(&dirs);
    }
}

/// `value` replaced by the environment variable `name` when it is set and parses.
fn override_from_env<T: std::str::FromStr>(value: &mut T, name: &str) {
    if let Some(v) = std::env::var(name).ok().and_then(|v| v.parse().ok()) {
        *value = v;
    }
}

/// The wrong-model searches: each scene searched for every other built-in model, with its guess.
fn cross(dirs: &[String]) {
    let params = params_from_env();
    let debug = std::env::var("LOCATE_DEBUG").is_ok();
    println!("| set | wrong-model searches | successes (all wrong) |");
    println!("|---|---|---|");
    for dir in dirs {
        let (mut searched, mut wrong) = (0, 0);
        for s in &load_dir(std::path::Path::new(dir)) {
            let view = GrayView::new(s.image.width(), s.image.height(), s.image.data()).unwrap();
            for name in ["box", "house", "l-block", "u-block", "wedge"] {
                let model = geometry::polyhedron::Polyhedron::builtin(name).unwrap();
                if model.vertices() == s.model.vertices() {
                    continue;
                }
                searched += 1;
                if let Ok(l) = locate(&view, &model, &s.k_guess, &s.guess, &params) {
                    wrong += 1;
                    let e = l.localization.edge_evidence.unwrap_or_default();
                    println!(
                        "WRONG {name} found in {}: {} correspondences, support {:.2} ratio {:.1} llr {:.1} worst \
                         {:.1} gradient {:.2}{}",
                        s.name,
                        l.localization.correspondences(),
                        e.support,
                        e.ratio(),
                        e.llr,
                        e.worst_edge_llr,
                        l.localization.gradient_support.unwrap_or(f64::NAN),
                        residuals(&Ok(l.clone())),
                    );
                } else if debug {
                    println!("  refused {name} in {}", s.name);
                }
            }
        }
        println!("| {dir} | {searched} | {wrong} |");
    }
}

/// Every refined hypothesis of the guess search, for the scene's own model and for every other built-in
/// (`LOCATE_HYPS=1`): one line each with its error against the truth (own model; `cross` for another model,
/// every one wrong) and what each test of the verification said, to choose the acceptance rule on the dev sets.
fn hypotheses(dirs: &[String]) {
    use vision::camfit::PinholeView;
    let mut params = params_from_env();
    params.matching.evidence.measure_offsets = true;
    println!(
        "hyp set scene model err gate focal evidence rms counts support ratio llr worst against weak continued leaving unexplained gradient vm corr wcontrast whits wp0 wsil wlen offllr wstep unconf leastsig"
    );
    for dir in dirs {
        for s in &load_dir(std::path::Path::new(dir)) {
            if s.k_guess.is_distorted() {
                continue;
            }
            let view = GrayView::new(s.image.width(), s.image.height(), s.image.data()).unwrap();
            let front = FrontEnd::detect(&view, &params);
            let guess = PinholeView { intrinsics: s.k_guess, camera_T_object: s.guess };
            for name in ["box", "house", "l-block", "u-block", "wedge"] {
                let model = geometry::polyhedron::Polyhedron::builtin(name).unwrap();
                let own = model.vertices() == s.model.vertices();
                let checked = front.hypotheses(&model, &guess, &params);
                for c in &checked {
                    let err = if own { error_px(s, &c.cam) } else { f64::INFINITY };
                    let e = c.evidence.unwrap_or_default();
                    println!(
                        "hyp {dir} {} {name} {:.2} {} {} {} {} {} {:.3} {:.2} {:.1} {:.2} {} {} {} {} {} {:.3} {} {} {:.2} {:.2} {:.3} {} {:.0} {:.1} {:.2} {} {:.2}",
                        s.name,
                        if own { err } else { -1.0 },
                        u8::from(c.gate.is_ok()),
                        u8::from(c.focal_ok),
                        u8::from(c.evidence_ok),
                        u8::from(c.rms_ok),
                        u8::from(c.counts_ok),
                        e.support,
                        e.ratio().min(1e4),
                        e.llr,
                        e.worst_edge_llr,
                        e.against,
                        e.weak,
                        e.continued,
                        e.leaving,
                        e.unexplained,
                        c.gradient_support.unwrap_or(f64::NAN),
                        c.vertex_matches,
                        c.correspondences,
                        e.worst_edge.contrast,
                        e.worst_edge.hits,
                        e.worst_edge.p0,
                        u8::from(e.worst_edge.silhouette),
                        e.worst_edge.length_px,
                        e.offset_llr,
                        e.worst_edge.step,
                        e.unconfirmed,
                        e.least_significance.min(99.0),
                    );
                }
            }
        }
    }
}

/// The default parameters with the environment's overrides (module documentation).
fn params_from_env() -> LocateParams {
    let mut params = LocateParams::default();
    params.matching.final_edge_fit = std::env::var("FINAL_EDGE_FIT").map_or(true, |v| v != "0");
    let matching = &mut params.matching;
    override_from_env(&mut matching.final_fit_passes, "FINAL_FIT_PASSES");
    override_from_env(&mut matching.final_fit_contrast, "FINAL_FIT_CONTRAST");
    matching.final_fit_subpixel = match std::env::var("FINAL_FIT_SUBPIXEL").as_deref() {
        Ok("parabola") => vision::edgefit::SubPixel::Parabola,
        Ok("recentred") => vision::edgefit::SubPixel::Recentred,
        Ok("centroid") => vision::edgefit::SubPixel::Centroid,
        _ => matching.final_fit_subpixel,
    };
    override_from_env(&mut matching.residual_gate.false_refusal, "RESIDUAL_GATE");
    let evidence = &mut matching.evidence;
    let reals = [
        (&mut matching.focal_prior_sigma, "FOCAL_PRIOR_SIGMA"),
        (&mut matching.verify_focal_prior_sigma, "VERIFY_FOCAL_PRIOR_SIGMA"),
        (&mut evidence.min_support, "EVIDENCE_MIN_SUPPORT"),
        (&mut evidence.support_sd, "EVIDENCE_SUPPORT_SD"),
        (&mut evidence.min_ratio, "EVIDENCE_MIN_RATIO"),
        (&mut evidence.min_gradient_support, "EVIDENCE_MIN_GRADIENT"),
        (&mut evidence.min_gradient_support_complete, "EVIDENCE_MIN_GRADIENT_COMPLETE"),
        (&mut evidence.peak_fraction, "EVIDENCE_PEAK_FRACTION"),
        (&mut evidence.contradiction_contrast, "EVIDENCE_CONTRADICTION_CONTRAST"),
        (&mut evidence.detection, "EVIDENCE_DETECTION"),
        (&mut evidence.detection_floor, "EVIDENCE_DETECTION_FLOOR"),
        (&mut evidence.full_contrast, "EVIDENCE_FULL_CONTRAST"),
        (&mut evidence.effective_samples, "EVIDENCE_EFFECTIVE_SAMPLES"),
        (&mut evidence.min_llr, "EVIDENCE_MIN_LLR"),
        (&mut evidence.interior_veto_contrast, "EVIDENCE_INTERIOR_VETO_CONTRAST"),
        (&mut evidence.llr_window_px, "EVIDENCE_LLR_WINDOW"),
        (&mut evidence.max_edge_against, "EVIDENCE_MAX_EDGE_AGAINST"),
        (&mut evidence.veto_contrast, "EVIDENCE_VETO_CONTRAST"),
        (&mut evidence.null_support, "EVIDENCE_NULL_SUPPORT"),
        (&mut evidence.edge_significance, "EVIDENCE_EDGE_SIGNIFICANCE"),
    ];
    for (value, name) in reals {
        override_from_env(value, name);
    }
    let counts = [
        (&mut evidence.max_continued, "EVIDENCE_MAX_CONTINUED"),
        (&mut evidence.max_unexplained, "EVIDENCE_MAX_UNEXPLAINED"),
        (&mut evidence.max_leaving, "EVIDENCE_MAX_LEAVING"),
        (&mut evidence.null_vertex_matches, "EVIDENCE_NULL_VERTEX_MATCHES"),
    ];
    for (value, name) in counts {
        override_from_env(value, name);
    }
    override_from_env(&mut evidence.null_test, "EVIDENCE_NULL_TEST");
    if std::env::var("EVIDENCE_CONTRADICT_SILHOUETTES").is_ok() {
        evidence.contradict_silhouettes = true;
    }
    if std::env::var("EDGE_LINES").is_ok_and(|v| v == "0") {
        params.matching.edge_lines = None;
    }
    if std::env::var("EDGE_ENDS").is_ok_and(|v| v == "0") {
        params.matching.edge_ends = None;
    }
    params
}

/// One row per directory of scenes.
fn table(dirs: &[String]) {
    let debug = std::env::var("LOCATE_DEBUG").is_ok();
    let params = params_from_env();
    let diag = std::env::var("LOCATE_DIAG").is_ok();
    let recall = std::env::var("LOCATE_RECALL").is_ok();
    let per_scene = std::env::var("LOCATE_SCENES").is_ok();
    println!(
        "| set | scenes | localized | % | wrong successes | failed | goal error median px | goal error max px | ms CPU median | ms CPU max |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for dir in dirs {
        let scenes = load_dir(std::path::Path::new(dir));
        let (mut ok, mut wrong, mut failed) = (0, 0, 0);
        let (mut goal, mut ms) = (Vec::new(), Vec::new());
        let (mut recalled, mut searched) = (0, 0);
        for s in &scenes {
            let view = GrayView::new(s.image.width(), s.image.height(), s.image.data()).unwrap();
            if recall && !s.k_guess.is_distorted() {
                searched += 1;
                let err = nearest_hypothesis_px(s, &view, &params);
                recalled += usize::from(err <= 3.0);
                if err > 3.0 && debug {
                    println!("  not recalled {} ({:.0} px): nearest {err:.1} px", s.name, s.object_px);
                }
            }
            let t0 = benchtime::thread_cpu_ns();
            let r = locate(&view, &s.model, &s.k_guess, &s.guess, &params);
            ms.push((benchtime::thread_cpu_ns() - t0) * 1e-6);
            let verdict = judge(s, &r);
            if per_scene {
                let t = residuals(&r);
                match &verdict {
                    Verdict::Localized { goal_error_px } => {
                        println!("scene {} ok {goal_error_px:.4}{t}", s.name)
                    }
                    Verdict::Wrong(why) => println!("scene {} WRONG {why}{t}", s.name),
                    Verdict::Failed(why) => println!("scene {} failed {why}", s.name),
                }
            }
            match verdict {
                Verdict::Localized { goal_error_px } => {
                    ok += 1;
                    goal.push(goal_error_px);
                    if let (true, Ok(l)) = (diag, &r) {
                        let e = l.localization.edge_evidence.unwrap_or_default();
                        println!(
                            "  ok {}: support {:.2} ratio {:.1} llr {:.1} worst {:.1} continued {}/{} unexplained {} \
                             leaving {} gradient {:.2} against {}",
                            s.name,
                            e.support,
                            e.ratio(),
                            e.llr,
                            e.worst_edge_llr,
                            e.continued,
                            e.extensions,
                            e.unexplained,
                            e.leaving,
                            l.localization.gradient_support.unwrap_or(f64::NAN),
                            e.against,
                        );
                    }
                }
                Verdict::Wrong(why) => {
                    wrong += 1;
                    println!("WRONG {}: {why}", s.name);
                    if let Ok(l) = &r {
                        let (l, e) = (&l.localization, l.localization.edge_evidence.unwrap_or_default());
                        println!(
                            "  {} vertex + {} edge matches, rms {:.2} px, focal {:.1} (guess {:.1}), support {:.2} \
                             ratio {:.1} continued {} leaving {} gradient {:.2} edge support {:.2}",
                            l.matches.len(),
                            l.correspondences() - l.matches.len(),
                            l.inlier_rms_px,
                            l.alignment.intrinsics.map_or(f64::NAN, |k| k.fx),
                            s.k_guess.fx,
                            e.support,
                            e.ratio(),
                            e.continued,
                            e.leaving,
                            l.gradient_support.unwrap_or(f64::NAN),
                            l.edge_support,
                        );
                    }
                }
                Verdict::Failed(why) => {
                    failed += 1;
                    if debug {
                        println!("failed {} ({:.0} px): {why}", s.name, s.object_px);
                    }
                    if diag {
                        println!("  {}: {}", s.name, diagnose(s, &view, &params));
                    }
                }
            }
        }
        let n = scenes.len();
        let gmax = goal.iter().copied().fold(f64::NAN, f64::max);
        let mmax = ms.iter().copied().fold(f64::NAN, f64::max);
        println!(
            "| {dir} | {n} | {ok} | {:.0}% | {wrong} | {failed} | {:.2} | {gmax:.2} | {:.1} | {mmax:.1} |",
            100.0 * ok as f64 / n.max(1) as f64,
            quantile(&mut goal, 0.5),
            quantile(&mut ms, 0.5),
        );
        if recall {
            println!("  recall {dir}: a hypothesis within 3 px in {recalled} of {searched} scenes");
        }
    }
}

/// The residual test of a localization, for `LOCATE_SCENES=1`: ` | F(d1, d2) F p P vertex V px lines L px`.
fn residuals(r: &Result<vision::locate::Located, vision::locate::LocateError>) -> String {
    let Some(t) = r.as_ref().ok().and_then(|l| l.localization.residual_test) else {
        return " | F none".into();
    };
    format!(
        " | F({}, {}) {:.2} p {:.2e} vertex {:.3} px lines {:.3} px",
        t.vertex_dof,
        t.line_dof,
        t.statistic,
        t.p_value,
        t.vertex_var.sqrt(),
        t.line_var.sqrt()
    )
}

/// The error (largest over the visible vertices, pixels) of the guess search's nearest refined hypothesis.
fn nearest_hypothesis_px(s: &independent::Scene, view: &GrayView<'_>, params: &LocateParams) -> f64 {
    use vision::camfit::PinholeView;
    use vision::guess_search::search;
    let mut det = vision::segments::SegmentDetector::new(params.segments).unwrap();
    det.detect(view);
    let guess = PinholeView { intrinsics: s.k_guess, camera_T_object: s.guess };
    let p = recall_search();
    let cams = search(&s.model, &guess, view, det.last_threshold(), &p);
    cams.iter().map(|c| error_px(s, c)).fold(f64::INFINITY, f64::min)
}

/// The guess search's tuning with the environment's `RECALL_*` overrides (module documentation).
fn recall_search() -> vision::guess_search::GuessSearch {
    let mut p = vision::guess_search::GuessSearch::default();
    override_from_env(&mut p.hypotheses, "RECALL_HYPOTHESES");
    override_from_env(&mut p.rotation_deg, "RECALL_ROTATION_DEG");
    override_from_env(&mut p.starts, "RECALL_STARTS");
    // RECALL_ENERGY_FACTOR=0: the former fixed cap; RECALL_ENERGY_RADIUS: the window's half-width.
    if let vision::oriented_maps::Strength::Relative { radius, factor } = &mut p.strength {
        override_from_env(radius, "RECALL_ENERGY_RADIUS");
        override_from_env(factor, "RECALL_ENERGY_FACTOR");
        if *factor <= 0.0 {
            p.strength = vision::oriented_maps::Strength::Capped;
        }
    }
    p
}

/// The largest distance of a camera's image of a visible vertex from its true image, pixels.
fn error_px(s: &independent::Scene, cam: &vision::camfit::PinholeView) -> f64 {
    let truth = if s.k_guess.is_distorted() { &s.pinhole_px } else { &s.seen_px };
    s.model
        .vertices()
        .iter()
        .enumerate()
        .filter(|(i, _)| s.visible[*i])
        .map(|(i, v)| cam.project(v).map_or(f64::INFINITY, |p| (p - truth[i]).norm()))
        .fold(0.0, f64::max)
}

/// Each visible edge part of `cam`'s wire frame measured alone (`LOCATE_EDGES=1`): silhouette or not,
/// length, support and log-likelihood ratio.
fn edge_report(
    s: &independent::Scene,
    cam: &vision::camfit::PinholeView,
    g: &vision::matching::GradientCheck<'_>,
    p: &vision::evidence::EvidenceParams,
) {
    let Ok(view) = vision::wireframe::project_wireframe(&s.model, &cam.intrinsics, &cam.camera_T_object, 8.0)
    else {
        return;
    };
    for e in &view.edges {
        let one = vision::wireframe::WireframeView { edges: vec![*e], ..Default::default() };
        let ev = vision::evidence::measure(&one, &g.image, g.threshold, p);
        println!(
            "    edge {}-{} {} {:.0} px: support {:.2} llr {:.1} weight per sample {:.2}",
            e.a,
            e.b,
            if e.silhouette { "silhouette" } else { "interior" },
            (e.p1 - e.p0).norm(),
            ev.support,
            ev.llr,
            ev.weight / ev.samples.max(1) as f64
        );
    }
}

/// Why the guess search found nothing: its hypotheses' errors against the truth, and the tests that refused
/// the nearest one (an undistorted guess only).
fn diagnose(s: &independent::Scene, view: &GrayView<'_>, params: &LocateParams) -> String {
    use vision::camfit::PinholeView;
    if s.k_guess.is_distorted() {
        return "distorted guess: not diagnosed".into();
    }
    let front = FrontEnd::detect(view, params);
    let guess = PinholeView { intrinsics: s.k_guess, camera_T_object: s.guess };
    let checked = front.hypotheses(&s.model, &guess, params);
    let Some(near) = checked.iter().min_by(|a, b| error_px(s, &a.cam).total_cmp(&error_px(s, &b.cam))) else {
        return format!("no hypothesis; {}", truth_figures(s, view, front.gradient.threshold));
    };
    let err = error_px(s, &near.cam);
    if std::env::var("LOCATE_EDGES").is_ok() {
        edge_report(s, &near.cam, &front.gradient, &params.matching.evidence);
    }
    let why = vision::locate::Refused::nearest(std::slice::from_ref(near), &guess, &params.matching)
        .map_or_else(|| "-".to_string(), |r| r.reason.to_string());
    format!(
        "{} hypotheses, nearest {err:.1} px ({}; {}); {}; first test failed: {why}; {}",
        checked.len(),
        if err <= 3.0 { "near" } else { "FAR" },
        pose_error(s, &near.cam),
        truth_figures(s, view, front.gradient.threshold),
        verdict(near, &params.matching.evidence)
    )
}

/// The true camera of a scene (undistorted pinhole: `K_true^-1 M`).
fn true_view(s: &independent::Scene) -> vision::camfit::PinholeView {
    let k = &s.k_true;
    let kinv = nalgebra::Matrix3::new(k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0).try_inverse().unwrap();
    let rt = kinv * s.camera_matrix;
    let r = nalgebra::Rotation3::from_matrix(&rt.fixed_view::<3, 3>(0, 0).into_owned());
    let t = nalgebra::Translation3::from(rt.column(3).into_owned());
    let pose = geometry::Pose::from_parts(t, nalgebra::UnitQuaternion::from_rotation_matrix(&r));
    vision::camfit::PinholeView { intrinsics: s.k_true, camera_T_object: pose }
}

/// How far `cam` is from the truth: rotation (deg), the object centre's position (cm), focal ratio.
fn pose_error(s: &independent::Scene, cam: &vision::camfit::PinholeView) -> String {
    let t = true_view(s);
    let c = s.model.centre_of_mass();
    let dr = t.camera_T_object.rotation.angle_to(&cam.camera_T_object.rotation).to_degrees();
    let dt = (t.camera_T_object * c - cam.camera_T_object * c).norm() * 100.0;
    format!("rot {dr:.1} deg, centre {dt:.1} cm, focal x{:.3}", cam.intrinsics.fx / t.intrinsics.fx)
}

/// What the truth offers the coarse search: the nearest of its rotations (deg from the true rotation), the
/// guess's own, and how well the image's edges agree with the true view ([`guess_search::agreement`]).
fn truth_figures(s: &independent::Scene, view: &GrayView<'_>, threshold: f64) -> String {
    let t = true_view(s);
    let rots = vision::guess_search::rotations(&recall_search());
    let g = s.guess.rotation;
    let nearest = rots
        .iter()
        .map(|r| (r * g).angle_to(&t.camera_T_object.rotation).to_degrees())
        .fold(f64::INFINITY, f64::min);
    let agree = vision::guess_search::agreement(&s.model, &t, view, threshold, 8.0);
    let visible = s.visible.iter().filter(|v| **v).count();
    format!(
        "size {:.0} px, {visible} vertices seen, truth agreement {agree:.2}, guess {:.1} deg off, nearest rotation sample {nearest:.1} deg",
        s.object_px,
        g.angle_to(&t.camera_T_object.rotation).to_degrees()
    )
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end on the committed `heldout` fixtures (5 scenes; the figures of
    /// docs/localization.md come from `cargo run --release` on every set).
    #[test]
    fn the_table_runs() {
        super::table(&[super::independent::fixtures().join("heldout").display().to_string()]);
    }
}
