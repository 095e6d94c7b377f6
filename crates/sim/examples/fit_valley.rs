//! Where the final fit of `vision::locate` ends in the focal-depth valley, against the fit from the truth
//! (docs/localization.md, "The final fit's end point"): for every built-in object at yaw 0, 30 and 60 deg of
//! the cell, the localization frame is rendered and localized from the cell's guess; then the final fit's
//! observations (the vertex matches, the matched segments and the edge points found around a wire frame) are
//! fitted from the located camera and from the true camera, and each end point's robust cost and goal error
//! are printed: a lower cost at the truth's end point is a convergence problem, the same end point from both
//! starts (or a lower cost at the located one) puts the error in the observations.
//!
//! `cargo run --release -p servograsp-sim --example fit_valley [-- CELL_TOML_PREFIX]`
//!
//! Environment: `FIT_VALLEY_OBJECTS=l-block,house`, `FIT_VALLEY_YAWS=0,30`, `FIT_VALLEY_EDGES=1` (per model
//! edge, the points' mean and largest offset from the true edge, for both searches),
//! `FIT_VALLEY_ESTIMATOR=recentred|centroid` (the edge points' sub-pixel estimator, else the parabola),
//! `FIT_VALLEY_CONSENSUS=px` (only the points of each edge on its consensus line, `guess_search::consensus`).

#[path = "support/goal_error.rs"]
mod goal_error;

use goal_error::goal_error;
use sim::scenario::Scenario;
use sim::simulate::World;
use vision::camfit::{FocalPrior, LineObs, PinholeView, PointObs, fit_view_prior};
use vision::edgefit::{EdgeSearch, SubPixel, edge_points};
use vision::segments::{GrayView, SegmentDetector, SegmentParams};
use vision::wireframe::{WireframeView, object_px, project_wireframe};

fn main() {
    let prefix = std::env::args().nth(1).unwrap_or_default();
    let list = |name: &str, all: &str| std::env::var(name).unwrap_or_else(|_| all.to_string());
    let objects = list("FIT_VALLEY_OBJECTS", "cuboid,box,l-block,house,wedge,u-block");
    let yaws = list("FIT_VALLEY_YAWS", "0,30,60");
    println!("| object | yaw | observations | start | cost | goal px | f px |");
    println!("|---|---|---|---|---|---|---|");
    for shape in objects.split(',') {
        for yaw in yaws.split(',').filter_map(|y| y.parse::<f64>().ok()) {
            let obj = if shape == "cuboid" { String::new() } else { format!("shape = \"{shape}\"\n") };
            let text = format!("{prefix}\n[object]\n{obj}yaw_deg = {yaw}\n");
            match Scenario::from_toml(&text) {
                Ok(sc) => case(&sc, shape, yaw),
                Err(e) => eprintln!("{shape} {yaw}: {e}"),
            }
        }
    }
}

/// The robust cost of the final fit (`vision::camfit`): Huber (1 px) of each point's 2-D error, of each line
/// observation's two end distances, and of the focal prior's residual.
fn cost(cam: &PinholeView, pts: &[PointObs], lines: &[LineObs], prior: &FocalPrior) -> f64 {
    let rho = |e: f64| if e <= 1.0 { 0.5 * e * e } else { e - 0.5 };
    let mut c = 0.0;
    for p in pts {
        c += cam.project(&p.object).map_or(f64::INFINITY, |q| rho((q - p.image).norm()));
    }
    for l in lines {
        c += cam.line_distances(l).map_or(f64::INFINITY, |d| rho(d[0].abs()) + rho(d[1].abs()));
    }
    c + rho(((cam.intrinsics.fx / prior.focal).ln() / prior.sigma_log).abs())
}

fn case(sc: &Scenario, shape: &str, yaw: f64) {
    let world = World::new(sc).expect("world");
    let parked = geometry::Pose::translation(0.0, 0.0, -5.0);
    let scene = sim::view::scene(&world, &parked);
    let options = sim::render::RenderOptions {
        noise_sigma: sc.camera.image_noise as f32,
        seed: sim::observe::frame_seed(sc.camera.seed, 0),
        ..Default::default()
    };
    let image = sim::render::Renderer::new().render_gray(&scene, &options).expect("render");
    let gray = GrayView::new(image.width(), image.height(), image.data()).expect("gray");
    let guess = sim::goal::camera_guess(&world);
    let params = vision::locate::LocateParams::default();
    let Ok(located) = vision::locate::locate(&gray, &world.object, &world.k_guess, &guess, &params) else {
        println!("| {shape} | {yaw} | not localized | | | | |");
        return;
    };
    let loc = &located.localization;
    let a = &loc.alignment;
    let cam = PinholeView {
        intrinsics: a.intrinsics.expect("K"),
        camera_T_object: a.camera_T_object.expect("pose"),
    };
    let truth =
        PinholeView { intrinsics: world.k_true, camera_T_object: world.camera_T_base * world.base_T_object };
    let model = &world.object;
    let mut det = SegmentDetector::new(SegmentParams::default()).expect("detector");
    det.detect(&gray);
    let search = EdgeSearch {
        step_px: (object_px(&loc.view) / 150.0).max(1.0),
        search_px: 2.0,
        end_px: 3.0,
        threshold: det.last_threshold(),
        skip_ambiguous: true,
        estimator: match std::env::var("FIT_VALLEY_ESTIMATOR").as_deref() {
            Ok("centroid") => SubPixel::Centroid,
            Ok("recentred") => SubPixel::Recentred,
            _ => SubPixel::Parabola,
        },
        min_edge_contrast: 0.0,
    };
    let prior = FocalPrior { focal: world.k_guess.fx, sigma_log: 0.1 };
    let v = model.vertices();
    let pts: Vec<PointObs> = loc.matches.iter().map(|&(i, image)| PointObs { object: v[i], image }).collect();
    let segs: Vec<LineObs> = loc.line_matches.iter().map(|l| l.obs(model, &located.segments)).collect();
    let view_of = |c: &PinholeView| -> WireframeView {
        project_wireframe(model, &c.intrinsics, &c.camera_T_object, 8.0).expect("view")
    };
    let around_located = edge_points(model, &view_of(&cam), &gray, &search);
    let around_truth = edge_points(model, &view_of(&truth), &gray, &search);
    let (around_located, around_truth) =
        match std::env::var("FIT_VALLEY_CONSENSUS").ok().and_then(|v| v.parse::<f64>().ok()) {
            Some(t) => (
                vision::guess_search::consensus(around_located, t),
                vision::guess_search::consensus(around_truth, t),
            ),
            None => (around_located, around_truth),
        };
    let goal = |c: &PinholeView| goal_error(&world, &truth, c);
    let row = |what: &str, start: &str, c: &PinholeView, p: &[PointObs], l: &[LineObs]| {
        println!(
            "| {shape} | {yaw} | {what} | {start} | {:.4} | {:.3} | {:.1} |",
            cost(c, p, l, &prior),
            goal(c),
            c.intrinsics.fx
        );
    };
    let none: [PointObs; 0] = [];
    for (what, edges) in
        [("edge points around the located", &around_located), ("around the truth", &around_truth)]
    {
        let mut all = edges.clone();
        all.extend_from_slice(&segs);
        let sets: [(&str, &[PointObs], &[LineObs]); 3] =
            [("all", &pts, &all), ("no vertices", &none, &all), ("edge points only", &none, edges)];
        for (sub, p, l) in sets {
            let label = format!("{what}: {sub} ({} pts, {} lines)", p.len(), l.len());
            row(&label, "located, unfitted", &cam, p, l);
            for (start, s) in [("located", &cam), ("truth", &truth)] {
                match fit_view_prior(p, l, s, 1.0, 200, Some(&prior)) {
                    Some(f) => row(&label, &format!("fit from {start}"), &f, p, l),
                    None => println!("| {shape} | {yaw} | {label} | {start} | fit failed | | |"),
                }
            }
        }
    }
    if std::env::var("FIT_VALLEY_EDGES").is_ok() {
        for (what, edges) in [("located", &around_located), ("truth", &around_truth)] {
            let mut groups: Vec<(usize, usize, Vec<f64>)> = Vec::new();
            for l in edges.iter() {
                let ia = v.iter().position(|p| *p == l.a).unwrap_or(99);
                let ib = v.iter().position(|p| *p == l.b).unwrap_or(99);
                let d = truth.line_distances(l).expect("line")[0];
                match groups.iter_mut().find(|g| g.0 == ia && g.1 == ib) {
                    Some(g) => g.2.push(d),
                    None => groups.push((ia, ib, vec![d])),
                }
            }
            for (ia, ib, d) in &groups {
                let mean = d.iter().sum::<f64>() / d.len() as f64;
                let worst = d.iter().fold(0.0f64, |m, x| if x.abs() > m.abs() { *x } else { m });
                println!("|   {what} edge {ia}-{ib} | n {} | mean {mean:+.3} | worst {worst:+.3} |", d.len());
            }
        }
    }
    // The vertex matches' own residuals at the truth: junction minus true projection.
    for (i, p) in &loc.matches {
        let t = truth.project(&v[*i]).expect("vertex");
        println!("|   vertex {i} | junction - truth {:+.3} {:+.3} px |", p.x - t.x, p.y - t.y);
    }
}
