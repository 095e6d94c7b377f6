//! Junctions on rendered polyhedra against the true projected vertices.

mod support;

use support::detected::detected_scenes;
use support::scene::{self, SceneOptions, TrueKind};
use vision::junctions::{JunctionKind, JunctionParams, find_junctions};
use vision::segments::{GrayView, SegmentDetector, SegmentParams};

/// True rays at vertex `p` from the visible edges: None when the view is close to a type boundary (two rays
/// within 20 degrees, or the largest gap within 15 degrees of 180).
fn general_position(p: [f64; 2], edges: &[[f64; 4]]) -> bool {
    let mut ang = Vec::new();
    for e in edges {
        let (a, b) = ([e[0], e[1]], [e[2], e[3]]);
        let close = |q: [f64; 2]| (q[0] - p[0]).hypot(q[1] - p[1]) < 1e-9;
        if close(a) {
            ang.push((b[1] - a[1]).atan2(b[0] - a[0]));
        } else if close(b) {
            ang.push((a[1] - b[1]).atan2(a[0] - b[0]));
        }
    }
    ang.sort_by(|a, b| a.total_cmp(b));
    let n = ang.len();
    let tau = std::f64::consts::TAU;
    let gaps: Vec<f64> =
        (0..n).map(|i| if i + 1 < n { ang[i + 1] - ang[i] } else { tau - (ang[n - 1] - ang[0]) }).collect();
    let max = gaps.iter().copied().fold(0.0, f64::max);
    let min = gaps.iter().copied().fold(tau, f64::min);
    min > 20f64.to_radians() && (n < 3 || (max - std::f64::consts::PI).abs() > 15f64.to_radians())
}

#[test]
fn rendered_polyhedra_give_their_visible_corners() {
    let (mut total, mut found) = (0usize, 0usize);
    let mut errors = Vec::new();
    for (k, seed, sc, _, js) in detected_scenes(500, 12) {
        for &(p, kind) in &sc.vertices {
            if !general_position(p, &sc.edges) {
                continue;
            }
            total += 1;
            let want = match kind {
                TrueKind::L => JunctionKind::L,
                TrueKind::Fork => JunctionKind::Fork,
                TrueKind::Arrow => JunctionKind::Arrow,
            };
            let best = js
                .iter()
                .map(|j| ((j.position.x - p[0]).hypot(j.position.y - p[1]), j.kind))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            match best {
                Some((d, kind)) if d <= 1.0 && kind == want => {
                    found += 1;
                    errors.push(d);
                }
                other => eprintln!("solid {k} seed {seed}: vertex {p:?} {want:?}: nearest {other:?}"),
            }
        }
    }
    let rate = found as f64 / total as f64;
    eprintln!("{found}/{total} vertices found, median error {:.3} px", scene::median(&errors));
    assert!(total >= 60);
    assert!(rate >= 0.9, "found {found} of {total}");
    assert!(scene::median(&errors) < 0.5);
}

/// Occlusions of the L-block make T junctions where an edge disappears behind a face: the ends of the sampled
/// visible runs that are not model vertices.
#[test]
fn occlusions_of_the_l_block_give_t_junctions() {
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    let solid = scene::l_block(0.16, 0.07, 0.10, 0.06, 0.09);
    let (mut total, mut found) = (0, 0);
    for seed in 0..16u64 {
        let sc = scene::render(&solid, 3000 + seed, SceneOptions { noise_sigma: 3.0, clutter: 0 });
        let segs = det.detect(&GrayView::new(scene::W, scene::H, &sc.pixels).unwrap());
        let js = find_junctions(&segs, &JunctionParams::default()).unwrap();
        let vertex_near =
            |p: [f64; 2]| sc.vertices.iter().any(|(q, _)| (q[0] - p[0]).hypot(q[1] - p[1]) < 3.0);
        for e in &sc.edges {
            for p in [[e[0], e[1]], [e[2], e[3]]] {
                // Occlusion ends only, and long enough stems to be detected.
                if vertex_near(p) || (e[2] - e[0]).hypot(e[3] - e[1]) < 20.0 {
                    continue;
                }
                total += 1;
                let hit = js.iter().any(|j| {
                    j.kind == JunctionKind::T && (j.position.x - p[0]).hypot(j.position.y - p[1]) <= 1.5
                });
                found += hit as usize;
                if !hit {
                    let near: Vec<_> = js
                        .iter()
                        .filter(|j| (j.position.x - p[0]).hypot(j.position.y - p[1]) < 6.0)
                        .map(|j| (j.kind, j.position, j.ends.len(), j.through.len()))
                        .collect();
                    let sg: Vec<_> = segs
                        .iter()
                        .filter(|s| {
                            (s.p0.x - p[0]).hypot(s.p0.y - p[1]) < 8.0
                                || (s.p1.x - p[0]).hypot(s.p1.y - p[1]) < 8.0
                        })
                        .map(|s| (s.p0, s.p1))
                        .collect();
                    eprintln!(
                        "seed {seed}: occlusion end {p:?} without a T junction; near {near:?} segs {sg:?}"
                    );
                }
            }
        }
    }
    eprintln!("{found}/{total} occlusion T junctions");
    // Measured 3 of 5: the other two come out as L or multi junctions (the silhouette turns at the occlusion).
    assert!(total >= 5);
    assert!(found >= 3, "{found} of {total}");
}
