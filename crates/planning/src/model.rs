//! The object models the planner accepts: at most [`MAX_FACES`] faces, every vertex on a face, one solid.
//!
//! `geometry::polyhedron::Polyhedron` already guarantees a closed, consistently oriented, manifold surface with
//! planar simple faces. The planner needs more: an unreferenced vertex changes the torque scale λ (the largest
//! vertex distance from the centre of mass, hence ε: a vertex 8 m away turns the box's 0.138 into 0.0008), and
//! two disjoint solids are not one rigid object a gripper can hold by two faces. A hollow solid (a cavity
//! bounded by an inward-facing surface, negative volume) is one object and accepted.

use crate::error::PlanError;
use geometry::polyhedron::Polyhedron;

/// The largest face count the planner accepts. Planning is near-linear in the face count (coplanar faces are
/// merged into contact regions, face pairs are found through a bounding-volume hierarchy): 20,000 faces plan
/// well under a second (docs/planning.md, "Timings"); the bound keeps the worst case within seconds.
pub const MAX_FACES: usize = 100_000;

/// Checks that `object` is a model the planner accepts (see the module documentation).
pub fn check_model(object: &Polyhedron) -> Result<(), PlanError> {
    let faces = object.faces();
    if faces.len() > MAX_FACES {
        return Err(PlanError::TooManyFaces { faces: faces.len(), max: MAX_FACES });
    }
    let mut used = vec![false; object.vertices().len()];
    for &v in faces.iter().flatten() {
        used[v] = true;
    }
    if let Some(vertex) = used.iter().position(|u| !u) {
        return Err(PlanError::UnreferencedVertex { vertex });
    }
    let component = surface_components(object);
    // Signed volume per closed surface (independent of the reference point for a closed surface).
    let count = component.iter().copied().max().map_or(0, |m| m + 1);
    let mut volume = vec![0.0; count];
    let o = object.vertices()[0].coords;
    for (t, &f) in object.triangles().iter().zip(object.triangle_faces()) {
        let [a, b, c] = t.map(|i| object.vertices()[i].coords - o);
        volume[component[f]] += a.dot(&b.cross(&c)) / 6.0;
    }
    let solids: Vec<usize> = (0..count).filter(|&k| volume[k] > 0.0).collect();
    if solids.len() > 1 {
        let first_face = component.iter().position(|&k| k == solids[1]).unwrap_or(0);
        return Err(PlanError::DisjointSolids { solids: solids.len(), first_face });
    }
    Ok(())
}

/// The edge-connected component of every face, numbered from 0 in order of each component's first face.
fn surface_components(object: &Polyhedron) -> Vec<usize> {
    let faces = object.faces();
    let mut by_vertex: Vec<Vec<usize>> = vec![Vec::new(); object.vertices().len()];
    for (f, face) in faces.iter().enumerate() {
        for &v in face {
            by_vertex[v].push(f);
        }
    }
    // Faces sharing a vertex of a closed manifold surface are connected through edges around that vertex
    // (or touch at a pinch vertex, which the polyhedron's edge checks accept: counted as connected, which
    // errs towards accepting). A breadth-first walk over shared vertices.
    let mut component = vec![usize::MAX; faces.len()];
    let mut next = 0;
    for start in 0..faces.len() {
        if component[start] != usize::MAX {
            continue;
        }
        component[start] = next;
        let mut stack = vec![start];
        while let Some(f) = stack.pop() {
            for &v in &faces[f] {
                for &g in &by_vertex[v] {
                    if component[g] == usize::MAX {
                        component[g] = next;
                        stack.push(g);
                    }
                }
            }
        }
        next += 1;
    }
    component
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Point3;

    fn boxes(offsets: &[[f64; 3]], scale: &[f64]) -> (Vec<Point3>, Vec<Vec<usize>>) {
        let unit = Polyhedron::builtin("box").unwrap();
        let (mut v, mut f) = (Vec::new(), Vec::new());
        for (o, &s) in offsets.iter().zip(scale) {
            let base = v.len();
            v.extend(
                unit.vertices().iter().map(|p| Point3::new(o[0] + s * p.x, o[1] + s * p.y, o[2] + s * p.z)),
            );
            f.extend(unit.faces().iter().map(|face| face.iter().map(|i| i + base).collect::<Vec<_>>()));
        }
        (v, f)
    }

    #[test]
    fn one_box_is_accepted_and_two_are_refused_with_the_second_solid_named() {
        let (v, f) = boxes(&[[0.0; 3]], &[1.0]);
        assert_eq!(check_model(&Polyhedron::new(v, f).unwrap()), Ok(()));
        let (v, f) = boxes(&[[0.0; 3], [0.2, 0.0, 0.0]], &[1.0, 1.0]);
        let two = Polyhedron::new(v, f).unwrap();
        assert_eq!(check_model(&two), Err(PlanError::DisjointSolids { solids: 2, first_face: 6 }));
    }

    #[test]
    fn a_hollow_box_is_one_object() {
        // A 10 cm box with a 2 cm cavity: the inner surface reversed (negative volume).
        let (mut v, mut f) = boxes(&[[0.0; 3]], &[2.0]);
        let (v2, f2) = boxes(&[[0.04, 0.0, 0.06]], &[0.25]);
        let base = v.len();
        v.extend(v2);
        f.extend(f2.into_iter().map(|face| face.into_iter().rev().map(|i| i + base).collect()));
        let hollow = Polyhedron::new(v, f).unwrap();
        assert_eq!(check_model(&hollow), Ok(()));
    }

    #[test]
    fn an_unreferenced_vertex_is_refused_by_index() {
        let (mut v, f) = boxes(&[[0.0; 3]], &[1.0]);
        v.push(Point3::new(8.0, 0.0, 0.0));
        let object = Polyhedron::new(v, f).unwrap();
        assert_eq!(check_model(&object), Err(PlanError::UnreferencedVertex { vertex: 8 }));
    }
}
