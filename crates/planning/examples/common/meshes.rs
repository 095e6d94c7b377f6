//! Large triangulated test models for the planner's scaling runs (shared by the `plan_large` example, the
//! `plan` bench and the scaling tests): a box whose every side is a fine grid of triangles, as a CAD export
//! gives it, and the same grid pushed onto a sphere (every facet its own plane).

use geometry::Point3;
use geometry::polyhedron::Polyhedron;

/// The box `[0, sx] × [−sy/2, sy/2] × [0, sz]` (metres) with each side split into an `n × n` grid of cells of
/// two triangles each: `12 n²` faces, `6 n² + 2` vertices. `spherical`: every vertex pushed radially onto the
/// sphere through the box's corners (centred on the box's centre), so that no two facets are coplanar.
pub fn grid_box(size: [f64; 3], n: usize, spherical: bool) -> Polyhedron {
    let centre = [0.5 * size[0], 0.0, 0.5 * size[2]];
    let radius = 0.5 * (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt();
    let mut index = std::collections::HashMap::new();
    let mut vertices: Vec<Point3> = Vec::new();
    let mut faces: Vec<Vec<usize>> = Vec::new();
    // Integer lattice coordinates (0..=n on each axis) keep shared vertices shared.
    let mut vertex = |l: [usize; 3]| -> usize {
        *index.entry(l).or_insert_with(|| {
            let p = [0, 1, 2]
                .map(|k| l[k] as f64 / n as f64 * size[k] - if k == 1 { 0.5 * size[1] } else { 0.0 });
            let mut q = Point3::new(p[0], p[1], p[2]);
            if spherical {
                let c = Point3::new(centre[0], centre[1], centre[2]);
                q = c + (q - c).normalize() * radius;
            }
            vertices.push(q);
            vertices.len() - 1
        })
    };
    // Each side: a fixed axis `a` at lattice 0 or n, the two others (u, v) with u × v pointing outward.
    for (a, u, v) in [(0usize, 1usize, 2usize), (1, 2, 0), (2, 0, 1)] {
        for high in [false, true] {
            for i in 0..n {
                for j in 0..n {
                    let corner = |di: usize, dj: usize| {
                        let mut l = [0; 3];
                        l[a] = if high { n } else { 0 };
                        l[u] = i + di;
                        l[v] = j + dj;
                        l
                    };
                    let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)].map(&mut vertex);
                    // Counter-clockwise seen from outside: (u, v) order on the high side, reversed on the low.
                    let (t1, t2) = if high {
                        (vec![q[0], q[1], q[2]], vec![q[0], q[2], q[3]])
                    } else {
                        (vec![q[0], q[2], q[1]], vec![q[0], q[3], q[2]])
                    };
                    faces.push(t1);
                    faces.push(t2);
                }
            }
        }
    }
    Polyhedron::new(vertices, faces).expect("the grid box is a valid closed surface")
}

/// The grid size `n` giving about `faces` faces (`12 n²`).
pub fn grid_for(faces: usize) -> usize {
    ((faces as f64 / 12.0).sqrt().round() as usize).max(1)
}
