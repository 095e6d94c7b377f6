//! Small 2-D polygon routines for the grasp plane (coordinates in metres).

/// A 2-D point `[u, v]`.
pub type P2 = [f64; 2];

fn cross(o: P2, a: P2, b: P2) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Signed area (positive counter-clockwise).
pub fn area(poly: &[P2]) -> f64 {
    geometry::polyhedron::signed_area_2d(poly)
}

/// Area centroid of a counter-clockwise polygon (its vertex mean if the area vanishes).
pub fn centroid(poly: &[P2]) -> P2 {
    let a = area(poly);
    if a.abs() < 1e-300 {
        let n = poly.len().max(1) as f64;
        return [poly.iter().map(|p| p[0]).sum::<f64>() / n, poly.iter().map(|p| p[1]).sum::<f64>() / n];
    }
    let (mut cx, mut cy) = (0.0, 0.0);
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let c = p[0] * q[1] - q[0] * p[1];
        cx += (p[0] + q[0]) * c;
        cy += (p[1] + q[1]) * c;
    }
    [cx / (6.0 * a), cy / (6.0 * a)]
}

/// The intersection of a polygon with a convex counter-clockwise polygon `clip` (Sutherland–Hodgman);
/// convex when `subject` is convex.
pub(crate) fn clip_convex(subject: &[P2], clip: &[P2]) -> Vec<P2> {
    let mut out: Vec<P2> = subject.to_vec();
    for i in 0..clip.len() {
        if out.is_empty() {
            break;
        }
        let (a, b) = (clip[i], clip[(i + 1) % clip.len()]);
        let input = std::mem::take(&mut out);
        for k in 0..input.len() {
            let (p, q) = (input[k], input[(k + 1) % input.len()]);
            let (sp, sq) = (cross(a, b, p), cross(a, b, q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
    }
    out
}

/// Convex hull (counter-clockwise, no collinear points) of a point set (Andrew's monotone chain).
pub(crate) fn convex_hull(points: &[P2]) -> Vec<P2> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<P2> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &P2>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Whether the polygon is convex (counter-clockwise turns only, collinear allowed).
pub fn is_convex(poly: &[P2]) -> bool {
    let n = poly.len();
    (0..n).all(|i| cross(poly[i], poly[(i + 1) % n], poly[(i + 2) % n]) >= -1e-18)
}

fn point_segment_distance(p: P2, a: P2, b: P2) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let t =
        if len2 > 0.0 { (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (x, y) = (a[0] + t * d[0] - p[0], a[1] + t * d[1] - p[1]);
    (x * x + y * y).sqrt()
}

/// Distance between two segments of the plane (0 if they meet).
pub(crate) fn segment_distance(a: P2, b: P2, c: P2, d: P2) -> f64 {
    if geometry::polyhedron::segments_intersect_2d(a, b, c, d) {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

/// Whether the convex polygon `inner` lies inside the simple polygon `outer`, and if so the smallest distance
/// between their boundaries (how far `inner` can slide in any direction and stay inside); `None` otherwise.
pub fn containment_margin(inner: &[P2], outer: &[P2]) -> Option<f64> {
    if !inner.iter().all(|&p| geometry::polyhedron::point_in_polygon_2d(p, outer)) {
        return None;
    }
    let mut m = f64::INFINITY;
    for i in 0..inner.len() {
        let (a, b) = (inner[i], inner[(i + 1) % inner.len()]);
        for k in 0..outer.len() {
            let d = segment_distance(a, b, outer[k], outer[(k + 1) % outer.len()]);
            if d == 0.0 {
                return None;
            }
            m = m.min(d);
        }
    }
    Some(m)
}

/// Whether the convex polygon `inner` lies inside a region given as a union of simple polygons (`members`,
/// tiling it) with outer `boundary` segments, and if so the smallest distance between `inner`'s boundary and the
/// region's; `None` otherwise.
pub(crate) fn region_margin<'a>(
    inner: &[P2],
    members: impl Iterator<Item = &'a [P2]> + Clone,
    boundary: &[(P2, P2)],
) -> Option<f64> {
    if !inner.iter().all(|&p| members.clone().any(|m| geometry::polyhedron::point_in_polygon_2d(p, m))) {
        return None;
    }
    let mut m = f64::INFINITY;
    for i in 0..inner.len() {
        let (a, b) = (inner[i], inner[(i + 1) % inner.len()]);
        for &(c, d) in boundary {
            let dist = segment_distance(a, b, c, d);
            if dist == 0.0 {
                return None;
            }
            m = m.min(dist);
        }
    }
    Some(m)
}

/// The 2-D bounding box `(lo, hi)` of a point set.
pub fn bounds(points: &[P2]) -> (P2, P2) {
    points.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), q| {
        ([lo[0].min(q[0]), lo[1].min(q[1])], [hi[0].max(q[0]), hi[1].max(q[1])])
    })
}

/// The intersection of two sets of counter-clockwise triangles: the pieces of positive area of every pair,
/// in the order (first set, then second). Only pairs whose bounding boxes meet are clipped; above 1,024
/// pairs they are found through a bounding-volume hierarchy over the second set (parry3d-f64's `Bvh`), so
/// the cost follows the pieces, not the product of the sizes.
pub(crate) fn clip_triangle_sets(a: &[Vec<P2>], b: &[Vec<P2>]) -> Vec<Vec<P2>> {
    use parry3d_f64::bounding_volume::Aabb;
    use parry3d_f64::math::Vector;
    use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};
    let boxes_b: Vec<(P2, P2)> = b.iter().map(|t| bounds(t)).collect();
    let meet = |p: &(P2, P2), q: &(P2, P2)| (0..2).all(|k| p.0[k] <= q.1[k] && q.0[k] <= p.1[k]);
    let to_aabb =
        |(lo, hi): (P2, P2)| Aabb::new(Vector::new(lo[0], lo[1], 0.0), Vector::new(hi[0], hi[1], 0.0));
    let bvh = (a.len() * b.len() > 1024).then(|| {
        Bvh::from_leaves(BvhBuildStrategy::Binned, &boxes_b.iter().map(|&p| to_aabb(p)).collect::<Vec<_>>())
    });
    let mut out = Vec::new();
    let mut candidates: Vec<usize> = Vec::new();
    for ta in a {
        let box_a = bounds(ta);
        candidates.clear();
        match &bvh {
            Some(tree) => {
                candidates.extend(tree.intersect_aabb(&to_aabb(box_a)).map(|k| k as usize));
                candidates.sort_unstable();
            }
            None => candidates.extend(0..b.len()),
        }
        for &k in &candidates {
            if !meet(&box_a, &boxes_b[k]) {
                continue;
            }
            let c = clip_convex(ta, &b[k]);
            if c.len() >= 3 && area(&c) > 0.0 {
                out.push(c);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_two_squares() {
        let a = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        let b = [[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0]];
        let c = clip_convex(&a, &b);
        assert!((area(&c) - 1.0).abs() < 1e-12);
        let g = centroid(&c);
        assert!((g[0] - 1.5).abs() < 1e-12 && (g[1] - 1.5).abs() < 1e-12);
        assert!(clip_convex(&a, &[[5.0, 5.0], [6.0, 5.0], [6.0, 6.0]]).is_empty());
    }

    #[test]
    fn hull_and_margin() {
        let pts = [[0.0, 0.0], [1.0, 0.0], [0.5, 0.2], [1.0, 1.0], [0.0, 1.0], [0.5, 1.0]];
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4);
        assert!((area(&h) - 1.0).abs() < 1e-12);
        let outer = [[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [1.0, 1.0], [1.0, 4.0], [0.0, 4.0]]; // an L
        let inner = [[0.2, 0.2], [0.7, 0.2], [0.7, 0.7], [0.2, 0.7]];
        assert!((containment_margin(&inner, &outer).unwrap() - 0.2).abs() < 1e-12);
        // A square straddling the L's notch corner has its corners inside but crosses the boundary.
        let straddle = [[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5]];
        assert!(containment_margin(&straddle, &outer).is_none());
        let across = [[0.6, 0.8], [1.4, 0.8], [0.8, 1.4]];
        assert!(containment_margin(&across, &outer).is_none());
    }

    #[test]
    fn triangle_sets_clip_like_all_pairs_with_or_without_the_hierarchy() {
        // Two fine triangulations of overlapping squares: the pieces' total area is the squares' overlap,
        // both below and above the size where the bounding-volume hierarchy takes over.
        let grid = |n: usize, o: f64| -> Vec<Vec<P2>> {
            let h = 1.0 / n as f64;
            let mut t = Vec::new();
            for i in 0..n {
                for j in 0..n {
                    let (x, y) = (o + i as f64 * h, o + j as f64 * h);
                    t.push(vec![[x, y], [x + h, y], [x + h, y + h]]);
                    t.push(vec![[x, y], [x + h, y + h], [x, y + h]]);
                }
            }
            t
        };
        for n in [3, 30] {
            let pieces = clip_triangle_sets(&grid(n, 0.0), &grid(n + 1, 0.25));
            let total: f64 = pieces.iter().map(|p| area(p)).sum();
            assert!((total - 0.75 * 0.75).abs() < 1e-12, "{n}: {total}");
        }
    }
}
