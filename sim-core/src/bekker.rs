//! Bekker-Wong terramechanics: the equations of a wheel or a track on soil.
//!
//! This module owns the closed-form single-element equations (one wheel or
//! one track, carrying load W): Bekker's pressure-sinkage law, rigid-wheel
//! sinkage and compaction resistance, the rigid/elastic test of a pneumatic
//! tire against the critical ground pressure, bulldozing resistance, and the
//! Janosi-Hanamoto shear law integrated over the contact patch to give thrust
//! against slip. Equation numbers refer to Wong, *Theory of Ground Vehicles*,
//! 4th ed. (2008), chapter 2. Vehicle-level sums (several wheels, driven
//! axles, tire hysteresis) live in `terrain`.
//!
//! Inputs are assumed validated (a valid [`Soil`] and positive dimensions);
//! every function still returns a finite number for any finite input, so a
//! simulation step cannot produce NaN here.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use crate::soils::Soil;

/// Equivalent stiffness kc/b + kφ of Bekker's law for a plate of width b.
#[inline]
fn stiffness(soil: &Soil, width_m: f64) -> f64 {
    soil.kc_n_per_m_pow_n_plus_1 / width_m + soil.kphi_n_per_m_pow_n_plus_2
}

/// Bekker's pressure-sinkage law p = (kc/b + kφ) zⁿ, in Pa.
pub fn pressure_pa(soil: &Soil, width_m: f64, sinkage_m: f64) -> f64 {
    stiffness(soil, width_m) * sinkage_m.max(0.0).powf(soil.sinkage_exponent)
}

/// Sinkage of a plate of width b pressed with a uniform pressure p, the
/// inverse of [`pressure_pa`]: z = (p / (kc/b + kφ))^(1/n) (Wong 2.47).
pub fn sinkage_under_pressure_m(soil: &Soil, width_m: f64, pressure_pa: f64) -> f64 {
    (pressure_pa.max(0.0) / stiffness(soil, width_m)).powf(1.0 / soil.sinkage_exponent)
}

/// Sinkage of a rigid wheel, Bekker's closed form (Wong 2.64):
/// z₀ = [3W / ((3 − n)(kc + b kφ)√D)]^(2/(2n+1)).
pub fn rigid_wheel_sinkage_m(soil: &Soil, load_n: f64, diameter_m: f64, width_m: f64) -> f64 {
    let n = soil.sinkage_exponent;
    let k_b = width_m * stiffness(soil, width_m);
    (3.0 * load_n.max(0.0) / ((3.0 - n) * k_b * diameter_m.sqrt())).powf(2.0 / (2.0 * n + 1.0))
}

/// Compaction resistance of a wheel or track of width b sunk to z: the work
/// of making a rut of depth z per metre travelled, R_c = b (kc/b + kφ)
/// z^(n+1) / (n + 1) (Wong 2.50 and 2.65).
pub fn compaction_resistance_n(soil: &Soil, width_m: f64, sinkage_m: f64) -> f64 {
    let n = soil.sinkage_exponent;
    width_m * stiffness(soil, width_m) * sinkage_m.max(0.0).powf(n + 1.0) / (n + 1.0)
}

/// Compaction resistance of a rigid wheel written directly in its load, the
/// form Bekker published (Wong 2.66):
/// R_c = (3W/√D)^((2n+2)/(2n+1)) / [(3 − n)^((2n+2)/(2n+1)) (n + 1) (kc + b kφ)^(1/(2n+1))].
/// It equals [`compaction_resistance_n`] at [`rigid_wheel_sinkage_m`]; both
/// are kept because the tests check one against the other.
pub fn rigid_wheel_compaction_resistance_n(
    soil: &Soil,
    load_n: f64,
    diameter_m: f64,
    width_m: f64,
) -> f64 {
    let n = soil.sinkage_exponent;
    let e = (2.0 * n + 2.0) / (2.0 * n + 1.0);
    let k_b = width_m * stiffness(soil, width_m);
    (3.0 * load_n.max(0.0) / diameter_m.sqrt()).powf(e)
        / ((3.0 - n).powf(e) * (n + 1.0) * k_b.powf(1.0 / (2.0 * n + 1.0)))
}

/// Critical ground pressure of a tire (Wong 2.70): the pressure under a rigid
/// wheel of the tire's size at the bottom of its rut,
/// p_gcr = (kc/b + kφ)^(1/(2n+1)) [3W / ((3 − n) b √D)]^(2n/(2n+1)).
/// A tire whose inflation plus carcass pressure exceeds it rolls as a rigid
/// wheel; below it the tire flattens and presses with its own pressure.
pub fn critical_ground_pressure_pa(soil: &Soil, load_n: f64, diameter_m: f64, width_m: f64) -> f64 {
    let n = soil.sinkage_exponent;
    let m = 2.0 * n + 1.0;
    stiffness(soil, width_m).powf(1.0 / m)
        * (3.0 * load_n.max(0.0) / ((3.0 - n) * width_m * diameter_m.sqrt())).powf(2.0 * n / m)
}

/// Terzaghi-type bearing-capacity coefficients (K_c, K_γ) of Bekker's
/// bulldozing formula: K_c = (N_c − tan φ) cos²φ, K_γ = (2 N_γ / tan φ + 1) cos²φ.
///
/// Wong reads N_c and N_γ off Terzaghi's chart; here they are the closed forms
/// N_q = e^(π tan φ) tan²(π/4 + φ/2) and N_c = (N_q − 1) cot φ (Prandtl-Reissner)
/// and N_γ = 2 (N_q + 1) tan φ (Vesic), which agree with the chart within its
/// reading accuracy and have finite limits as φ → 0 (N_c → π + 2).
pub fn bulldozing_coefficients(soil: &Soil) -> (f64, f64) {
    let phi = soil.friction_angle_deg.to_radians();
    let tan_phi = phi.tan();
    let nq = (PI * tan_phi).exp() * (FRAC_PI_4 + phi / 2.0).tan().powi(2);
    let nc = if tan_phi > 1e-9 {
        (nq - 1.0) / tan_phi
    } else {
        PI + 2.0
    };
    let cos2 = phi.cos().powi(2);
    // 2 N_γ / tan φ with N_γ = 2 (N_q + 1) tan φ simplifies to 4 (N_q + 1),
    // which avoids dividing by tan φ near zero.
    ((nc - tan_phi) * cos2, (4.0 * (nq + 1.0) + 1.0) * cos2)
}

/// Bekker's bulldozing resistance of a wheel pushing the soil ahead of it
/// (Wong 2.74):
/// R_b = b sin(α + φ) / (2 sin α cos φ) · (2 z c K_c + γ z² K_γ)
///       + l₀³ γ (π/2 − φ) / 3 + c l₀² [1 + tan(π/4 + φ/2)],
/// with α = acos(1 − 2z/D) the entry angle and l₀ = z tan²(π/4 − φ/2) the
/// length of the ruptured zone. α is held at or below 90° (z ≤ D/2), past
/// which the wheel is buried and the formula has no meaning. This is the
/// bare formula; [`wheel_on_soil`] phases it in with sinkage, see
/// [`bulldozing_share`].
pub fn bulldozing_resistance_n(soil: &Soil, width_m: f64, diameter_m: f64, sinkage_m: f64) -> f64 {
    let z = sinkage_m.max(0.0);
    if z <= 0.0 {
        return 0.0;
    }
    let phi = soil.friction_angle_deg.to_radians();
    let c = soil.cohesion_pa;
    let gamma = soil.unit_weight_n_per_m3;
    let (kc, kg) = bulldozing_coefficients(soil);
    let alpha = (1.0 - 2.0 * z / diameter_m).clamp(0.0, 1.0).acos();
    let sin_alpha = alpha.sin();
    if sin_alpha <= 0.0 {
        return 0.0;
    }
    let l0 = z * (FRAC_PI_4 - phi / 2.0).tan().powi(2);
    width_m * (alpha + phi).sin() / (2.0 * sin_alpha * phi.cos())
        * (2.0 * z * c * kc + gamma * z * z * kg)
        + l0.powi(3) * gamma * (FRAC_PI_2 - phi) / 3.0
        + c * l0 * l0 * (1.0 + (FRAC_PI_4 + phi / 2.0).tan())
}

/// Sinkage, as a fraction of the wheel diameter, below which bulldozing is
/// left out, and the fraction at which it is counted in full.
pub const BULLDOZING_ONSET_SINKAGE_RATIO: (f64, f64) = (1.0 / 40.0, 1.0 / 20.0);

/// Share of Bekker's bulldozing resistance a wheel at sinkage z meets: 0 up
/// to z = D/40, rising linearly to 1 at z = D/20.
///
/// Bekker's formula treats the front of the wheel as a blade of height z. At
/// shallow sinkage its 1/sin α factor makes it fall off only as √z, so on a
/// cohesive soil (lean clay, c = 69 kPa) it gives several kN per wheel at a
/// rut of 2 mm, which no tire measurement shows: bulldozing is a deep-rut
/// effect. The onset band is an assumption (2.5 % to 5 % of the diameter, 3
/// to 6 cm for a 1.18 m tire); a ramp rather than a step keeps the motion
/// resistance continuous in the normal force, which changes with grade.
pub fn bulldozing_share(diameter_m: f64, sinkage_m: f64) -> f64 {
    let (lo, hi) = BULLDOZING_ONSET_SINKAGE_RATIO;
    let ratio = sinkage_m / diameter_m;
    if ratio.is_nan() {
        return 0.0;
    }
    ((ratio - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// Janosi-Hanamoto shear stress τ = (c + p tan φ)(1 − e^(−j/K)) at normal
/// pressure p and shear displacement j (Wong 2.29).
pub fn shear_stress_pa(soil: &Soil, normal_pressure_pa: f64, shear_displacement_m: f64) -> f64 {
    let j = shear_displacement_m.max(0.0);
    (soil.cohesion_pa + normal_pressure_pa.max(0.0) * soil.tan_phi())
        * -(-j / soil.shear_deformation_modulus_m).exp_m1()
}

/// Maximum thrust F_max = A c + W tan φ, the Mohr-Coulomb limit of the soil
/// under a contact patch of area A carrying W (Wong 2.57, j → ∞).
pub fn max_thrust_n(soil: &Soil, contact_area_m2: f64, load_n: f64) -> f64 {
    contact_area_m2.max(0.0) * soil.cohesion_pa + load_n.max(0.0) * soil.tan_phi()
}

/// Thrust at slip i of a contact patch of length l with uniform pressure,
/// the Janosi-Hanamoto law integrated along the patch where the shear
/// displacement grows as j = i x (Wong 2.56):
/// F = F_max [1 − K/(i l) (1 − e^(−i l/K))].
/// Slip is clamped to [0, 1] (NaN counts as 0); thrust rises monotonically
/// with slip and tends to F_max only as i l / K grows without bound.
pub fn thrust_n(
    soil: &Soil,
    contact_area_m2: f64,
    contact_length_m: f64,
    load_n: f64,
    slip: f64,
) -> f64 {
    let slip = if slip.is_nan() {
        0.0
    } else {
        slip.clamp(0.0, 1.0)
    };
    let x = slip * contact_length_m.max(0.0) / soil.shear_deformation_modulus_m;
    let fraction = if x > 1e-12 {
        1.0 + (-x).exp_m1() / x
    } else {
        // Series of 1 − (1 − e^(−x))/x: x/2 − x²/6, exact to rounding here.
        x / 2.0
    };
    max_thrust_n(soil, contact_area_m2, load_n) * fraction
}

/// How a pneumatic tire behaves on a given soil under a given load.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TireMode {
    /// Inflation plus carcass pressure exceeds the critical ground pressure:
    /// the tire keeps its round shape and sinks like a rigid wheel.
    Rigid,
    /// The tire flattens; its contact pressure is inflation plus carcass
    /// pressure.
    Elastic,
}

/// A single wheel as Bekker sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wheel {
    pub diameter_m: f64,
    pub width_m: f64,
    /// `None` for a rigid (steel) wheel.
    pub tire: Option<Tire>,
}

/// The pressures and section of a pneumatic tire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tire {
    pub inflation_pressure_pa: f64,
    /// Pressure equivalent of the carcass stiffness, added to the inflation
    /// pressure to give the tire's ground pressure when it flattens.
    pub carcass_pressure_pa: f64,
    /// Section height, the most the tire can deflect before the rim bottoms.
    pub section_height_m: f64,
}

/// One running-gear element (a wheel or a track) on soil: its sinkage,
/// contact patch and the forces of Bekker's model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoilContact {
    pub load_n: f64,
    /// `None` for rigid wheels and tracks.
    pub tire_mode: Option<TireMode>,
    pub sinkage_m: f64,
    /// Sinkage beyond which the model no longer holds and the element is
    /// immobilized: D/6 for wheels, the belly clearance for tracks.
    pub sinkage_limit_m: f64,
    /// Mean pressure on the contact patch (load over area).
    pub ground_pressure_pa: f64,
    pub contact_length_m: f64,
    pub contact_area_m2: f64,
    pub compaction_resistance_n: f64,
    pub bulldozing_resistance_n: f64,
    pub max_thrust_n: f64,
}

impl SoilContact {
    /// Soil motion resistance: compaction plus bulldozing.
    pub fn motion_resistance_n(&self) -> f64 {
        self.compaction_resistance_n + self.bulldozing_resistance_n
    }

    /// Sinkage at or past the model's validity limit: the element is stuck,
    /// a result and not an error.
    pub fn sinkage_immobilized(&self) -> bool {
        self.sinkage_m >= self.sinkage_limit_m
    }

    /// Thrust at slip `slip` (0..1), see [`thrust_n`].
    pub fn thrust_n(&self, soil: &Soil, slip: f64) -> f64 {
        thrust_n(
            soil,
            self.contact_area_m2,
            self.contact_length_m,
            self.load_n,
            slip,
        )
    }

    /// Drawbar pull at slip `slip`: thrust less soil motion resistance
    /// (negative when the element cannot pull itself along).
    pub fn drawbar_pull_n(&self, soil: &Soil, slip: f64) -> f64 {
        self.thrust_n(soil, slip) - self.motion_resistance_n()
    }
}

/// A wheel carrying `load_n` on `soil`.
///
/// A rigid wheel (or a tire stiffer than the critical ground pressure) sinks
/// to Bekker's z₀ and touches the soil along the arc from the entry angle to
/// the bottom, l = (D/2) acos(1 − 2z/D). A tire in elastic mode presses with
/// p_g = p_i + p_c over a flat patch of area W/p_g and length W/(b p_g),
/// unless that would deflect it past its section height, in which case the
/// patch stops growing and the pressure rises to W/(b l_max). Sinkage follows
/// from that pressure through Bekker's law. Bulldozing is counted by
/// [`bulldozing_share`] of the sinkage.
pub fn wheel_on_soil(soil: &Soil, wheel: &Wheel, load_n: f64) -> SoilContact {
    let load_n = load_n.max(0.0);
    let d = wheel.diameter_m;
    let b = wheel.width_m;
    let elastic = wheel.tire.and_then(|t| {
        let pg = t.inflation_pressure_pa + t.carcass_pressure_pa;
        (pg < critical_ground_pressure_pa(soil, load_n, d, b)).then_some((t, pg))
    });
    let (tire_mode, sinkage_m, contact_length_m, ground_pressure_pa) = match elastic {
        Some((tire, pg)) => {
            let h = tire.section_height_m.min(d / 2.0);
            let l_max = 2.0 * (d * h - h * h).max(0.0).sqrt();
            let l_flat = load_n / (b * pg);
            let (l, p) = if l_flat <= l_max || l_max <= 0.0 {
                (l_flat, pg)
            } else {
                (l_max, load_n / (b * l_max))
            };
            (
                Some(TireMode::Elastic),
                sinkage_under_pressure_m(soil, b, p),
                l,
                p,
            )
        }
        None => {
            let z = rigid_wheel_sinkage_m(soil, load_n, d, b);
            let l = d / 2.0 * (1.0 - 2.0 * z / d).clamp(-1.0, 1.0).acos();
            let p = if l > 0.0 { load_n / (b * l) } else { 0.0 };
            (wheel.tire.map(|_| TireMode::Rigid), z, l, p)
        }
    };
    let area = b * contact_length_m;
    // Most shallow ruts meet no bulldozing; skip its dozen trig calls then.
    let share = bulldozing_share(d, sinkage_m);
    let bulldozing = if share > 0.0 {
        share * bulldozing_resistance_n(soil, b, d, sinkage_m)
    } else {
        0.0
    };
    SoilContact {
        load_n,
        tire_mode,
        sinkage_m,
        sinkage_limit_m: d / 6.0,
        ground_pressure_pa,
        contact_length_m,
        contact_area_m2: area,
        compaction_resistance_n: compaction_resistance_n(soil, b, sinkage_m),
        bulldozing_resistance_n: bulldozing,
        max_thrust_n: max_thrust_n(soil, area, load_n),
    }
}

/// One track of contact length l and width b carrying `load_n` with uniform
/// pressure W/(b l) (Wong 2.48-2.57). Tracks present no wheel front to the
/// soil, so bulldozing is not included (Wong notes it matters for tracks only
/// in deep snow); the validity limit is the belly clearance, past which the
/// hull rests on the soil.
pub fn track_on_soil(
    soil: &Soil,
    contact_length_m: f64,
    width_m: f64,
    ground_clearance_m: f64,
    load_n: f64,
) -> SoilContact {
    let load_n = load_n.max(0.0);
    let area = contact_length_m * width_m;
    let p = load_n / area;
    let z = sinkage_under_pressure_m(soil, width_m, p);
    SoilContact {
        load_n,
        tire_mode: None,
        sinkage_m: z,
        sinkage_limit_m: ground_clearance_m,
        ground_pressure_pa: p,
        contact_length_m,
        contact_area_m2: area,
        compaction_resistance_n: compaction_resistance_n(soil, width_m, z),
        bulldozing_resistance_n: 0.0,
        max_thrust_n: max_thrust_n(soil, area, load_n),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A made-up soil with n = 1 so that the powers can be done by hand:
    /// kc = 20 kN/m², kφ = 800 kN/m³, c = 1 kPa, φ = 30°, K = 2 cm,
    /// γ = 15 kN/m³. For b = 0.5 m, kc/b + kφ = 40 000 + 800 000 = 840 000 N/m³.
    fn linear_soil() -> Soil {
        Soil {
            name: "linear".into(),
            sinkage_exponent: 1.0,
            kc_n_per_m_pow_n_plus_1: 20_000.0,
            kphi_n_per_m_pow_n_plus_2: 800_000.0,
            cohesion_pa: 1000.0,
            friction_angle_deg: 30.0,
            shear_deformation_modulus_m: 0.02,
            unit_weight_n_per_m3: 15_000.0,
        }
    }

    /// n = 0.5, kc = 0, kφ = 1 MN/m^2.5: the rigid-wheel exponent 2/(2n+1) is 1.
    fn root_soil() -> Soil {
        Soil {
            name: "root".into(),
            sinkage_exponent: 0.5,
            kc_n_per_m_pow_n_plus_1: 0.0,
            kphi_n_per_m_pow_n_plus_2: 1.0e6,
            ..linear_soil()
        }
    }

    fn close(actual: f64, expected: f64, tol: f64) {
        assert!(
            (actual - expected).abs() <= tol,
            "got {actual}, expected {expected} ± {tol}"
        );
    }

    fn preset(name: &str) -> Soil {
        crate::soils::soil_by_name(name).unwrap()
    }

    #[test]
    fn pressure_sinkage_law() {
        // Linear soil, b = 0.5, z = 0.05: p = 840 000 × 0.05 = 42 000 Pa.
        close(pressure_pa(&linear_soil(), 0.5, 0.05), 42_000.0, 1e-6);
        // Root soil, any b, z = 0.04: p = 1e6 × √0.04 = 200 000 Pa.
        close(pressure_pa(&root_soil(), 0.4, 0.04), 200_000.0, 1e-6);
        // And back: z = (200 000 / 1e6)² = 0.04 m.
        close(
            sinkage_under_pressure_m(&root_soil(), 0.4, 200_000.0),
            0.04,
            1e-12,
        );
    }

    #[test]
    fn rigid_wheel_sinkage_closed_form() {
        // Linear soil, W = 10 kN, D = 1 m, b = 0.5 m:
        // z₀ = [3 × 10 000 / ((3 − 1)(20 000 + 0.5 × 800 000) × 1)]^(2/3)
        //    = (30 000 / 840 000)^(2/3) = 0.035714^(2/3) = 0.108450 m.
        close(
            rigid_wheel_sinkage_m(&linear_soil(), 10_000.0, 1.0, 0.5),
            0.108450,
            1e-6,
        );
        // Root soil, W = 5 kN, D = 1 m, b = 0.4 m:
        // z₀ = [15 000 / (2.5 × 0.4 × 1e6 × 1)]^1 = 0.015 m.
        close(
            rigid_wheel_sinkage_m(&root_soil(), 5000.0, 1.0, 0.4),
            0.015,
            1e-12,
        );
    }

    #[test]
    fn compaction_resistance_both_forms() {
        // Linear soil: R_c = b k z²/2 = 0.5 × 840 000 × 0.108450² / 2 = 2469.88 N.
        let z = rigid_wheel_sinkage_m(&linear_soil(), 10_000.0, 1.0, 0.5);
        close(
            compaction_resistance_n(&linear_soil(), 0.5, z),
            2469.88,
            0.01,
        );
        // Bekker's form in W: (30 000)^(4/3) / (2^(4/3) × 2 × 420 000^(1/3))
        // = 930 796 / (2.519 84 × 2 × 74.8887) = 2469.88 N.
        close(
            rigid_wheel_compaction_resistance_n(&linear_soil(), 10_000.0, 1.0, 0.5),
            2469.88,
            0.01,
        );
        // Root soil: R_c = 0.4 × 1e6 × 0.015^1.5 / 1.5 = 400 000 × 0.001 837 12 / 1.5
        // = 489.898 N.
        close(
            compaction_resistance_n(&root_soil(), 0.4, 0.015),
            489.898,
            1e-3,
        );
        close(
            rigid_wheel_compaction_resistance_n(&root_soil(), 5000.0, 1.0, 0.4),
            489.898,
            1e-3,
        );
        // The two forms also agree on a real soil with a fractional exponent.
        let s = preset("sandy_loam_15");
        let z = rigid_wheel_sinkage_m(&s, 25_000.0, 1.18, 0.395);
        close(
            compaction_resistance_n(&s, 0.395, z),
            rigid_wheel_compaction_resistance_n(&s, 25_000.0, 1.18, 0.395),
            1e-6,
        );
    }

    #[test]
    fn critical_ground_pressure_is_the_rut_bottom_pressure() {
        // Linear soil, W = 10 kN, D = 1, b = 0.5:
        // p_gcr = 840 000^(1/3) × [30 000 / (2 × 0.5 × 1)]^(2/3)
        //       = 94.354 × 965.489 = 91 097.7 Pa,
        // which is also k z₀ = 840 000 × 0.108450 = 91 097.7 Pa.
        close(
            critical_ground_pressure_pa(&linear_soil(), 10_000.0, 1.0, 0.5),
            91_097.7,
            0.1,
        );
    }

    #[test]
    fn pneumatic_tire_rigid_and_elastic_modes() {
        let tire = |inflation_pa: f64| Wheel {
            diameter_m: 1.0,
            width_m: 0.5,
            tire: Some(Tire {
                inflation_pressure_pa: inflation_pa,
                carcass_pressure_pa: 10_000.0,
                section_height_m: 0.3,
            }),
        };
        // 200 + 10 kPa is above p_gcr = 91.1 kPa: rigid, z = z₀ = 0.108450 m.
        let hard = wheel_on_soil(&linear_soil(), &tire(200_000.0), 10_000.0);
        assert_eq!(hard.tire_mode, Some(TireMode::Rigid));
        close(hard.sinkage_m, 0.108450, 1e-6);
        // Contact arc (D/2) acos(1 − 2 × 0.108450) = 0.5 × acos(0.783 10) = 0.5 × 0.671 16
        // = 0.335 58 m.
        close(hard.contact_length_m, 0.33558, 1e-5);
        // 40 + 10 kPa is below it: elastic, p_g = 50 kPa,
        // z = 50 000 / 840 000 = 0.059 524 m, patch length 10 000 / (0.5 × 50 000)
        // = 0.4 m (within the 2√(0.3 − 0.09) = 0.9165 m a 0.3 m section allows),
        // R_c = 0.5 × 840 000 × 0.059 524² / 2 = 744.05 N.
        let soft = wheel_on_soil(&linear_soil(), &tire(40_000.0), 10_000.0);
        assert_eq!(soft.tire_mode, Some(TireMode::Elastic));
        close(soft.sinkage_m, 0.059524, 1e-6);
        close(soft.contact_length_m, 0.4, 1e-12);
        close(soft.compaction_resistance_n, 744.05, 0.01);
        // Max thrust A c + W tan φ = 0.2 × 1000 + 10 000 × 0.577 35 = 5973.50 N.
        close(soft.max_thrust_n, 5973.50, 0.01);
        // A tire at 1 kPa would need a 20 m patch; it bottoms at 0.9165 m, so
        // p = 10 000 / (0.5 × 0.916 52) = 21 822 Pa and z = 0.025 979 m.
        let flat = wheel_on_soil(&linear_soil(), &tire(1000.0), 10_000.0);
        close(flat.contact_length_m, 0.916515, 1e-6);
        close(flat.sinkage_m, 21_821.8 / 840_000.0, 1e-6);
        // The rigid wheel (no tire) has no tire mode.
        let steel = Wheel {
            tire: None,
            ..tire(0.0)
        };
        assert_eq!(
            wheel_on_soil(&linear_soil(), &steel, 10_000.0).tire_mode,
            None
        );
    }

    #[test]
    fn bulldozing_resistance_closed_form() {
        // Linear soil (φ 30°, c 1 kPa, γ 15 kN/m³), b 0.5, D 1, z 0.1:
        // N_q = e^(π tan 30°) tan² 60° = 6.1337 × 3 = 18.401,
        // N_c = 17.401 / 0.577 35 = 30.140, N_γ = 2 × 19.401 × 0.577 35 = 22.402;
        // K_c = (30.140 − 0.577) × 0.75 = 22.172, K_γ = (2 × 22.402/0.577 35 + 1) × 0.75 = 58.953.
        let (kc, kg) = bulldozing_coefficients(&linear_soil());
        close(kc, 22.1717, 1e-4);
        close(kg, 58.9534, 1e-4);
        // α = acos(0.8) = 36.87°, l₀ = 0.1 tan² 30° = 0.033 33 m;
        // term 1 = 0.5 sin 66.87° / (2 × 0.6 × 0.866 03) × (2 × 0.1 × 1000 × 22.172
        //          + 15 000 × 0.01 × 58.953) = 0.442 57 × 13 277.3 = 5874.56 N,
        // term 2 = 0.033 33³ × 15 000 × (π/6) / 3 = 0.194 N,
        // term 3 = 1000 × 0.033 33² × (1 + tan 60°) = 3.036 N; sum 5877.79 N.
        close(
            bulldozing_resistance_n(&linear_soil(), 0.5, 1.0, 0.1),
            5877.79,
            0.01,
        );
        assert_eq!(bulldozing_resistance_n(&linear_soil(), 0.5, 1.0, 0.0), 0.0);
    }

    #[test]
    fn bulldozing_is_phased_in_between_d_40_and_d_20() {
        // D = 1.2 m: nothing up to 0.03 m, half at 0.045 m, all from 0.06 m.
        assert_eq!(bulldozing_share(1.2, 0.0), 0.0);
        assert_eq!(bulldozing_share(1.2, 0.03), 0.0);
        close(bulldozing_share(1.2, 0.045), 0.5, 1e-12);
        assert_eq!(bulldozing_share(1.2, 0.06), 1.0);
        assert_eq!(bulldozing_share(1.2, 0.5), 1.0);
        // An FMTV tire at 480 kPa on lean clay sinks about 2 mm: no bulldozing,
        // where the bare formula would give several kN.
        let soil = preset("lean_clay_22");
        let wheel = Wheel {
            diameter_m: 1.18,
            width_m: 0.395,
            tire: None,
        };
        let c = wheel_on_soil(&soil, &wheel, 25_833.0);
        assert!(c.sinkage_m < 0.01, "{}", c.sinkage_m);
        assert_eq!(c.bulldozing_resistance_n, 0.0);
        assert!(bulldozing_resistance_n(&soil, 0.395, 1.18, c.sinkage_m) > 1000.0);
    }

    #[test]
    fn janosi_hanamoto_shear_and_thrust() {
        // τ at p = 50 kPa, j = K: (1000 + 50 000 × 0.577 35)(1 − e^−1)
        // = 29 867.5 × 0.632 12 = 18 879.9 Pa.
        close(
            shear_stress_pa(&linear_soil(), 50_000.0, 0.02),
            18_879.87,
            0.01,
        );
        // A 0.2 m², l 0.4 m, W 10 kN, slip 0.25: i l / K = 0.25 × 0.4 / 0.02 = 5,
        // F = 5973.50 × [1 − (1 − e^−5)/5] = 5973.50 × 0.801 35 = 4786.85 N.
        close(
            thrust_n(&linear_soil(), 0.2, 0.4, 10_000.0, 0.25),
            4786.85,
            0.01,
        );
        close(max_thrust_n(&linear_soil(), 0.2, 10_000.0), 5973.50, 0.01);
        assert_eq!(thrust_n(&linear_soil(), 0.2, 0.4, 10_000.0, 0.0), 0.0);
    }

    #[test]
    fn track_sinkage_and_resistance() {
        // One track 4 m × 0.5 m carrying 100 kN: p = 50 kPa,
        // z = 50 000 / 840 000 = 0.059 524 m, R_c = 0.5 × 840 000 × z² / 2 = 744.05 N.
        let t = track_on_soil(&linear_soil(), 4.0, 0.5, 0.4, 100_000.0);
        close(t.sinkage_m, 0.059524, 1e-6);
        close(t.compaction_resistance_n, 744.05, 0.01);
        assert_eq!(t.bulldozing_resistance_n, 0.0);
        assert!(!t.sinkage_immobilized());
        // Max thrust: 2 m² × 1000 + 100 000 × 0.577 35 = 59 735.0 N.
        close(t.max_thrust_n, 59_735.03, 0.01);
    }

    #[test]
    fn sinkage_rises_with_load_and_falls_with_width() {
        for soil in crate::soils::soil_presets() {
            let z = |w: f64, b: f64| rigid_wheel_sinkage_m(&soil, w, 1.18, b);
            assert!(z(30_000.0, 0.4) > z(20_000.0, 0.4), "{}", soil.name);
            assert!(z(20_000.0, 0.6) < z(20_000.0, 0.4), "{}", soil.name);
            let t = |w: f64, b: f64| track_on_soil(&soil, 3.0, b, 0.4, w).sinkage_m;
            assert!(t(60_000.0, 0.5) > t(40_000.0, 0.5), "{}", soil.name);
            assert!(t(40_000.0, 0.7) < t(40_000.0, 0.5), "{}", soil.name);
        }
    }

    #[test]
    fn thrust_rises_with_slip_toward_the_maximum() {
        let soil = preset("lete_sand");
        let wheel = Wheel {
            diameter_m: 1.18,
            width_m: 0.395,
            tire: None,
        };
        let c = wheel_on_soil(&soil, &wheel, 25_000.0);
        let mut last = 0.0;
        for k in 1..=100 {
            let f = c.thrust_n(&soil, f64::from(k) / 100.0);
            assert!(f > last, "thrust fell at slip {k} %");
            assert!(f < c.max_thrust_n);
            last = f;
        }
        // At 100 % slip i l/K is about 0.2 m / 0.012 m ≈ 17, so thrust is
        // within 1/17 ≈ 6 % of the maximum.
        assert!(last > 0.93 * c.max_thrust_n);
    }

    #[test]
    fn drawbar_pull_is_higher_on_lete_sand_than_on_dry_sand() {
        let wheel = Wheel {
            diameter_m: 1.18,
            width_m: 0.395,
            tire: None,
        };
        let dp = |name: &str| {
            let soil = preset(name);
            wheel_on_soil(&soil, &wheel, 25_000.0).drawbar_pull_n(&soil, 0.2)
        };
        // LETE sand is far stiffer (kφ 5301 against 1528 kN/m^(n+2)), so the
        // wheel sinks less and pulls more.
        assert!(dp("lete_sand") > dp("dry_sand") + 1000.0);
    }

    #[test]
    fn every_output_is_finite_for_extreme_inputs() {
        let wheel = Wheel {
            diameter_m: 1.18,
            width_m: 0.395,
            tire: Some(Tire {
                inflation_pressure_pa: 100_000.0,
                carcass_pressure_pa: 0.0,
                section_height_m: 0.33,
            }),
        };
        for soil in crate::soils::soil_presets() {
            for load in [0.0, 1e-9, 1.0, 1e5, 1e9] {
                for c in [
                    wheel_on_soil(&soil, &wheel, load),
                    track_on_soil(&soil, 3.0, 0.5, 0.4, load),
                ] {
                    for slip in [0.0, 1e-15, 0.5, 1.0, f64::NAN] {
                        assert!(
                            c.drawbar_pull_n(&soil, slip).is_finite(),
                            "{} {load}",
                            soil.name
                        );
                    }
                    assert!(c.sinkage_m.is_finite() && c.ground_pressure_pa.is_finite());
                }
            }
        }
    }
}
