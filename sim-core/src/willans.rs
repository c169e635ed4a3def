//! The Willans-line fuel model of an engine in normalized variables, and its
//! least-squares fit.
//!
//! Heywood's normalized variables make a map independent of engine size: mean
//! piston speed `S_p = 2·stroke·N` (N in rev/s), brake mean effective pressure
//! `bmep = 4π·T/V_d` and mean available pressure `MAP = 4π·ṁ_f·Q_LHV/(V_d·ω)`
//! (the bmep the engine would make if all the fuel energy became work; both
//! pressures are for a four-stroke, two revolutions per cycle).
//!
//! A Willans line says that at a given piston speed the fuel energy grows
//! linearly with the work: `MAP = (bmep + fmep(S_p)) / e(S_p)`, with `e` the
//! marginal (indicated) efficiency and `fmep` the friction and pumping mean
//! pressure. We fit the equivalent form that is linear in its coefficients,
//! `MAP = a(S_p) + b(S_p)·bmep` with `a` and `b` quadratics in `S_p`, so that
//! `e = 1/b` and `fmep = a/b`. The fit is ordinary linear least squares on the
//! relative residual `(MAP_model − MAP)/MAP`: the error that matters to a
//! truck that idles and cruises at part load is the fraction of its fuel, not
//! the absolute pressure, which a plain fit would let grow large at low load.

use nalgebra::{DMatrix, DVector};

use crate::error::ParamError;

/// One operating point of a measured map in normalized variables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WillansPoint {
    pub mean_piston_speed_mps: f64,
    pub bmep_pa: f64,
    pub map_pa: f64,
}

/// `MAP = a(S) + b(S)·bmep`, `a(S) = Σ intercept_pa[k]·S^k` (Pa with S in
/// m/s), `b(S) = Σ slope[k]·S^k` (dimensionless with S in m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WillansCoefficients {
    pub intercept_pa: [f64; 3],
    pub slope: [f64; 3],
}

/// `c[0] + c[1]·x + c[2]·x²` in Horner form.
#[inline]
pub(crate) fn quadratic(c: &[f64; 3], x: f64) -> f64 {
    c[0] + x * (c[1] + x * c[2])
}

impl WillansCoefficients {
    /// Mean available pressure at a mean piston speed and bmep.
    #[inline]
    pub fn map_pa(&self, mean_piston_speed_mps: f64, bmep_pa: f64) -> f64 {
        quadratic(&self.intercept_pa, mean_piston_speed_mps)
            + quadratic(&self.slope, mean_piston_speed_mps) * bmep_pa
    }

    /// Marginal efficiency `e(S) = 1/b(S)`: work gained per unit fuel energy
    /// added at constant speed.
    pub fn marginal_efficiency(&self, mean_piston_speed_mps: f64) -> f64 {
        1.0 / quadratic(&self.slope, mean_piston_speed_mps)
    }

    /// Friction mean effective pressure implied by the line, `a(S)/b(S)`: the
    /// negative bmep at which the line reaches zero fuel.
    pub fn fmep_pa(&self, mean_piston_speed_mps: f64) -> f64 {
        quadratic(&self.intercept_pa, mean_piston_speed_mps)
            / quadratic(&self.slope, mean_piston_speed_mps)
    }

    /// Checks that both `a` and `b` stay strictly positive over a speed range,
    /// so that fuel is positive at every non-negative load. A quadratic's
    /// minimum on an interval is at an end or at its vertex.
    pub fn check_positive_on(
        &self,
        field: &str,
        lo_mps: f64,
        hi_mps: f64,
    ) -> Result<(), ParamError> {
        for (name, c) in [("intercept_pa", &self.intercept_pa), ("slope", &self.slope)] {
            let mut candidates = vec![lo_mps, hi_mps];
            if c[2] != 0.0 {
                let vertex = -c[1] / (2.0 * c[2]);
                if vertex > lo_mps && vertex < hi_mps {
                    candidates.push(vertex);
                }
            }
            for s in candidates {
                let v = quadratic(c, s);
                if !(v.is_finite() && v > 0.0) {
                    return Err(ParamError::new(
                        format!("{field}.{name}"),
                        format!(
                            "must stay positive between {lo_mps} and {hi_mps} m/s, but is {v} at {s} m/s"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Relative residual `(model − point)/point` of each point, in order.
pub fn relative_residuals(c: &WillansCoefficients, points: &[WillansPoint]) -> Vec<f64> {
    points
        .iter()
        .map(|p| (c.map_pa(p.mean_piston_speed_mps, p.bmep_pa) - p.map_pa) / p.map_pa)
        .collect()
}

/// Fits a Willans line to points by least squares on the relative residual.
///
/// Needs at least six points at three or more piston speeds with two or more
/// loads, every value finite and every MAP positive; otherwise the error
/// names the offending point or says why the points do not determine the
/// six coefficients.
pub fn fit_willans(points: &[WillansPoint]) -> Result<WillansCoefficients, ParamError> {
    const N_COEF: usize = 6;
    if points.len() < N_COEF {
        return Err(ParamError::new(
            "points",
            format!("needs at least {N_COEF} points, got {}", points.len()),
        ));
    }
    for (i, p) in points.iter().enumerate() {
        for (name, v) in [
            ("mean_piston_speed_mps", p.mean_piston_speed_mps),
            ("bmep_pa", p.bmep_pa),
            ("map_pa", p.map_pa),
        ] {
            if !v.is_finite() {
                return Err(ParamError::new(
                    format!("points[{i}].{name}"),
                    format!("must be finite, got {v}"),
                ));
            }
        }
        if p.map_pa <= 0.0 {
            return Err(ParamError::new(
                format!("points[{i}].map_pa"),
                format!("must be greater than zero, got {}", p.map_pa),
            ));
        }
    }
    // Columns are scaled to order one so that the conditioning test below
    // measures the geometry of the points, not their units.
    let s_ref = points
        .iter()
        .map(|p| p.mean_piston_speed_mps.abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let bmep_ref = points
        .iter()
        .map(|p| p.bmep_pa.abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let map_ref = points.iter().map(|p| p.map_pa).fold(0.0, f64::max);
    let n = points.len();
    let design = DMatrix::from_fn(n, N_COEF, |i, j| {
        let p = &points[i];
        let s = p.mean_piston_speed_mps / s_ref;
        let load = if j < 3 {
            map_ref
        } else {
            p.bmep_pa / bmep_ref * map_ref
        };
        let power = (j % 3) as i32;
        s.powi(power) * load / p.map_pa
    });
    let rhs = DVector::from_element(n, 1.0);
    let svd = design.svd(true, true);
    let sv = &svd.singular_values;
    let (sv_max, sv_min) = (sv.max(), sv.min());
    let well_posed = sv_min > 1e-10 * sv_max;
    if !well_posed {
        return Err(ParamError::new(
            "points",
            "do not determine a Willans line: need at least three distinct piston speeds and two loads",
        ));
    }
    let x = svd
        .solve(&rhs, 0.0)
        .map_err(|e| ParamError::new("points", format!("least squares failed: {e}")))?;
    // Undo the column scaling: the unknown for S^k carries map_ref/s_ref^k
    // and the one for S^k·bmep carries map_ref/(bmep_ref·s_ref^k).
    let mut intercept_pa = [0.0; 3];
    let mut slope = [0.0; 3];
    for k in 0..3 {
        let s_scale = s_ref.powi(k as i32);
        intercept_pa[k] = x[k] * map_ref / s_scale;
        slope[k] = x[k + 3] * map_ref / bmep_ref / s_scale;
    }
    Ok(WillansCoefficients {
        intercept_pa,
        slope,
    })
}

/// Least-squares polynomial `y ≈ Σ c[k]·x^k` of the given degree, lowest
/// order first; used to fit the normalized full-load and motoring curves.
pub fn fit_polynomial(
    field: &str,
    xs: &[f64],
    ys: &[f64],
    degree: usize,
) -> Result<Vec<f64>, ParamError> {
    let m = degree + 1;
    if xs.len() != ys.len() {
        return Err(ParamError::new(
            field,
            format!("has {} x values and {} y values", xs.len(), ys.len()),
        ));
    }
    if xs.len() < m {
        return Err(ParamError::new(
            field,
            format!(
                "needs at least {m} points for degree {degree}, got {}",
                xs.len()
            ),
        ));
    }
    if let Some(i) = xs.iter().chain(ys).position(|v| !v.is_finite()) {
        return Err(ParamError::new(
            format!("{field}[{}]", i % xs.len()),
            "must be finite",
        ));
    }
    let x_ref = xs
        .iter()
        .map(|v| v.abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let design = DMatrix::from_fn(xs.len(), m, |i, j| (xs[i] / x_ref).powi(j as i32));
    let rhs = DVector::from_column_slice(ys);
    let svd = design.svd(true, true);
    let well_posed = svd.singular_values.min() > 1e-10 * svd.singular_values.max();
    if !well_posed {
        return Err(ParamError::new(
            field,
            format!("needs at least {m} distinct x values for degree {degree}"),
        ));
    }
    let c = svd
        .solve(&rhs, 0.0)
        .map_err(|e| ParamError::new(field, format!("least squares failed: {e}")))?;
    Ok((0..m).map(|k| c[k] / x_ref.powi(k as i32)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exact_willans_surface_is_recovered() {
        // Points generated from known quadratics must come back to rounding.
        let truth = WillansCoefficients {
            intercept_pa: [2.0e5, -3.0e4, 4.0e3],
            slope: [5.8, -0.93, 0.058],
        };
        let mut pts = Vec::new();
        for s in [3.0, 5.0, 7.0, 9.0] {
            for bmep in [2.0e5, 8.0e5, 1.5e6] {
                pts.push(WillansPoint {
                    mean_piston_speed_mps: s,
                    bmep_pa: bmep,
                    map_pa: truth.map_pa(s, bmep),
                });
            }
        }
        let fit = fit_willans(&pts).unwrap();
        for k in 0..3 {
            assert!(
                (fit.intercept_pa[k] - truth.intercept_pa[k]).abs() < 1e-6 * truth.intercept_pa[0]
            );
            assert!((fit.slope[k] - truth.slope[k]).abs() < 1e-9 * truth.slope[0]);
        }
        // e and fmep at S = 5: b = 5.8 − 4.65 + 1.45 = 2.6, a = 2e5 − 1.5e5 + 1e5 = 1.5e5.
        assert!((fit.marginal_efficiency(5.0) - 1.0 / 2.6).abs() < 1e-9);
        assert!((fit.fmep_pa(5.0) - 1.5e5 / 2.6).abs() < 1e-3);
    }

    #[test]
    fn points_at_one_speed_are_refused() {
        let pts: Vec<_> = (1..=8)
            .map(|k| WillansPoint {
                mean_piston_speed_mps: 6.0,
                bmep_pa: k as f64 * 1e5,
                map_pa: 1e5 + 2.5 * k as f64 * 1e5,
            })
            .collect();
        let e = fit_willans(&pts).unwrap_err();
        assert_eq!(e.field, "points");
        assert!(e.reason.contains("three distinct piston speeds"));
    }

    #[test]
    fn a_bad_point_is_named() {
        let mut pts: Vec<_> = (0..6)
            .map(|k| WillansPoint {
                mean_piston_speed_mps: 3.0 + k as f64,
                bmep_pa: 1e5 * (1 + k % 2) as f64,
                map_pa: 1e6,
            })
            .collect();
        pts[4].map_pa = -1.0;
        assert_eq!(fit_willans(&pts).unwrap_err().field, "points[4].map_pa");
        pts[2].bmep_pa = f64::NAN;
        assert_eq!(fit_willans(&pts).unwrap_err().field, "points[2].bmep_pa");
        assert_eq!(fit_willans(&pts[..5]).unwrap_err().field, "points");
    }

    #[test]
    fn a_polynomial_is_recovered() {
        // y = 1 + 2x − 0.5x² exactly.
        let xs = [0.0, 1.0, 2.0, 3.0, 4.0];
        let ys: Vec<f64> = xs.iter().map(|x| 1.0 + 2.0 * x - 0.5 * x * x).collect();
        let c = fit_polynomial("curve", &xs, &ys, 2).unwrap();
        assert!(
            (c[0] - 1.0).abs() < 1e-12 && (c[1] - 2.0).abs() < 1e-12 && (c[2] + 0.5).abs() < 1e-12
        );
        assert!(fit_polynomial("curve", &[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0], 2).is_err());
    }
}
