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
pub fn clip_convex(subject: &[P2], clip: &[P2]) -> Vec<P2> {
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
pub fn convex_hull(points: &[P2]) -> Vec<P2> {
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
pub fn segment_distance(a: P2, b: P2, c: P2, d: P2) -> f64 {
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
}
