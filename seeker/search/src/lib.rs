//! Guided multi-objective search over a finite design space, for spaces too
//! large to enumerate, and the indicators that measure it against the
//! exhaustive front.
//!
//! The crate knows nothing of seeker: a problem is a list of variables with
//! a finite number of levels each, a caller's rule for which level vectors
//! are points of the space ([`Domain`]), and for every evaluated point its
//! objectives (all minimised) and its constraint violation (0 = feasible).
//! It is pure: no I/O, no clock, no global state; a search's proposals are
//! a function of its seed, its configuration and the results told so far.

pub mod indicators;
pub mod rng;
pub mod search;
pub mod table;

pub use search::{Config, Domain, Evaluated, Search, SearchError, Strategy};
