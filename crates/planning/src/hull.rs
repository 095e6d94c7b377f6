//! Exact convex hulls in `D` dimensions (beneath–beyond with simplicial facets), used on 6-D wrench sets.
//!
//! No crate on crates.io gave a usable N-dimensional hull here: `qhull` 0.4 generates its bindings with
//! bindgen and needs libclang at build time, `chull` works in 2-D and 3-D only. This is the textbook
//! incremental algorithm: start from a full-dimensional simplex, add the points one at a time (furthest first);
//! the facets a new point sees are removed and the horizon ridges (those of exactly one visible facet) are coned
//! to the point. Facet hyperplanes are oriented with a point strictly inside the first simplex. A point within
//! `tolerance` of every facet it would see is taken as on the hull and dropped (it cannot move a facet by more
//! than the tolerance).

/// Why a hull could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HullError {
    /// The points span an affine subspace of dimension `rank` < D (no full-dimensional hull).
    #[error("the points span only {rank} of {dim} dimensions")]
    Flat {
        /// Dimension of the points' affine span.
        rank: usize,
        /// The space's dimension D.
        dim: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("a point has a non-finite coordinate")]
    NonFinite,
}

/// One facet: `D` vertex indices (sorted) and its hyperplane `normal · x = offset`, unit `normal` pointing out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facet<const D: usize> {
    /// Indices of the facet's vertices in the input, ascending.
    pub vertices: [usize; D],
    /// Outward unit normal.
    pub normal: [f64; D],
    /// Offset: `normal · x ≤ offset` for every point of the hull.
    pub offset: f64,
}

/// The convex hull of a point set, as simplicial facets.
#[derive(Debug, Clone)]
pub struct Hull<const D: usize> {
    /// The facets (a triangulation of the hull's boundary).
    pub facets: Vec<Facet<D>>,
    /// A point strictly inside the hull.
    pub interior: [f64; D],
}

fn dot<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for i in 0..D {
        s += a[i] * b[i];
    }
    s
}

/// The unit normal of the hyperplane through `D` points, or `None` when they are affinely dependent
/// (Gauss–Jordan elimination with partial pivoting on the `D − 1` difference rows; the one column without a
/// pivot is the free variable of the null vector).
fn hyperplane<const D: usize>(pts: &[[f64; D]; D], scale: f64) -> Option<[f64; D]> {
    let mut m = [[0.0; D]; D];
    for r in 1..D {
        for c in 0..D {
            m[r - 1][c] = pts[r][c] - pts[0][c];
        }
    }
    let rows = D - 1;
    let mut pivot_col = [usize::MAX; D]; // pivot column of each reduced row
    let mut free = usize::MAX;
    let mut r = 0;
    let tiny = 1e-13 * scale;
    for c in 0..D {
        if r == rows {
            if free == usize::MAX {
                free = c;
            }
            break;
        }
        let (mut br, mut bv) = (r, m[r][c].abs());
        for rr in r + 1..rows {
            if m[rr][c].abs() > bv {
                (br, bv) = (rr, m[rr][c].abs());
            }
        }
        if bv <= tiny {
            if free != usize::MAX {
                return None; // two free columns: rank below D − 1
            }
            free = c;
            continue;
        }
        m.swap(r, br);
        let inv = 1.0 / m[r][c];
        for cc in c..D {
            m[r][cc] *= inv;
        }
        for rr in 0..rows {
            if rr != r {
                let f = m[rr][c];
                if f != 0.0 {
                    for cc in c..D {
                        m[rr][cc] -= f * m[r][cc];
                    }
                }
            }
        }
        pivot_col[r] = c;
        r += 1;
    }
    if r < rows || free == usize::MAX {
        return None;
    }
    let mut n = [0.0; D];
    n[free] = 1.0;
    for k in 0..rows {
        n[pivot_col[k]] = -m[k][free];
    }
    let len = dot(&n, &n).sqrt();
    if !(len.is_finite() && len > 0.0) {
        return None;
    }
    for v in n.iter_mut() {
        *v /= len;
    }
    Some(n)
}

fn make_facet<const D: usize>(
    points: &[[f64; D]],
    mut vertices: [usize; D],
    interior: &[f64; D],
    scale: f64,
) -> Option<Facet<D>> {
    vertices.sort_unstable();
    let pts: [[f64; D]; D] = std::array::from_fn(|i| points[vertices[i]]);
    let mut normal = hyperplane(&pts, scale)?;
    let mut offset = dot(&normal, &pts[0]);
    if dot(&normal, interior) > offset {
        for v in normal.iter_mut() {
            *v = -*v;
        }
        offset = -offset;
    }
    Some(Facet { vertices, normal, offset })
}

/// Picks `D + 1` affinely independent points greedily (each the furthest from the span of those before);
/// returns them or the rank reached.
fn initial_simplex<const D: usize>(points: &[[f64; D]], tol: f64) -> Result<Vec<usize>, usize> {
    let mut centroid = [0.0; D];
    for p in points {
        for i in 0..D {
            centroid[i] += p[i] / points.len() as f64;
        }
    }
    let far = |q: &[f64; D]| (0..D).map(|i| (q[i] - centroid[i]).powi(2)).sum::<f64>();
    let first =
        (0..points.len()).max_by(|&a, &b| far(&points[a]).total_cmp(&far(&points[b]))).ok_or(0usize)?;
    let mut chosen = vec![first];
    let mut basis: Vec<[f64; D]> = Vec::new(); // orthonormal directions of the span so far
    while chosen.len() < D + 1 {
        let o = points[first];
        let residual = |p: &[f64; D]| {
            let mut r = [0.0; D];
            for i in 0..D {
                r[i] = p[i] - o[i];
            }
            for b in &basis {
                let s = dot(&r, b);
                for i in 0..D {
                    r[i] -= s * b[i];
                }
            }
            r
        };
        let (best, dist) = (0..points.len())
            .map(|k| {
                let r = residual(&points[k]);
                (k, dot(&r, &r).sqrt())
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        if dist <= tol {
            return Err(basis.len());
        }
        let mut r = residual(&points[best]);
        // Re-orthogonalise once for accuracy.
        for b in &basis {
            let s = dot(&r, b);
            for i in 0..D {
                r[i] -= s * b[i];
            }
        }
        let len = dot(&r, &r).sqrt();
        for v in r.iter_mut() {
            *v /= len;
        }
        basis.push(r);
        chosen.push(best);
    }
    Ok(chosen)
}

impl<const D: usize> Hull<D> {
    /// The convex hull of `points`. Points within `tolerance` (in the points' units; `0` picks
    /// `1e-10 ×` the largest coordinate magnitude) outside the current hull are treated as on it.
    pub fn new(points: &[[f64; D]], tolerance: f64) -> Result<Self, HullError> {
        Self::build(points, tolerance, true)
    }

    /// [`Self::new`], optionally without the fast adjacency path (for testing the two against each other).
    fn build(points: &[[f64; D]], tolerance: f64, fast: bool) -> Result<Self, HullError> {
        if points.iter().flatten().any(|v| !v.is_finite()) {
            return Err(HullError::NonFinite);
        }
        let scale = points.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
        let tol = if tolerance > 0.0 { tolerance } else { 1e-10 * scale };
        let simplex = initial_simplex(points, tol.max(1e-9 * scale))
            .map_err(|rank| HullError::Flat { rank, dim: D })?;
        let mut interior = [0.0; D];
        for &k in &simplex {
            for i in 0..D {
                interior[i] += points[k][i] / (D + 1) as f64;
            }
        }
        let facets = simplex_facets(points, &simplex, &interior, scale)?;
        // Remaining points, furthest from the interior point first (fewer facets created and destroyed).
        let mut order: Vec<usize> = (0..points.len()).filter(|k| !simplex.contains(k)).collect();
        let d2 = |k: usize| (0..D).map(|i| (points[k][i] - interior[i]).powi(2)).sum::<f64>();
        order.sort_by(|&a, &b| d2(b).total_cmp(&d2(a)));
        if fast && let Some(facets) = build_adjacent(points, &facets, &order, tol) {
            return Ok(Self { facets, interior });
        }
        Ok(Self { facets: beneath_beyond(points, facets, &order, &interior, scale, tol), interior })
    }

    /// The signed distance from `x` to the hull's boundary, positive inside: `min over facets (offset − n·x)`.
    pub fn depth(&self, x: &[f64; D]) -> f64 {
        self.facets.iter().map(|f| f.offset - dot(&f.normal, x)).fold(f64::INFINITY, f64::min)
    }
}

/// The `D + 1` facets of the initial simplex (facet `skip` omits simplex vertex `skip`).
fn simplex_facets<const D: usize>(
    points: &[[f64; D]],
    simplex: &[usize],
    interior: &[f64; D],
    scale: f64,
) -> Result<Vec<Facet<D>>, HullError> {
    let mut facets: Vec<Facet<D>> = Vec::with_capacity(64);
    for skip in 0..=D {
        let mut v = [0usize; D];
        let mut j = 0;
        for (k, &p) in simplex.iter().enumerate() {
            if k != skip {
                v[j] = p;
                j += 1;
            }
        }
        facets.push(make_facet(points, v, interior, scale).ok_or(HullError::Flat { rank: D - 1, dim: D })?);
    }
    Ok(facets)
}

/// Plain beneath–beyond: each point in `order` removes the facets it sees and cones the horizon ridges (those
/// of exactly one visible facet) to itself, hyperplanes by Gauss–Jordan elimination.
fn beneath_beyond<const D: usize>(
    points: &[[f64; D]],
    mut facets: Vec<Facet<D>>,
    order: &[usize],
    interior: &[f64; D],
    scale: f64,
    tol: f64,
) -> Vec<Facet<D>> {
    let mut ridges: Vec<([usize; D], usize)> = Vec::new();
    let mut visible: Vec<usize> = Vec::new();
    let mut new_facets: Vec<Facet<D>> = Vec::new();
    for &p in order {
        visible.clear();
        let q = &points[p];
        for (fi, f) in facets.iter().enumerate() {
            if dot(&f.normal, q) - f.offset > tol {
                visible.push(fi);
            }
        }
        if visible.is_empty() {
            continue;
        }
        visible_ridges(&facets, &visible, &mut ridges);
        new_facets.clear();
        let mut i = 0;
        while i < ridges.len() {
            let mut j = i + 1;
            while j < ridges.len() && ridges[j].0 == ridges[i].0 {
                j += 1;
            }
            if j - i == 1 {
                let mut v = ridges[i].0;
                v[D - 1] = p;
                if let Some(f) = make_facet(points, v, interior, scale) {
                    new_facets.push(f);
                }
            }
            i = j;
        }
        // Remove visible facets (descending indices so swap_remove keeps the others valid).
        visible.sort_unstable_by(|a, b| b.cmp(a));
        for &fi in &visible {
            facets.swap_remove(fi);
        }
        facets.extend_from_slice(&new_facets);
    }
    facets
}

/// The ridges of the visible facets, sorted by key (the `D − 1` other vertices, padded with `usize::MAX` so
/// that keys stay sorted): a key that occurs once is a horizon ridge (sorting, no hashing).
fn visible_ridges<const D: usize>(
    facets: &[Facet<D>],
    visible: &[usize],
    ridges: &mut Vec<([usize; D], usize)>,
) {
    ridges.clear();
    for &fi in visible {
        let f = &facets[fi];
        for skip in 0..D {
            let mut key = [usize::MAX; D];
            let mut j = 0;
            for (k, &v) in f.vertices.iter().enumerate() {
                if k != skip {
                    key[j] = v;
                    j += 1;
                }
            }
            ridges.push((key, fi));
        }
    }
    ridges.sort_unstable_by_key(|r| r.0);
}

/// A facet with its neighbours: `neighbors[k]` is the facet across the ridge opposite `vertices[k]`.
#[derive(Clone, Copy)]
struct Node<const D: usize> {
    vertices: [usize; D],
    neighbors: [usize; D],
    normal: [f64; D],
    offset: f64,
    alive: bool,
}

/// Beneath–beyond with facet adjacency: the horizon is read off the neighbours of the visible facets and each
/// new facet's hyperplane comes from the pencil of the two facets at its horizon ridge,
/// `n ∝ −dist_G n_F + dist_F n_G` (O(D) per facet, oriented outwards by construction). Returns `None` when the
/// horizon is not a closed manifold (a tolerance-induced degeneracy) or there are more than 128 points; the
/// caller then uses the simple method.
fn build_adjacent<const D: usize>(
    points: &[[f64; D]],
    initial: &[Facet<D>],
    order: &[usize],
    tol: f64,
) -> Option<Vec<Facet<D>>> {
    if points.len() > 128 {
        return None;
    }
    let mut state = Adjacent::new(points, initial, order, tol)?;
    while let Some(start) = state.pending.pop() {
        if !state.nodes[start].alive || state.outside[start].is_empty() {
            continue;
        }
        let p = state.furthest_outside(points, start);
        state.flood_visible(start, &points[p], tol);
        if state.visible.is_empty() {
            // Cannot happen (p was outside `start`), but never loop forever.
            state.outside[start].retain(|&x| x != p);
            state.pending.push(start);
            continue;
        }
        state.cone_horizon(p)?;
        state.link_new_facets()?;
        state.retire_visible(points, p, tol);
    }
    Some(state.facets())
}

/// The state of [`build_adjacent`]: the facets with their neighbours, the conflict lists, and scratch space.
struct Adjacent<const D: usize> {
    nodes: Vec<Node<D>>,
    free: Vec<usize>,
    /// Conflict lists (Quickhull): each point outside the hull waits in the outside set of one facet it sees.
    outside: Vec<Vec<usize>>,
    is_visible: Vec<bool>,
    dist: Vec<f64>,
    visible: Vec<usize>,
    stack: Vec<usize>,
    created: Vec<usize>,
    orphans: Vec<usize>,
    /// (the D − 2 vertex set as a bit mask, facet, slot): point indices are below 128 on this path.
    keys: Vec<(u128, usize, usize)>,
    table: Vec<(u128, usize, usize)>,
    seen: Vec<u32>,
    stamp: u32,
    /// Facets that may have a non-empty outside set (stale entries are skipped when popped).
    pending: Vec<usize>,
}

impl<const D: usize> Adjacent<D> {
    /// The initial simplex with its adjacency (facet i omits simplex vertex s_i; it meets facet j across the
    /// ridge omitting s_i, s_j) and the points' conflict lists.
    fn new(points: &[[f64; D]], initial: &[Facet<D>], order: &[usize], tol: f64) -> Option<Self> {
        let mut all: Vec<usize> = initial.iter().flat_map(|f| f.vertices).collect();
        all.sort_unstable();
        all.dedup();
        let omitted = |f: &Facet<D>| {
            *all.iter().find(|v| !f.vertices.contains(v)).expect("simplex facet omits one vertex")
        };
        let mut nodes: Vec<Node<D>> = Vec::with_capacity(1024);
        for f in initial {
            let mut neighbors = [usize::MAX; D];
            for (k, v) in f.vertices.iter().enumerate() {
                neighbors[k] = initial.iter().position(|g| omitted(g) == *v)?;
            }
            nodes.push(Node {
                vertices: f.vertices,
                neighbors,
                normal: f.normal,
                offset: f.offset,
                alive: true,
            });
        }
        let mut outside: Vec<Vec<usize>> = vec![Vec::new(); nodes.len()];
        for &p in order {
            if let Some(i) =
                (0..nodes.len()).find(|&i| dot(&nodes[i].normal, &points[p]) - nodes[i].offset > tol)
            {
                outside[i].push(p);
            }
        }
        let n = nodes.len();
        let pending = (0..n).filter(|&i| !outside[i].is_empty()).collect();
        Some(Self {
            nodes,
            free: Vec::new(),
            outside,
            is_visible: vec![false; n],
            dist: vec![0.0; n],
            visible: Vec::new(),
            stack: Vec::new(),
            created: Vec::new(),
            orphans: Vec::new(),
            keys: Vec::new(),
            table: Vec::new(),
            seen: vec![0; n],
            stamp: 0,
            pending,
        })
    }

    /// The point of `start`'s outside set furthest beyond its hyperplane.
    fn furthest_outside(&self, points: &[[f64; D]], start: usize) -> usize {
        let n = &self.nodes[start];
        let beyond = |a: usize| dot(&n.normal, &points[a]) - n.offset;
        *self.outside[start].iter().max_by(|&&a, &&b| beyond(a).total_cmp(&beyond(b))).expect("non-empty")
    }

    /// The facets `q` sees: flood fill from `start` over neighbours (distances kept in `dist`).
    fn flood_visible(&mut self, start: usize, q: &[f64; D], tol: f64) {
        self.stamp += 1;
        self.visible.clear();
        self.stack.clear();
        self.stack.push(start);
        self.seen[start] = self.stamp;
        while let Some(f) = self.stack.pop() {
            let d = dot(&self.nodes[f].normal, q) - self.nodes[f].offset;
            self.dist[f] = d;
            if d > tol {
                self.visible.push(f);
                self.is_visible[f] = true;
                for k in 0..D {
                    let g = self.nodes[f].neighbors[k];
                    if self.seen[g] != self.stamp {
                        self.seen[g] = self.stamp;
                        self.stack.push(g);
                    }
                }
            }
        }
    }

    /// A new facet through `p` for every horizon ridge (a visible facet F, an invisible neighbour G), its
    /// hyperplane from the pencil of F and G; the ridges containing `p` are queued in `keys`.
    fn cone_horizon(&mut self, p: usize) -> Option<()> {
        self.created.clear();
        self.keys.clear();
        for vi in 0..self.visible.len() {
            let f = self.visible[vi];
            for k in 0..D {
                let g = self.nodes[f].neighbors[k];
                if self.is_visible[g] {
                    continue;
                }
                // Horizon ridge: F's vertices without vertices[k]; the new facet puts p in slot k.
                let (a, b) = (-self.dist[g], self.dist[f]);
                let mut normal = [0.0; D];
                for c in 0..D {
                    normal[c] = a * self.nodes[f].normal[c] + b * self.nodes[g].normal[c];
                }
                let len = dot(&normal, &normal).sqrt();
                if !(len > 0.0 && len.is_finite()) {
                    return None;
                }
                for v in normal.iter_mut() {
                    *v /= len;
                }
                let offset = (a * self.nodes[f].offset + b * self.nodes[g].offset) / len;
                let mut vertices = self.nodes[f].vertices;
                vertices[k] = p;
                let mut neighbors = [usize::MAX; D];
                neighbors[k] = g;
                let id = self.allocate(Node { vertices, neighbors, normal, offset, alive: true });
                // G now meets the new facet instead of F.
                let slot = self.nodes[g].neighbors.iter().position(|&x| x == f)?;
                self.nodes[g].neighbors[slot] = id;
                self.created.push(id);
                for j in (0..D).filter(|&j| j != k) {
                    let mut key = 0u128;
                    for (jj, &v) in vertices.iter().enumerate() {
                        if jj != j && jj != k {
                            key |= 1u128 << v;
                        }
                    }
                    self.keys.push((key, id, j));
                }
            }
        }
        Some(())
    }

    /// Stores a node in a free slot or a new one.
    fn allocate(&mut self, node: Node<D>) -> usize {
        if let Some(id) = self.free.pop() {
            self.nodes[id] = node;
            return id;
        }
        self.nodes.push(node);
        self.is_visible.push(false);
        self.dist.push(0.0);
        self.seen.push(0);
        self.outside.push(Vec::new());
        self.nodes.len() - 1
    }

    /// New facets meet each other across ridges that contain p: equal keys matched exactly in pairs, in an
    /// open-addressing table (a key is a non-empty vertex set, so 0 marks an empty slot). `None` when a ridge
    /// has one or three new facets (not a manifold horizon).
    fn link_new_facets(&mut self) -> Option<()> {
        let cap = (2 * self.keys.len()).next_power_of_two().max(16);
        self.table.clear();
        self.table.resize(cap, (0, usize::MAX, 0));
        let shift = 64 - cap.trailing_zeros();
        let mut matched = 0usize;
        for &(key, f, slot) in &self.keys {
            let h = ((key as u64) ^ ((key >> 64) as u64)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let mut at = (h >> shift) as usize;
            loop {
                let e = self.table[at];
                if e.0 == 0 {
                    self.table[at] = (key, f, slot);
                    break;
                }
                if e.0 == key {
                    if e.1 == usize::MAX {
                        return None; // a third facet on this ridge
                    }
                    self.nodes[e.1].neighbors[e.2] = f;
                    self.nodes[f].neighbors[slot] = e.1;
                    self.table[at].1 = usize::MAX;
                    matched += 1;
                    break;
                }
                at = (at + 1) & (cap - 1);
            }
        }
        (2 * matched == self.keys.len()).then_some(()) // else an unmatched ridge
    }

    /// Retires the visible facets and hands their outside points to the new facets (or drops them: inside).
    fn retire_visible(&mut self, points: &[[f64; D]], p: usize, tol: f64) {
        self.orphans.clear();
        for &f in &self.visible {
            self.nodes[f].alive = false;
            self.is_visible[f] = false;
            self.orphans.append(&mut self.outside[f]);
        }
        for &x in &self.orphans {
            if x == p {
                continue;
            }
            let nodes = &self.nodes;
            if let Some(&c) =
                self.created.iter().find(|&&c| dot(&nodes[c].normal, &points[x]) - nodes[c].offset > tol)
            {
                if self.outside[c].is_empty() {
                    self.pending.push(c);
                }
                self.outside[c].push(x);
            }
        }
        self.free.extend(self.visible.iter().copied());
    }

    /// The live facets, vertices sorted.
    fn facets(&self) -> Vec<Facet<D>> {
        self.nodes
            .iter()
            .filter(|n| n.alive)
            .map(|n| {
                let mut vertices = n.vertices;
                vertices.sort_unstable();
                Facet { vertices, normal: n.normal, offset: n.offset }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn check_supporting<const D: usize>(h: &Hull<D>, pts: &[[f64; D]]) {
        for f in &h.facets {
            for p in pts {
                assert!(dot(&f.normal, p) <= f.offset + 1e-9, "a point lies beyond a facet");
            }
            for &v in &f.vertices {
                assert!((dot(&f.normal, &pts[v]) - f.offset).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn hypercube_inradius_is_one() {
        let pts: Vec<[f64; 6]> =
            (0..64).map(|m| std::array::from_fn(|i| if m >> i & 1 == 1 { 1.0 } else { -1.0 })).collect();
        let h = Hull::new(&pts, 0.0).unwrap();
        check_supporting(&h, &pts);
        assert!((h.depth(&[0.0; 6]) - 1.0).abs() < 1e-12);
        // Every facet lies on one of the 12 cube hyperplanes.
        for f in &h.facets {
            let big = f.normal.iter().filter(|v| (v.abs() - 1.0).abs() < 1e-9).count();
            assert_eq!(big, 1);
        }
    }

    #[test]
    fn cross_polytope_inradius() {
        // conv(±a_i e_i) has facets sum_i s_i x_i / a_i = 1; inradius 1/sqrt(sum 1/a_i^2).
        let a = [1.0, 2.0, 0.5, 3.0, 1.5, 0.7];
        let mut pts = Vec::new();
        for i in 0..6 {
            for s in [-1.0, 1.0] {
                let mut p = [0.0; 6];
                p[i] = s * a[i];
                pts.push(p);
            }
        }
        let h = Hull::new(&pts, 0.0).unwrap();
        check_supporting(&h, &pts);
        assert_eq!(h.facets.len(), 64);
        let expected = 1.0 / a.iter().map(|x| 1.0 / (x * x)).sum::<f64>().sqrt();
        assert!((h.depth(&[0.0; 6]) - expected).abs() < 1e-12);
    }

    #[test]
    fn flat_sets_are_reported() {
        let pts: Vec<[f64; 6]> = (0..20).map(|k| [k as f64, (k * k) as f64, 0.0, 1.0, 0.0, 0.0]).collect();
        assert!(matches!(Hull::new(&pts, 0.0), Err(HullError::Flat { rank: 2, dim: 6 })));
    }

    #[test]
    fn random_hulls_support_every_point_and_match_sampled_support() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..5 {
            let pts: Vec<[f64; 6]> =
                (0..60).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
            let h = Hull::new(&pts, 0.0).unwrap();
            check_supporting(&h, &pts);
            // Every input point is inside or on the hull, and the hull's facets are supporting planes that
            // touch the set; a random direction's support value is never below the hull's depth at 0.
            let eps = h.depth(&[0.0; 6]);
            for _ in 0..2000 {
                let mut u: [f64; 6] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                let n = dot(&u, &u).sqrt();
                u.iter_mut().for_each(|v| *v /= n);
                let support = pts.iter().map(|p| dot(&u, p)).fold(f64::NEG_INFINITY, f64::max);
                assert!(support >= eps - 1e-12);
            }
        }
    }

    #[test]
    fn square_and_cube_in_low_dimensions() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5], [0.2, 0.9]];
        let h = Hull::<2>::new(&sq, 0.0).unwrap();
        assert_eq!(h.facets.len(), 4);
        assert!((h.depth(&[0.5, 0.5]) - 0.5).abs() < 1e-12);
        let cube: Vec<[f64; 3]> =
            (0..8).map(|m| std::array::from_fn(|i| (m >> i & 1) as f64)).chain([[0.5, 0.5, 0.5]]).collect();
        let h = Hull::<3>::new(&cube, 0.0).unwrap();
        assert_eq!(h.facets.len(), 12);
        check_supporting(&h, &cube);
    }

    #[test]
    fn fast_and_simple_paths_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for n in [20usize, 64, 100] {
            let pts: Vec<[f64; 6]> =
                (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
            let a = Hull::build(&pts, 0.0, true).unwrap();
            let b = Hull::build(&pts, 0.0, false).unwrap();
            check_supporting(&a, &pts);
            check_supporting(&b, &pts);
            // Random points are in general position: the same simplicial facets either way.
            let key = |h: &Hull<6>| {
                let mut v: Vec<[usize; 6]> = h.facets.iter().map(|f| f.vertices).collect();
                v.sort_unstable();
                v
            };
            assert_eq!(key(&a), key(&b), "n = {n}");
            assert!((a.depth(&[0.0; 6]) - b.depth(&[0.0; 6])).abs() < 1e-12);
        }
        // More than 128 points: the simple path, still exact.
        let pts: Vec<[f64; 6]> =
            (0..150).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
        let h = Hull::new(&pts, 0.0).unwrap();
        check_supporting(&h, &pts);
    }
}
