//! Electric machines with their inverters: the traction motors and the generator.
//!
//! The paper scales machine maps with torque, following the practice of using
//! one stator/rotor lamination for a family of machines and stacking more
//! laminations for more torque; torque is then nearly linear with stack
//! length. This module owns that scaling and a quasi-static operating-point
//! model built on it. The model is our own analytic design (it is not copied
//! from any data file) so that scaling can be derived rather than assumed:
//!
//! * Envelope: peak torque is constant up to a base speed and then falls as
//!   `1/ω` (constant power) up to the maximum speed; above it nothing is
//!   available. The continuous (rated) torque is the peak divided by
//!   [`PEAK_TO_RATED`] = 1.5, an assumption typical of liquid-cooled traction
//!   machines that may run at peak for tens of seconds.
//! * Machine loss: `k_cu T² + k_h |ω| + k_e ω² + P_0` (copper, hysteresis and
//!   bearing friction, eddy current and windage, constant auxiliaries such
//!   as the resolver and cooling pump).
//! * Inverter loss: a constant switching term plus a conduction term
//!   proportional to the current. With the bus voltage treated as nominally
//!   constant, current is proportional to AC power, so conduction loss is a
//!   fixed fraction of `|P_ac|` (see [`INVERTER_CONDUCTION_FRACTION`]).
//!
//! Scaling with the stack-length factor `s` (s = 1 is the base design):
//! torque at a given current is proportional to flux linkage, which is
//! proportional to stack length, so `T ∝ s`. Winding resistance is dominated
//! by the active length (end turns neglected), so `R ∝ s`; at a torque `T` the
//! current is `T / (k_t s)`, and copper loss `I²R ∝ (T/s)² s = T²/s`: the
//! copper coefficient scales as `1/s`. Iron volume, rotor surface and rotor
//! mass are all proportional to `s`, so iron, windage, friction and the
//! constant terms scale as `s`. Together these give the exact map scaling
//! `loss(s, s·T, ω) = s · loss(1, T, ω)`: the efficiency map in per-unit
//! torque is the same for every member of the family, as the paper's
//! scalable map assumes.
//!
//! Sign convention: shaft torque positive is motoring (the shaft delivers
//! power), negative is generating. DC power positive is drawn from the bus.
//! `dc_power_w = shaft_power_w + machine_loss_w + inverter_loss_w` holds for
//! every operating point, and both losses are never negative; when
//! generating with losses larger than the shaft power, the machine draws from
//! the bus and the identity still holds.

use crate::error::{ParamError, positive};

/// Peak torque over continuous (rated) torque, at every speed. An assumption:
/// liquid-cooled permanent-magnet traction machines are typically rated for
/// 1.5 to 2 times their continuous torque for short periods.
pub const PEAK_TO_RATED: f64 = 1.5;

/// Copper loss at rated torque, as a fraction of rated power (rated torque at
/// base speed). Calibration of the base design, see [`Machine`].
const COPPER_PU: f64 = 0.035;
/// Hysteresis and bearing-friction loss at base speed, fraction of rated power.
const HYSTERESIS_PU: f64 = 0.018;
/// Eddy-current and windage loss at base speed, fraction of rated power.
const EDDY_PU: f64 = 0.009;
/// Constant loss (resolver, pump, excitation of sensors), fraction of rated power.
const CONSTANT_PU: f64 = 0.004;

/// Inverter switching loss, as a fraction of the machine's peak power
/// (peak torque at base speed). Switching loss depends on DC voltage, current
/// ripple and frequency rather than on load, so it is modelled as constant
/// while the inverter is enabled.
pub const INVERTER_SWITCHING_FRACTION: f64 = 0.002;
/// Inverter conduction loss as a fraction of `|P_ac|`: a lumped device drop of
/// about 1.5 % of the bus voltage (IGBT plus diode at a 650 V bus) makes the
/// conduction loss `V_drop |I| ≈ 0.015 |P_ac|`.
pub const INVERTER_CONDUCTION_FRACTION: f64 = 0.015;

/// One machine family (a lamination design) before stack-length scaling.
#[derive(Debug, Clone, Copy)]
struct Design {
    peak_torque_nm: f64,
    base_speed_radps: f64,
    max_speed_radps: f64,
    /// Mass per N·m of peak torque: active parts and housing both grow with
    /// the stack.
    mass_kg_per_nm: f64,
    /// Rotor inertia per N·m of peak torque (rotor mass grows with the stack
    /// at a fixed diameter).
    inertia_kgm2_per_nm: f64,
}

const fn rpm(n: f64) -> f64 {
    n * std::f64::consts::PI / 30.0
}

/// Traction motor base design: 748 N·m peak (the paper's smallest preferred
/// motor), base speed 1800 rpm (141 kW peak, 94 kW continuous) and maximum
/// speed 6000 rpm. With a 9.8 final drive and 1.18 m wheels, 6000 rpm is
/// about 136 km/h in a 1:1 reduction, so a 2-speed reduction covers both
/// gradeability and highway speed. Mass 0.15 kg per N·m peak (112 kg; an
/// assumption for a liquid-cooled PM machine with housing, about 6.7 N·m/kg).
/// Inertia: a 25 kg rotor of 0.12 m radius, `½ m r² = 0.18 kg·m²`.
const TRACTION_BASE: Design = Design {
    peak_torque_nm: 748.0,
    base_speed_radps: rpm(1800.0),
    max_speed_radps: rpm(6000.0),
    mass_kg_per_nm: 0.15,
    inertia_kgm2_per_nm: 0.18 / 748.0,
};

/// Generator base design, direct-coupled to a diesel governed at up to about
/// 2600 rpm: continuous power reached from 1500 rpm (base speed, where a
/// genset's diesel makes its best efficiency at high load) and held constant
/// to 2700 rpm (maximum speed, a margin over the governed speed). The base
/// member is rated 285 kW continuous, i.e. 1814 N·m continuous and 2722 N·m
/// peak: a large-torque, low-speed machine. Mass 0.15 kg per N·m of peak
/// (408 kg; an assumption for a PM machine, lighter than a wound-field
/// industrial alternator). Inertia: a 100 kg rotor of 0.2 m radius,
/// `½ m r² = 2 kg·m²`.
const GENERATOR_BASE_RATED_POWER_W: f64 = 285_000.0;
const GENERATOR_BASE_SPEED_RADPS: f64 = rpm(1500.0);
const GENERATOR_BASE: Design = Design {
    peak_torque_nm: PEAK_TO_RATED * GENERATOR_BASE_RATED_POWER_W / GENERATOR_BASE_SPEED_RADPS,
    base_speed_radps: GENERATOR_BASE_SPEED_RADPS,
    max_speed_radps: rpm(2700.0),
    mass_kg_per_nm: 0.15,
    inertia_kgm2_per_nm: 2.0
        / (PEAK_TO_RATED * GENERATOR_BASE_RATED_POWER_W / GENERATOR_BASE_SPEED_RADPS),
};

/// A validated, scaled machine with its inverter.
///
/// Calibration (same per-unit coefficients for both families): at rated
/// torque and base speed the machine loses 3.5 % copper, 1.8 % hysteresis and
/// friction, 0.9 % eddy and windage and 0.4 % constant, i.e. 6.6 % of rated
/// power, giving a machine efficiency of `1 / 1.066 = 0.938` there. The peak
/// machine-only efficiency over the envelope is 0.946 (near 1.5 times base
/// speed, at about rated torque); with the inverter it is about 0.93.
#[derive(Debug, Clone, PartialEq)]
pub struct Machine {
    stack_scale: f64,
    peak_torque_nm: f64,
    base_speed_radps: f64,
    max_speed_radps: f64,
    copper_coef: f64,
    hysteresis_coef: f64,
    eddy_coef: f64,
    constant_loss_w: f64,
    inverter_switching_w: f64,
    mass_kg: f64,
    inertia_kgm2: f64,
}

/// One quasi-static operating point. Invariant:
/// `dc_power_w == shaft_power_w + machine_loss_w + inverter_loss_w`, with
/// both losses at or above zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MachineOp {
    pub shaft_power_w: f64,
    pub machine_loss_w: f64,
    pub inverter_loss_w: f64,
    pub dc_power_w: f64,
}

impl Machine {
    fn from_design(d: Design, stack_scale: f64) -> Machine {
        let peak = d.peak_torque_nm * stack_scale;
        let rated_torque = peak / PEAK_TO_RATED;
        let rated_power = rated_torque * d.base_speed_radps;
        Machine {
            stack_scale,
            peak_torque_nm: peak,
            base_speed_radps: d.base_speed_radps,
            max_speed_radps: d.max_speed_radps,
            // k_cu T_r² = COPPER_PU P_r  =>  k_cu = COPPER_PU ω_b / T_r  (∝ 1/s).
            copper_coef: COPPER_PU * rated_power / (rated_torque * rated_torque),
            // k_h ω_b = HYSTERESIS_PU P_r  =>  k_h = HYSTERESIS_PU T_r  (∝ s).
            hysteresis_coef: HYSTERESIS_PU * rated_power / d.base_speed_radps,
            // k_e ω_b² = EDDY_PU P_r  =>  k_e = EDDY_PU T_r / ω_b  (∝ s).
            eddy_coef: EDDY_PU * rated_power / (d.base_speed_radps * d.base_speed_radps),
            constant_loss_w: CONSTANT_PU * rated_power,
            inverter_switching_w: INVERTER_SWITCHING_FRACTION * peak * d.base_speed_radps,
            mass_kg: d.mass_kg_per_nm * peak,
            inertia_kgm2: d.inertia_kgm2_per_nm * peak,
        }
    }

    /// A traction motor of the base family scaled by stack length so that
    /// its peak torque is `peak_torque_nm`.
    pub fn traction_motor(peak_torque_nm: f64) -> Result<Machine, ParamError> {
        let t = positive("peak_torque_nm", peak_torque_nm)?;
        Ok(Self::from_design(
            TRACTION_BASE,
            t / TRACTION_BASE.peak_torque_nm,
        ))
    }

    /// A generator of the base family scaled by stack length so that its
    /// continuous power (rated torque at and above base speed) is
    /// `rated_power_w`.
    pub fn generator(rated_power_w: f64) -> Result<Machine, ParamError> {
        let p = positive("rated_power_w", rated_power_w)?;
        Ok(Self::from_design(
            GENERATOR_BASE,
            p / GENERATOR_BASE_RATED_POWER_W,
        ))
    }

    /// Stack-length factor relative to the base design of the family.
    pub fn stack_scale(&self) -> f64 {
        self.stack_scale
    }

    pub fn max_speed_radps(&self) -> f64 {
        self.max_speed_radps
    }

    pub fn base_speed_radps(&self) -> f64 {
        self.base_speed_radps
    }

    /// Peak torque magnitude available at `speed_radps` (either direction of
    /// rotation, motoring or generating); zero above the maximum speed.
    #[inline]
    pub fn peak_torque_nm(&self, speed_radps: f64) -> f64 {
        let w = speed_radps.abs();
        if w > self.max_speed_radps || w.is_nan() {
            0.0
        } else if w <= self.base_speed_radps {
            self.peak_torque_nm
        } else {
            self.peak_torque_nm * self.base_speed_radps / w
        }
    }

    /// Continuous torque magnitude at `speed_radps`.
    #[inline]
    pub fn rated_torque_nm(&self, speed_radps: f64) -> f64 {
        self.peak_torque_nm(speed_radps) / PEAK_TO_RATED
    }

    /// Continuous power: rated torque times base speed, held to max speed.
    pub fn rated_power_w(&self) -> f64 {
        self.peak_torque_nm / PEAK_TO_RATED * self.base_speed_radps
    }

    /// Peak power: peak torque times base speed.
    pub fn peak_power_w(&self) -> f64 {
        self.peak_torque_nm * self.base_speed_radps
    }

    /// Copper loss at a torque, `k_cu T²`.
    #[inline]
    pub fn copper_loss_w(&self, torque_nm: f64) -> f64 {
        self.copper_coef * torque_nm * torque_nm
    }

    /// Machine (not inverter) loss at a point: copper, iron, windage,
    /// friction and constant terms.
    #[inline]
    pub fn machine_loss_w(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        let w = speed_radps.abs();
        self.copper_loss_w(torque_nm)
            + self.hysteresis_coef * w
            + self.eddy_coef * w * w
            + self.constant_loss_w
    }

    /// The quasi-static operating point at a shaft speed and torque. The
    /// point is evaluated as asked: callers keep torque within
    /// [`Machine::peak_torque_nm`] (the analytic losses extrapolate smoothly
    /// if they do not). At standstill with no torque the inverter is
    /// disabled and nothing is lost.
    #[inline]
    pub fn operate(&self, speed_radps: f64, torque_nm: f64) -> MachineOp {
        if torque_nm == 0.0 && speed_radps == 0.0 {
            return MachineOp {
                shaft_power_w: 0.0,
                machine_loss_w: 0.0,
                inverter_loss_w: 0.0,
                dc_power_w: 0.0,
            };
        }
        let shaft_power_w = torque_nm * speed_radps;
        let machine_loss_w = self.machine_loss_w(speed_radps, torque_nm);
        let ac_power_w = shaft_power_w + machine_loss_w;
        let inverter_loss_w =
            self.inverter_switching_w + INVERTER_CONDUCTION_FRACTION * ac_power_w.abs();
        MachineOp {
            shaft_power_w,
            machine_loss_w,
            inverter_loss_w,
            dc_power_w: ac_power_w + inverter_loss_w,
        }
    }

    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }

    pub fn inertia_kgm2(&self) -> f64 {
        self.inertia_kgm2
    }

    /// Total loss (machine plus inverter) at a point; for the TMTSF metric,
    /// which compares losses at actual torque with losses at rated torque.
    #[inline]
    pub fn total_loss_w(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        let op = self.operate(speed_radps, torque_nm);
        op.machine_loss_w + op.inverter_loss_w
    }

    /// Total loss at rated (continuous) torque at a speed: the denominator
    /// of the TMTSF, `P_elec(T_rate(ω), ω) - T_rate(ω) ω`.
    #[inline]
    pub fn rated_loss_w(&self, speed_radps: f64) -> f64 {
        self.total_loss_w(speed_radps, self.rated_torque_nm(speed_radps))
    }

    /// Electrical power delivered to the bus when generating a shaft power
    /// `shaft_input_w >= 0` at `speed_radps` (positive result = delivered),
    /// for the genset optimum search. Zero torque gives the negative of the
    /// spinning losses.
    #[inline]
    pub fn generated_power_w(&self, speed_radps: f64, shaft_input_w: f64) -> f64 {
        if speed_radps <= 0.0 {
            return 0.0;
        }
        -self
            .operate(speed_radps, -shaft_input_w / speed_radps)
            .dc_power_w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn dc_power_is_shaft_plus_losses_and_losses_are_not_negative() {
        let m = Machine::traction_motor(748.0).unwrap();
        for &w in &[0.0, 10.0, 188.0, 400.0, 628.0, -50.0] {
            for &t in &[-748.0, -200.0, 0.0, 1.0, 300.0, 748.0] {
                let op = m.operate(w, t);
                assert!(op.machine_loss_w >= 0.0 && op.inverter_loss_w >= 0.0);
                let sum = op.shaft_power_w + op.machine_loss_w + op.inverter_loss_w;
                assert!((op.dc_power_w - sum).abs() <= 1e-9 * sum.abs().max(1.0));
                assert_eq!(op.shaft_power_w, t * w);
            }
        }
    }

    #[test]
    fn efficiency_at_rated_torque_and_base_speed_matches_the_calibration() {
        // At T_r, ω_b the machine loss is (0.035 + 0.018 + 0.009 + 0.004) P_r
        // = 0.066 P_r, so η_machine = 1 / 1.066 = 0.938086. Inverter:
        // 0.002 · 1.5 P_r + 0.015 · 1.066 P_r = 0.01899 P_r, so the drive
        // efficiency is 1 / (1.066 + 0.01899) = 0.921668.
        let m = Machine::traction_motor(748.0).unwrap();
        let wb = 1800.0 * std::f64::consts::PI / 30.0;
        let tr = 748.0 / 1.5;
        let op = m.operate(wb, tr);
        let eta_m = op.shaft_power_w / (op.shaft_power_w + op.machine_loss_w);
        assert!((eta_m - 1.0 / 1.066).abs() < 1e-12);
        let eta = op.shaft_power_w / op.dc_power_w;
        assert!((eta - 1.0 / (1.066 + 0.002 * 1.5 + 0.015 * 1.066)).abs() < 1e-12);
        assert!((m.rated_power_w() - tr * wb).abs() < 1e-6);
    }

    #[test]
    fn peak_machine_efficiency_is_in_the_documented_range() {
        // A grid search over the envelope; the documented peak is 0.946.
        let m = Machine::traction_motor(748.0).unwrap();
        let mut best: f64 = 0.0;
        for i in 1..=300 {
            let w = m.max_speed_radps() * i as f64 / 300.0;
            for j in 1..=100 {
                let t = m.peak_torque_nm(w) * j as f64 / 100.0;
                let op = m.operate(w, t);
                best = best.max(op.shaft_power_w / (op.shaft_power_w + op.machine_loss_w));
            }
        }
        assert!((best - 0.9456).abs() < 0.001, "peak efficiency {best}");
    }

    #[test]
    fn envelope_is_constant_torque_then_constant_power_then_zero() {
        let m = Machine::traction_motor(748.0).unwrap();
        let wb = m.base_speed_radps();
        assert_eq!(m.peak_torque_nm(0.5 * wb), 748.0);
        // At twice base speed, constant power halves the torque.
        assert!((m.peak_torque_nm(2.0 * wb) - 374.0).abs() < 1e-9);
        assert!((m.rated_torque_nm(2.0 * wb) - 374.0 / 1.5).abs() < 1e-9);
        assert_eq!(m.peak_torque_nm(m.max_speed_radps() * 1.001), 0.0);
        assert!((m.max_speed_radps() - 6000.0 * std::f64::consts::PI / 30.0).abs() < 1e-9);
    }

    #[test]
    fn peak_torque_mass_and_inertia_scale_linearly_with_stack_length() {
        let a = Machine::traction_motor(748.0).unwrap();
        let b = Machine::traction_motor(941.0).unwrap();
        let s = 941.0 / 748.0;
        for &w in &[0.0, 100.0, 300.0, 600.0] {
            assert!(close(b.peak_torque_nm(w), s * a.peak_torque_nm(w), 1e-12));
        }
        assert!(close(b.stack_scale(), s, 1e-12));
        assert!(close(b.mass_kg(), s * a.mass_kg(), 1e-12));
        assert!(close(b.inertia_kgm2(), s * a.inertia_kgm2(), 1e-12));
        // 0.15 kg per N·m peak: 748 N·m weighs 112.2 kg.
        assert!(close(a.mass_kg(), 112.2, 1e-12));
    }

    #[test]
    fn copper_loss_coefficient_scales_inversely_and_the_map_scales_exactly() {
        let a = Machine::traction_motor(748.0).unwrap();
        let b = Machine::traction_motor(2.0 * 748.0).unwrap();
        // Same torque in a machine twice as long: half the copper loss.
        assert!(close(
            b.copper_loss_w(400.0),
            0.5 * a.copper_loss_w(400.0),
            1e-12
        ));
        // loss(s, sT, ω) = s · loss(1, T, ω) for the whole machine loss.
        for &(w, t) in &[(50.0, 700.0), (200.0, 300.0), (500.0, 100.0)] {
            assert!(close(
                b.machine_loss_w(w, 2.0 * t),
                2.0 * a.machine_loss_w(w, t),
                1e-12
            ));
            assert!(close(
                b.total_loss_w(w, 2.0 * t),
                2.0 * a.total_loss_w(w, t),
                1e-12
            ));
        }
    }

    #[test]
    fn generator_is_rated_at_the_requested_power_over_the_diesel_range() {
        let g = Machine::generator(285_000.0).unwrap();
        assert!(close(g.rated_power_w(), 285_000.0, 1e-12));
        // Continuous power is available from 1500 rpm to 2700 rpm.
        for rpm in [1500.0, 2100.0, 2700.0] {
            let w = rpm * std::f64::consts::PI / 30.0;
            assert!(close(g.rated_torque_nm(w) * w, 285_000.0, 1e-12));
        }
        // Rated torque below base speed: 285 kW / 157.08 rad/s = 1814.4 N·m.
        assert!(close(
            g.rated_torque_nm(62.83),
            285_000.0 / (1500.0 * std::f64::consts::PI / 30.0),
            1e-12
        ));
        let g2 = Machine::generator(142_500.0).unwrap();
        assert!(close(g2.mass_kg(), 0.5 * g.mass_kg(), 1e-12));
        // Generating 285 kW shaft at 1800 rpm delivers less to the bus.
        let w = 1800.0 * std::f64::consts::PI / 30.0;
        let p = g.generated_power_w(w, 285_000.0);
        assert!(p < 285_000.0 && p > 0.9 * 285_000.0);
    }

    #[test]
    fn generating_with_losses_above_shaft_power_draws_from_the_bus() {
        let m = Machine::traction_motor(748.0).unwrap();
        let op = m.operate(600.0, -0.1);
        assert!(op.dc_power_w > 0.0);
        assert!(op.shaft_power_w < 0.0);
    }

    #[test]
    fn rated_loss_for_the_thermal_stress_factor() {
        // At base speed: machine 0.066 P_r, inverter 0.002 · 1.5 P_r +
        // 0.015 · 1.066 P_r, total 0.08499 P_r with P_r = 498.67 · 188.50 W.
        let m = Machine::traction_motor(748.0).unwrap();
        let wb = m.base_speed_radps();
        let pr = 748.0 / 1.5 * wb;
        assert!(close(
            m.rated_loss_w(wb),
            (0.066 + 0.003 + 0.015 * 1.066) * pr,
            1e-12
        ));
        let op = m.operate(wb, m.rated_torque_nm(wb));
        assert!(close(
            m.rated_loss_w(wb),
            op.dc_power_w - op.shaft_power_w,
            1e-12
        ));
    }

    proptest::proptest! {
        #[test]
        fn energy_identity_holds_for_any_point(
            peak in 100.0f64..3000.0,
            w in -700.0f64..700.0,
            frac in -1.2f64..1.2,
        ) {
            for m in [Machine::traction_motor(peak).unwrap(), Machine::generator(peak * 300.0).unwrap()] {
                let t = frac * m.peak_torque_nm(w);
                let op = m.operate(w, t);
                proptest::prop_assert!(op.machine_loss_w >= 0.0 && op.inverter_loss_w >= 0.0);
                let sum = op.shaft_power_w + op.machine_loss_w + op.inverter_loss_w;
                proptest::prop_assert!((op.dc_power_w - sum).abs() <= 1e-12 * sum.abs().max(1.0));
            }
        }
    }

    #[test]
    fn bad_parameters_are_refused_naming_the_field() {
        assert_eq!(
            Machine::traction_motor(0.0).unwrap_err().field,
            "peak_torque_nm"
        );
        assert_eq!(
            Machine::traction_motor(f64::NAN).unwrap_err().field,
            "peak_torque_nm"
        );
        assert_eq!(Machine::generator(-1.0).unwrap_err().field, "rated_power_w");
    }
}
