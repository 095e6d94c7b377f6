//! The best grasp of every built-in, with the default options and with the simulator's scene, against the
//! figures recorded before the planner was reshaped into stages (merged coplanar regions, face pairs through a
//! bounding-volume hierarchy): the same pose, ε, score, opening, contact faces, rejection counts and sample
//! counts (`tests/data/builtin_best.json`, written by the planner of commit e47ac10).

use geometry::polyhedron::Polyhedron;
use planning::{Gripper, PlanOptions, plan_grasps};

#[path = "../examples/common/scene.rs"]
mod scene;

#[test]
fn every_builtin_plans_the_recorded_best_grasp() {
    let recorded: serde_json::Value =
        serde_json::from_str(include_str!("data/builtin_best.json")).expect("the recorded figures parse");
    let recorded = recorded.as_array().expect("a list");
    assert_eq!(recorded.len(), 10);
    for r in recorded {
        let (name, setup) = (r["object"].as_str().unwrap(), r["setup"].as_str().unwrap());
        let object = Polyhedron::builtin(name).unwrap();
        let (gripper, options) = match setup {
            "default" => (Gripper::default(), PlanOptions::default()),
            _ => scene::scene_options(&object),
        };
        let plan = plan_grasps(&object, &gripper, &options).unwrap();
        let best = &plan.grasps[0];
        let what = format!("{name} ({setup})");
        let m = best.object_T_gripper.to_homogeneous();
        for i in 0..4 {
            for j in 0..4 {
                let want = r["object_T_gripper"][i][j].as_f64().unwrap();
                assert!((m[(i, j)] - want).abs() < 1e-12, "{what}: D[{i}][{j}] {} vs {want}", m[(i, j)]);
            }
        }
        for (key, got) in [("epsilon", best.epsilon), ("score", best.score), ("opening", best.opening)] {
            let want = r[key].as_f64().unwrap();
            assert!((got - want).abs() < 1e-12, "{what}: {key} {got} vs {want}");
        }
        let faces = [best.contacts[0].face, best.contacts[1].face];
        assert_eq!(serde_json::json!(faces), r["faces"], "{what}: contact faces");
        assert_eq!(serde_json::json!(plan.grasps.len()), r["grasps"], "{what}: grasp count");
        assert_eq!(serde_json::json!(plan.rejected), r["rejected"], "{what}: rejection counts");
        assert_eq!(serde_json::json!(plan.samples), r["samples"], "{what}: samples");
        assert_eq!(serde_json::json!(plan.unexamined), r["unexamined"], "{what}: unexamined");
    }
}
