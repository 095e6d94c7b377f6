//! Disjoint sets (union-find with path halving and union by size): the connected components of the
//! polyhedron's coplanar faces (planning) and of the image's segment ends and line network (vision).

/// Union-find over `0..n` with path halving and union by size.
#[derive(Clone, Debug, Default)]
pub struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    /// `n` singletons.
    pub fn new(n: usize) -> Self {
        Self { parent: (0..n as u32).collect(), size: vec![1; n] }
    }

    /// The representative of `x`'s set.
    pub fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] as usize != x {
            let g = self.parent[self.parent[x] as usize];
            self.parent[x] = g;
            x = g as usize;
        }
        x
    }

    /// Joins the sets of `a` and `b`; returns false when they were already one.
    pub fn union(&mut self, a: usize, b: usize) -> bool {
        let (mut ra, mut rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        if self.size[ra] < self.size[rb] {
            std::mem::swap(&mut ra, &mut rb);
        }
        self.parent[rb] = ra as u32;
        self.size[ra] += self.size[rb];
        true
    }

    /// The sets numbered in the order of their smallest element: each element's set number, and each set's
    /// elements in increasing order.
    pub fn sets(&mut self) -> (Vec<usize>, Vec<Vec<usize>>) {
        let n = self.parent.len();
        let mut number = vec![usize::MAX; n];
        let mut set_of = vec![0; n];
        let mut members: Vec<Vec<usize>> = Vec::new();
        for x in 0..n {
            let r = self.find(x);
            if number[r] == usize::MAX {
                number[r] = members.len();
                members.push(Vec::new());
            }
            set_of[x] = number[r];
            members[number[r]].push(x);
        }
        (set_of, members)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn union_find_joins() {
        let mut uf = UnionFind::new(5);
        assert!(uf.union(0, 1));
        assert!(uf.union(3, 4));
        assert!(!uf.union(1, 0));
        assert_eq!(uf.find(0), uf.find(1));
        assert_ne!(uf.find(0), uf.find(3));
        assert!(uf.union(1, 4));
        assert_eq!(uf.find(0), uf.find(3));
    }

    proptest! {
        /// The sets equal the connected components found by a plain flood fill over the same edges.
        #[test]
        fn sets_are_the_connected_components(
            n in 1usize..40,
            edges in prop::collection::vec((0usize..40, 0usize..40), 0..60),
        ) {
            let edges: Vec<(usize, usize)> = edges.into_iter().map(|(a, b)| (a % n, b % n)).collect();
            let mut uf = UnionFind::new(n);
            for &(a, b) in &edges {
                uf.union(a, b);
            }
            let mut label = vec![usize::MAX; n];
            for start in 0..n {
                if label[start] != usize::MAX {
                    continue;
                }
                let mut stack = vec![start];
                label[start] = start;
                while let Some(v) = stack.pop() {
                    for &(a, b) in &edges {
                        for (x, y) in [(a, b), (b, a)] {
                            if x == v && label[y] == usize::MAX {
                                label[y] = start;
                                stack.push(y);
                            }
                        }
                    }
                }
            }
            for a in 0..n {
                for b in 0..n {
                    prop_assert_eq!(uf.find(a) == uf.find(b), label[a] == label[b]);
                }
            }
            // `sets`: the same partition, numbered by smallest element, members increasing.
            let (set_of, members) = uf.sets();
            let mut seen = 0;
            for (k, m) in members.iter().enumerate() {
                prop_assert!(!m.is_empty() && m.windows(2).all(|w| w[0] < w[1]));
                prop_assert!(k == 0 || members[k - 1][0] < m[0]);
                for &x in m {
                    prop_assert_eq!(set_of[x], k);
                    prop_assert_eq!(label[x], label[m[0]]);
                }
                seen += m.len();
            }
            prop_assert_eq!(seen, n);
            for a in 0..n {
                for b in 0..n {
                    prop_assert_eq!(set_of[a] == set_of[b], label[a] == label[b]);
                }
            }
        }
    }
}
