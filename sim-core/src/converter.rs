//! The torque converter of the conventional truck: the standard
//! capacity-factor model (Kotwicki's "K-factor" model), with its lock-up
//! clutch left to the caller.
//!
//! A converter's characteristic is two curves over the speed ratio
//! `SR = ω_turbine / ω_pump`: the torque ratio `TR = T_turbine / T_pump` and
//! the capacity factor `K = ω_pump / √T_pump`, so that the pump (engine)
//! torque at a speed ratio is `T_pump = (ω_pump / K)²`. The tables are given
//! for speed ratios below 1; the model adds the fluid-coupling end point
//! (SR = 1, no torque: a converter transmits nothing without slip), and
//! interpolates the pump torque coefficient `1/K²` linearly so that it
//! reaches zero there.
//!
//! Efficiency `TR·SR` is never above 1: [`Converter::new`] refuses a table
//! whose torque ratio would make it so anywhere (at a node or inside a
//! segment, where `TR·SR` is a quadratic), so the converter loss
//! `T_p ω_p − T_t ω_t` is never negative.

use crate::error::{ParamError, in_range, positive};

/// A validated converter characteristic.
#[derive(Debug, Clone, PartialEq)]
pub struct Converter {
    /// Speed-ratio nodes, from 0 up to and including the coupling end 1.
    sr: Vec<f64>,
    tr: Vec<f64>,
    /// Pump torque coefficient `1/K²`, N·m per (rad/s)²; zero at SR = 1.
    c: Vec<f64>,
    /// `TR·c/SR²` at each node: the turbine torque over turbine speed
    /// squared, which falls strictly from infinity at stall to zero at
    /// coupling; the backward solve inverts it.
    h: Vec<f64>,
}

/// Default shape, used when a vehicle file gives no characteristic: the
/// speed ratios of the nodes, and the capacity factor relative to its stall
/// value. The usual shape of a three-element converter (e.g. Gillespie,
/// *Fundamentals of Vehicle Dynamics*, ch. 2): K nearly flat up to SR 0.6,
/// then rising steeply toward coupling. An assumption, named as such in
/// the output.
pub const DEFAULT_SPEED_RATIOS: [f64; 12] =
    [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95];
pub const DEFAULT_RELATIVE_CAPACITY: [f64; 12] = [
    1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.02, 1.06, 1.15, 1.25, 1.45, 2.0,
];
/// Coupling point of the default shape: the torque ratio falls from the
/// stall ratio as `1 + (s − 1)(1 − SR/0.85)²` and is 1 beyond 0.85, which
/// keeps the efficiency below 1 for any stall ratio from 1 to 5.
pub const DEFAULT_COUPLING_SPEED_RATIO: f64 = 0.85;

/// The default characteristic for a stall torque ratio and a stall
/// capacity factor: (speed ratios, torque ratios, capacity factors).
pub fn default_characteristic(stall_ratio: f64, stall_k: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let sr = DEFAULT_SPEED_RATIOS.to_vec();
    let tr = sr
        .iter()
        .map(|s| {
            let x = (1.0 - s / DEFAULT_COUPLING_SPEED_RATIO).max(0.0);
            1.0 + (stall_ratio - 1.0) * x * x
        })
        .collect();
    let k = DEFAULT_RELATIVE_CAPACITY
        .iter()
        .map(|r| r * stall_k)
        .collect();
    (sr, tr, k)
}

/// One operating point of the converter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConverterOp {
    pub pump_speed_radps: f64,
    pub pump_torque_nm: f64,
    pub turbine_torque_nm: f64,
    pub speed_ratio: f64,
}

impl Converter {
    /// Builds a converter from its tables (speed ratio from 0, strictly
    /// increasing, below 1; torque ratio at least 1 at stall and never
    /// rising; capacity factor in rad/s per √(N·m)). `field` prefixes
    /// errors.
    pub fn new(field: &str, sr: &[f64], tr: &[f64], k: &[f64]) -> Result<Self, ParamError> {
        crate::map::check_grid(&format!("{field}.converter_speed_ratios"), sr)?;
        if sr[0] != 0.0 {
            return Err(ParamError::new(
                format!("{field}.converter_speed_ratios[0]"),
                format!("must be 0 (stall), got {}", sr[0]),
            ));
        }
        let last = sr.len() - 1;
        if sr[last] >= 1.0 {
            return Err(ParamError::new(
                format!("{field}.converter_speed_ratios[{last}]"),
                format!(
                    "must be below 1 (the model adds the coupling end itself), got {}",
                    sr[last]
                ),
            ));
        }
        for (name, v) in [
            ("converter_torque_ratios", tr),
            ("converter_capacity_factors", k),
        ] {
            if v.len() != sr.len() {
                return Err(ParamError::new(
                    format!("{field}.{name}"),
                    format!("has {} values for {} speed ratios", v.len(), sr.len()),
                ));
            }
        }
        for (i, t) in tr.iter().enumerate() {
            in_range(
                &format!("{field}.converter_torque_ratios[{i}]"),
                *t,
                0.0,
                5.0,
            )?;
            if i > 0 && *t > tr[i - 1] {
                return Err(ParamError::new(
                    format!("{field}.converter_torque_ratios[{i}]"),
                    format!(
                        "must not rise with speed ratio, but {t} follows {}",
                        tr[i - 1]
                    ),
                ));
            }
        }
        in_range(
            &format!("{field}.converter_torque_ratios[0]"),
            tr[0],
            1.0,
            5.0,
        )?;
        for (i, v) in k.iter().enumerate() {
            positive(&format!("{field}.converter_capacity_factors[{i}]"), *v)?;
            // A capacity that rises with speed ratio (as every converter's
            // does) keeps the backward solve's function monotonic.
            if i > 0 && *v < k[i - 1] {
                return Err(ParamError::new(
                    format!("{field}.converter_capacity_factors[{i}]"),
                    format!(
                        "must not fall with speed ratio, but {v} follows {}",
                        k[i - 1]
                    ),
                ));
            }
        }
        // The coupling end: torque ratio 1 (or the last one, if lower), no
        // torque.
        let mut sr = sr.to_vec();
        let mut tr = tr.to_vec();
        let mut c: Vec<f64> = k.iter().map(|k| 1.0 / (k * k)).collect();
        sr.push(1.0);
        tr.push(tr[last].min(1.0));
        c.push(0.0);
        // Efficiency TR·SR at most 1 on every segment: the quadratic
        // (a + b SR) SR peaks at its vertex if that lies inside.
        for i in 0..sr.len() - 1 {
            let (s0, s1) = (sr[i], sr[i + 1]);
            let b = (tr[i + 1] - tr[i]) / (s1 - s0);
            let a = tr[i] - b * s0;
            let mut worst = (tr[i] * s0).max(tr[i + 1] * s1);
            if b < 0.0 {
                let v = -a / (2.0 * b);
                if v > s0 && v < s1 {
                    worst = worst.max((a + b * v) * v);
                }
            }
            if worst > 1.0 + 1e-12 {
                return Err(ParamError::new(
                    format!("{field}.converter_torque_ratios[{}]", (i + 1).min(last)),
                    format!(
                        "gives an efficiency TR·SR of {worst:.4} between speed ratios {s0} and {s1}; \
                         a converter cannot return more power than it takes"
                    ),
                ));
            }
        }
        let h = sr
            .iter()
            .zip(&tr)
            .zip(&c)
            .map(|((s, t), c)| {
                if *s > 0.0 {
                    t * c / (s * s)
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        Ok(Self { sr, tr, c, h })
    }

    /// The speed ratio in segment `i` where `TR·c/SR² = target`. Both TR
    /// and c are linear in SR on the segment, `(a_t + b_t s)(a_c + b_c s)
    /// = target s²`, a quadratic with one root in the segment (the function
    /// is monotonic there and the node values bracket the target).
    #[inline]
    fn solve_segment(&self, i: usize, target: f64) -> f64 {
        let (s0, s1) = (self.sr[i], self.sr[i + 1]);
        let bt = (self.tr[i + 1] - self.tr[i]) / (s1 - s0);
        let bc = (self.c[i + 1] - self.c[i]) / (s1 - s0);
        let at = self.tr[i] - bt * s0;
        let ac = self.c[i] - bc * s0;
        let qa = bt * bc - target;
        let qb = at * bc + bt * ac;
        let qc = at * ac;
        let inside = |s: f64| s.is_finite() && s >= s0 - 1e-12 && s <= s1 + 1e-12;
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            // The stable pair of roots, q/qa and qc/q.
            let q = -0.5 * (qb + qb.signum() * disc.sqrt());
            for s in [q / qa, qc / q] {
                if inside(s) {
                    return s.clamp(s0, s1);
                }
            }
        }
        // Rounding at a segment end: bisect instead.
        let h = |s: f64| {
            let (tr, c) = self.at(s);
            tr * c / (s * s)
        };
        let (mut lo, mut hi) = (s0, s1);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if mid > 0.0 && h(mid) < target {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Stall torque ratio.
    pub fn stall_ratio(&self) -> f64 {
        self.tr[0]
    }

    /// Torque ratio and pump torque coefficient at a speed ratio in [0, 1].
    #[inline]
    fn at(&self, sr: f64) -> (f64, f64) {
        let sr = sr.clamp(0.0, 1.0);
        let n = self.sr.len();
        let mut i = 0;
        while i + 2 < n && sr > self.sr[i + 1] {
            i += 1;
        }
        let f = (sr - self.sr[i]) / (self.sr[i + 1] - self.sr[i]);
        (
            self.tr[i] + f * (self.tr[i + 1] - self.tr[i]),
            self.c[i] + f * (self.c[i + 1] - self.c[i]),
        )
    }

    /// Efficiency at a speed ratio, `TR·SR` (at most 1).
    pub fn efficiency(&self, sr: f64) -> f64 {
        let (tr, _) = self.at(sr);
        tr * sr.clamp(0.0, 1.0)
    }

    /// The operating point at a turbine speed (>= 0) with the pump turning
    /// at `pump_radps` (> 0): the pump torque the engine must give and the
    /// turbine torque it gets. A pump slower than the turbine is treated as
    /// coupled (no torque).
    #[inline]
    pub fn at_pump_speed(&self, turbine_radps: f64, pump_radps: f64) -> ConverterOp {
        let sr = (turbine_radps.max(0.0) / pump_radps).min(1.0);
        let (tr, c) = self.at(sr);
        let pump_torque_nm = c * pump_radps * pump_radps;
        ConverterOp {
            pump_speed_radps: pump_radps,
            pump_torque_nm,
            turbine_torque_nm: tr * pump_torque_nm,
            speed_ratio: sr,
        }
    }

    /// The operating point that delivers `turbine_torque_nm` (> 0) at a
    /// turbine speed (>= 0): the pump speed follows from the
    /// characteristic. Bisection on the speed ratio inside the one segment
    /// that holds the answer (the node values of `TR·c/SR²` bracket it).
    #[inline]
    pub fn for_turbine_torque(&self, turbine_radps: f64, turbine_torque_nm: f64) -> ConverterOp {
        let wt = turbine_radps.max(0.0);
        let tt = turbine_torque_nm.max(0.0);
        let (tr0, c0) = (self.tr[0], self.c[0]);
        if wt <= 0.0 || tt <= 0.0 {
            // At stall the pump speed is set by the torque alone; with no
            // torque, the pump turns with the turbine.
            let wp = if wt <= 0.0 {
                (tt / (tr0 * c0)).sqrt()
            } else {
                wt
            };
            return ConverterOp {
                pump_speed_radps: wp,
                pump_torque_nm: tt / tr0,
                turbine_torque_nm: tt,
                speed_ratio: if wt <= 0.0 { 0.0 } else { 1.0 },
            };
        }
        let target = tt / (wt * wt);
        let n = self.h.len();
        let mut i = 0;
        while i + 2 < n && self.h[i + 1] > target {
            i += 1;
        }
        let sr = self.solve_segment(i, target);
        let (tr, _) = self.at(sr);
        ConverterOp {
            pump_speed_radps: wt / sr,
            pump_torque_nm: tt / tr,
            turbine_torque_nm: tt,
            speed_ratio: sr,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> Converter {
        let sr = [0.0, 0.2, 0.4, 0.6, 0.8, 0.85, 0.9, 0.95];
        let tr: Vec<f64> = sr
            .iter()
            .map(|s: &f64| (2.2 - 1.2 * s / 0.85).max(1.0))
            .collect();
        let k = [6.0, 6.0, 6.0, 6.1, 6.9, 7.5, 8.7, 12.0];
        Converter::new("conventional", &sr, &tr, &k).unwrap()
    }

    #[test]
    fn stall_follows_the_capacity_factor() {
        let c = example();
        // At stall T_p = (ω/K)²: 200 rad/s on K = 6 takes 1111.1 N·m and
        // the turbine gets 2.2 times that.
        let op = c.at_pump_speed(0.0, 200.0);
        assert!((op.pump_torque_nm - 200.0 * 200.0 / 36.0).abs() < 1e-9);
        assert!((op.turbine_torque_nm - 2.2 * op.pump_torque_nm).abs() < 1e-9);
        let back = c.for_turbine_torque(0.0, op.turbine_torque_nm);
        assert!((back.pump_speed_radps - 200.0).abs() < 1e-9);
    }

    #[test]
    fn the_backward_solve_inverts_the_forward_one_at_every_speed_ratio() {
        let c = example();
        for k in 1..100 {
            let sr = k as f64 / 100.0;
            let wp = 180.0;
            let fwd = c.at_pump_speed(sr * wp, wp);
            let back = c.for_turbine_torque(sr * wp, fwd.turbine_torque_nm);
            assert!(
                (back.pump_speed_radps - wp).abs() < 1e-6,
                "sr {sr}: {} vs {wp}",
                back.pump_speed_radps
            );
            assert!(back.pump_torque_nm * back.pump_speed_radps >= fwd.turbine_torque_nm * sr * wp);
        }
    }

    #[test]
    fn efficiency_never_exceeds_one_and_a_table_that_would_is_refused() {
        let c = example();
        for k in 0..=1000 {
            let sr = k as f64 / 1000.0;
            assert!(c.efficiency(sr) <= 1.0 + 1e-12, "sr {sr}");
        }
        // The old linear law without a coupling point: TR = 2.2 − 1.2 SR
        // gives 2.2·0.9 − 1.2·0.81 = 1.008 at SR 0.9.
        let sr = [0.0, 0.5, 0.9];
        let tr = [2.2, 1.6, 1.12];
        let e = Converter::new("conventional", &sr, &tr, &[6.0, 6.0, 8.0]).unwrap_err();
        assert_eq!(e.field, "conventional.converter_torque_ratios[2]");
        // The default shape is valid for every allowed stall ratio.
        for s in [1.0, 1.5, 2.2, 3.0, 4.0, 5.0] {
            let (sr, tr, k) = default_characteristic(s, 6.0);
            Converter::new("conventional", &sr, &tr, &k).unwrap();
        }
    }
}
