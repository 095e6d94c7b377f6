//! Models the planner refuses (typed errors, named), and large triangulated models it plans like their polygon
//! counterparts.

use geometry::Point3;
use geometry::polyhedron::Polyhedron;
use planning::{Gripper, PlanError, PlanOptions, model::MAX_FACES, plan_grasps};

#[path = "../examples/common/meshes.rs"]
mod meshes;

fn plan(object: &Polyhedron) -> Result<planning::GraspPlan, PlanError> {
    plan_grasps(object, &Gripper::default(), &PlanOptions::default())
}

#[test]
fn a_vertex_on_no_face_is_refused_instead_of_changing_epsilon() {
    let boxed = Polyhedron::builtin("box").unwrap();
    let mut vertices = boxed.vertices().to_vec();
    vertices.push(Point3::new(8.0, 0.0, 0.0));
    let stray = Polyhedron::new(vertices, boxed.faces().to_vec()).unwrap();
    let err = plan(&stray).unwrap_err();
    assert_eq!(err, PlanError::UnreferencedVertex { vertex: 8 });
    assert!(err.is_model_error() && err.to_string().contains("vertex 8"), "{err}");
}

#[test]
fn two_disjoint_solids_are_refused() {
    let boxed = Polyhedron::builtin("box").unwrap();
    let mut vertices = boxed.vertices().to_vec();
    vertices.extend(boxed.vertices().iter().map(|v| Point3::new(v.x + 0.2, v.y, v.z)));
    let mut faces = boxed.faces().to_vec();
    faces.extend(boxed.faces().iter().map(|f| f.iter().map(|i| i + 8).collect::<Vec<_>>()));
    let two = Polyhedron::new(vertices, faces).unwrap();
    let err = plan(&two).unwrap_err();
    assert_eq!(err, PlanError::DisjointSolids { solids: 2, first_face: 6 });
    assert!(err.to_string().contains("2 disjoint solids"), "{err}");
}

#[test]
fn a_model_above_the_face_bound_is_refused_with_the_bound() {
    let n = meshes::grid_for(MAX_FACES) + 1;
    let big = meshes::grid_box([0.05, 0.04, 0.08], n, false);
    assert!(big.faces().len() > MAX_FACES);
    let err = plan(&big).unwrap_err();
    assert_eq!(err, PlanError::TooManyFaces { faces: big.faces().len(), max: MAX_FACES });
    assert!(err.to_string().contains(&MAX_FACES.to_string()), "{err}");
}

#[test]
fn a_finely_triangulated_box_plans_like_the_polygon_box() {
    // 12 × 13² = 2,028 triangles; coplanar triangles merge into the 6 sides.
    let fine = meshes::grid_box([0.05, 0.04, 0.08], 13, false);
    assert_eq!(fine.faces().len(), 2028);
    let coarse = meshes::grid_box([0.05, 0.04, 0.08], 1, false);
    let (a, b) = (plan(&coarse).unwrap(), plan(&fine).unwrap());
    assert!(!b.grasps.is_empty());
    for (ga, gb) in a.grasps.iter().zip(&b.grasps) {
        assert!((ga.epsilon - gb.epsilon).abs() < 1e-12 && (ga.score - gb.score).abs() < 1e-12);
        assert!(
            (ga.object_T_gripper.translation.vector - gb.object_T_gripper.translation.vector).norm() < 1e-12
        );
        // The reported face is the triangle under the pad centre.
        for c in &gb.contacts {
            let centre = c.patch.iter().fold(Point3::origin(), |s, p| s + p.coords / c.patch.len() as f64);
            assert!((fine.face_normal(c.face).dot(&-c.normal) - 1.0).abs() < 1e-12);
            assert!((fine.face_normal(c.face).dot(&centre.coords) - fine.face_offset(c.face)).abs() < 1e-12);
        }
    }
    assert_eq!(a.samples, b.samples);
}

#[test]
fn a_sphere_of_small_facets_has_no_grasp_and_says_why() {
    // 2,028 facets of about 18 mm²: none holds a 2 × 2 cm pad.
    let sphere = meshes::grid_box([0.05, 0.04, 0.08], 13, true);
    let p = plan(&sphere).unwrap();
    assert!(p.grasps.is_empty());
    // Every region (a facet, or two coplanar ones where the grid's symmetry makes a cell flat) is too small,
    // and nothing else is examined.
    assert_eq!(p.rejected.keys().collect::<Vec<_>>(), vec![&"face_too_small"], "{:?}", p.rejected);
    assert!(p.rejected["face_too_small"] >= sphere.faces().len() / 2, "{:?}", p.rejected);
    assert_eq!(p.samples, 0);
}
