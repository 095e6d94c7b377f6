//! The residual gate on a near pose of the goal's localization (`vision::residual_gate`): the 3 cm cube of the
//! default cell seen nearly from above, whose front face shows as a thin strip. Without the gate the
//! localization returned the pose with that face turned away (4 vertex and 4 edge matches, two corners
//! 0.45 px off the junctions against segment ends at 0.06 px, every visible vertex 7.5 px off, the grasp
//! 20 mm off and a collision); with it that camera is refused and the next hypothesis, the true pose, is
//! returned.

use rand::SeedableRng;
use sim::goal::Goals;
use sim::scenario::Scenario;
use sim::simulate::World;
use vision::camfit::PinholeView;
use vision::wireframe::project_wireframe;

#[test]
fn the_cube_seen_from_above_is_not_localized_with_its_front_face_turned_away() {
    let text = "[camera]\nseed = 6\n[object]\nshape = \"cuboid\"\nsize_m = [0.03, 0.03, 0.03]\n\
                [start]\nrandom_max_rotation_deg = 170.0\nrandom_seed = 6\n";
    let world = World::new(&Scenario::from_toml(text).unwrap()).unwrap();
    let goals = Goals::new(&world, &mut rand_chacha::ChaCha8Rng::seed_from_u64(6)).unwrap();
    let loc = &goals.localization.unwrap().located.localization;
    let a = &loc.alignment;
    let cam = PinholeView { intrinsics: a.intrinsics.unwrap(), camera_T_object: a.camera_T_object.unwrap() };
    let truth = world.camera_T_base * world.base_T_object;
    let view = project_wireframe(&world.object, &world.k_true, &truth, 8.0).unwrap();
    let worst = view
        .vertices
        .iter()
        .map(|x| (cam.project(&world.object.vertices()[x.index]).unwrap() - x.position).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1.0, "a visible vertex {worst:.2} px off");
    let t = loc.residual_test.expect("a residual test");
    assert!(t.p_value >= vision::residual_gate::ResidualGateParams::strict().false_refusal, "{t}");
}
