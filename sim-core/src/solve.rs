//! The root-finding tool the models share: bisection on a monotone
//! predicate. It is slow next to Newton's method but cannot fail, diverge or
//! leave its bracket, which is what a simulator that must never fail needs.
//! The two searches on the hot path are their models' own and keep that
//! property by other means: the saturated step's speed (`drive.rs`, a
//! secant guess checked by a bracket) and the slip for a thrust
//! (`terrain.rs`, Newton's method that can only climb toward the root).

/// Bisects `[a, b]` for the boundary of `holds`, which is true at `a` and
/// false at `b` (or the other way round), over `iterations` halvings.
/// Returns the bracket `(where it holds, where it does not)`, narrowed.
pub fn bisect(
    mut holds_at: f64,
    mut fails_at: f64,
    iterations: u32,
    holds: impl Fn(f64) -> bool,
) -> (f64, f64) {
    for _ in 0..iterations {
        let mid = 0.5 * (holds_at + fails_at);
        if holds(mid) {
            holds_at = mid;
        } else {
            fails_at = mid;
        }
    }
    (holds_at, fails_at)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bisection_brackets_a_square_root() {
        let (lo, hi) = bisect(0.0, 2.0, 60, |x| x * x <= 2.0);
        assert!(lo <= std::f64::consts::SQRT_2 && hi >= std::f64::consts::SQRT_2);
        assert!(hi - lo < 1e-15);
        // Either orientation of the bracket works.
        let (holds, fails) = bisect(2.0, 0.0, 60, |x| x * x >= 2.0);
        assert!(holds >= std::f64::consts::SQRT_2 && fails <= std::f64::consts::SQRT_2);
    }
}
