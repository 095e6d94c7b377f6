//! Contact regions: maximal sets of edge-connected coplanar faces of the model (one face of a polygon model,
//! the many triangles of a side of a triangulated CAD export), each treated as one contact surface.
//!
//! A region of several faces whose boundary is one loop is merged into that loop (collinear vertices
//! dropped): the planner then sees the same polygon a polygon model gives, whatever the triangulation. A
//! region with holes keeps its member faces.

use geometry::polyhedron::{Polyhedron, plane_basis, point_in_polygon_2d, triangulate_2d};
use geometry::union_find::UnionFind;
use geometry::{Point3, Vec3};
use std::collections::HashMap;

/// One contact region (object frame).
pub(crate) struct Region {
    /// The model's faces in the region, ascending.
    pub faces: Vec<usize>,
    /// Outward unit normal.
    pub normal: Vec3,
    /// Plane offset: `normal · x = offset` on the region.
    pub offset: f64,
    /// Area, square metres.
    pub area: f64,
    /// Vertex loops tiling the region, each with the face it stands for (the merged outline stands for the
    /// region's first face).
    pub polygons: Vec<(usize, Vec<usize>)>,
    /// Directed boundary edges (vertex indices).
    pub boundary: Vec<[usize; 2]>,
    /// Triangles covering the region.
    pub tris: Vec<[usize; 3]>,
    /// Axis-aligned bounding box `(lo, hi)`.
    pub aabb: (Point3, Point3),
}

/// The regions of a model, and the region of every face.
pub(crate) struct Regions {
    /// The regions, in order of their first face.
    pub list: Vec<Region>,
    /// The region of each face.
    pub of_face: Vec<usize>,
}

impl Region {
    /// The member face containing point `p` (on the region's plane); the first face if none does (`p` on an
    /// edge between members, or outside).
    pub fn face_containing(&self, object: &Polyhedron, p: &Point3) -> usize {
        if self.faces.len() == 1 {
            return self.faces[0];
        }
        let (u, w) = plane_basis(&self.normal);
        let flat = |q: &Point3| [q.coords.dot(&u), q.coords.dot(&w)];
        let target = flat(p);
        let contains = |f: &usize| {
            let poly: Vec<[f64; 2]> = object.face_points(*f).iter().map(flat).collect();
            point_in_polygon_2d(target, &poly)
        };
        self.faces.iter().copied().find(contains).unwrap_or(self.faces[0])
    }
}

/// Groups faces into coplanar regions (same plane within 1e-9 in normal and 1e-9 m in offset).
pub(crate) fn coplanar_regions(object: &Polyhedron) -> Regions {
    let nf = object.faces().len();
    let mut edge_face: HashMap<(usize, usize), usize> = HashMap::new();
    for (f, face) in object.faces().iter().enumerate() {
        for k in 0..face.len() {
            edge_face.insert((face[k], face[(k + 1) % face.len()]), f);
        }
    }
    let coplanar = |a: usize, b: usize| {
        object.face_normal(a).dot(&object.face_normal(b)) > 1.0 - 1e-9
            && (object.face_offset(a) - object.face_offset(b)).abs() < 1e-9
    };
    let mut sets = UnionFind::new(nf);
    for (&(a, b), &f) in &edge_face {
        if let Some(&g) = edge_face.get(&(b, a))
            && coplanar(f, g)
        {
            sets.union(f, g);
        }
    }
    let (of_face, members) = sets.sets();
    let mut tris: Vec<Vec<[usize; 3]>> = vec![Vec::new(); members.len()];
    for (t, &f) in object.triangles().iter().zip(object.triangle_faces()) {
        tris[of_face[f]].push(*t);
    }
    let list = members
        .into_iter()
        .zip(tris)
        .enumerate()
        .map(|(r, (faces, tris))| build_region(object, &edge_face, &of_face, r, faces, tris))
        .collect();
    Regions { list, of_face }
}

fn build_region(
    object: &Polyhedron,
    edge_face: &HashMap<(usize, usize), usize>,
    of_face: &[usize],
    r: usize,
    faces: Vec<usize>,
    tris: Vec<[usize; 3]>,
) -> Region {
    let mut boundary = Vec::new();
    for &f in &faces {
        let face = &object.faces()[f];
        for k in 0..face.len() {
            let (a, b) = (face[k], face[(k + 1) % face.len()]);
            if edge_face.get(&(b, a)).is_none_or(|&g| of_face[g] != r) {
                boundary.push([a, b]);
            }
        }
    }
    let (lo, hi) = boundary.iter().map(|e| object.vertices()[e[0]]).fold(
        (Point3::from(Vec3::repeat(f64::INFINITY)), Point3::from(Vec3::repeat(f64::NEG_INFINITY))),
        |(lo, hi), p| (lo.inf(&p), hi.sup(&p)),
    );
    let f0 = faces[0];
    let normal = object.face_normal(f0);
    let mut region = Region {
        area: faces.iter().map(|&f| object.face_area(f)).sum(),
        polygons: faces.iter().map(|&f| (f, object.faces()[f].clone())).collect(),
        offset: object.face_offset(f0),
        normal,
        faces,
        boundary,
        tris,
        aabb: (lo, hi),
    };
    if region.faces.len() > 1
        && let Some(outline) = single_loop(object, &region.boundary)
    {
        merge_into_outline(object, &mut region, outline);
    }
    region
}

/// The boundary as one closed vertex loop with collinear vertices dropped, if it is one loop.
fn single_loop(object: &Polyhedron, boundary: &[[usize; 2]]) -> Option<Vec<usize>> {
    let mut next: HashMap<usize, usize> = HashMap::with_capacity(boundary.len());
    for e in boundary {
        if next.insert(e[0], e[1]).is_some() {
            return None; // two boundary edges leave one vertex: a pinch
        }
    }
    let start = boundary.first()?[0];
    let mut chain = vec![start];
    let mut v = next[&start];
    while v != start {
        chain.push(v);
        v = *next.get(&v)?;
        if chain.len() > boundary.len() {
            return None;
        }
    }
    if chain.len() != boundary.len() {
        return None; // more than one loop: the region has holes
    }
    let p = |i: usize| object.vertices()[chain[i % chain.len()]];
    let n = chain.len();
    let kept: Vec<usize> = (0..n)
        .filter(|&i| {
            let (a, b, c) = (p(i + n - 1), p(i), p(i + 1));
            let (u, w) = (b - a, c - b);
            u.cross(&w).norm() > 1e-9 * u.norm() * w.norm()
        })
        .map(|i| chain[i])
        .collect();
    (kept.len() >= 3).then_some(kept)
}

/// Replaces the region's member faces by its outline, triangulated in the region's plane.
fn merge_into_outline(object: &Polyhedron, region: &mut Region, outline: Vec<usize>) {
    let (u, w) = plane_basis(&region.normal);
    let flat: Vec<[f64; 2]> = outline
        .iter()
        .map(|&i| {
            let c = object.vertices()[i].coords;
            [c.dot(&u), c.dot(&w)]
        })
        .collect();
    let Some(tris) = triangulate_2d(&flat) else {
        return; // keep the member faces
    };
    region.tris = tris.into_iter().map(|t| t.map(|k| outline[k])).collect();
    region.boundary = (0..outline.len()).map(|k| [outline[k], outline[(k + 1) % outline.len()]]).collect();
    region.polygons = vec![(region.faces[0], outline)];
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split_into_triangles(p: &Polyhedron) -> Polyhedron {
        // The model's own (ear-clipping) triangulation: valid for non-convex faces too.
        let faces: Vec<Vec<usize>> = p.triangles().iter().map(|t| t.to_vec()).collect();
        Polyhedron::new(p.vertices().to_vec(), faces).unwrap()
    }

    #[test]
    fn a_triangulated_model_merges_back_into_its_polygons() {
        for name in geometry::polyhedron::BUILTIN_NAMES {
            let poly = Polyhedron::builtin(name).unwrap();
            let tri = split_into_triangles(&poly);
            let (a, b) = (coplanar_regions(&poly), coplanar_regions(&tri));
            assert_eq!(a.list.len(), poly.faces().len(), "{name}");
            assert_eq!(b.list.len(), a.list.len(), "{name}");
            for (ra, rb) in a.list.iter().zip(&b.list) {
                assert!((ra.area - rb.area).abs() < 1e-15, "{name}");
                assert_eq!(rb.polygons.len(), 1, "{name}: merged into one outline");
                let mut va = ra.polygons[0].1.clone();
                let mut vb = rb.polygons[0].1.clone();
                va.sort_unstable();
                vb.sort_unstable();
                assert_eq!(va, vb, "{name}: the outline has the polygon's vertices");
                let tri_area: f64 = rb
                    .tris
                    .iter()
                    .map(|t| {
                        let [p, q, r] = t.map(|i| tri.vertices()[i]);
                        0.5 * (q - p).cross(&(r - p)).norm()
                    })
                    .sum();
                assert!(
                    (tri_area - ra.area).abs() < 1e-12,
                    "{name}: the outline's triangles cover the region"
                );
            }
        }
    }
}
