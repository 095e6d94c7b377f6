//! Polyhedral object models: the shape shared by grasp planning, localization and the renderer.
//!
//! A [`Polyhedron`] is a closed, consistently oriented surface made of planar polygonal faces, in the object
//! frame, metres. Each face lists vertex indices counter-clockwise seen from outside (so its Newell normal
//! points outwards). Faces may be non-convex (an L-shaped side) but must be simple polygons; edges are derived
//! from the faces.
//!
//! The JSON form is `{"vertices": [[x, y, z], ...], "faces": [[i, j, k, ...], ...]}` (indices from 0); an
//! OBJ file (`v` and `f` records, indices from 1 or negative) is read by [`Polyhedron::from_obj_str`].
//!
//! ```
//! use geometry::polyhedron::Polyhedron;
//! let cube = Polyhedron::from_json_str(
//!     r#"{"vertices": [[0,0,0],[1,0,0],[1,1,0],[0,1,0],[0,0,1],[1,0,1],[1,1,1],[0,1,1]],
//!         "faces": [[0,3,2,1],[4,5,6,7],[0,1,5,4],[1,2,6,5],[2,3,7,6],[3,0,4,7]]}"#,
//! ).unwrap();
//! assert!((cube.volume() - 1.0).abs() < 1e-12);
//! assert_eq!(cube.edges().len(), 12);
//! ```

use crate::{Point3, Vec3};
use std::collections::HashMap;

/// Reasons a polyhedron description is rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolyhedronError {
    /// The JSON text does not parse or has the wrong shape (serde's message names the key and position).
    #[error("invalid polyhedron JSON: {0}")]
    Json(String),
    /// An OBJ record cannot be read.
    #[error("OBJ line {line}: {what}")]
    Obj {
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        what: String,
    },
    /// Fewer than 4 vertices or 4 faces: no closed solid.
    #[error("a closed polyhedron needs at least 4 vertices and 4 faces, got {vertices} and {faces}")]
    TooSmall {
        /// Number of vertices given.
        vertices: usize,
        /// Number of faces given.
        faces: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {0} has a non-finite coordinate")]
    NonFiniteVertex(usize),
    /// A face has fewer than 3 vertices.
    #[error("face {face} has {len} vertices; a face needs at least 3")]
    FaceTooSmall {
        /// Face index.
        face: usize,
        /// Number of vertices listed.
        len: usize,
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {index}, but there are only {vertex_count} vertices")]
    BadIndex {
        /// Face index.
        face: usize,
        /// The offending vertex index.
        index: usize,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// A face lists the same vertex twice.
    #[error("face {face} lists vertex {vertex} twice")]
    RepeatedVertex {
        /// Face index.
        face: usize,
        /// The repeated vertex.
        vertex: usize,
    },
    /// A face has (almost) zero area.
    #[error("face {face} is degenerate (area {area:.3e} m^2)")]
    DegenerateFace {
        /// Face index.
        face: usize,
        /// Its area, square metres.
        area: f64,
    },
    /// A face's vertices do not lie on one plane.
    #[error(
        "face {face} is not planar: a vertex is {deviation:.3e} m off its plane (tolerance {tolerance:.1e} m)"
    )]
    NonPlanarFace {
        /// Face index.
        face: usize,
        /// Largest distance of a vertex from the face's plane, metres.
        deviation: f64,
        /// The tolerance used, metres.
        tolerance: f64,
    },
    /// A face's boundary crosses itself (or turns back on itself).
    #[error("face {face} is not a simple polygon (its boundary crosses itself)")]
    SelfIntersectingFace {
        /// Face index.
        face: usize,
    },
    /// An edge belongs to one face only: the surface has a hole.
    #[error("the surface is open: edge {edge:?} belongs to face {face} only")]
    OpenSurface {
        /// The edge's vertices.
        edge: [usize; 2],
        /// The one face that has it.
        face: usize,
    },
    /// Two faces run along a shared edge in the same direction: their orientations disagree.
    #[error(
        "faces {faces:?} are inconsistently oriented: both run along edge {edge:?} in the same direction"
    )]
    InconsistentOrientation {
        /// The edge, in the direction both faces use.
        edge: [usize; 2],
        /// The two faces.
        faces: [usize; 2],
    },
    /// More than two faces share an edge.
    #[error("edge {edge:?} is shared by {count} faces; at most 2 are allowed")]
    NonManifoldEdge {
        /// The edge's vertices.
        edge: [usize; 2],
        /// Number of faces that use it.
        count: usize,
    },
    /// The faces are consistently oriented but clockwise seen from outside (the enclosed volume is negative).
    #[error("the faces are clockwise seen from outside (signed volume {volume:.3e} m^3); reverse every face")]
    InwardOrientation {
        /// Signed volume, cubic metres.
        volume: f64,
    },
    /// No built-in polyhedron has this name.
    #[error("no built-in polyhedron `{name}`; known: {known}")]
    UnknownBuiltin {
        /// The requested name.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
}

/// The JSON file form of a polyhedron.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct PolyhedronFile {
    vertices: Vec<[f64; 3]>,
    faces: Vec<Vec<usize>>,
}

/// A closed polyhedral surface in the object frame (metres), with derived edges, face normals and areas.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyhedron {
    vertices: Vec<Point3>,
    faces: Vec<Vec<usize>>,
    edges: Vec<[usize; 2]>,
    normals: Vec<Vec3>,
    areas: Vec<f64>,
    triangles: Vec<[usize; 3]>,
    triangle_face: Vec<usize>,
    volume: f64,
    centre_of_mass: Point3,
}

/// Names accepted by [`Polyhedron::builtin`].
pub const BUILTIN_NAMES: [&str; 5] = ["box", "l-block", "house", "wedge", "u-block"];

/// An orthonormal basis `(u, w)` of the plane orthogonal to the unit vector `n`, with `u × w = n`.
pub fn plane_basis(n: &Vec3) -> (Vec3, Vec3) {
    let helper = if n.x.abs() < 0.6 { Vec3::x() } else { Vec3::y() };
    let u = n.cross(&helper).normalize();
    let w = n.cross(&u);
    (u, w)
}

/// Newell's normal of a polygon: twice its vector area (its direction is the polygon's normal).
fn newell(points: &[Point3]) -> Vec3 {
    let mut n = Vec3::zeros();
    for i in 0..points.len() {
        let a = points[i].coords;
        let b = points[(i + 1) % points.len()].coords;
        n += a.cross(&b);
    }
    n
}

/// Signed area of a 2-D polygon (positive when counter-clockwise).
pub fn signed_area_2d(poly: &[[f64; 2]]) -> f64 {
    let mut s = 0.0;
    for i in 0..poly.len() {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        s += a[0] * b[1] - a[1] * b[0];
    }
    0.5 * s
}

fn cross2(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Whether the closed segments `ab` and `cd` of the plane intersect.
pub fn segments_intersect_2d(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let d1 = cross2(c, d, a);
    let d2 = cross2(c, d, b);
    let d3 = cross2(a, b, c);
    let d4 = cross2(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        r[0] >= p[0].min(q[0]) && r[0] <= p[0].max(q[0]) && r[1] >= p[1].min(q[1]) && r[1] <= p[1].max(q[1])
    };
    (d1 == 0.0 && on(c, d, a))
        || (d2 == 0.0 && on(c, d, b))
        || (d3 == 0.0 && on(a, b, c))
        || (d4 == 0.0 && on(a, b, d))
}

/// Whether a point lies inside (or on the boundary of) a simple 2-D polygon (crossing-number test).
pub fn point_in_polygon_2d(p: [f64; 2], poly: &[[f64; 2]]) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Ear-clipping triangulation of a simple counter-clockwise 2-D polygon; indices into `poly`.
/// Returns `None` when no ear can be found (the polygon is not simple).
pub fn triangulate_2d(poly: &[[f64; 2]]) -> Option<Vec<[usize; 3]>> {
    let mut idx: Vec<usize> = (0..poly.len()).collect();
    let mut out = Vec::with_capacity(poly.len().saturating_sub(2));
    let scale = poly.iter().fold(0.0f64, |m, p| m.max(p[0].abs()).max(p[1].abs())).max(1e-300);
    let tiny = 1e-14 * scale * scale;
    while idx.len() > 3 {
        let n = idx.len();
        let mut clipped = false;
        for k in 0..n {
            let (ia, ib, ic) = (idx[(k + n - 1) % n], idx[k], idx[(k + 1) % n]);
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            if cross2(a, b, c) <= tiny {
                continue; // reflex or flat corner
            }
            let blocked = idx.iter().any(|&j| {
                if j == ia || j == ib || j == ic {
                    return false;
                }
                let p = poly[j];
                cross2(a, b, p) >= 0.0 && cross2(b, c, p) >= 0.0 && cross2(c, a, p) >= 0.0
            });
            if !blocked {
                out.push([ia, ib, ic]);
                idx.remove(k);
                clipped = true;
                break;
            }
        }
        if !clipped {
            // Remove a flat (collinear) corner if there is one, else give up.
            let flat = (0..n).find(|&k| {
                let (a, b, c) = (poly[idx[(k + n - 1) % n]], poly[idx[k]], poly[idx[(k + 1) % n]]);
                cross2(a, b, c).abs() <= tiny
            })?;
            idx.remove(flat);
        }
    }
    if idx.len() == 3 && cross2(poly[idx[0]], poly[idx[1]], poly[idx[2]]) > tiny {
        out.push([idx[0], idx[1], idx[2]]);
    }
    Some(out)
}

/// Checks face `fi` (at least 3 distinct valid indices, not degenerate, planar within `1e-6 size`, a simple
/// polygon) and gives its outward unit normal (Newell), its area and its triangles (indices into the face).
fn face_geometry(
    fi: usize,
    face: &[usize],
    vertices: &[Point3],
    size: f64,
) -> Result<(Vec3, f64, Vec<[usize; 3]>), PolyhedronError> {
    let plane_tol = 1e-6 * size;
    if face.len() < 3 {
        return Err(PolyhedronError::FaceTooSmall { face: fi, len: face.len() });
    }
    for (k, &i) in face.iter().enumerate() {
        if i >= vertices.len() {
            return Err(PolyhedronError::BadIndex { face: fi, index: i, vertex_count: vertices.len() });
        }
        if face[..k].contains(&i) {
            return Err(PolyhedronError::RepeatedVertex { face: fi, vertex: i });
        }
    }
    let pts: Vec<Point3> = face.iter().map(|&i| vertices[i]).collect();
    let nw = newell(&pts);
    let area = 0.5 * nw.norm();
    if area <= 1e-12 * size * size {
        return Err(PolyhedronError::DegenerateFace { face: fi, area });
    }
    let n = nw / (2.0 * area);
    let centroid = pts.iter().fold(Vec3::zeros(), |s, p| s + p.coords) / pts.len() as f64;
    let deviation = pts.iter().map(|p| (p.coords - centroid).dot(&n).abs()).fold(0.0, f64::max);
    if deviation > plane_tol {
        return Err(PolyhedronError::NonPlanarFace { face: fi, deviation, tolerance: plane_tol });
    }
    let (u, w) = plane_basis(&n);
    let poly: Vec<[f64; 2]> =
        pts.iter().map(|p| [(p.coords - centroid).dot(&u), (p.coords - centroid).dot(&w)]).collect();
    // Simple polygon: no two non-adjacent edges meet.
    let m = poly.len();
    for a in 0..m {
        for b in a + 1..m {
            if b == a + 1 || (a == 0 && b == m - 1) {
                continue;
            }
            if segments_intersect_2d(poly[a], poly[(a + 1) % m], poly[b], poly[(b + 1) % m]) {
                return Err(PolyhedronError::SelfIntersectingFace { face: fi });
            }
        }
    }
    let tris = triangulate_2d(&poly).ok_or(PolyhedronError::SelfIntersectingFace { face: fi })?;
    Ok((n, area, tris))
}

/// The undirected edges, sorted, of a closed, consistently oriented 2-manifold: every directed edge once,
/// and its reverse once.
fn manifold_edges(faces: &[Vec<usize>]) -> Result<Vec<[usize; 2]>, PolyhedronError> {
    let mut directed: HashMap<(usize, usize), usize> = HashMap::new();
    let mut undirected: HashMap<(usize, usize), usize> = HashMap::new();
    for (fi, face) in faces.iter().enumerate() {
        for k in 0..face.len() {
            let (a, b) = (face[k], face[(k + 1) % face.len()]);
            let key = (a.min(b), a.max(b));
            let count = undirected.entry(key).or_insert(0);
            *count += 1;
            if *count > 2 {
                return Err(PolyhedronError::NonManifoldEdge { edge: [key.0, key.1], count: *count });
            }
            if let Some(&other) = directed.get(&(a, b)) {
                return Err(PolyhedronError::InconsistentOrientation { edge: [a, b], faces: [other, fi] });
            }
            directed.insert((a, b), fi);
        }
    }
    let mut open: Vec<(&(usize, usize), &usize)> =
        directed.iter().filter(|((a, b), _)| !directed.contains_key(&(*b, *a))).collect();
    open.sort();
    if let Some(((a, b), f)) = open.first() {
        return Err(PolyhedronError::OpenSurface { edge: [*a, *b], face: **f });
    }
    let mut edges: Vec<[usize; 2]> = undirected.keys().map(|&(a, b)| [a, b]).collect();
    edges.sort_unstable();
    Ok(edges)
}

/// Volume and centre of mass from signed tetrahedra on the triangles (reference point `o`); a non-positive
/// volume means inward-facing faces.
fn volume_and_centre(
    vertices: &[Point3],
    triangles: &[[usize; 3]],
    o: Vec3,
) -> Result<(f64, Point3), PolyhedronError> {
    let mut volume = 0.0;
    let mut moment = Vec3::zeros();
    for t in triangles {
        let (a, b, c) = (vertices[t[0]].coords - o, vertices[t[1]].coords - o, vertices[t[2]].coords - o);
        let v = a.dot(&b.cross(&c)) / 6.0;
        volume += v;
        moment += (a + b + c) * (v / 4.0);
    }
    if volume <= 0.0 {
        return Err(PolyhedronError::InwardOrientation { volume });
    }
    Ok((volume, Point3::from(o + moment / volume)))
}

impl Polyhedron {
    /// Builds and validates a polyhedron from vertices (metres, object frame) and faces (indices,
    /// counter-clockwise seen from outside).
    pub fn new(vertices: Vec<Point3>, faces: Vec<Vec<usize>>) -> Result<Self, PolyhedronError> {
        if vertices.len() < 4 || faces.len() < 4 {
            return Err(PolyhedronError::TooSmall { vertices: vertices.len(), faces: faces.len() });
        }
        if let Some(i) = vertices.iter().position(|v| !v.coords.iter().all(|c| c.is_finite())) {
            return Err(PolyhedronError::NonFiniteVertex(i));
        }
        let (lo, hi) = vertices
            .iter()
            .fold((Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY)), |(lo, hi), v| {
                (lo.inf(&v.coords), hi.sup(&v.coords))
            });
        let size = (hi - lo).norm().max(1e-12);
        let mut normals = Vec::with_capacity(faces.len());
        let mut areas = Vec::with_capacity(faces.len());
        let mut triangles = Vec::new();
        let mut triangle_face = Vec::new();
        for (fi, face) in faces.iter().enumerate() {
            let (n, area, tris) = face_geometry(fi, face, &vertices, size)?;
            for t in tris {
                triangles.push([face[t[0]], face[t[1]], face[t[2]]]);
                triangle_face.push(fi);
            }
            normals.push(n);
            areas.push(area);
        }
        let edges = manifold_edges(&faces)?;
        let (volume, centre_of_mass) = volume_and_centre(&vertices, &triangles, (lo + hi) * 0.5)?;
        Ok(Self { vertices, faces, edges, normals, areas, triangles, triangle_face, volume, centre_of_mass })
    }

    /// Parses and validates the JSON form `{"vertices": [[x,y,z],...], "faces": [[i,j,k,...],...]}`.
    pub fn from_json_str(text: &str) -> Result<Self, PolyhedronError> {
        let file: PolyhedronFile =
            serde_json::from_str(text).map_err(|e| PolyhedronError::Json(e.to_string()))?;
        Self::new(file.vertices.iter().map(|v| Point3::new(v[0], v[1], v[2])).collect(), file.faces)
    }

    /// The JSON form (see [`Self::from_json_str`]).
    pub fn to_json_string(&self) -> String {
        let file = PolyhedronFile {
            vertices: self.vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
            faces: self.faces.clone(),
        };
        serde_json::to_string(&file).expect("a polyhedron always encodes as JSON")
    }

    /// Parses a Wavefront OBJ text: `v x y z` and `f a b c ...` records (indices from 1, negative = relative
    /// to the end, `a/t/n` forms accepted); other records (`vt`, `vn`, `o`, `g`, `s`, `usemtl`, ...) are
    /// ignored. Coordinates are taken as metres, in the object frame.
    pub fn from_obj_str(text: &str) -> Result<Self, PolyhedronError> {
        let mut vertices = Vec::new();
        let mut faces = Vec::new();
        for (ln, line) in text.lines().enumerate() {
            let line_no = ln + 1;
            let line = line.split('#').next().unwrap_or("").trim();
            let mut parts = line.split_whitespace();
            match parts.next() {
                Some("v") => {
                    let c: Result<Vec<f64>, _> = parts.take(3).map(str::parse::<f64>).collect();
                    match c {
                        Ok(c) if c.len() == 3 => vertices.push(Point3::new(c[0], c[1], c[2])),
                        _ => {
                            return Err(PolyhedronError::Obj {
                                line: line_no,
                                what: "a `v` record needs 3 numbers".into(),
                            });
                        }
                    }
                }
                Some("f") => {
                    let mut face = Vec::new();
                    for p in parts {
                        let first = p.split('/').next().unwrap_or("");
                        let i: i64 = first.parse().map_err(|_| PolyhedronError::Obj {
                            line: line_no,
                            what: format!("bad vertex index `{p}`"),
                        })?;
                        let n = vertices.len() as i64;
                        let idx = if i > 0 { i - 1 } else { n + i };
                        if i == 0 || idx < 0 || idx >= n {
                            return Err(PolyhedronError::Obj {
                                line: line_no,
                                what: format!("vertex index {i} out of range (1..={n} defined so far)"),
                            });
                        }
                        face.push(idx as usize);
                    }
                    faces.push(face);
                }
                _ => {}
            }
        }
        Self::new(vertices, faces)
    }

    /// A built-in object by name (see [`BUILTIN_NAMES`]): `box` (5 × 4 × 8 cm), `l-block` (an L profile,
    /// non-convex), `house` (a box with a gable roof), `wedge` (a triangular prism), `u-block` (a U-shaped
    /// channel, non-convex). Each stands on the plane `z = 0` with its base centred on the z axis.
    pub fn builtin(name: &str) -> Result<Self, PolyhedronError> {
        let profile: Vec<[f64; 2]> = match name {
            "box" => vec![[-0.025, 0.0], [0.025, 0.0], [0.025, 0.08], [-0.025, 0.08]],
            "l-block" => vec![
                [-0.035, 0.0],
                [0.035, 0.0],
                [0.035, 0.025],
                [-0.01, 0.025],
                [-0.01, 0.07],
                [-0.035, 0.07],
            ],
            "house" => vec![[-0.025, 0.0], [0.025, 0.0], [0.025, 0.05], [0.0, 0.075], [-0.025, 0.05]],
            "wedge" => vec![[-0.04, 0.0], [0.04, 0.0], [-0.04, 0.05]],
            "u-block" => vec![
                [-0.035, 0.0],
                [0.035, 0.0],
                [0.035, 0.05],
                [0.015, 0.05],
                [0.015, 0.02],
                [-0.015, 0.02],
                [-0.015, 0.05],
                [-0.035, 0.05],
            ],
            _ => {
                return Err(PolyhedronError::UnknownBuiltin {
                    name: name.to_string(),
                    known: BUILTIN_NAMES.join(", "),
                });
            }
        };
        Self::prism(&profile, 0.04)
    }

    /// A right prism: the counter-clockwise profile `(x, z)` (metres) extruded along y over `depth`,
    /// centred on `y = 0`.
    pub fn prism(profile: &[[f64; 2]], depth: f64) -> Result<Self, PolyhedronError> {
        let n = profile.len();
        let h = 0.5 * depth;
        let mut vertices = Vec::with_capacity(2 * n);
        for p in profile {
            vertices.push(Point3::new(p[0], -h, p[1]));
        }
        for p in profile {
            vertices.push(Point3::new(p[0], h, p[1]));
        }
        // The profile is CCW in (x, z); x × z = −y, so in profile order it faces −y (the front cap).
        let mut faces = vec![(0..n).collect::<Vec<_>>(), (n..2 * n).rev().collect()];
        for i in 0..n {
            let j = (i + 1) % n;
            faces.push(vec![i, n + i, n + j, j]);
        }
        Self::new(vertices, faces)
    }

    /// The vertices, object frame, metres.
    pub fn vertices(&self) -> &[Point3] {
        &self.vertices
    }

    /// The faces: vertex indices, counter-clockwise seen from outside.
    pub fn faces(&self) -> &[Vec<usize>] {
        &self.faces
    }

    /// The edges (vertex index pairs, smaller first, sorted), derived from the faces.
    pub fn edges(&self) -> &[[usize; 2]] {
        &self.edges
    }

    /// The outward unit normal of face `i` (object frame).
    pub fn face_normal(&self, i: usize) -> Vec3 {
        self.normals[i]
    }

    /// The area of face `i`, square metres.
    pub fn face_area(&self, i: usize) -> f64 {
        self.areas[i]
    }

    /// The offset `d` of face `i`'s plane `n · x = d` (metres, `n` its outward normal).
    pub fn face_offset(&self, i: usize) -> f64 {
        self.normals[i].dot(&self.vertices[self.faces[i][0]].coords)
    }

    /// The area centroid of face `i` (object frame, metres).
    pub fn face_centroid(&self, i: usize) -> Point3 {
        let mut s = Vec3::zeros();
        let mut a = 0.0;
        for (t, &f) in self.triangles.iter().zip(&self.triangle_face) {
            if f == i {
                let (p, q, r) =
                    (self.vertices[t[0]].coords, self.vertices[t[1]].coords, self.vertices[t[2]].coords);
                let w = 0.5 * (q - p).cross(&(r - p)).norm();
                s += (p + q + r) * (w / 3.0);
                a += w;
            }
        }
        Point3::from(s / a)
    }

    /// The vertices of face `i` in order (object frame, metres).
    pub fn face_points(&self, i: usize) -> Vec<Point3> {
        self.faces[i].iter().map(|&k| self.vertices[k]).collect()
    }

    /// A triangulation of the surface (ear clipping of each face), counter-clockwise seen from outside.
    pub fn triangles(&self) -> &[[usize; 3]] {
        &self.triangles
    }

    /// For each triangle of [`Self::triangles`], the face it comes from.
    pub fn triangle_faces(&self) -> &[usize] {
        &self.triangle_face
    }

    /// The enclosed volume, cubic metres.
    pub fn volume(&self) -> f64 {
        self.volume
    }

    /// The centre of mass of the solid of uniform density (object frame, metres).
    pub fn centre_of_mass(&self) -> Point3 {
        self.centre_of_mass
    }

    /// The largest distance from `p` to a vertex, metres.
    pub fn max_distance_from(&self, p: &Point3) -> f64 {
        self.vertices.iter().map(|v| (v - p).norm()).fold(0.0, f64::max)
    }

    /// Whether the polyhedron is convex (every vertex on the inner side of every face plane, to 1e-9 m).
    pub fn is_convex(&self) -> bool {
        (0..self.faces.len()).all(|f| {
            let (n, d) = (self.normals[f], self.face_offset(f));
            self.vertices.iter().all(|v| n.dot(&v.coords) <= d + 1e-9)
        })
    }

    /// The generalized winding number of the surface around `p`: 1 inside, 0 outside (solid angles of the
    /// triangles, van Oosterom–Strackee), ½ on a face.
    pub fn winding_number(&self, p: &Point3) -> f64 {
        let mut total = 0.0;
        for t in &self.triangles {
            let a = self.vertices[t[0]] - p;
            let b = self.vertices[t[1]] - p;
            let c = self.vertices[t[2]] - p;
            let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
            let num = a.dot(&b.cross(&c));
            let den = la * lb * lc + a.dot(&b) * lc + b.dot(&c) * la + c.dot(&a) * lb;
            total += 2.0 * num.atan2(den);
        }
        total / (4.0 * std::f64::consts::PI)
    }

    /// Whether `p` (object frame) is strictly inside the solid (winding number above ½).
    pub fn contains_point(&self, p: &Point3) -> bool {
        self.winding_number(p) > 0.5
    }

    /// The face the solid rests on when placed on a table "under its lowest face": among the faces whose
    /// plane supports the whole solid (no vertex beyond it), the one with the lowest centroid height z,
    /// ties (within 1 µm) broken by the most downward normal. `None` if no face plane supports the solid.
    pub fn lowest_face(&self) -> Option<usize> {
        resting_face((0..self.faces.len()).filter_map(|f| {
            let (n, d) = (self.normals[f], self.face_offset(f));
            let supports = !self.vertices.iter().any(|v| n.dot(&v.coords) > d + 1e-9);
            supports.then(|| (f, self.face_centroid(f).z, n.z))
        }))
    }
}

/// The rule of [`Polyhedron::lowest_face`] among the faces whose plane supports the solid, given as
/// `(face, centroid height z, normal's z)` in face order: the lowest centroid, ties (within 1 µm) broken by
/// the most downward normal, then by the first face. `None` without a supporting face.
pub fn resting_face(supporting: impl IntoIterator<Item = (usize, f64, f64)>) -> Option<usize> {
    let mut best: Option<(usize, f64, f64)> = None;
    for (f, z, nz) in supporting {
        let better = match best {
            None => true,
            Some((_, bz, bnz)) => z < bz - 1e-6 || ((z - bz).abs() <= 1e-6 && nz < bnz),
        };
        if better {
            best = Some((f, z, nz));
        }
    }
    best.map(|b| b.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    const CUBE: &str = r#"{"vertices": [[0,0,0],[1,0,0],[1,1,0],[0,1,0],[0,0,1],[1,0,1],[1,1,1],[0,1,1]],
        "faces": [[0,3,2,1],[4,5,6,7],[0,1,5,4],[1,2,6,5],[2,3,7,6],[3,0,4,7]]}"#;

    #[test]
    fn cube_properties() {
        let c = Polyhedron::from_json_str(CUBE).unwrap();
        assert_relative_eq!(c.volume(), 1.0, epsilon = 1e-12);
        assert_relative_eq!(c.centre_of_mass(), Point3::new(0.5, 0.5, 0.5), epsilon = 1e-12);
        assert_relative_eq!(c.face_normal(0), -Vec3::z(), epsilon = 1e-12);
        assert_relative_eq!(c.face_normal(3), Vec3::x(), epsilon = 1e-12);
        assert_relative_eq!(c.face_area(2), 1.0, epsilon = 1e-12);
        assert_eq!(c.edges().len(), 12);
        assert_eq!(c.triangles().len(), 12);
        assert!(c.is_convex());
        assert_eq!(c.lowest_face(), Some(0));
        assert!(c.contains_point(&Point3::new(0.3, 0.6, 0.2)));
        assert!(!c.contains_point(&Point3::new(1.3, 0.6, 0.2)));
        // Euler: V − E + F = 2.
        assert_eq!(c.vertices().len() + c.faces().len(), c.edges().len() + 2);
    }

    #[test]
    fn the_resting_face_is_the_lowest_then_the_most_downward_then_the_first() {
        assert_eq!(resting_face([]), None);
        assert_eq!(resting_face([(0, 0.2, -1.0), (1, 0.1, 0.0), (2, 0.3, -1.0)]), Some(1));
        // Heights within 1 µm tie: the more downward normal wins, whichever comes first.
        assert_eq!(resting_face([(0, 0.1 + 5e-7, -1.0), (1, 0.1, -0.5)]), Some(0));
        assert_eq!(resting_face([(0, 0.1, -0.5), (1, 0.1 + 5e-7, -1.0)]), Some(1));
        // A full tie keeps the first face.
        assert_eq!(resting_face([(3, 0.1, -1.0), (1, 0.1, -1.0)]), Some(3));
    }
    #[test]
    fn json_round_trip_and_unknown_key() {
        let c = Polyhedron::from_json_str(CUBE).unwrap();
        let back = Polyhedron::from_json_str(&c.to_json_string()).unwrap();
        assert_eq!(c, back);
        let bad = r#"{"vertices": [], "faces": [], "colour": 1}"#;
        match Polyhedron::from_json_str(bad) {
            Err(PolyhedronError::Json(m)) => assert!(m.contains("colour"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn validation_errors_are_typed() {
        let v: Vec<Point3> = Polyhedron::from_json_str(CUBE).unwrap().vertices().to_vec();
        let faces = |f: &[&[usize]]| f.iter().map(|x| x.to_vec()).collect::<Vec<_>>();
        let good: &[&[usize]] =
            &[&[0, 3, 2, 1], &[4, 5, 6, 7], &[0, 1, 5, 4], &[1, 2, 6, 5], &[2, 3, 7, 6], &[3, 0, 4, 7]];
        // Open: drop a face.
        assert!(matches!(
            Polyhedron::new(v.clone(), faces(&good[..5])),
            Err(PolyhedronError::OpenSurface { .. })
        ));
        // One face flipped.
        let mut f = faces(good);
        f[1].reverse();
        assert!(matches!(
            Polyhedron::new(v.clone(), f),
            Err(PolyhedronError::InconsistentOrientation { .. })
        ));
        // All flipped.
        let mut f = faces(good);
        f.iter_mut().for_each(|x| x.reverse());
        assert!(matches!(Polyhedron::new(v.clone(), f), Err(PolyhedronError::InwardOrientation { .. })));
        // Bad index.
        let mut f = faces(good);
        f[2][1] = 9;
        assert!(matches!(Polyhedron::new(v.clone(), f), Err(PolyhedronError::BadIndex { index: 9, .. })));
        // Non-planar: lift one vertex.
        let mut w = v.clone();
        w[6].z += 0.1;
        assert!(matches!(Polyhedron::new(w, faces(good)), Err(PolyhedronError::NonPlanarFace { .. })));
        // Repeated vertex and too-short face.
        let mut f = faces(good);
        f[0] = vec![0, 3, 3, 1];
        assert!(matches!(Polyhedron::new(v.clone(), f), Err(PolyhedronError::RepeatedVertex { .. })));
        let mut f = faces(good);
        f[0] = vec![0, 3];
        assert!(matches!(Polyhedron::new(v.clone(), f), Err(PolyhedronError::FaceTooSmall { .. })));
        let mut w = v.clone();
        w[0].x = f64::NAN;
        assert_eq!(Polyhedron::new(w, faces(good)), Err(PolyhedronError::NonFiniteVertex(0)));
        // Self-intersecting (bow-tie) face order.
        let mut f = faces(good);
        f[0] = vec![0, 2, 3, 1];
        assert!(Polyhedron::new(v.clone(), f).is_err());
        assert!(matches!(Polyhedron::builtin("sphere"), Err(PolyhedronError::UnknownBuiltin { .. })));
    }

    #[test]
    fn obj_import_matches_json() {
        let obj = "# cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nvn 0 0 1\n\
                   f 1//1 4//1 3//1 2//1\nf 5 6 7 8\nf 1 2 6 5\nf 2/1 3/1 7/1 6/1\nf 3 4 8 7\nf -5 -8 -4 -1\n";
        let a = Polyhedron::from_obj_str(obj).unwrap();
        let b = Polyhedron::from_json_str(CUBE).unwrap();
        assert_eq!(a, b);
        assert!(matches!(Polyhedron::from_obj_str("v 0 0\n"), Err(PolyhedronError::Obj { line: 1, .. })));
        assert!(matches!(
            Polyhedron::from_obj_str("v 0 0 0\nf 1 2 3\n"),
            Err(PolyhedronError::Obj { line: 2, .. })
        ));
    }

    #[test]
    fn builtins_are_valid_with_the_right_volumes() {
        // Volume = profile area × depth (shoelace area of the profile, independent of the tetrahedra sum).
        for name in BUILTIN_NAMES {
            let p = Polyhedron::builtin(name).unwrap();
            let expected = match name {
                "box" => 0.05 * 0.08,
                "l-block" => 0.07 * 0.025 + 0.025 * 0.045,
                "house" => 0.05 * 0.05 + 0.5 * 0.05 * 0.025,
                "wedge" => 0.5 * 0.08 * 0.05,
                "u-block" => 0.07 * 0.05 - 0.03 * 0.03,
                _ => unreachable!(),
            } * 0.04;
            assert_relative_eq!(p.volume(), expected, max_relative = 1e-12);
            assert_eq!(p.vertices().len() + p.faces().len(), p.edges().len() + 2, "{name}");
            let lf = p.lowest_face().unwrap();
            assert_relative_eq!(p.face_normal(lf), -Vec3::z(), epsilon = 1e-12);
            assert!(!p.is_convex() || p.contains_point(&p.centre_of_mass()), "{name}");
            assert_eq!(p.is_convex(), !matches!(name, "l-block" | "u-block"), "{name}");
        }
        // The L's centre of mass from its two rectangles.
        let l = Polyhedron::builtin("l-block").unwrap();
        let (a1, c1) = (0.07 * 0.025, [0.0, 0.0125]);
        let (a2, c2) = (0.025 * 0.045, [-0.0225, 0.025 + 0.0225]);
        let cx = (a1 * c1[0] + a2 * c2[0]) / (a1 + a2);
        let cz = (a1 * c1[1] + a2 * c2[1]) / (a1 + a2);
        assert_relative_eq!(l.centre_of_mass(), Point3::new(cx, 0.0, cz), epsilon = 1e-12);
    }

    proptest! {
        #[test]
        fn random_box_volume_and_centre(sx in 0.01..0.3f64, sy in 0.01..0.3f64, sz in 0.01..0.3f64,
                                         ox in -1.0..1.0f64, oz in -1.0..1.0f64) {
            let profile = [[ox, oz], [ox + sx, oz], [ox + sx, oz + sz], [ox, oz + sz]];
            let p = Polyhedron::prism(&profile, sy).unwrap();
            prop_assert!((p.volume() - sx * sy * sz).abs() < 1e-12 * (1.0 + sx * sy * sz));
            let c = p.centre_of_mass();
            prop_assert!((c - Point3::new(ox + sx / 2.0, 0.0, oz + sz / 2.0)).norm() < 1e-9);
            // Winding number agrees with the box test at random points.
            let q = Point3::new(ox + sx * 0.3, sy * 0.2, oz + sz * 1.2);
            prop_assert!(!p.contains_point(&q));
            let q = Point3::new(ox + sx * 0.3, sy * 0.2, oz + sz * 0.7);
            prop_assert!(p.contains_point(&q));
        }
    }
}
