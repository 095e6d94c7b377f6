//! Exact area coverage of the pixels that polygon edges cross: each visible surface gets the area of the
//! pixel it covers after occlusion, the background only the uncovered rest.
//!
//! The pixel square is kept as a partition into convex pieces, each labelled with the surface seen there.
//! A face is inserted by clipping every piece against its edge lines (Sutherland–Hodgman, one half-plane at
//! a time): the part inside the face takes the face's label where the face is nearer (inverse depths
//! compared at that part's centroid), the parts outside keep their label. For planar faces that do not
//! pass through one another inside a pixel the result is the exact visible area of each.

/// An edge line `a u + b v + c ≥ 0` inside a polygon, with `(a, b)` unit (pixels).
pub(crate) type EdgeLine = (f64, f64, f64);

/// Label of the background (nothing drawn).
pub(crate) const NONE: u32 = u32::MAX;

/// A drawn face as the edge pixels need it: its edge lines, its inverse-depth plane, its colour.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FaceRecord {
    /// Range of its edge lines in the frame's line list.
    pub lines: (u32, u32),
    /// `1/z = izu u + izv v + iz0` (pixels).
    pub iz: (f64, f64, f64),
    /// Colour per channel (only the first `CH` used).
    pub col: [f32; 3],
}

/// Most vertices a piece may have (a pixel square clipped by 12 lines); more are dropped.
const MAX_PIECE: usize = 16;

/// A convex part of a pixel square, in coordinates relative to the pixel's centre, seen as `label`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Piece {
    n: usize,
    v: [(f64, f64); MAX_PIECE],
    label: u32,
}

impl Piece {
    fn square(label: u32) -> Self {
        let mut v = [(0.0, 0.0); MAX_PIECE];
        v[..4].copy_from_slice(&[(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]);
        Self { n: 4, v, label }
    }

    /// Twice the signed area and the centroid (shoelace).
    fn area_centroid(&self) -> (f64, (f64, f64)) {
        let (mut a2, mut cx, mut cy) = (0.0, 0.0, 0.0);
        for i in 0..self.n {
            let (p, q) = (self.v[i], self.v[(i + 1) % self.n]);
            let cr = p.0 * q.1 - q.0 * p.1;
            a2 += cr;
            cx += (p.0 + q.0) * cr;
            cy += (p.1 + q.1) * cr;
        }
        if a2.abs() < 1e-300 {
            return (0.0, (0.0, 0.0));
        }
        (a2, (cx / (3.0 * a2), cy / (3.0 * a2)))
    }

    /// The part where `a x + b y + c` has the sign `side` (+1: ≥ 0, −1: ≤ 0).
    fn clip(&self, (a, b, c): EdgeLine, side: f64) -> Self {
        let mut out = Self { n: 0, v: [(0.0, 0.0); MAX_PIECE], label: self.label };
        let mut push = |p: (f64, f64)| {
            if out.n < MAX_PIECE {
                out.v[out.n] = p;
                out.n += 1;
            }
        };
        for i in 0..self.n {
            let (p, q) = (self.v[i], self.v[(i + 1) % self.n]);
            let (dp, dq) = (side * (a * p.0 + b * p.1 + c), side * (a * q.0 + b * q.1 + c));
            if dp >= 0.0 {
                push(p);
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                let t = dp / (dp - dq);
                push((p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1)));
            }
        }
        if out.n < 3 {
            out.n = 0;
        }
        out
    }

    fn contains_origin(&self) -> bool {
        (0..self.n).all(|i| {
            let (p, q) = (self.v[i], self.v[(i + 1) % self.n]);
            p.0 * q.1 - q.0 * p.1 >= 0.0
        })
    }
}

/// Pieces smaller than this (pixel², doubled) are dropped.
const SLIVER: f64 = 1e-12;

/// Inverse depth of `label` at the pixel-relative point `p` of pixel `(uc, vc)` (0 for the background).
fn inverse_depth(faces: &[FaceRecord], label: u32, uc: f64, vc: f64, p: (f64, f64)) -> f64 {
    if label == NONE {
        return 0.0;
    }
    let (izu, izv, iz0) = faces[label as usize].iz;
    izu * (uc + p.0) + izv * (vc + p.1) + iz0
}

/// Reusable state of the exact coverage of one pixel.
#[derive(Debug, Default)]
pub(crate) struct PixelCoverage {
    pieces: Vec<Piece>,
    cut: Vec<EdgeLine>,
}

impl PixelCoverage {
    /// Starts pixel `(uc, vc)` as wholly `label` (the nearest face covering all of it, or [`NONE`]).
    pub fn start(&mut self, label: u32) {
        self.pieces.clear();
        self.pieces.push(Piece::square(label));
    }

    /// Inserts face `fi`: its parts nearer than what is seen there take its label.
    pub fn insert(&mut self, faces: &[FaceRecord], lines: &[EdgeLine], fi: u32, uc: f64, vc: f64) {
        let f = &faces[fi as usize];
        self.cut.clear();
        for &(a, b, c) in &lines[f.lines.0 as usize..f.lines.1 as usize] {
            let d = a * uc + b * vc + c;
            let s = 0.5 * (a.abs() + b.abs());
            if d <= -s {
                return; // the pixel lies outside this edge
            }
            if d < s {
                self.cut.push((a, b, d));
            }
        }
        let n = self.pieces.len();
        for k in 0..n {
            let r = self.pieces[k];
            let mut inside = r;
            for &l in &self.cut {
                inside = inside.clip(l, 1.0);
            }
            let (a2, c) = inside.area_centroid();
            if a2 < SLIVER || inverse_depth(faces, fi, uc, vc, c) < inverse_depth(faces, r.label, uc, vc, c) {
                continue;
            }
            let mut rest = r;
            for &l in &self.cut {
                let out = rest.clip(l, -1.0);
                if out.area_centroid().0 >= SLIVER {
                    self.pieces.push(out);
                }
                rest = rest.clip(l, 1.0);
            }
            self.pieces[k] = Piece { label: fi, ..inside };
        }
    }

    /// The pixel's colour (area-weighted over the pieces, `bg` for the background) and the inverse depth
    /// of the surface seen at its centre.
    pub fn resolve<const CH: usize>(
        &self,
        faces: &[FaceRecord],
        bg: &[f32; 3],
        uc: f64,
        vc: f64,
    ) -> ([f32; CH], f32) {
        let mut col = [0.0f64; CH];
        let mut iz = 0.0;
        for p in &self.pieces {
            let (a2, _) = p.area_centroid();
            let c = if p.label == NONE { bg } else { &faces[p.label as usize].col };
            for (o, ci) in col.iter_mut().zip(c) {
                *o += 0.5 * a2 * f64::from(*ci);
            }
            if p.contains_origin() {
                iz = inverse_depth(faces, p.label, uc, vc, (0.0, 0.0));
            }
        }
        (col.map(|c| c as f32), iz as f32)
    }
}
