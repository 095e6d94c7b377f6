//! The most object-like component of rendered scenes with clutter is the polyhedron.

mod support;

use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use support::detected::{detected_scenes, three_solids};
use support::scene;
use vision::network::{Network, NodeKind};
use vision::wireframe::project_wireframe;

/// Scenes (out of 24: box, wedge and L-block, sigma 3, 20 clutter shapes) whose best component is the one holding the
/// most true vertices (junction within 1 px); with a prior, from the model projected with a rough camera.
fn run(with_prior: bool) -> usize {
    let solids = three_solids();
    let (mut scenes, mut good, mut found, mut total) = (0, 0, 0, 0);
    for (k, seed, sc, segs, js) in detected_scenes(900, 20) {
        let solid = &solids[k];
        let net = Network::build(&segs, &js);
        // The prior comes from the model's wire frame seen by a rough camera: focal length +10%, pose off by
        // 10 degrees about a seeded axis and 5 cm.
        let pts = solid.vertices.iter().map(|p| geometry::Point3::new(p[0], p[1], p[2])).collect();
        let model = Polyhedron::new(pts, solid.faces.clone()).unwrap();
        let rough_k = Intrinsics::centred(1.1 * scene::F, scene::W as u32, scene::H as u32);
        let r = nalgebra::Matrix3::from_fn(|i, j| sc.rotation[i][j]);
        let axis = nalgebra::Unit::new_normalize(nalgebra::Vector3::new(1.0, 0.5 + 0.1 * seed as f64, -0.3));
        let dr = nalgebra::Rotation3::from_axis_angle(&axis, 10f64.to_radians());
        let dt = nalgebra::Vector3::new(0.03, -0.03, 0.028);
        let t = nalgebra::Vector3::new(sc.translation[0], sc.translation[1], sc.translation[2]) + dt;
        let rough_pose = geometry::se3::pose_from_parts(&(dr.matrix() * r), &t);
        let prior = project_wireframe(&model, &rough_k, &rough_pose, 8.0).unwrap().component_prior().unwrap();
        let best = &net.components[net.best_component(with_prior.then_some(&prior)).unwrap()];
        // True vertices with a junction node of a component within 1 px.
        let hits = |c: &vision::network::Component| {
            sc.vertices
                .iter()
                .filter(|(p, _)| {
                    c.nodes.iter().any(|&n| {
                        matches!(net.nodes[n].kind, NodeKind::Junction(_))
                            && (net.nodes[n].position.x - p[0]).hypot(net.nodes[n].position.y - p[1]) <= 1.0
                    })
                })
                .count()
        };
        let most = net.components.iter().map(hits).max().unwrap_or(0);
        let hit = hits(best);
        scenes += 1;
        let ok = hit > 0 && hit == most;
        good += ok as usize;
        found += hit;
        total += sc.vertices.len();
        if !ok {
            eprintln!(
                "solid {k} seed {seed}: best component has {hit} of {} vertices, another {most}",
                sc.vertices.len()
            );
        }
    }
    eprintln!(
        "prior {with_prior}: {good}/{scenes} scenes, {found}/{total} true vertices in the chosen component"
    );
    good
}

#[test]
fn best_component_is_the_object_in_cluttered_scenes() {
    // Measured: 24 of 24 both ways. Without a prior a wedge seen from two faces can look much like a clutter
    // quadrilateral, hence the margin.
    assert!(run(false) >= 22);
    assert_eq!(run(true), 24);
}
