//! Localization rate on rendered scenes: each built-in polyhedron in N random poses (default 50), 12 clutter
//! shapes, noise sigma 3, camera guess off by 10% in focal length and 10 deg / 5 cm in pose.
//! `cargo run -p servograsp-vision --example locate_rate -- 50`
//!
//! **Correct**: at least 6 correspondences (vertex matches plus model edges with a matched segment), every
//! vertex match within 2 px of its vertex's true image and both ends of every matched segment within 2 px of
//! its edge's true image line. **Wrong**: any other success. s* error: every model vertex (hidden ones too)
//! through the returned `camera_matrix` against its true image.
//!
//! Environment: `CROSS=1` looks for every model in the scenes of the other objects instead (every success is
//! wrong); `LOCATE_ONLY=name` one object; `LOCATE_DEBUG=1` prints every failure and wrong result; `EDGE_ENDS=0`
//! turns off the edge ends (`MatchParams::edge_ends`: the vertex matches alone under the support floor).

/// The default parameters, with `EDGE_ENDS=0`'s override.
fn params() -> LocateParams {
    let mut p = LocateParams::default();
    if std::env::var("EDGE_ENDS").is_ok_and(|v| v == "0") {
        p.matching.edge_ends = None;
    }
    p
}

#[path = "../tests/support/locate_scene.rs"]
#[allow(missing_docs)]
mod locate_scene;
#[path = "../tests/support/scene.rs"]
#[allow(missing_docs)]
mod scene;

use geometry::Point2;
use geometry::polyhedron::BUILTIN_NAMES;
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

fn cpu_ms() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid pointer to a timespec; CLOCK_PROCESS_CPUTIME_ID is always available on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    let n: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(50);
    if std::env::var("CROSS").is_ok() {
        cross(n);
        return;
    }
    table(n, std::env::var("LOCATE_ONLY").ok());
}

/// The table over `n` scenes per object (only the object `only` when given).
fn table(n: u64, only: Option<String>) {
    println!(
        "| object | scenes | correct | wrong returned as success | of which M off > 2 px | failed (typed) | vertex matches median | s* median err px | s* p90 err px | ms CPU median | ms CPU p90 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for name in BUILTIN_NAMES {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let (mut correct, mut wrong, mut failed, mut wrong_far) = (0, 0, 0, 0);
        let (mut errs, mut times, mut n_vertex) = (Vec::new(), Vec::new(), Vec::new());
        let mut grads: Vec<f64> = Vec::new();
        for seed in 0..n {
            let case = locate_scene::case(name, seed);
            let (model, sc, guess, k_guess) = (&case.model, &case.scene, case.guess, case.k_guess);
            let img = GrayView::new(scene::W, scene::H, &sc.pixels).unwrap();
            let t0 = cpu_ms();
            let params = params();
            let res = locate(&img, model, &k_guess, &guess, &params);
            times.push(cpu_ms() - t0);
            let proj = |p: &geometry::Point3| case.project(p);
            match res {
                Ok(l) => {
                    let loc = &l.localization;
                    // A line match is right when both segment ends are within 2 px of the edge's true image line.
                    let line_ok = |lm: &vision::matching::LineMatch| {
                        let s = &l.segments[lm.segment];
                        let (a, b) =
                            (proj(&model.vertices()[lm.edge[0]]), proj(&model.vertices()[lm.edge[1]]));
                        let d = (b - a).normalize();
                        let dist = |p: &Point2| ((p.x - a.x) * d.y - (p.y - a.y) * d.x).abs();
                        dist(&s.p0) < 2.0 && dist(&s.p1) < 2.0
                    };
                    let ok = loc.correspondences() >= 6
                        && loc.matches.iter().all(|(i, p)| (proj(&model.vertices()[*i]) - p).norm() < 2.0)
                        && loc.line_matches.iter().all(line_ok);
                    n_vertex.push(loc.matches.len() as f64);
                    // s*: the goal image of all model vertices through M against their true projection.
                    let m = loc.alignment.camera_matrix;
                    let mut worst = 0.0f64;
                    for v in model.vertices() {
                        let h = m * nalgebra::Vector4::new(v.x, v.y, v.z, 1.0);
                        let e = (Point2::new(h.x / h.z, h.y / h.z) - proj(v)).norm();
                        worst = worst.max(e);
                        errs.push(e);
                    }
                    if std::env::var("LOCATE_DEBUG").is_ok() && !ok {
                        let e: Vec<String> = loc
                            .matches
                            .iter()
                            .map(|(i, p)| format!("{i}:{:.2}", (proj(&model.vertices()[*i]) - p).norm()))
                            .collect();
                        eprintln!(
                            "{name} seed {seed}: WRONG worst M {worst:.2} support {:.2} rms {:.2} lines {} {e:?}",
                            loc.edge_support,
                            loc.inlier_rms_px,
                            loc.line_matches.iter().filter(|x| !line_ok(x)).count()
                        );
                    }
                    if ok {
                        grads.push(loc.gradient_support.unwrap_or(f64::NAN));
                    }
                    if ok {
                        correct += 1;
                    } else {
                        wrong += 1;
                        if worst > 2.0 {
                            wrong_far += 1;
                        }
                    }
                }
                Err(e) => {
                    if std::env::var("LOCATE_DEBUG").is_ok() {
                        eprintln!("{name} seed {seed}: FAIL {e}");
                    }
                    failed += 1
                }
            }
        }
        errs.sort_by(|a, b| a.total_cmp(b));
        grads.sort_by(|a, b| a.total_cmp(b));
        if std::env::var("LOCATE_DEBUG").is_ok() {
            eprintln!("{name}: gradient support of correct ones, lowest: {:?}", &grads[..grads.len().min(5)]);
        }
        n_vertex.sort_by(|a, b| a.total_cmp(b));
        times.sort_by(|a, b| a.total_cmp(b));
        let med = |x: &[f64]| if x.is_empty() { f64::NAN } else { x[x.len() / 2] };
        let p90 = times[(times.len() * 9 / 10).min(times.len() - 1)];
        println!(
            "| {name} | {n} | {correct} | {wrong} | {wrong_far} | {failed} | {} | {:.2} | {:.2} | {:.1} | {:.1} |",
            med(&n_vertex),
            med(&errs),
            if errs.is_empty() { f64::NAN } else { errs[(errs.len() * 9 / 10).min(errs.len() - 1)] },
            med(&times),
            p90
        );
    }
}

/// Every built-in model looked for in the scenes of every other built-in: each success is a wrong
/// localization (`CROSS=1`).
fn cross(n: u64) {
    let only = std::env::var("LOCATE_ONLY").ok();
    println!("| model | scenes of the other objects | returned as success (all wrong) |");
    println!("|---|---|---|");
    for name in BUILTIN_NAMES.iter().filter(|n| only.as_deref().is_none_or(|o| o == **n)) {
        let model = geometry::polyhedron::Polyhedron::builtin(name).unwrap();
        let (mut tried, mut wrong) = (0, 0);
        for other in BUILTIN_NAMES.iter().filter(|o| **o != *name) {
            for seed in 0..n {
                let case = locate_scene::case(other, seed);
                let img = GrayView::new(scene::W, scene::H, &case.scene.pixels).unwrap();
                // The guess: the other object's guessed pose (where the object is) for this model.
                let res = locate(&img, &model, &case.k_guess, &case.guess, &params());
                tried += 1;
                if let Ok(l) = res {
                    wrong += 1;
                    if std::env::var("LOCATE_DEBUG").is_ok() {
                        eprintln!(
                            "{name} in {other} {seed}: gradient {:?} support {:.2} evidence {:?} {} matches {} lines",
                            l.localization.gradient_support,
                            l.localization.edge_support,
                            l.localization.edge_evidence,
                            l.localization.matches.len(),
                            l.localization.line_matches.len()
                        );
                    }
                }
            }
        }
        println!("| {name} | {tried} | {wrong} |");
    }
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (one scene of the box; the figures come from `cargo run --release`).
    #[test]
    fn the_table_runs() {
        super::table(1, Some("box".into()));
    }
}
