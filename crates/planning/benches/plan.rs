//! Planning time per object: the built-in polyhedra, a 200-face prism (a 198-gon extruded) and large
//! triangulated models (20,172 faces), one core; with default options (no arm, no camera) and with the
//! simulator's scene (its gripper, arm and camera filters).
//! Measured in CPU time of the benchmarking thread (`CLOCK_THREAD_CPUTIME_ID`), so that other processes on a
//! loaded machine do not inflate the figures; criterion's "time" lines are CPU time.

use benchtime::CpuTime;
use criterion::{Criterion, criterion_group, criterion_main};
use geometry::polyhedron::{BUILTIN_NAMES, Polyhedron};
use planning::{Gripper, PlanOptions, plan_grasps};
use std::hint::black_box;

#[path = "../examples/common/scene.rs"]
mod scene;

#[path = "../examples/common/meshes.rs"]
mod meshes;

/// A prism over a regular `sides`-gon of circumradius `r` (metres), `sides + 2` faces.
fn polygon_prism(sides: usize, r: f64, depth: f64) -> Polyhedron {
    let profile: Vec<[f64; 2]> = (0..sides)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / sides as f64;
            [r * t.cos(), r * (1.0 + t.sin())]
        })
        .collect();
    Polyhedron::prism(&profile, depth).unwrap()
}

/// The `sides`-gon prism of [`Polyhedron::prism`] with every face split into triangles (fans), as an OBJ export
/// would give it: `4 sides − 4` triangles.
fn triangulated(p: &Polyhedron) -> Polyhedron {
    let faces: Vec<Vec<usize>> =
        p.faces().iter().flat_map(|f| (1..f.len() - 1).map(move |k| vec![f[0], f[k], f[k + 1]])).collect();
    Polyhedron::new(p.vertices().to_vec(), faces).unwrap()
}

fn bench(c: &mut Criterion<CpuTime>) {
    let gripper = Gripper::default();
    let options = PlanOptions::default();
    let mut objects: Vec<(String, Polyhedron)> =
        BUILTIN_NAMES.iter().map(|n| (n.to_string(), Polyhedron::builtin(n).unwrap())).collect();
    objects.push(("prism-200-faces".into(), polygon_prism(198, 0.03, 0.05)));
    objects.push(("triangulated-prism".into(), triangulated(&polygon_prism(50, 0.03, 0.05))));
    for (name, object) in &objects {
        let plan = plan_grasps(object, &gripper, &options).unwrap();
        assert!(!plan.grasps.is_empty(), "{name}: no grasp");
        c.bench_function(&format!("plan/{name} ({} faces)", object.faces().len()), |b| {
            b.iter(|| plan_grasps(black_box(object), &gripper, &options).unwrap())
        });
        // With the simulator's scene: its gripper, the arm (inverse kinematics) and camera filters.
        let (scene_gripper, scene) = scene::scene_options(object);
        assert!(!plan_grasps(object, &scene_gripper, &scene).unwrap().grasps.is_empty(), "{name}: no grasp");
        c.bench_function(&format!("plan-scene/{name} ({} faces)", object.faces().len()), |b| {
            b.iter(|| plan_grasps(black_box(object), &scene_gripper, &scene).unwrap())
        });
    }
    // Large triangulated models (a CAD export's fine grids): a 5 × 4 × 8 cm box of 20,172 triangles, which
    // plans like the polygon box, and the same grid on a sphere (20,172 facets, none large enough for a pad).
    let mut large = c.benchmark_group("plan-large");
    large.sample_size(10);
    for (name, spherical) in [("grid-box", false), ("sphere-ish", true)] {
        let object = meshes::grid_box([0.05, 0.04, 0.08], meshes::grid_for(20_000), spherical);
        let plan = plan_grasps(&object, &gripper, &options).unwrap();
        assert_eq!(plan.grasps.is_empty(), spherical, "{name}");
        large.bench_function(format!("{name} ({} faces)", object.faces().len()), |b| {
            b.iter(|| plan_grasps(black_box(&object), &gripper, &options).unwrap())
        });
        if !spherical {
            let (scene_gripper, scene) = scene::scene_options(&object);
            assert!(
                !plan_grasps(&object, &scene_gripper, &scene).unwrap().grasps.is_empty(),
                "{name}: scene"
            );
            large.bench_function(format!("{name}-scene ({} faces)", object.faces().len()), |b| {
                b.iter(|| plan_grasps(black_box(&object), &scene_gripper, &scene).unwrap())
            });
        }
    }
    large.finish();
    // The ε evaluation alone (64 wrenches in 6-D) on the box's best grasp.
    let object = Polyhedron::builtin("box").unwrap();
    let g = plan_grasps(&object, &gripper, &options).unwrap().grasps.remove(0);
    let com = object.centre_of_mass();
    let lambda = object.max_distance_from(&com);
    c.bench_function("epsilon/two 4-vertex patches, 8-edge pyramids", |b| {
        b.iter(|| planning::quality::epsilon(black_box(&g.contacts), 0.5, 8, &com, lambda))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(CpuTime);
    targets = bench
}
criterion_main!(benches);
