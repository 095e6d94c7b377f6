//! Antipodal pairing: the pairs of contact regions a parallel jaw can squeeze, each prepared for sampling.
//!
//! Regions smaller than a pad are dropped; a bounding-volume hierarchy (parry3d-f64's `Bvh`) over the
//! regions' bounding boxes gives, for each region, the regions within the jaws' largest opening (no contact
//! pair of two regions farther apart can be in the jaw range), so the pairing is near-linear in the region
//! count; those pairs must have outward normals within the friction cone, `angle(n₁, −n₂) ≤ atan μ`, and
//! overlap by at least a pad's area once projected along the closing axis `y = (n₁ − n₂)/‖n₁ − n₂‖`.

use crate::plane::{self, P2};
use crate::region::{Region, Regions};
use crate::reject::{Reject, Rejections};
use geometry::polyhedron::{Polyhedron, plane_basis, point_in_polygon_2d};
use geometry::{Point3, Vec3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector as GVec;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};

/// The grasp-plane frame of a face pair: the closing axis `y` and the plane basis `(e1, e2)`.
pub(crate) struct PairFrame {
    /// A face of each region (the model's index).
    pub f: [usize; 2],
    /// The regions' outward normals.
    pub n: [Vec3; 2],
    /// The regions' plane offsets.
    pub d: [f64; 2],
    /// The closing axis (object frame).
    pub y: Vec3,
    /// First grasp-plane axis.
    pub e1: Vec3,
    /// Second grasp-plane axis (`e1 × e2 = y`).
    pub e2: Vec3,
}

impl PairFrame {
    /// The object-frame point of grasp-plane coordinates `q` (on the plane through the origin).
    pub fn lift(&self, q: P2) -> Vec3 {
        self.e1 * q[0] + self.e2 * q[1]
    }

    /// Parameter t along y where the line `lift(q) + t y` meets region k's plane.
    pub fn t_on(&self, k: usize, q: P2) -> f64 {
        (self.d[k] - self.n[k].dot(&self.lift(q))) / self.n[k].dot(&self.y)
    }

    /// Grasp-plane coordinates of an object-frame point.
    pub fn project(&self, p: &Point3) -> P2 {
        [p.coords.dot(&self.e1), p.coords.dot(&self.e2)]
    }
}

/// A face pair ready for sampling: both regions projected on the grasp plane and their overlap.
pub(crate) struct FacePair {
    /// The two regions (indices into [`Regions::list`]).
    pub regions: [usize; 2],
    /// The frame.
    pub frame: PairFrame,
    /// Per region: the polygons tiling it (with the face each stands for), counter-clockwise.
    pub members: [Vec<(usize, Vec<P2>)>; 2],
    /// Per region: the outer boundary segments.
    pub boundary: [Vec<(P2, P2)>; 2],
    /// The overlap as convex pieces (counter-clockwise).
    pub pieces: Vec<Vec<P2>>,
    /// The overlap's area.
    pub overlap: f64,
    /// The overlap's bounding box `(lo, hi)`.
    pub bounds: (P2, P2),
    /// The overlap's area centroid.
    pub centroid: P2,
}

impl FacePair {
    /// Whether `q` lies in the overlap.
    pub fn in_overlap(&self, q: P2) -> bool {
        self.pieces.iter().any(|p| point_in_polygon_2d(q, p))
    }
}

fn aabb(r: &Region, grow: f64) -> Aabb {
    let (lo, hi) = r.aabb;
    Aabb::new(
        GVec::new(lo.x, lo.y, lo.z) - GVec::splat(grow),
        GVec::new(hi.x, hi.y, hi.z) + GVec::splat(grow),
    )
}

/// The face pairs of `regions` that can hold a grasp of pads of area `pad_area` with jaws opening at most
/// `reach`, within the friction cone `cos_cone`; both orders of each pair when `ordered`. Rejections are
/// counted per region (too small) or per unordered pair (cone, distance) and per visited pair (overlap).
pub(crate) fn face_pairs(
    object: &Polyhedron,
    regions: &Regions,
    pad_area: f64,
    reach: f64,
    cos_cone: f64,
    ordered: bool,
    rejected: &mut Rejections,
) -> Vec<FacePair> {
    let eligible: Vec<usize> =
        (0..regions.list.len()).filter(|&r| regions.list[r].area >= pad_area).collect();
    rejected.add_many(Reject::FaceTooSmall, regions.list.len() - eligible.len());
    let boxes: Vec<Aabb> = eligible.iter().map(|&r| aabb(&regions.list[r], 0.0)).collect();
    let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &boxes);
    let mut near_unordered = 0usize;
    let mut pairs = Vec::new();
    for (i, &r1) in eligible.iter().enumerate() {
        let query = aabb(&regions.list[r1], reach);
        let mut near: Vec<usize> = bvh.intersect_aabb(&query).map(|k| k as usize).collect();
        near.sort_unstable();
        for j in near {
            let r2 = eligible[j];
            if j == i || (!ordered && j < i) || !within(&boxes[i], &boxes[j], reach) {
                continue;
            }
            near_unordered += usize::from(j > i);
            let (n1, n2) = (regions.list[r1].normal, regions.list[r2].normal);
            if n1.dot(&-n2) < cos_cone {
                if j > i {
                    rejected.add(Reject::FrictionCone);
                }
                continue;
            }
            match face_pair(object, &regions.list[r1], &regions.list[r2], pad_area) {
                Some(p) => pairs.push(FacePair { regions: [r1, r2], ..p }),
                None => rejected.add(Reject::OverlapTooSmall),
            }
        }
    }
    let all_unordered = eligible.len() * eligible.len().saturating_sub(1) / 2;
    rejected.add_many(Reject::JawRange, all_unordered - near_unordered);
    pairs
}

/// Whether two boxes are at most `reach` apart (Euclidean distance between the boxes).
fn within(a: &Aabb, b: &Aabb, reach: f64) -> bool {
    let gap = |k: usize| (a.mins[k] - b.maxs[k]).max(b.mins[k] - a.maxs[k]).max(0.0);
    let (x, y, z) = (gap(0), gap(1), gap(2));
    x * x + y * y + z * z <= reach * reach
}

/// The pair `(a, b)` projected on its grasp plane, or `None` when the overlap is smaller than `pad_area`.
fn face_pair(object: &Polyhedron, a: &Region, b: &Region, pad_area: f64) -> Option<FacePair> {
    let y = (a.normal - b.normal).normalize();
    let (e1, e2) = plane_basis(&y);
    let frame = PairFrame {
        f: [a.faces[0], b.faces[0]],
        n: [a.normal, b.normal],
        d: [a.offset, b.offset],
        y,
        e1,
        e2,
    };
    let proj = |v: usize| frame.project(&object.vertices()[v]);
    let ccw = |mut poly: Vec<P2>| {
        if plane::area(&poly) < 0.0 {
            poly.reverse();
        }
        poly
    };
    let members = [a, b].map(|r| {
        r.polygons
            .iter()
            .map(|(f, loop_)| (*f, ccw(loop_.iter().map(|&v| proj(v)).collect())))
            .collect::<Vec<_>>()
    });
    let boundary = [a, b].map(|r| r.boundary.iter().map(|e| (proj(e[0]), proj(e[1]))).collect::<Vec<_>>());
    let single_convex = |k: usize| members[k].len() == 1 && plane::is_convex(&members[k][0].1);
    let pieces: Vec<Vec<P2>> = if single_convex(0) && single_convex(1) {
        let c = plane::clip_convex(&members[0][0].1, &members[1][0].1);
        if c.len() >= 3 { vec![c] } else { vec![] }
    } else {
        let tri2d = |r: &Region| -> Vec<Vec<P2>> {
            r.tris.iter().map(|t| ccw(vec![proj(t[0]), proj(t[1]), proj(t[2])])).collect()
        };
        plane::clip_triangle_sets(&tri2d(a), &tri2d(b))
    };
    let overlap: f64 = pieces.iter().map(|p| plane::area(p)).sum();
    if overlap < pad_area {
        return None;
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let (mut gx, mut gy) = (0.0, 0.0);
    for p in &pieces {
        let (ar, g) = (plane::area(p), plane::centroid(p));
        gx += ar * g[0];
        gy += ar * g[1];
        for q in p {
            for i in 0..2 {
                lo[i] = lo[i].min(q[i]);
                hi[i] = hi[i].max(q[i]);
            }
        }
    }
    let centroid = [gx / overlap, gy / overlap];
    Some(FacePair { regions: [0, 0], frame, members, boundary, pieces, overlap, bounds: (lo, hi), centroid })
}
