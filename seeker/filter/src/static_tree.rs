//! A static bucket k-d tree over a whole set, for the batch path: built once by median
//! splits, laid out flat (nodes in depth-first order, points gathered in leaf order), and
//! queried in leaf order so that consecutive queries touch the same, already cached, nodes.

use crate::tree::{box_may_dominate, box_width, dominates_target, sum_range};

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

/// A point with its index in the input, moved as one during the build.
#[derive(Debug, Clone, Copy)]
struct Row<const K: usize> {
    p: [f64; K],
    i: u32,
}

/// The extended box of a node while it is built, for `K` known at compile time.
#[derive(Debug, Clone, Copy)]
struct ExtBox<const K: usize> {
    lo: [f64; K],
    slo: f64,
    hi: [f64; K],
    shi: f64,
}

impl<const K: usize> ExtBox<K> {
    const EMPTY: Self = Self {
        lo: [f64::INFINITY; K],
        slo: f64::INFINITY,
        hi: [f64::NEG_INFINITY; K],
        shi: f64::NEG_INFINITY,
    };

    fn grow(&mut self, p: &[f64; K]) {
        for (d, &x) in p.iter().enumerate() {
            self.lo[d] = self.lo[d].min(x);
            self.hi[d] = self.hi[d].max(x);
        }
        let (a, b) = sum_range(p);
        self.slo = self.slo.min(a);
        self.shi = self.shi.max(b);
    }

    fn union(&self, o: &Self) -> Self {
        let mut out = *self;
        for d in 0..K {
            out.lo[d] = out.lo[d].min(o.lo[d]);
            out.hi[d] = out.hi[d].max(o.hi[d]);
        }
        out.slo = out.slo.min(o.slo);
        out.shi = out.shi.max(o.shi);
        out
    }
}

#[derive(Debug)]
pub(crate) struct StaticTree {
    k: usize,
    nodes: Vec<Node>,
    /// Extended box of every node, as in the dynamic tree: ideal corner, smallest coordinate
    /// sum, nadir corner, largest sum ([`box_width`] values per node).
    bx: Vec<f64>,
    /// The points in leaf order, `k` values each.
    pts: Vec<f64>,
    /// For each point in leaf order, its index in the input.
    orig: Vec<u32>,
}

impl StaticTree {
    /// Builds the tree over `n` points given row-major in `coords` (k values each).
    pub(crate) fn build(k: usize, coords: &[f64]) -> Self {
        match k {
            2 => Self::build_rows::<2>(coords),
            3 => Self::build_rows::<3>(coords),
            4 => Self::build_rows::<4>(coords),
            5 => Self::build_rows::<5>(coords),
            6 => Self::build_rows::<6>(coords),
            7 => Self::build_rows::<7>(coords),
            8 => Self::build_rows::<8>(coords),
            _ => Self::build_indexed(k, coords),
        }
    }

    /// The build for `K` criteria known at compile time: the points themselves (with their
    /// input index) are partitioned in place, so every pass runs over contiguous memory and
    /// the result is already in leaf order.
    fn build_rows<const K: usize>(coords: &[f64]) -> Self {
        let mut rows: Vec<Row<K>> = coords
            .chunks_exact(K)
            .enumerate()
            .map(|(i, c)| {
                let mut p = [0.0; K];
                p.copy_from_slice(c);
                Row { p, i: i as u32 }
            })
            .collect();
        let n = rows.len();
        let mut t = Self {
            k: K,
            nodes: Vec::with_capacity(2 * n / BUCKET + 1),
            bx: Vec::with_capacity((2 * n / BUCKET + 1) * box_width(K)),
            pts: Vec::with_capacity(n * K),
            orig: Vec::with_capacity(n),
        };
        if n > 0 {
            let mut bl = [f64::INFINITY; K];
            let mut bh = [f64::NEG_INFINITY; K];
            for r in &rows {
                for d in 0..K {
                    bl[d] = bl[d].min(r.p[d]);
                    bh[d] = bh[d].max(r.p[d]);
                }
            }
            t.build_row_node(&mut rows, 0, bl, bh);
        }
        for r in &rows {
            t.pts.extend_from_slice(&r.p);
            t.orig.push(r.i);
        }
        t
    }

    /// Builds the node over `rows` (at `start` in leaf order) and returns its exact extended
    /// box. `bl`, `bh` bound the rows (from the ancestors' splits): they only choose the split
    /// criterion, so no pass over the points is needed above the leaves.
    fn build_row_node<const K: usize>(
        &mut self,
        rows: &mut [Row<K>],
        start: usize,
        bl: [f64; K],
        bh: [f64; K],
    ) -> ExtBox<K> {
        let me = self.nodes.len();
        self.nodes.push(Node {
            start: start as u32,
            end: (start + rows.len()) as u32,
            right: u32::MAX,
        });
        let w = box_width(K);
        self.bx.extend(std::iter::repeat_n(0.0, w));
        let b = if rows.len() <= BUCKET {
            let mut b = ExtBox::<K>::EMPTY;
            for r in rows.iter() {
                b.grow(&r.p);
            }
            b
        } else {
            let dim = (0..K)
                .max_by(|&a, &b| (bh[a] - bl[a]).total_cmp(&(bh[b] - bl[b])))
                .unwrap_or(0);
            let mid = rows.len() / 2;
            rows.select_nth_unstable_by(mid, |a, b| a.p[dim].total_cmp(&b.p[dim]));
            let split = rows[mid].p[dim];
            let (l, r) = rows.split_at_mut(mid);
            let mut lh = bh;
            lh[dim] = split;
            let mut rl = bl;
            rl[dim] = split;
            let b_l = self.build_row_node(l, start, bl, lh);
            self.nodes[me].right = self.nodes.len() as u32;
            let b_r = self.build_row_node(r, start + mid, rl, bh);
            b_l.union(&b_r)
        };
        let out = &mut self.bx[me * w..(me + 1) * w];
        out[..K].copy_from_slice(&b.lo);
        out[K] = b.slo;
        out[K + 1..2 * K + 1].copy_from_slice(&b.hi);
        out[2 * K + 1] = b.shi;
        b
    }

    /// The build for any number of criteria, through an index array.
    fn build_indexed(k: usize, coords: &[f64]) -> Self {
        let n = coords.len() / k.max(1);
        let mut idx: Vec<u32> = (0..n as u32).collect();
        let mut t = Self {
            k,
            nodes: Vec::with_capacity(2 * n / BUCKET + 1),
            bx: Vec::new(),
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
        let (mut slo, mut shi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &p in idx.iter() {
            let p = &coords[p as usize * k..(p as usize + 1) * k];
            for d in 0..k {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
            let (a, b) = sum_range(p);
            slo = slo.min(a);
            shi = shi.max(b);
        }
        self.bx.extend_from_slice(&lo);
        self.bx.push(slo);
        self.bx.extend_from_slice(&hi);
        self.bx.push(shi);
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
        let w = box_width(k);
        if !box_may_dominate(&self.bx[n * w..(n + 1) * w], t, k) {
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
