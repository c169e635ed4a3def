//! The Filter of the Seeker-Filter-Viewer architecture: keeps the Pareto-optimal subset of the
//! designs as their results stream in.
//!
//! # Semantics
//!
//! Each criterion is minimized or maximized ([`Sense`]). Candidate A *dominates* B when A is
//! better than or equal to B in every criterion and strictly better in at least one; every
//! dominated candidate is discarded, and the survivors never dominate each other. Two
//! candidates with identical objective vectors do not dominate each other, so both survive.
//! NaN or infinite objectives are an error naming the candidate and the criterion
//! ([`FilterError::NonFinite`]); they are never kept or dropped silently.
//!
//! Hard constraints ([`Constraint`], e.g. `can_move_60pct==1`) come before dominance: the
//! [`Filter`] rejects a candidate that fails one, with the [`Violation`] as the reason, and it
//! never enters the archive.
//!
//! Optional ε-dominance ([`Criterion::tolerance`], zero by default) keeps the nearly optimal
//! designs too: B is discarded only when some A is better by at least the tolerance in every
//! criterion, `a[i] <= b[i] - eps[i]` (in minimization form) for all `i`, strictly for one.
//! The relation is still transitive, so a discarded candidate never needs to be remembered and
//! the result does not depend on the insertion order; survivors may then dominate each other
//! by less than the tolerance, which is the point.
//!
//! # API
//!
//! - [`Archive::insert`]`(id, &objectives) -> Inserted { accepted, evicted }`: one candidate
//!   at a time; the evicted ids are returned so a coordinator can persist them.
//! - [`pareto_front`]: the same answer for a whole set at once.
//! - [`Filter`]: constraints in front of an archive, fed with named [`Metrics`].
//!
//! # Data structure, and why
//!
//! The archive must be exact and fast on fronts that are large: with four or more criteria
//! most candidates can be non-dominated (every point of a simplex is), so anything linear in
//! the front per insertion, such as the sorted linear lists or block-nested loops of classic
//! archives, becomes quadratic. The options considered:
//!
//! - *Quad-trees* (Mostaghim & Teich; Sun & Steuer) branch `2^k` ways per node and need
//!   subtree reinsertion on deletion, which is costly exactly when evictions are frequent.
//! - *ND-Tree* (Jaszkiewicz & Lust, 2018) keeps, per node, the ideal and nadir point of its
//!   subtree and skips a whole node when the candidate cannot be dominated by (or dominate)
//!   anything in that box. That pruning rule is the core of its speed, but its nodes are
//!   formed by clustering, are not balanced and are split by a heuristic.
//! - *Batch methods* (Kung, Luccio & Preparata's divide and conquer; the ENS family and
//!   Best Order Sort, which sort by one criterion or a sum so that only "earlier" points can
//!   dominate "later" ones) are fastest when the whole set is known, but cannot evict.
//!
//! The archive uses ND-Tree's box pruning on a *bucket k-d tree*: median splits on the widest
//! criterion, leaves of up to 32 points scanned as contiguous arrays with branch-free tests,
//! every node carrying its ideal and nadir corners and the range of its points' coordinate
//! sums, balance kept by rebuilding the highest subtree in which one child holds more than
//! 75 % of the points (scapegoat style), so a candidate stream sorted by one criterion, as CSV
//! files often are, cannot degrade it into a list.
//!
//! A dominance query for a target `t` visits only nodes whose ideal corner is no worse than
//! `t` in every criterion *and* whose box can hold a point below `t` with a sum as small as the
//! node's: a dominator `a` satisfies `a <= min(nadir, t)` componentwise, so its sum is at most
//! `sum(min(nadir, t))`, and the node is pruned when that falls short of the node's least sum.
//! For 4 criteria this is a 4-D orthant emptiness query, and the corner test alone keeps every
//! box that touches the orthant; with the sum test, on a front that lies on a simplex (where no
//! point dominates another) only the boxes that contain `t` (up to rounding) pass, so proving
//! that nothing dominates a newcomer follows little more than the paths to those boxes (on
//! the exact simplex benchmark it cut the incremental time from 5.6 s to 1.3 s of CPU). An
//! eviction query is the mirror image (nadir corner no better than the candidate,
//! `sum(max(ideal, q))` at most the node's largest sum). Rounded addition is monotone, so the
//! sums bound exactly in floating point too, in one fixed order of evaluation; a point whose
//! sum overflows to NaN gets an unbounded range. The sum *alone* (least sum no greater than
//! the target's) prunes almost nothing on a simplex, where all sums are equal, and was
//! measured not to pay; it is the combination with the box that works.
//!
//! Both queries test the two children of a node side by side (children are allocated in
//! pairs, so their boxes are adjacent in memory, each node's box one contiguous run) and
//! descend only into those that pass, the dominance query first into the child on the
//! target's side of the split, where a dominator is likeliest; the loops are specialized at
//! compile time for 2 to 8 criteria. Boxes are tightened on the way back from every eviction,
//! and the whole tree is rebuilt once as many points were evicted as remain, so memory stays
//! proportional to the front, not to the candidates seen. In front of the tree sits a
//! move-to-front list of the last eight dominators: when the front is a few hundred points, a
//! few strong survivors dominate most candidates, and this rejects them in a handful of
//! comparisons. Measured alternatives that did not pay: criterion-major leaf storage with
//! bit-mask scans, one combined dominance-and-eviction traversal, and (with the sum test)
//! leaves of 16 points.
//!
//! The batch path ([`pareto_front`]) keeps what the sort-based batch methods exploit, that
//! the whole set is known, but uses it for locality rather than order: a pivot pass drops
//! whatever a few low-sum candidates dominate, a static k-d tree with the same extended boxes
//! and pruning test is built over the rest, and every candidate asks it for a dominator, in
//! the tree's own leaf order so that consecutive queries hit the same cached nodes. Its
//! answer is the definition itself (no candidate of the set dominates it), so no sorting
//! argument is needed for exactness.
//!
mod archive;
mod batch;
mod constraint;
mod criteria;
mod error;
mod static_tree;
mod tree;

pub use archive::{Archive, Filter, Inserted, Metrics, Offer};
pub use batch::pareto_front;
pub use constraint::{CmpOp, Constraint, Violation};
pub use criteria::{Criteria, Criterion, Sense};
pub use error::{ConstraintError, CriteriaError, FilterError};
