//! Each vertex match of the renderer's test scenes (`tests/support/locate_scene.rs`, N scenes per built-in)
//! against its true image and through the returned camera, with its junction's kind, spread (the RMS
//! distance of the junction to its own lines) and segment ends (length, gap to the junction, `m` when the
//! segment is a line match), and the residual test of each localization (docs/localization.md, "The residual
//! test with the junctions' spread").
//! `cargo run --release -p servograsp-vision --example junction_bias -- N`

#[path = "../tests/support/locate_scene.rs"]
#[allow(missing_docs)]
mod locate_scene;
#[path = "../tests/support/scene.rs"]
#[allow(missing_docs)]
mod scene;

use geometry::polyhedron::BUILTIN_NAMES;
use vision::camfit::PinholeView;
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

fn main() {
    let n: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(4);
    for name in BUILTIN_NAMES {
        for seed in 0..n {
            let c = locate_scene::case(name, seed);
            let g = GrayView::new(scene::W, scene::H, &c.scene.pixels).unwrap();
            let Ok(l) = locate(&g, &c.model, &c.k_guess, &c.guess, &LocateParams::default()) else {
                println!("{name} {seed}: failed");
                continue;
            };
            let loc = &l.localization;
            let a = &loc.alignment;
            let cam = PinholeView {
                intrinsics: a.intrinsics.unwrap(),
                camera_T_object: a.camera_T_object.unwrap(),
            };
            let t = loc.residual_test;
            println!("{name} {seed}: {}", t.map_or("-".into(), |t| t.to_string()));
            let v = c.model.vertices();
            for (i, p) in &loc.matches {
                let truth = c.project(&v[*i]);
                let fit = cam.project(&v[*i]).unwrap();
                let j = l.junctions.iter().find(|j| (j.position - p).norm() < 1e-9);
                let info = j.map_or(String::from("?"), |j| {
                    let ends: Vec<String> = j
                        .ends
                        .iter()
                        .map(|e| {
                            let s = &l.segments[e.segment];
                            let q = if e.end == 0 { s.p0 } else { s.p1 };
                            let matched = loc.line_matches.iter().any(|m| m.segment == e.segment);
                            format!(
                                "len {:.0} gap {:.2}{}",
                                s.length(),
                                (q - p).norm(),
                                if matched { " m" } else { "" }
                            )
                        })
                        .collect();
                    format!(
                        "{:?} res {:.3} through {} [{}]",
                        j.kind,
                        j.residual,
                        j.through.len(),
                        ends.join("; ")
                    )
                });
                println!(
                    "   v{i}: junction-truth {:+.3} {:+.3}, junction-fit {:+.3} {:+.3}, {info}",
                    p.x - truth.x,
                    p.y - truth.y,
                    p.x - fit.x,
                    p.y - fit.y
                );
            }
        }
    }
}
