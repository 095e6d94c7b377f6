//! The network graph of an image's segments and junctions, its connected components, and a scored choice of
//! the component most likely to be a polyhedral object (the paper's section 4, steps 3 and 4).
//!
//! Nodes are the junctions and the free segment ends; every segment is an edge between the nodes of its two
//! ends, split at the junctions that it passes through (the bars of T junctions). Components come from
//! union-find over the edges.
//!
//! Score of a component (higher is more object-like), with `c = E - V + 1` independent cycles and `f` the
//! fraction of its edges that have junctions at both ends:
//!
//! `score = 2 (forks + arrows) + multis + 0.5 T + 1.5 min(c, 12) + 3 f + log2(1 + length / 50 px)`
//!
//! and, when the projected model is known ([`ComponentPrior`]), minus
//! `2 |V_j - V*| / V* + 2 |E - E*| / E* + 4 min(1, |centroid - centre*| / radius*)`, where `V_j` counts the
//! junction nodes.

use crate::junctions::{Junction, JunctionKind, SegmentEnd};
use crate::segments::Segment;
use geometry::Point2;
use geometry::union_find::UnionFind;

/// What a network node stands for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NodeKind {
    /// A junction (index into the junction slice given to [`Network::build`]).
    Junction(usize),
    /// A segment end that belongs to no junction.
    Free(SegmentEnd),
}

/// A node of the network.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// Pixel position (the junction vertex, or the free end point).
    pub position: Point2,
    /// What the node stands for.
    pub kind: NodeKind,
    /// Number of incident edges.
    pub degree: usize,
    /// Index of the node's component in [`Network::components`].
    pub component: usize,
}

/// An edge of the network: a segment, or the piece of one between two nodes on it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// First node.
    pub a: usize,
    /// Second node.
    pub b: usize,
    /// The segment it comes from.
    pub segment: usize,
    /// Distance between the two nodes, pixels.
    pub length: f64,
}

/// Junction counts by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KindCounts {
    /// L junctions.
    pub l: usize,
    /// T junctions.
    pub t: usize,
    /// Forks (Y).
    pub fork: usize,
    /// Arrows.
    pub arrow: usize,
    /// Four or more rays.
    pub multi: usize,
}

impl KindCounts {
    /// All junctions.
    pub fn total(&self) -> usize {
        self.l + self.t + self.fork + self.arrow + self.multi
    }
}

/// A connected component with the figures of its score.
#[derive(Clone, Debug, PartialEq)]
pub struct Component {
    /// Its nodes (indices into [`Network::nodes`]).
    pub nodes: Vec<usize>,
    /// Its edges (indices into [`Network::edges`]).
    pub edges: Vec<usize>,
    /// Junctions by kind.
    pub kinds: KindCounts,
    /// Independent cycles, `E - V + 1`.
    pub cycles: usize,
    /// Fraction of edges with junctions at both ends.
    pub closed_fraction: f64,
    /// Sum of edge lengths, pixels.
    pub length: f64,
    /// Mean node position, pixels.
    pub centroid: Point2,
    /// Bounding box of the nodes: (u_min, v_min, u_max, v_max), pixels.
    pub bbox: [f64; 4],
    /// Object-likeness without a prior (module documentation).
    pub score: f64,
}

/// What the projected model predicts about the object's component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComponentPrior {
    /// Visible model vertices.
    pub vertices: usize,
    /// Visible model edges.
    pub edges: usize,
    /// Predicted image centre of the object, pixels.
    pub centre: Point2,
    /// Predicted image radius of the object, pixels.
    pub radius: f64,
}

/// The network graph of one image.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Network {
    /// Junction and free-end nodes.
    pub nodes: Vec<Node>,
    /// Segment edges.
    pub edges: Vec<Edge>,
    /// Connected components, ordered by decreasing score.
    pub components: Vec<Component>,
}

impl Network {
    /// Builds the graph of `segments` and their `junctions` (from [`crate::junctions::find_junctions`] on
    /// the same segments) and scores its components.
    pub fn build(segments: &[Segment], junctions: &[Junction]) -> Network {
        let (mut nodes, mut end_node) = junction_nodes(segments, junctions);
        let edges = segment_edges(segments, junctions, &mut nodes, &mut end_node);
        for e in &edges {
            nodes[e.a].degree += 1;
            nodes[e.b].degree += 1;
        }
        let components = components(&mut nodes, &edges, junctions);
        Network { nodes, edges, components }
    }

    /// The score of component `c` given what the projected model predicts (module documentation).
    pub fn score_with_prior(&self, c: usize, prior: &ComponentPrior) -> f64 {
        let comp = &self.components[c];
        let vj = comp.kinds.total() as f64;
        let v = prior.vertices.max(1) as f64;
        let e = prior.edges.max(1) as f64;
        let dist = (comp.centroid - prior.centre).norm() / prior.radius.max(1.0);
        comp.score
            - 2.0 * (vj - v).abs() / v
            - 2.0 * (comp.edges.len() as f64 - e).abs() / e
            - 4.0 * dist.min(1.0)
    }

    /// The index of the most object-like component (with the prior when given); None for an empty network.
    pub fn best_component(&self, prior: Option<&ComponentPrior>) -> Option<usize> {
        match prior {
            None => (!self.components.is_empty()).then_some(0),
            Some(p) => (0..self.components.len())
                .max_by(|&a, &b| self.score_with_prior(a, p).total_cmp(&self.score_with_prior(b, p))),
        }
    }
}

/// One node per junction (node `ji` is junction `ji`), and for each segment end (`2 s + end`) the node of the
/// junction it belongs to (`usize::MAX` when none).
fn junction_nodes(segments: &[Segment], junctions: &[Junction]) -> (Vec<Node>, Vec<usize>) {
    let mut nodes: Vec<Node> = Vec::new();
    let mut end_node = vec![usize::MAX; 2 * segments.len()];
    for (ji, j) in junctions.iter().enumerate() {
        let id = nodes.len();
        nodes.push(Node { position: j.position, kind: NodeKind::Junction(ji), degree: 0, component: 0 });
        for e in &j.ends {
            if e.segment < segments.len() {
                end_node[2 * e.segment + e.end as usize] = id;
            }
        }
    }
    (nodes, end_node)
}

/// The edges along each segment: from its first end's node through the junctions on its interior (by position
/// along it) to its second end's node; ends in no junction get a free node.
fn segment_edges(
    segments: &[Segment],
    junctions: &[Junction],
    nodes: &mut Vec<Node>,
    end_node: &mut [usize],
) -> Vec<Edge> {
    // Junctions lying on a segment's interior, by position along it.
    let mut on_segment: Vec<Vec<(f64, usize)>> = vec![Vec::new(); segments.len()];
    for (ji, j) in junctions.iter().enumerate() {
        for &s in &j.through {
            if let Some(seg) = segments.get(s) {
                let d = seg.direction();
                let t = (j.position.x - seg.p0.x) * d[0] + (j.position.y - seg.p0.y) * d[1];
                on_segment[s].push((t, ji));
            }
        }
    }
    let mut edges = Vec::new();
    for (s, seg) in segments.iter().enumerate() {
        let mut chain = Vec::with_capacity(2 + on_segment[s].len());
        for end in 0..2u8 {
            let slot = 2 * s + end as usize;
            if end_node[slot] == usize::MAX {
                end_node[slot] = nodes.len();
                let position = if end == 0 { seg.p0 } else { seg.p1 };
                let kind = NodeKind::Free(SegmentEnd { segment: s, end });
                nodes.push(Node { position, kind, degree: 0, component: 0 });
            }
        }
        chain.push(end_node[2 * s]);
        on_segment[s].sort_by(|a, b| a.0.total_cmp(&b.0));
        chain.extend(on_segment[s].iter().map(|&(_, ji)| ji));
        chain.push(end_node[2 * s + 1]);
        for w in chain.windows(2) {
            if w[0] == w[1] {
                continue;
            }
            let length = (nodes[w[0]].position - nodes[w[1]].position).norm();
            edges.push(Edge { a: w[0], b: w[1], segment: s, length });
        }
    }
    edges
}

/// The connected components with at least one edge, scored and ordered by decreasing score; sets each
/// node's component.
fn components(nodes: &mut [Node], edges: &[Edge], junctions: &[Junction]) -> Vec<Component> {
    let mut uf = UnionFind::new(nodes.len());
    for e in edges {
        uf.union(e.a, e.b);
    }
    let (set_of, members) = uf.sets();
    let mut groups: Vec<(Vec<usize>, Vec<usize>)> = members.into_iter().map(|m| (m, Vec::new())).collect();
    for (ei, e) in edges.iter().enumerate() {
        groups[set_of[e.a]].1.push(ei);
    }
    let mut components: Vec<Component> = groups
        .into_iter()
        .filter(|g| !g.1.is_empty())
        .map(|(ns, es)| summarize(nodes, edges, junctions, ns, es))
        .collect();
    components.sort_by(|a, b| b.score.total_cmp(&a.score));
    for (ci, c) in components.iter().enumerate() {
        for &n in &c.nodes {
            nodes[n].component = ci;
        }
    }
    components
}

fn summarize(
    nodes: &[Node],
    edges: &[Edge],
    junctions: &[Junction],
    ns: Vec<usize>,
    es: Vec<usize>,
) -> Component {
    let mut kinds = KindCounts::default();
    let mut bbox = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    let (mut sx, mut sy) = (0.0, 0.0);
    for &n in &ns {
        let p = nodes[n].position;
        sx += p.x;
        sy += p.y;
        bbox = [bbox[0].min(p.x), bbox[1].min(p.y), bbox[2].max(p.x), bbox[3].max(p.y)];
        if let NodeKind::Junction(j) = nodes[n].kind {
            match junctions[j].kind {
                JunctionKind::L => kinds.l += 1,
                JunctionKind::T => kinds.t += 1,
                JunctionKind::Fork => kinds.fork += 1,
                JunctionKind::Arrow => kinds.arrow += 1,
                JunctionKind::Multi => kinds.multi += 1,
            }
        }
    }
    let is_junction = |n: usize| matches!(nodes[n].kind, NodeKind::Junction(_));
    let closed = es.iter().filter(|&&e| is_junction(edges[e].a) && is_junction(edges[e].b)).count();
    let closed_fraction = closed as f64 / es.len() as f64;
    let length: f64 = es.iter().map(|&e| edges[e].length).sum();
    let cycles = (es.len() + 1).saturating_sub(ns.len());
    let score = 2.0 * (kinds.fork + kinds.arrow) as f64
        + kinds.multi as f64
        + 0.5 * kinds.t as f64
        + 1.5 * cycles.min(12) as f64
        + 3.0 * closed_fraction
        + (1.0 + length / 50.0).log2();
    let k = ns.len() as f64;
    Component {
        centroid: Point2::new(sx / k, sy / k),
        nodes: ns,
        edges: es,
        kinds,
        cycles,
        closed_fraction,
        length,
        bbox,
        score,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::junctions::{JunctionParams, find_junctions};

    use crate::segments::test_segment as seg;

    /// A segment between two points, shortened by `gap` px at both ends (as detected segments stop short of
    /// corners).
    fn gapped(a: [f64; 2], b: [f64; 2], gap: f64) -> Segment {
        let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let d = [(b[0] - a[0]) / l, (b[1] - a[1]) / l];
        seg([a[0] + gap * d[0], a[1] + gap * d[1]], [b[0] - gap * d[0], b[1] - gap * d[1]])
    }

    /// The line drawing of a box seen in general position: centre fork, three arrows, three L's.
    fn cube_drawing(o: [f64; 2]) -> Vec<Segment> {
        let p = |x: f64, y: f64| [o[0] + x, o[1] + y];
        let c = p(0.0, 0.0);
        let (a1, a2, a3) = (p(0.0, -80.0), p(75.0, 40.0), p(-70.0, 45.0));
        let (l1, l2, l3) = (p(75.0, -45.0), p(5.0, 120.0), p(-70.0, -35.0));
        let e = [(c, a1), (c, a2), (c, a3), (a1, l1), (l1, a2), (a2, l2), (l2, a3), (a3, l3), (l3, a1)];
        e.iter().map(|&(a, b)| gapped(a, b, 2.0)).collect()
    }

    #[test]
    fn cube_drawing_has_known_counts_and_wins_over_clutter() {
        let mut segs = cube_drawing([300.0, 240.0]);
        // Clutter: a rectangle (one cycle of L's) and two lone lines.
        let r = [[20.0, 20.0], [120.0, 20.0], [120.0, 80.0], [20.0, 80.0]];
        for k in 0..4 {
            segs.push(gapped(r[k], r[(k + 1) % 4], 2.0));
        }
        segs.push(seg([500.0, 400.0], [600.0, 430.0]));
        segs.push(seg([450.0, 50.0], [470.0, 150.0]));
        let js = find_junctions(&segs, &JunctionParams::default()).unwrap();
        let net = Network::build(&segs, &js);
        assert_eq!(net.components.len(), 4);
        let best = &net.components[net.best_component(None).unwrap()];
        assert_eq!(best.kinds, KindCounts { l: 3, t: 0, fork: 1, arrow: 3, multi: 0 });
        assert_eq!(best.edges.len(), 9);
        assert_eq!(best.nodes.len(), 7);
        assert_eq!(best.cycles, 3);
        assert_eq!(best.closed_fraction, 1.0);
        let rect = &net.components[1];
        assert_eq!((rect.kinds.l, rect.cycles, rect.nodes.len()), (4, 1, 4));
        // Every edge's nodes are in the component that lists it.
        for (ci, c) in net.components.iter().enumerate() {
            for &e in &c.edges {
                assert_eq!(net.nodes[net.edges[e].a].component, ci);
                assert_eq!(net.nodes[net.edges[e].b].component, ci);
            }
        }
    }

    #[test]
    fn a_prior_picks_the_predicted_object() {
        // Two identical cube drawings: the prior's centre decides.
        let mut segs = cube_drawing([150.0, 200.0]);
        segs.extend(cube_drawing([450.0, 200.0]));
        let js = find_junctions(&segs, &JunctionParams::default()).unwrap();
        let net = Network::build(&segs, &js);
        assert_eq!(net.components.len(), 2);
        for centre in [Point2::new(460.0, 190.0), Point2::new(140.0, 210.0)] {
            let prior = ComponentPrior { vertices: 7, edges: 9, centre, radius: 100.0 };
            let best = &net.components[net.best_component(Some(&prior)).unwrap()];
            assert!((best.centroid - centre).norm() < 30.0);
        }
    }

    #[test]
    fn t_bar_is_split_at_the_junction() {
        let segs = [seg([0.0, 50.0], [100.0, 50.0]), seg([50.0, 53.0], [50.0, 100.0])];
        let js = find_junctions(&segs, &JunctionParams::default()).unwrap();
        let net = Network::build(&segs, &js);
        assert_eq!(net.nodes.len(), 4); // the T and three free ends
        assert_eq!(net.edges.len(), 3);
        let t = net.nodes.iter().position(|n| matches!(n.kind, NodeKind::Junction(_))).unwrap();
        assert_eq!(net.nodes[t].degree, 3);
        assert_eq!(net.components.len(), 1);
        assert_eq!(net.components[0].kinds.t, 1);
    }

    #[test]
    fn empty_input_gives_an_empty_network() {
        let net = Network::build(&[], &[]);
        assert!(net.nodes.is_empty() && net.components.is_empty());
        assert_eq!(net.best_component(None), None);
    }
}
