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

/// The boundary of `g(x) <= 0` on `[holds_at, fails_at]`, where `g` is
/// continuous and monotone, `g(holds_at) <= 0 < g(fails_at)`: false
/// position with the Illinois modification, which converges superlinearly
/// on the smooth loss curves it is used on, with a bisection step whenever
/// four trials have not halved the bracket, so that it never takes more
/// than about four times bisection's evaluations. Returns the bracket
/// `(where it holds, where it does not)` once it is no wider than `tol`
/// (or after 100 evaluations): the first is always a point where `g <= 0`,
/// as [`bisect`]'s is.
pub fn false_position(
    mut holds_at: f64,
    mut fails_at: f64,
    tol: f64,
    g: impl Fn(f64) -> f64,
) -> (f64, f64) {
    let (mut g_holds, mut g_fails) = (g(holds_at), g(fails_at));
    // The side the last trial replaced (-1: holds, 1: fails), for the
    // Illinois halving of the other end's value.
    let mut side = 0i8;
    let mut width_before = f64::INFINITY;
    for k in 0..100 {
        let width = (fails_at - holds_at).abs();
        if width <= tol {
            break;
        }
        // Every fourth trial, if the bracket has not halved since the last
        // check, bisect.
        let stalled = k % 4 == 3 && width > 0.5 * width_before;
        if k % 4 == 3 {
            width_before = width;
        }
        let mut x = (holds_at * g_fails - fails_at * g_holds) / (g_fails - g_holds);
        let (lo, hi) = (holds_at.min(fails_at), holds_at.max(fails_at));
        if stalled || !(x > lo && x < hi) {
            x = 0.5 * (holds_at + fails_at);
        }
        let gx = g(x);
        if gx <= 0.0 {
            holds_at = x;
            g_holds = gx;
            if side == -1 {
                g_fails *= 0.5;
            }
            side = -1;
        } else {
            fails_at = x;
            g_fails = gx;
            if side == 1 {
                g_holds *= 0.5;
            }
            side = 1;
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

    #[test]
    fn false_position_brackets_roots_to_its_tolerance_with_few_evaluations() {
        let calls = std::cell::Cell::new(0);
        let (h, f) = false_position(0.0, 2.0, 1e-12, |x| {
            calls.set(calls.get() + 1);
            x * x - 2.0
        });
        assert!(h <= std::f64::consts::SQRT_2 && f >= std::f64::consts::SQRT_2);
        assert!(f - h <= 1e-12);
        assert!(h * h - 2.0 <= 0.0);
        assert!(calls.get() < 20, "{} evaluations", calls.get());
        // A curve bisection handles at the same cost: a steep cubic, and the
        // bracket the other way round.
        let (h, f) = false_position(3.0, -1.0, 1e-9, |x| 1.0 - x * x * x);
        assert!(1.0 - h * h * h <= 0.0 && f < 1.0 + 1e-9 && h - f <= 1e-9);
        // A root at an end.
        let (h, _) = false_position(0.0, 1.0, 1e-9, |x| x);
        assert!(h.abs() <= 1e-9);
    }
}
