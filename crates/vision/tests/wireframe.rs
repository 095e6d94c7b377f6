//! The projected wire frame with hidden edges removed against an independent ground truth: the scene
//! renderer's visible edges, found by sampling each edge every 0.25 px and ray-casting the faces.

mod support;

use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use support::scene::{self, SceneOptions, TrueKind};
use vision::junctions::JunctionKind;
use vision::wireframe::project_wireframe;

#[test]
fn visible_edges_and_vertices_match_the_sampled_truth() {
    let solids = [
        scene::cuboid(0.15, 0.12, 0.09),
        scene::wedge(0.16, 0.12, 0.10),
        scene::l_block(0.16, 0.07, 0.10, 0.06, 0.09),
    ];
    let k = Intrinsics::centred(scene::F, scene::W as u32, scene::H as u32);
    let mut checked_vertices = 0;
    for (si, solid) in solids.iter().enumerate() {
        let pts = solid.vertices.iter().map(|p| geometry::Point3::new(p[0], p[1], p[2])).collect();
        let model = Polyhedron::new(pts, solid.faces.clone()).unwrap();
        for seed in 0..6u64 {
            let sc = scene::render(
                solid,
                700 + 10 * si as u64 + seed,
                SceneOptions { noise_sigma: 0.0, clutter: 0 },
            );
            let r = nalgebra::Matrix3::from_fn(|i, j| sc.rotation[i][j]);
            let t = nalgebra::Vector3::new(sc.translation[0], sc.translation[1], sc.translation[2]);
            let pose = geometry::se3::pose_from_parts(&r, &t);
            let view = project_wireframe(&model, &k, &pose, 8.0).unwrap();
            let close = |a: [f64; 2], b: geometry::Point2| (a[0] - b.x).hypot(a[1] - b.y) < 0.5;
            // Every sampled run is a predicted piece (either orientation), and the other way round.
            for g in &sc.edges {
                let hit = view.edges.iter().any(|e| {
                    (close([g[0], g[1]], e.p0) && close([g[2], g[3]], e.p1))
                        || (close([g[0], g[1]], e.p1) && close([g[2], g[3]], e.p0))
                });
                assert!(hit, "solid {si} seed {seed}: sampled edge {g:?} not predicted");
            }
            let long = view.edges.iter().filter(|e| (e.p1 - e.p0).norm() > 2.0).count();
            assert_eq!(long, sc.edges.len(), "solid {si} seed {seed}");
            for &(p, kind) in &sc.vertices {
                let want = match kind {
                    TrueKind::L => JunctionKind::L,
                    TrueKind::Fork => JunctionKind::Fork,
                    TrueKind::Arrow => JunctionKind::Arrow,
                };
                let v = view.vertices.iter().find(|v| close(p, v.position));
                let got = v.and_then(|v| v.kind);
                // Near 180 degrees the prediction says T where the sampled truth has no T class.
                assert!(
                    got == Some(want) || got == Some(JunctionKind::T),
                    "solid {si} seed {seed}: {p:?} {want:?} vs {got:?}"
                );
                checked_vertices += 1;
            }
        }
    }
    assert!(checked_vertices > 80);
}
