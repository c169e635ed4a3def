//! The dominance index: a bucket k-d tree over minimization-form points whose every node keeps
//! the bounding box (ideal and nadir corner) of the points below it and the range of their
//! coordinate sums, kept balanced by
//! scapegoat-style subtree rebuilds. It answers the two questions of a non-dominated archive:
//! "does any stored point dominate this one?" and "remove every stored point this one
//! dominates".
//!
//! Dominance here is the ε-generalized relation of the crate docs: `a` dominates `b` when
//! `a[i] <= b[i] - eps[i]` for every `i` and `<` for at least one, evaluated in floating point
//! exactly as written; with `eps = 0` this is Pareto dominance.
//!
//! Every node's box is *extended* by the range of its points' coordinate sums, and the two
//! pruning tests combine the box with that range (see [`box_may_dominate`]): a node can hold a
//! dominator of `t` only if the largest sum a point of the box could have while staying below
//! `t` reaches the node's smallest sum. On fronts where the points lie near a hyperplane (a
//! simplex) this prunes every node whose box does not contain the query (up to rounding),
//! where the corner test alone keeps all the boxes that touch the query's orthant.

/// Points per leaf (32 measured a little faster than 8, 16 or 64 on large fronts, and still
/// faster than 16 with the sum bounds): large enough that leaf scans are tight loops over
/// contiguous memory, small enough that a leaf whose box passes the test costs little when no
/// point in it does.
const BUCKET: usize = 32;
/// A subtree is rebuilt when one child holds more than this share of it.
const ALPHA: f64 = 0.75;
/// Subtrees smaller than this are never rebuilt for balance (a leaf split is enough).
const MIN_REBUILD: usize = 4 * BUCKET;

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

/// `a < b ? a : b`; every value in the tree is finite or an infinite box sentinel, never NaN,
/// so the NaN handling of `f64::min` is not needed in the hot loops.
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// The sum of `f(0), .., f(k-1)`, evaluated always in the same order (even and odd positions
/// in two running sums, then added), so that it is the same function of its terms wherever it
/// is used. Rounded addition is monotone, so `x <= y` componentwise gives `sum(x) <= sum(y)`
/// in floating point too, as long as no NaN arises: that is what makes the sum bounds exact.
#[inline(always)]
fn sum_by(k: usize, f: impl Fn(usize) -> f64) -> f64 {
    let (mut even, mut odd) = (0.0, 0.0);
    let mut d = 0;
    while d + 1 < k {
        even += f(d);
        odd += f(d + 1);
        d += 2;
    }
    if d < k {
        even += f(d);
    }
    even + odd
}

/// The range `(low, high)` a point's coordinate sum contributes to its nodes' sum bounds. The
/// sum of finite values can still be NaN (`inf - inf` after an overflow); such a point gets
/// the range of all reals, so no bound ever excludes it.
#[inline(always)]
pub(crate) fn sum_range(p: &[f64]) -> (f64, f64) {
    let s = sum_by(p.len(), |d| p[d]);
    if s.is_nan() {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        (s, s)
    }
}

/// Values per node box for `k` criteria: the ideal corner, the smallest coordinate sum, the
/// nadir corner, the largest coordinate sum.
pub(crate) const fn box_width(k: usize) -> usize {
    2 * k + 2
}

/// Whether a node with extended box `b` (see [`box_width`]) may hold a point that dominates
/// the shifted target `t`.
///
/// A dominator `a` lies in the box and below `t`: `lo <= t` is needed, and `a <= min(hi, t)`
/// componentwise, so `sum(a) <= sum(min(hi, t))`, while `sum(a) >= smin` by construction. The
/// node is pruned when either fails. On a simplex `sum(min(hi, t))` falls short of the sums
/// near `sum(t)` as soon as `t` is above the box in some criterion, so only boxes that contain
/// the target pass. An empty box (`lo = +inf`) always fails.
#[inline(always)]
pub(crate) fn box_may_dominate(b: &[f64], t: &[f64], k: usize) -> bool {
    let (lo, smin, hi, t) = (&b[..k], b[k], &b[k + 1..2 * k + 1], &t[..k]);
    let above = lo.iter().zip(t).fold(false, |o, (l, x)| o | (l > x));
    let cap = sum_by(k, |d| fmin(hi[d], t[d]));
    // Written as "not pruned" so that a NaN bound (an overflowed sum) prunes nothing.
    let pruned = above | (cap < smin);
    !pruned
}

/// Whether a node with extended box `b` may hold a point that `q` dominates under `eps`.
///
/// A dominated `b` has `q <= b - eps <= b` (the tolerances are non-negative), so `q` must be
/// no worse than the nadir corner less the tolerance, and `sum(b) >= sum(max(lo, q))` must be
/// reachable: at most `smax`. An empty box (`hi = -inf`) always fails.
#[inline(always)]
fn box_may_be_dominated(b: &[f64], q: &[f64], eps: &[f64], k: usize) -> bool {
    let (lo, hi, smax) = (&b[..k], &b[k + 1..2 * k + 1], b[2 * k + 1]);
    let (q, eps) = (&q[..k], &eps[..k]);
    let below = hi
        .iter()
        .zip(q)
        .zip(eps)
        .fold(false, |o, ((h, x), e)| o | (*x > h - e));
    let floor = sum_by(k, |d| fmax(lo[d], q[d]));
    let pruned = below | (floor > smax);
    !pruned
}

/// Marks a `link` as a leaf; the low bits are then its slot in the leaf pool.
const LEAF: u32 = 1 << 31;
/// Slots per leaf in the pool: a leaf holds at most `BUCKET + 1` points, for the moment
/// between the insertion that overfills it and its split.
const CAP: usize = BUCKET + 1;
/// Criteria counts up to which a point is copied to the stack rather than the heap.
const MAX_STACK_K: usize = 16;

/// The tree, as parallel arrays indexed by node so that the search touches only what it
/// needs: the extended box it tests and a 4-byte link. Children are allocated in pairs, so an
/// inner node stores only its left child (the right one is next to it) and the two children's
/// boxes lie side by side in memory. Node 0 is the root.
#[derive(Debug)]
pub(crate) struct KdTree {
    k: usize,
    /// Per-node extended box, [`box_width`]`(k)` values per node: ideal corner (componentwise
    /// minimum), smallest coordinate sum, nadir corner (componentwise maximum), largest sum.
    /// Both searches read all of it, so it is one contiguous run per node.
    bx: Vec<f64>,
    /// Per node `[link, size]`: the link is the index of the left child of an inner node, or
    /// `LEAF | slot` for a leaf; the size is the number of points below (for a leaf, in it).
    meta: Vec<[u32; 2]>,
    /// Split criterion and value of inner nodes, used only to route insertions.
    split_dim: Vec<u32>,
    split_val: Vec<f64>,
    /// Leaf storage in one pool of `CAP`-point slots, so a leaf scan reads the points
    /// directly: slot `s` holds ids `pool_ids[s * CAP..]` and points `pool_pts[s * CAP * k..]`.
    pool_ids: Vec<u64>,
    pool_pts: Vec<f64>,
    free_pairs: Vec<u32>,
    free_leaves: Vec<u32>,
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
            bx: Vec::new(),
            meta: Vec::new(),
            split_dim: Vec::new(),
            split_val: Vec::new(),
            pool_ids: Vec::new(),
            pool_pts: Vec::new(),
            free_pairs: Vec::new(),
            free_leaves: Vec::new(),
            len: 0,
            removed_since_rebuild: 0,
            path: Vec::new(),
            scratch_ids: Vec::new(),
            scratch_coords: Vec::new(),
            scratch_idx: Vec::new(),
        };
        t.push_node();
        let leaf = t.alloc_leaf();
        t.meta[0] = [LEAF | leaf, 0];
        t
    }

    pub(crate) fn len(&self) -> usize {
        self.len
    }

    fn push_node(&mut self) -> u32 {
        self.bx.extend(std::iter::repeat_n(0.0, box_width(self.k)));
        self.set_empty_box(self.meta.len());
        self.meta.push([0, 0]);
        self.split_dim.push(0);
        self.split_val.push(0.0);
        (self.meta.len() - 1) as u32
    }

    /// Two sibling nodes at consecutive indices; returns the left one.
    fn alloc_pair(&mut self) -> u32 {
        if let Some(l) = self.free_pairs.pop() {
            l
        } else {
            let l = self.push_node();
            self.push_node();
            l
        }
    }

    fn alloc_leaf(&mut self) -> u32 {
        if let Some(i) = self.free_leaves.pop() {
            i
        } else {
            let slot = self.pool_ids.len() / CAP;
            self.pool_ids.resize((slot + 1) * CAP, 0);
            self.pool_pts.resize((slot + 1) * CAP * self.k, 0.0);
            slot as u32
        }
    }

    /// The extended box of node `i`.
    #[cfg(test)]
    fn node_box(&self, i: usize) -> &[f64] {
        let w = box_width(self.k);
        &self.bx[i * w..(i + 1) * w]
    }

    fn set_empty_box(&mut self, i: usize) {
        let (k, w) = (self.k, box_width(self.k));
        self.bx[i * w..i * w + k + 1].fill(f64::INFINITY);
        self.bx[i * w + k + 1..(i + 1) * w].fill(f64::NEG_INFINITY);
    }

    /// Widens the box of node `i` to cover point `p`; `K` as in [`KdTree::find_in`].
    #[inline(always)]
    fn grow_box<const K: usize>(&mut self, i: usize, p: &[f64]) {
        let k = if K == 0 { self.k } else { K };
        let w = box_width(k);
        let p = &p[..k];
        let (slo, shi) = sum_range(p);
        let b = &mut self.bx[i * w..(i + 1) * w];
        for (d, &x) in p.iter().enumerate() {
            b[d] = fmin(b[d], x);
            b[k + 1 + d] = fmax(b[k + 1 + d], x);
        }
        b[k] = fmin(b[k], slo);
        b[2 * k + 1] = fmax(b[2 * k + 1], shi);
    }

    fn size(&self, n: u32) -> usize {
        self.meta[n as usize][1] as usize
    }

    /// The ids and points of leaf slot `slot` holding `m` points.
    fn leaf(&self, slot: u32, m: usize) -> (&[u64], &[f64]) {
        let s = slot as usize;
        (
            &self.pool_ids[s * CAP..s * CAP + m],
            &self.pool_pts[s * CAP * self.k..(s * CAP + m) * self.k],
        )
    }

    /// Calls `f(id, point)` for every stored point.
    pub(crate) fn for_each(&self, mut f: impl FnMut(u64, &[f64])) {
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let [link, m] = self.meta[n as usize];
            if link & LEAF != 0 {
                let (ids, pts) = self.leaf(link & !LEAF, m as usize);
                for (&id, p) in ids.iter().zip(pts.chunks_exact(self.k)) {
                    f(id, p);
                }
            } else {
                stack.push(link + 1);
                stack.push(link);
            }
        }
    }

    /// Finds a stored point that dominates the shifted target `t` (that is `q - eps`),
    /// returning its id and a copy of it in `found`.
    pub(crate) fn find_dominator(&self, t: &[f64], found: &mut [f64]) -> Option<u64> {
        match self.k {
            2 => self.find_in::<2>(0, t, found),
            3 => self.find_in::<3>(0, t, found),
            4 => self.find_in::<4>(0, t, found),
            5 => self.find_in::<5>(0, t, found),
            6 => self.find_in::<6>(0, t, found),
            7 => self.find_in::<7>(0, t, found),
            8 => self.find_in::<8>(0, t, found),
            _ => self.find_in::<0>(0, t, found),
        }
    }

    /// Whether node `n` may hold a point that dominates `t` ([`box_may_dominate`]).
    #[inline(always)]
    fn may_dominate<const K: usize>(&self, n: u32, t: &[f64]) -> bool {
        let k = if K == 0 { self.k } else { K };
        let w = box_width(k);
        let i = n as usize;
        box_may_dominate(&self.bx[i * w..(i + 1) * w], t, k)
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
        let [link, m] = self.meta[n as usize];
        if link & LEAF != 0 {
            let s = (link & !LEAF) as usize;
            let pts = &self.pool_pts[s * CAP * k..(s * CAP + m as usize) * k];
            for (j, p) in pts.chunks_exact(k).enumerate() {
                if dominates_target(p, t) {
                    found[..k].copy_from_slice(p);
                    return Some(self.pool_ids[s * CAP + j]);
                }
            }
            return None;
        }
        let (l, r) = (link, link + 1);
        let (pl, pr) = (self.may_dominate::<K>(l, t), self.may_dominate::<K>(r, t));
        if pl && pr {
            // A dominator is likeliest among the points nearest the target, so the child on
            // the target's side of the split is searched first (measured faster than always
            // left first, or the child of smaller least coordinate sum first).
            let i = n as usize;
            let (d, s) = (self.split_dim[i] as usize, self.split_val[i]);
            let (a, b) = if t[d] >= s { (r, l) } else { (l, r) };
            return self
                .find_below::<K>(a, t, found)
                .or_else(|| self.find_below::<K>(b, t, found));
        }
        if pl {
            return self.find_below::<K>(l, t, found);
        }
        if pr {
            return self.find_below::<K>(r, t, found);
        }
        None
    }

    /// Removes every stored point that `q` dominates under `eps`, appending their ids to `out`.
    pub(crate) fn remove_dominated(&mut self, q: &[f64], eps: &[f64], out: &mut Vec<u64>) {
        let removed = match self.k {
            2 => self.remove_in::<2>(0, q, eps, out),
            3 => self.remove_in::<3>(0, q, eps, out),
            4 => self.remove_in::<4>(0, q, eps, out),
            5 => self.remove_in::<5>(0, q, eps, out),
            6 => self.remove_in::<6>(0, q, eps, out),
            7 => self.remove_in::<7>(0, q, eps, out),
            8 => self.remove_in::<8>(0, q, eps, out),
            _ => self.remove_in::<0>(0, q, eps, out),
        };
        self.len -= removed;
        self.removed_since_rebuild += removed;
        // Removals leave empty leaves and loose boxes behind; a full rebuild once as many
        // points were removed as remain keeps memory and query cost proportional to the front.
        if self.removed_since_rebuild > self.len.max(4 * MIN_REBUILD) {
            self.rebuild(0);
            self.removed_since_rebuild = 0;
        }
    }

    /// Whether node `n` may hold a point that `q` dominates ([`box_may_be_dominated`]).
    #[inline(always)]
    fn may_be_dominated<const K: usize>(&self, n: u32, q: &[f64], eps: &[f64]) -> bool {
        let k = if K == 0 { self.k } else { K };
        let w = box_width(k);
        let i = n as usize;
        box_may_be_dominated(&self.bx[i * w..(i + 1) * w], q, eps, k)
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
        let [link, before] = self.meta[i];
        if link & LEAF != 0 {
            let s = (link & !LEAF) as usize;
            let ids = &mut self.pool_ids[s * CAP..(s + 1) * CAP];
            let pts = &mut self.pool_pts[s * CAP * k..(s + 1) * CAP * k];
            let mut m = before as usize;
            let mut j = 0;
            while j < m {
                if dominates_eps(q, &pts[j * k..(j + 1) * k], eps) {
                    // Swap-remove: the last point takes the place of the removed one.
                    out.push(ids[j]);
                    m -= 1;
                    ids[j] = ids[m];
                    pts.copy_within(m * k..(m + 1) * k, j * k);
                } else {
                    j += 1;
                }
            }
            let removed = before as usize - m;
            if removed > 0 {
                self.meta[i][1] = m as u32;
                self.leaf_box(i);
            }
            return removed;
        }
        let (l, r) = (link, link + 1);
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
            self.meta[i][1] -= removed as u32;
            self.union_box(i, l as usize, r as usize);
        }
        removed
    }

    fn union_box(&mut self, i: usize, l: usize, r: usize) {
        let (k, w) = (self.k, box_width(self.k));
        for d in 0..w {
            let (a, b) = (self.bx[l * w + d], self.bx[r * w + d]);
            self.bx[i * w + d] = if d <= k { fmin(a, b) } else { fmax(a, b) };
        }
    }

    /// Recomputes the box of leaf node `i` from its points.
    fn leaf_box(&mut self, i: usize) {
        let k = self.k;
        self.set_empty_box(i);
        let [link, m] = self.meta[i];
        let s = (link & !LEAF) as usize;
        for j in 0..m as usize {
            let at = (s * CAP + j) * k;
            let mut p = [0.0; MAX_STACK_K];
            if k <= MAX_STACK_K {
                p[..k].copy_from_slice(&self.pool_pts[at..at + k]);
                self.grow_box::<0>(i, &p[..k]);
            } else {
                let p = self.pool_pts[at..at + k].to_vec();
                self.grow_box::<0>(i, &p);
            }
        }
    }

    /// Stores a point (no dominance check: the archive does that first).
    pub(crate) fn insert(&mut self, id: u64, x: &[f64]) {
        match self.k {
            2 => self.insert_k::<2>(id, x),
            3 => self.insert_k::<3>(id, x),
            4 => self.insert_k::<4>(id, x),
            5 => self.insert_k::<5>(id, x),
            6 => self.insert_k::<6>(id, x),
            7 => self.insert_k::<7>(id, x),
            8 => self.insert_k::<8>(id, x),
            _ => self.insert_k::<0>(id, x),
        }
    }

    /// `K` as in [`KdTree::find_in`].
    fn insert_k<const K: usize>(&mut self, id: u64, x: &[f64]) {
        let k = if K == 0 { self.k } else { K };
        let x = &x[..k];
        let mut path = std::mem::take(&mut self.path);
        path.clear();
        let mut n = 0u32;
        loop {
            let i = n as usize;
            self.grow_box::<K>(i, x);
            let [link, m] = self.meta[i];
            self.meta[i][1] = m + 1;
            path.push(n);
            if link & LEAF != 0 {
                // A leaf has room for BUCKET + 1 points; one that reaches it is split below.
                let s = (link & !LEAF) as usize;
                let j = m as usize;
                self.pool_ids[s * CAP + j] = id;
                self.pool_pts[(s * CAP + j) * k..(s * CAP + j + 1) * k].copy_from_slice(x);
                break;
            }
            let (l, r) = (link, link + 1);
            let (d, s) = (self.split_dim[i] as usize, self.split_val[i]);
            n = if x[d] < s {
                l
            } else if x[d] > s {
                r
            } else if self.size(l) <= self.size(r) {
                // Ties on the split value go to the smaller side, so runs of equal values
                // (flags, duplicates) do not pile up on one side.
                l
            } else {
                r
            };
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
        self.collect(n, &mut ids, &mut coords);
        idx.clear();
        idx.extend(0..ids.len() as u32);
        self.build(n, &mut idx, &ids, &coords);
        self.scratch_ids = ids;
        self.scratch_coords = coords;
        self.scratch_idx = idx;
    }

    /// Moves the points below `n` into the buffers and frees every node below `n` and every
    /// leaf's storage (node `n` itself stays, to be rebuilt).
    fn collect(&mut self, n: u32, ids: &mut Vec<u64>, coords: &mut Vec<f64>) {
        let [link, m] = self.meta[n as usize];
        if link & LEAF != 0 {
            let li = link & !LEAF;
            let (lids, lpts) = self.leaf(li, m as usize);
            ids.extend_from_slice(lids);
            coords.extend_from_slice(lpts);
            self.free_leaves.push(li);
        } else {
            self.collect(link, ids, coords);
            self.collect(link + 1, ids, coords);
            self.free_pairs.push(link);
        }
    }

    fn build(&mut self, slot: u32, idx: &mut [u32], ids: &[u64], coords: &[f64]) {
        let (k, w) = (self.k, box_width(self.k));
        let s = slot as usize;
        self.set_empty_box(s);
        for &p in idx.iter() {
            let p = p as usize;
            self.grow_box::<0>(s, &coords[p * k..(p + 1) * k]);
        }
        if idx.len() <= BUCKET {
            let li = self.alloc_leaf();
            let base = li as usize * CAP;
            for (j, &p) in idx.iter().enumerate() {
                let p = p as usize;
                self.pool_ids[base + j] = ids[p];
                self.pool_pts[(base + j) * k..(base + j + 1) * k]
                    .copy_from_slice(&coords[p * k..(p + 1) * k]);
            }
            self.meta[s] = [LEAF | li, idx.len() as u32];
            return;
        }
        // Split the widest dimension at its median so both halves are equal in size whatever
        // the distribution of the values (ties included).
        let dim = (0..k)
            .max_by(|&a, &b| {
                let b0 = &self.bx[s * w..(s + 1) * w];
                (b0[k + 1 + a] - b0[a]).total_cmp(&(b0[k + 1 + b] - b0[b]))
            })
            .unwrap_or(0);
        let mid = idx.len() / 2;
        idx.select_nth_unstable_by(mid, |&a, &b| {
            coords[a as usize * k + dim].total_cmp(&coords[b as usize * k + dim])
        });
        self.split_dim[s] = dim as u32;
        self.split_val[s] = coords[idx[mid] as usize * k + dim];
        let l = self.alloc_pair();
        self.meta[s] = [l, idx.len() as u32];
        let (li, ri) = idx.split_at_mut(mid);
        self.build(l, li, ids, coords);
        self.build(l + 1, ri, ids, coords);
    }

    /// Nodes and leaf slots allocated (live or free), for tests of the memory bound.
    #[cfg(test)]
    pub(crate) fn storage(&self) -> (usize, usize) {
        (self.meta.len(), self.pool_ids.len() / CAP)
    }

    /// Checks the structural invariants (sizes, boxes, storage accounting); used by tests.
    #[cfg(test)]
    pub(crate) fn check_invariants(&self) {
        let count = self.check_node(0);
        assert_eq!(count, self.len);
        let mut stored = 0;
        self.for_each(|_, _| stored += 1);
        assert_eq!(stored, self.len);
    }

    #[cfg(test)]
    fn check_node(&self, n: u32) -> usize {
        let k = self.k;
        let i = n as usize;
        let w = box_width(k);
        // The exact extended box of the points below, recomputed from scratch.
        let mut exact = vec![f64::INFINITY; w];
        exact[k + 1..].fill(f64::NEG_INFINITY);
        let [link, m] = self.meta[i];
        let (_, pts) = if link & LEAF != 0 {
            self.leaf(link & !LEAF, m as usize)
        } else {
            (&[][..], &[][..])
        };
        let count = if link & LEAF != 0 {
            assert!(m as usize <= BUCKET);
            for p in pts.chunks_exact(k) {
                let (slo, shi) = sum_range(p);
                for d in 0..k {
                    exact[d] = exact[d].min(p[d]);
                    exact[k + 1 + d] = exact[k + 1 + d].max(p[d]);
                }
                exact[k] = exact[k].min(slo);
                exact[w - 1] = exact[w - 1].max(shi);
            }
            m as usize
        } else {
            let a = self.check_node(link);
            let b = self.check_node(link + 1);
            for c in [link as usize, link as usize + 1] {
                let cb = self.node_box(c);
                for d in 0..w {
                    exact[d] = if d <= k {
                        exact[d].min(cb[d])
                    } else {
                        exact[d].max(cb[d])
                    };
                }
            }
            a + b
        };
        assert_eq!(count, self.size(n));
        // Stored boxes may be looser than the points (never tighter), or the search would miss.
        let stored = self.node_box(i);
        for d in 0..w {
            if d <= k {
                assert!(stored[d] <= exact[d]);
            } else {
                assert!(stored[d] >= exact[d]);
            }
        }
        count
    }
}
