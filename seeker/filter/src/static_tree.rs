//! A static bucket k-d tree over a whole set, for the batch path: built once by median
//! splits, laid out flat (nodes in depth-first order, points gathered in leaf order), and
//! queried in leaf order so that consecutive queries touch the same, already cached, nodes.

use crate::tree::dominates_target;

/// Points per leaf, as in the dynamic tree.
const BUCKET: usize = 32;

#[derive(Debug, Clone, Copy)]
struct Node {
    /// Range of the node's points in `pts` (leaf order).
    start: u32,
    end: u32,
    /// Index of the right child; the left child is the next node. `u32::MAX` for a leaf.
    right: u32,
}

#[derive(Debug)]
pub(crate) struct StaticTree {
    k: usize,
    nodes: Vec<Node>,
    /// Ideal corner of every node, `k` values per node.
    lo: Vec<f64>,
    /// The points in leaf order, `k` values each.
    pts: Vec<f64>,
    /// For each point in leaf order, its index in the input.
    orig: Vec<u32>,
}

impl StaticTree {
    /// Builds the tree over `n` points given row-major in `coords` (k values each).
    pub(crate) fn build(k: usize, coords: &[f64]) -> Self {
        let n = coords.len() / k.max(1);
        let mut idx: Vec<u32> = (0..n as u32).collect();
        let mut t = Self {
            k,
            nodes: Vec::with_capacity(2 * n / BUCKET + 1),
            lo: Vec::new(),
            pts: Vec::with_capacity(n * k),
            orig: Vec::with_capacity(n),
        };
        if n > 0 {
            t.build_node(&mut idx, 0, coords);
        }
        for &i in &idx {
            t.pts
                .extend_from_slice(&coords[i as usize * k..(i as usize + 1) * k]);
        }
        t.orig = idx;
        t
    }

    fn build_node(&mut self, idx: &mut [u32], start: usize, coords: &[f64]) {
        let k = self.k;
        let me = self.nodes.len();
        self.nodes.push(Node {
            start: start as u32,
            end: (start + idx.len()) as u32,
            right: u32::MAX,
        });
        let mut lo = vec![f64::INFINITY; k];
        let mut hi = vec![f64::NEG_INFINITY; k];
        for &p in idx.iter() {
            let p = &coords[p as usize * k..(p as usize + 1) * k];
            for d in 0..k {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        self.lo.extend_from_slice(&lo);
        if idx.len() <= BUCKET {
            return;
        }
        let dim = (0..k)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        let mid = idx.len() / 2;
        idx.select_nth_unstable_by(mid, |&a, &b| {
            coords[a as usize * k + dim].total_cmp(&coords[b as usize * k + dim])
        });
        let (l, r) = idx.split_at_mut(mid);
        self.build_node(l, start, coords);
        self.nodes[me].right = self.nodes.len() as u32;
        self.build_node(r, start + mid, coords);
    }

    /// Number of points.
    pub(crate) fn len(&self) -> usize {
        self.orig.len()
    }

    /// The point at leaf-order position `pos` and its input index.
    pub(crate) fn point(&self, pos: usize) -> (&[f64], u32) {
        (&self.pts[pos * self.k..(pos + 1) * self.k], self.orig[pos])
    }

    /// Whether some point of the tree dominates the target `t`; the dominator is copied to
    /// `found`.
    pub(crate) fn dominated(&self, t: &[f64], found: &mut [f64]) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        match self.k {
            2 => self.find::<2>(0, t, found),
            3 => self.find::<3>(0, t, found),
            4 => self.find::<4>(0, t, found),
            5 => self.find::<5>(0, t, found),
            6 => self.find::<6>(0, t, found),
            7 => self.find::<7>(0, t, found),
            8 => self.find::<8>(0, t, found),
            _ => self.find::<0>(0, t, found),
        }
    }

    /// `K` is the number of criteria when known at compile time, or 0 (see the dynamic tree).
    fn find<const K: usize>(&self, n: usize, t: &[f64], found: &mut [f64]) -> bool {
        let k = if K == 0 { self.k } else { K };
        if self.lo[n * k..(n + 1) * k]
            .iter()
            .zip(t)
            .fold(false, |out, (l, x)| out | (l > x))
        {
            return false;
        }
        let node = self.nodes[n];
        if node.right == u32::MAX {
            let pts = &self.pts[node.start as usize * k..node.end as usize * k];
            for p in pts.chunks_exact(k) {
                if dominates_target(p, t) {
                    found.copy_from_slice(p);
                    return true;
                }
            }
            return false;
        }
        self.find::<K>(n + 1, t, found) || self.find::<K>(node.right as usize, t, found)
    }
}
