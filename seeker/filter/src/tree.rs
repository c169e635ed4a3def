//! The dominance index: a bucket k-d tree over minimization-form points whose every node keeps
//! the bounding box (ideal and nadir corner) of the points below it, kept balanced by
//! scapegoat-style subtree rebuilds. It answers the two questions of a non-dominated archive:
//! "does any stored point dominate this one?" and "remove every stored point this one
//! dominates".
//!
//! Dominance here is the ε-generalized relation of the crate docs: `a` dominates `b` when
//! `a[i] <= b[i] - eps[i]` for every `i` and `<` for at least one, evaluated in floating point
//! exactly as written; with `eps = 0` this is Pareto dominance.

/// Points per leaf (32 measured a little faster than 8 or 16 on large fronts): large enough that leaf scans are tight loops over contiguous memory, small
/// enough that a leaf whose box passes the test costs little when no point in it does.
const BUCKET: usize = 32;
/// A subtree is rebuilt when one child holds more than this share of it.
const ALPHA: f64 = 0.75;
/// Subtrees smaller than this are never rebuilt for balance (a leaf split is enough).
const MIN_REBUILD: usize = 4 * BUCKET;

#[derive(Debug)]
enum Node {
    Inner {
        dim: usize,
        split: f64,
        left: u32,
        right: u32,
        size: usize,
    },
    Leaf {
        ids: Vec<u64>,
        coords: Vec<f64>,
    },
}

/// True when `a` dominates the already-shifted target `t = b - eps`: `a <= t` everywhere and
/// `a < t` somewhere.
#[inline(always)]
pub(crate) fn dominates_target(a: &[f64], t: &[f64]) -> bool {
    // Branch-free on purpose: leaf scans test many points that mostly fail at a random
    // criterion, and an early exit there is a mispredicted branch per point.
    let mut le = true;
    let mut lt = false;
    for (x, y) in a.iter().zip(t) {
        le &= x <= y;
        lt |= x < y;
    }
    le & lt
}

/// True when `q` dominates `b` under tolerance `eps`: `q[i] <= b[i] - eps[i]` everywhere and
/// `<` somewhere.
#[inline(always)]
pub(crate) fn dominates_eps(q: &[f64], b: &[f64], eps: &[f64]) -> bool {
    let mut le = true;
    let mut lt = false;
    for ((x, y), e) in q.iter().zip(b).zip(eps) {
        let t = y - e;
        le &= *x <= t;
        lt |= *x < t;
    }
    le & lt
}

#[derive(Debug)]
pub(crate) struct KdTree {
    k: usize,
    nodes: Vec<Node>,
    /// Per-node ideal corner (componentwise minimum), `k` values per node.
    lo: Vec<f64>,
    /// Per-node nadir corner (componentwise maximum), `k` values per node.
    hi: Vec<f64>,
    free: Vec<u32>,
    root: u32,
    len: usize,
    /// Points removed since the last full rebuild; bounds the garbage of empty leaves.
    removed_since_rebuild: usize,
    path: Vec<u32>,
    scratch_ids: Vec<u64>,
    scratch_coords: Vec<f64>,
    scratch_idx: Vec<u32>,
}

impl KdTree {
    pub(crate) fn new(k: usize) -> Self {
        let mut t = Self {
            k,
            nodes: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            free: Vec::new(),
            root: 0,
            len: 0,
            removed_since_rebuild: 0,
            path: Vec::new(),
            scratch_ids: Vec::new(),
            scratch_coords: Vec::new(),
            scratch_idx: Vec::new(),
        };
        t.root = t.alloc_leaf();
        t
    }

    pub(crate) fn len(&self) -> usize {
        self.len
    }

    fn alloc_leaf(&mut self) -> u32 {
        let leaf = Node::Leaf {
            ids: Vec::new(),
            coords: Vec::new(),
        };
        if let Some(n) = self.free.pop() {
            let i = n as usize;
            self.nodes[i] = leaf;
            self.set_empty_box(i);
            n
        } else {
            self.nodes.push(leaf);
            self.lo.extend(std::iter::repeat_n(f64::INFINITY, self.k));
            self.hi
                .extend(std::iter::repeat_n(f64::NEG_INFINITY, self.k));
            (self.nodes.len() - 1) as u32
        }
    }

    fn set_empty_box(&mut self, i: usize) {
        let k = self.k;
        self.lo[i * k..(i + 1) * k].fill(f64::INFINITY);
        self.hi[i * k..(i + 1) * k].fill(f64::NEG_INFINITY);
    }

    fn size(&self, n: u32) -> usize {
        match &self.nodes[n as usize] {
            Node::Inner { size, .. } => *size,
            Node::Leaf { ids, .. } => ids.len(),
        }
    }

    /// Calls `f(id, point)` for every stored point.
    pub(crate) fn for_each(&self, mut f: impl FnMut(u64, &[f64])) {
        for node in &self.nodes {
            if let Node::Leaf { ids, coords } = node {
                for (j, &id) in ids.iter().enumerate() {
                    f(id, &coords[j * self.k..(j + 1) * self.k]);
                }
            }
        }
    }

    /// Finds a stored point that dominates the shifted target `t` (that is `q - eps`),
    /// returning its id and a copy of it in `found`.
    pub(crate) fn find_dominator(&self, t: &[f64], found: &mut [f64]) -> Option<u64> {
        match self.k {
            2 => self.find_in::<2>(self.root, t, found),
            3 => self.find_in::<3>(self.root, t, found),
            4 => self.find_in::<4>(self.root, t, found),
            5 => self.find_in::<5>(self.root, t, found),
            6 => self.find_in::<6>(self.root, t, found),
            7 => self.find_in::<7>(self.root, t, found),
            8 => self.find_in::<8>(self.root, t, found),
            _ => self.find_in::<0>(self.root, t, found),
        }
    }

    /// Whether node `n`'s ideal corner is no worse than `t` in every criterion, the necessary
    /// condition for a point of `n` to dominate `t` (an empty node's ideal is +inf).
    #[inline(always)]
    fn may_dominate<const K: usize>(&self, n: u32, t: &[f64]) -> bool {
        let k = if K == 0 { self.k } else { K };
        let i = n as usize;
        !self.lo[i * k..(i + 1) * k]
            .iter()
            .zip(t)
            .fold(false, |out, (l, x)| out | (l > x))
    }

    /// `K` is the number of criteria when it is a compile-time constant (2 to 8, the common
    /// design spaces, for which the compiler unrolls the loops), or 0 for any other count.
    fn find_in<const K: usize>(&self, n: u32, t: &[f64], found: &mut [f64]) -> Option<u64> {
        if !self.may_dominate::<K>(n, t) {
            return None;
        }
        self.find_below::<K>(n, t, found)
    }

    /// The search below a node whose box already passed; both children's boxes are tested here
    /// before descending, so a pruned child costs no call.
    fn find_below<const K: usize>(&self, n: u32, t: &[f64], found: &mut [f64]) -> Option<u64> {
        let k = if K == 0 { self.k } else { K };
        match &self.nodes[n as usize] {
            Node::Inner { left, right, .. } => {
                let (l, r) = (*left, *right);
                let (pl, pr) = (self.may_dominate::<K>(l, t), self.may_dominate::<K>(r, t));
                // The left child holds the smaller values of the split dimension, so it is the
                // likelier home of a dominator.
                if pl && let Some(id) = self.find_below::<K>(l, t, found) {
                    return Some(id);
                }
                if pr {
                    return self.find_below::<K>(r, t, found);
                }
                None
            }
            Node::Leaf { ids, coords } => {
                for (j, p) in coords.chunks_exact(k).enumerate() {
                    if dominates_target(p, t) {
                        found.copy_from_slice(p);
                        return Some(ids[j]);
                    }
                }
                None
            }
        }
    }

    /// Removes every stored point that `q` dominates under `eps`, appending their ids to `out`.
    pub(crate) fn remove_dominated(&mut self, q: &[f64], eps: &[f64], out: &mut Vec<u64>) {
        let root = self.root;
        let removed = match self.k {
            2 => self.remove_in::<2>(root, q, eps, out),
            3 => self.remove_in::<3>(root, q, eps, out),
            4 => self.remove_in::<4>(root, q, eps, out),
            5 => self.remove_in::<5>(root, q, eps, out),
            6 => self.remove_in::<6>(root, q, eps, out),
            7 => self.remove_in::<7>(root, q, eps, out),
            8 => self.remove_in::<8>(root, q, eps, out),
            _ => self.remove_in::<0>(root, q, eps, out),
        };
        self.len -= removed;
        self.removed_since_rebuild += removed;
        // Removals leave empty leaves and loose boxes behind; a full rebuild once as many
        // points were removed as remain keeps memory and query cost proportional to the front.
        if self.removed_since_rebuild > self.len.max(4 * MIN_REBUILD) {
            self.rebuild(self.root);
            self.removed_since_rebuild = 0;
        }
    }

    /// Whether node `n` may hold a point that `q` dominates: `q` is no worse than the node's
    /// nadir corner (less the tolerance) in every criterion (an empty node's nadir is -inf).
    #[inline(always)]
    fn may_be_dominated<const K: usize>(&self, n: u32, q: &[f64], eps: &[f64]) -> bool {
        let k = if K == 0 { self.k } else { K };
        let i = n as usize;
        !self.hi[i * k..(i + 1) * k]
            .iter()
            .zip(q)
            .zip(eps)
            .fold(false, |out, ((h, x), e)| out | (*x > h - e))
    }

    /// `K` as in [`KdTree::find_in`].
    fn remove_in<const K: usize>(
        &mut self,
        n: u32,
        q: &[f64],
        eps: &[f64],
        out: &mut Vec<u64>,
    ) -> usize {
        if !self.may_be_dominated::<K>(n, q, eps) {
            return 0;
        }
        self.remove_below::<K>(n, q, eps, out)
    }

    /// The removal below a node whose box already passed, children tested before descending.
    fn remove_below<const K: usize>(
        &mut self,
        n: u32,
        q: &[f64],
        eps: &[f64],
        out: &mut Vec<u64>,
    ) -> usize {
        let k = if K == 0 { self.k } else { K };
        let i = n as usize;
        match &mut self.nodes[i] {
            Node::Inner { left, right, .. } => {
                let (l, r) = (*left, *right);
                let (pl, pr) = (
                    self.may_be_dominated::<K>(l, q, eps),
                    self.may_be_dominated::<K>(r, q, eps),
                );
                let mut removed = 0;
                if pl {
                    removed += self.remove_below::<K>(l, q, eps, out);
                }
                if pr {
                    removed += self.remove_below::<K>(r, q, eps, out);
                }
                if removed > 0 {
                    if let Node::Inner { size, .. } = &mut self.nodes[i] {
                        *size -= removed;
                    }
                    self.union_box(i, l as usize, r as usize);
                }
                removed
            }
            Node::Leaf { ids, coords } => {
                let before = ids.len();
                let mut j = 0;
                while j < ids.len() {
                    if dominates_eps(q, &coords[j * k..(j + 1) * k], eps) {
                        out.push(ids.swap_remove(j));
                        let last = ids.len();
                        if j != last {
                            coords.copy_within(last * k..(last + 1) * k, j * k);
                        }
                        coords.truncate(last * k);
                    } else {
                        j += 1;
                    }
                }
                let removed = before - ids.len();
                if removed > 0 {
                    self.leaf_box(i);
                }
                removed
            }
        }
    }

    fn union_box(&mut self, i: usize, l: usize, r: usize) {
        let k = self.k;
        for d in 0..k {
            self.lo[i * k + d] = self.lo[l * k + d].min(self.lo[r * k + d]);
            self.hi[i * k + d] = self.hi[l * k + d].max(self.hi[r * k + d]);
        }
    }

    fn leaf_box(&mut self, i: usize) {
        let k = self.k;
        self.set_empty_box(i);
        if let Node::Leaf { coords, .. } = &self.nodes[i] {
            for p in coords.chunks_exact(k) {
                for (d, &x) in p.iter().enumerate() {
                    self.lo[i * k + d] = self.lo[i * k + d].min(x);
                    self.hi[i * k + d] = self.hi[i * k + d].max(x);
                }
            }
        }
    }

    /// Stores a point (no dominance check: the archive does that first).
    pub(crate) fn insert(&mut self, id: u64, x: &[f64]) {
        let k = self.k;
        let mut path = std::mem::take(&mut self.path);
        path.clear();
        let mut n = self.root;
        loop {
            let i = n as usize;
            for (d, &v) in x.iter().enumerate() {
                let lo = &mut self.lo[i * k + d];
                *lo = lo.min(v);
                let hi = &mut self.hi[i * k + d];
                *hi = hi.max(v);
            }
            path.push(n);
            let next = match &mut self.nodes[i] {
                Node::Inner {
                    dim,
                    split,
                    left,
                    right,
                    size,
                } => {
                    *size += 1;
                    let (d, s, l, r) = (*dim, *split, *left, *right);
                    if x[d] < s {
                        l
                    } else if x[d] > s {
                        r
                    } else if self.size(l) <= self.size(r) {
                        // Ties on the split value go to the smaller side, so runs of equal
                        // values (flags, duplicates) do not pile up on one side.
                        l
                    } else {
                        r
                    }
                }
                Node::Leaf { ids, coords } => {
                    ids.push(id);
                    coords.extend_from_slice(x);
                    break;
                }
            };
            n = next;
        }
        self.len += 1;
        // Rebuild the highest subtree on the path that is out of balance; a full leaf is split.
        let mut target = None;
        for w in path.windows(2) {
            let (p, c) = (w[0], w[1]);
            let ps = self.size(p);
            if ps >= MIN_REBUILD && self.size(c) as f64 > ALPHA * ps as f64 {
                target = Some(p);
                break;
            }
        }
        if target.is_none() && self.size(n) > BUCKET {
            target = Some(n);
        }
        self.path = path;
        if let Some(t) = target {
            self.rebuild(t);
        }
    }

    /// Rebuilds the subtree rooted at `n` as a balanced tree of median splits, in place.
    fn rebuild(&mut self, n: u32) {
        let mut ids = std::mem::take(&mut self.scratch_ids);
        let mut coords = std::mem::take(&mut self.scratch_coords);
        let mut idx = std::mem::take(&mut self.scratch_idx);
        ids.clear();
        coords.clear();
        self.collect(n, &mut ids, &mut coords, true);
        idx.clear();
        idx.extend(0..ids.len() as u32);
        self.build(n, &mut idx, &ids, &coords);
        self.scratch_ids = ids;
        self.scratch_coords = coords;
        self.scratch_idx = idx;
    }

    /// Moves the points below `n` into the buffers and frees every node below `n` (but not `n`).
    fn collect(&mut self, n: u32, ids: &mut Vec<u64>, coords: &mut Vec<f64>, top: bool) {
        let i = n as usize;
        let children = match &mut self.nodes[i] {
            Node::Inner { left, right, .. } => Some((*left, *right)),
            Node::Leaf {
                ids: lids,
                coords: lc,
            } => {
                ids.append(lids);
                coords.append(lc);
                None
            }
        };
        if let Some((l, r)) = children {
            self.collect(l, ids, coords, false);
            self.collect(r, ids, coords, false);
        }
        if !top {
            self.free.push(n);
        }
    }

    fn build(&mut self, slot: u32, idx: &mut [u32], ids: &[u64], coords: &[f64]) {
        let k = self.k;
        let s = slot as usize;
        self.set_empty_box(s);
        for &p in idx.iter() {
            let p = p as usize;
            for d in 0..k {
                self.lo[s * k + d] = self.lo[s * k + d].min(coords[p * k + d]);
                self.hi[s * k + d] = self.hi[s * k + d].max(coords[p * k + d]);
            }
        }
        if idx.len() <= BUCKET {
            let mut lids = Vec::with_capacity(BUCKET + 1);
            let mut lc = Vec::with_capacity((BUCKET + 1) * k);
            for &p in idx.iter() {
                let p = p as usize;
                lids.push(ids[p]);
                lc.extend_from_slice(&coords[p * k..(p + 1) * k]);
            }
            self.nodes[s] = Node::Leaf {
                ids: lids,
                coords: lc,
            };
            return;
        }
        // Split the widest dimension at its median so both halves are equal in size whatever
        // the distribution of the values (ties included).
        let dim = (0..k)
            .max_by(|&a, &b| {
                (self.hi[s * k + a] - self.lo[s * k + a])
                    .total_cmp(&(self.hi[s * k + b] - self.lo[s * k + b]))
            })
            .unwrap_or(0);
        let mid = idx.len() / 2;
        idx.select_nth_unstable_by(mid, |&a, &b| {
            coords[a as usize * k + dim].total_cmp(&coords[b as usize * k + dim])
        });
        let split = coords[idx[mid] as usize * k + dim];
        let size = idx.len();
        let left = self.alloc_leaf();
        let right = self.alloc_leaf();
        let (li, ri) = idx.split_at_mut(mid);
        self.build(left, li, ids, coords);
        self.build(right, ri, ids, coords);
        self.nodes[s] = Node::Inner {
            dim,
            split,
            left,
            right,
            size,
        };
    }

    /// Checks the structural invariants (sizes, boxes); used by tests.
    #[cfg(test)]
    pub(crate) fn check_invariants(&self) {
        let (count, lo, hi) = self.check_node(self.root);
        assert_eq!(count, self.len);
        let _ = (lo, hi);
    }

    #[cfg(test)]
    fn check_node(&self, n: u32) -> (usize, Vec<f64>, Vec<f64>) {
        let k = self.k;
        let i = n as usize;
        let mut lo = vec![f64::INFINITY; k];
        let mut hi = vec![f64::NEG_INFINITY; k];
        let count = match &self.nodes[i] {
            Node::Inner {
                left, right, size, ..
            } => {
                let (a, alo, ahi) = self.check_node(*left);
                let (b, blo, bhi) = self.check_node(*right);
                assert_eq!(a + b, *size);
                for d in 0..k {
                    lo[d] = alo[d].min(blo[d]);
                    hi[d] = ahi[d].max(bhi[d]);
                }
                *size
            }
            Node::Leaf { ids, coords } => {
                assert_eq!(ids.len() * k, coords.len());
                for p in coords.chunks_exact(k) {
                    for d in 0..k {
                        lo[d] = lo[d].min(p[d]);
                        hi[d] = hi[d].max(p[d]);
                    }
                }
                ids.len()
            }
        };
        // Stored boxes may be looser than the points (never tighter), or the search would miss.
        for d in 0..k {
            assert!(self.lo[i * k + d] <= lo[d]);
            assert!(self.hi[i * k + d] >= hi[d]);
        }
        (count, lo, hi)
    }
}
