//! The final fit's edge points at the true camera, per model edge, in the simulator's localization frames
//! (docs/localization.md, "Bias of the edge points"): for every built-in object at yaw 0, 30 and 60 deg, the
//! frame `servograsp run` localizes in (the arm parked out of sight) is rendered, the true wire frame projected,
//! and the edge points of `vision::edgefit::edge_points` (the final fit's search) found around it. Per edge: the
//! number of points, their mean signed offset from the true edge's image (pixels, along the edge's normal),
//! their RMS, and whether the edge is a silhouette; per case, the goal image error of a camera fitted to those
//! points alone from the truth (the bias's share of `goal_error_px`).
//!
//! `cargo run --release -p servograsp-sim --example edge_bias [-- CELL_TOML_PREFIX]`
//!
//! Environment: `EDGE_BIAS_NOISE=x` (gray levels, else the cell's), `EDGE_BIAS_SEED=n`, `EDGE_BIAS_EDGES=1`
//! (one row per edge: outward mean offset, scatter, its true image's ends), `EDGE_BIAS_ESTIMATOR=centroid`,
//! `EDGE_BIAS_PRIOR=x` (the focal prior's sigma of the fit from the truth), `EDGE_BIAS_SILHOUETTES=1` (fit
//! to the silhouettes' points only), `EDGE_BIAS_SUPERSAMPLE=S` (area-sampled frames, [`frame`]),
//! `EDGE_BIAS_LOCATE=1` (one more column: `goal_error_px` of the whole `locate` from the cell's guess),
//! `EDGE_BIAS_PASSES=n` (its `MatchParams::final_fit_passes`), `EDGE_BIAS_DUMP=DIR` (the frames as PGM).

use sim::render::{RenderOptions, Renderer};
#[path = "support/goal_error.rs"]
mod goal_error;

use goal_error::goal_error;
use sim::scenario::Scenario;
use sim::simulate::World;
use vision::camfit::{FocalPrior, PinholeView, fit_view_prior};
use vision::edgefit::{EdgeSearch, SubPixel, edge_points};
use vision::segments::GrayView;
use vision::wireframe::{object_px, project_wireframe};

fn main() {
    let prefix = std::env::args().nth(1).unwrap_or_default();
    let verbose = std::env::var("EDGE_BIAS_EDGES").is_ok();
    println!(
        "| object | yaw | edges | points | largest edge mean px | RMS px | goal px (edge points only) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for shape in ["cuboid", "box", "l-block", "house", "wedge", "u-block"] {
        for yaw in [0.0, 30.0, 60.0] {
            let obj = if shape == "cuboid" { String::new() } else { format!("shape = \"{shape}\"\n") };
            let text = format!("{prefix}\n[object]\n{obj}yaw_deg = {yaw}\n");
            let sc = match Scenario::from_toml(&text) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("{shape} {yaw}: {e}");
                    continue;
                }
            };
            case(&sc, shape, yaw, verbose);
        }
    }
}

fn case(sc: &Scenario, shape: &str, yaw: f64, verbose: bool) {
    let world = World::new(sc).expect("world");
    let image = frame(&world, sc);
    let gray = GrayView::new(image.width(), image.height(), image.data()).expect("gray");
    let located = std::env::var("EDGE_BIAS_LOCATE").is_ok().then(|| {
        let guess = sim::goal::camera_guess(&world);
        let mut params = vision::locate::LocateParams::default();
        if let Some(n) = std::env::var("EDGE_BIAS_PASSES").ok().and_then(|v| v.parse().ok()) {
            params.matching.final_fit_passes = n;
        }
        vision::locate::locate(&gray, &world.object, &world.k_guess, &guess, &params).ok().and_then(|l| {
            let a = &l.localization.alignment;
            Some(PinholeView { intrinsics: a.intrinsics?, camera_T_object: a.camera_T_object? })
        })
    });
    if let Ok(dir) = std::env::var("EDGE_BIAS_DUMP") {
        let path = format!("{dir}/{shape}-{yaw}.pgm");
        let mut f = format!("P5\n{} {}\n255\n", image.width(), image.height()).into_bytes();
        f.extend_from_slice(image.data());
        std::fs::write(&path, f).expect("dump");
    }
    let truth =
        PinholeView { intrinsics: world.k_true, camera_T_object: world.camera_T_base * world.base_T_object };
    let model = &world.object;
    let view = project_wireframe(model, &truth.intrinsics, &truth.camera_T_object, 8.0).expect("view");
    let search = EdgeSearch {
        step_px: (object_px(&view) / 150.0).max(1.0),
        search_px: 2.0,
        end_px: 3.0,
        threshold: 8.0,
        skip_ambiguous: true,
        estimator: match std::env::var("EDGE_BIAS_ESTIMATOR").as_deref() {
            Ok("centroid") => SubPixel::Centroid,
            _ => SubPixel::Parabola,
        },
        min_edge_contrast: 0.0,
    };
    let mut pts = edge_points(model, &view, &gray, &search);
    if std::env::var("EDGE_BIAS_SILHOUETTES").is_ok() {
        let v = model.vertices();
        pts.retain(|l| view.edges.iter().any(|e| e.silhouette && v[e.a] == l.a && v[e.b] == l.b));
    }
    let mut edges: Vec<(vision::camfit::LineObs, Vec<f64>)> = Vec::new();
    for l in &pts {
        let d = truth.line_distances(l).expect("line")[0];
        match edges.iter_mut().find(|(e, _)| e.a == l.a && e.b == l.b) {
            Some((_, v)) => v.push(d),
            None => edges.push((*l, vec![d])),
        }
    }
    let mut worst = 0.0f64;
    let mut sq = 0.0;
    for (e, d) in &edges {
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let rms = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
        if d.len() >= 3 && mean.abs() > worst.abs() {
            worst = mean;
        }
        sq += d.iter().map(|x| x * x).sum::<f64>();
        if verbose {
            let v = model.vertices();
            let ia = v.iter().position(|p| *p == e.a).unwrap_or(99);
            let ib = v.iter().position(|p| *p == e.b).unwrap_or(99);
            let sil = view.edges.iter().find(|x| x.a == ia && x.b == ib).is_some_and(|x| x.silhouette);
            // Signed so that + is away from the object's image centre.
            let c = view
                .vertices
                .iter()
                .fold(geometry::Point2::origin(), |s, x| s + x.position.coords / view.vertices.len() as f64);
            let la = truth.project(&e.a).expect("a");
            let lb = truth.project(&e.b).expect("b");
            let t = (lb - la).normalize();
            let n = nalgebra::Vector2::new(-t.y, t.x);
            let out = if n.dot(&(la - c)) >= 0.0 { 1.0 } else { -1.0 };
            let kind = if sil { "silhouette" } else { "crease" };
            println!(
                "|   edge {ia}-{ib} | {kind} | n {} | outward mean {:+.3} | rms {rms:.3} | {:.2} {:.2} {:.2} {:.2} |",
                d.len(),
                out * mean,
                la.x,
                la.y,
                lb.x,
                lb.y
            );
        }
    }
    let sigma_log = std::env::var("EDGE_BIAS_PRIOR").ok().and_then(|v| v.parse().ok()).unwrap_or(0.1);
    let prior = FocalPrior { focal: world.k_guess.fx, sigma_log };
    let fit = fit_view_prior(&[], &pts, &truth, 1.0, 20, Some(&prior));
    let goal = fit.map(|f| goal_error(&world, &truth, &f));
    let located = match located {
        Some(Some(cam)) => format!(" {:.3} |", goal_error(&world, &truth, &cam)),
        Some(None) => " not localized |".into(),
        None => String::new(),
    };
    println!(
        "| {shape} | {yaw} | {} | {} | {worst:+.3} | {:.3} | {} |{located}",
        edges.len(),
        pts.len(),
        (sq / pts.len().max(1) as f64).sqrt(),
        goal.map_or("-".into(), |g| format!("{g:.3}"))
    );
}

/// The frame `servograsp run` localizes in (the arm parked out of sight), or with `EDGE_BIAS_SUPERSAMPLE=S`
/// the same scene drawn noise-free at S times the resolution, averaged over S x S blocks (each pixel the
/// mean over its area, creases and contact edges included) and then given the cell's Gaussian noise.
fn frame(world: &World, sc: &Scenario) -> vision::GrayImage {
    let env = |name: &str| std::env::var(name).ok().and_then(|v| v.parse::<f64>().ok());
    let parked = geometry::Pose::translation(0.0, 0.0, -5.0);
    let mut scene = sim::view::scene(world, &parked);
    let noise = env("EDGE_BIAS_NOISE").unwrap_or(sc.camera.image_noise);
    let seed = sim::observe::frame_seed(env("EDGE_BIAS_SEED").map_or(sc.camera.seed, |s| s as u64), 0);
    let s = env("EDGE_BIAS_SUPERSAMPLE").map_or(1, |s| s as usize);
    if s <= 1 {
        let options = RenderOptions { noise_sigma: noise as f32, seed, ..Default::default() };
        return Renderer::new().render_gray(&scene, &options).expect("render");
    }
    let k = scene.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    // A fine pixel (U, V) has its centre at ((U + 0.5) / s - 0.5, ...) in the coarse image.
    let sf = s as f64;
    scene.intrinsics = geometry::camera::Intrinsics {
        fx: k.fx * sf,
        fy: k.fy * sf,
        skew: k.skew * sf,
        cx: sf * (k.cx + 0.5) - 0.5,
        cy: sf * (k.cy + 0.5) - 0.5,
        width: k.width * s as u32,
        height: k.height * s as u32,
        ..k
    };
    let fine = Renderer::new().render_gray(&scene, &RenderOptions::default()).expect("render");
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let normal = rand_distr::Normal::new(0.0, noise.max(1e-12)).expect("noise");
    let mut out = vec![0u8; w * h];
    for (i, o) in out.iter_mut().enumerate() {
        let (x, y) = (i % w, i / w);
        let mut sum = 0.0;
        for dy in 0..s {
            let row = &fine.data()[(y * s + dy) * w * s + x * s..][..s];
            sum += row.iter().map(|&v| v as f64).sum::<f64>();
        }
        *o = (sum / (s * s) as f64 + normal.sample(&mut rng)).round().clamp(0.0, 255.0) as u8;
    }
    vision::GrayImage::from_vec(w, h, out).expect("image")
}
