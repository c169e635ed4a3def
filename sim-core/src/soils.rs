//! Soil parameters for the Bekker terramechanics model, and the named presets.
//!
//! A [`Soil`] holds the Bevameter parameters of Bekker's pressure-sinkage law
//! and of the Janosi-Hanamoto shear law, in SI units (N, m, Pa), plus the unit
//! weight that the bulldozing resistance needs. The same struct is what users
//! write in a TOML file to add their own soil; reading the file is the
//! seeker's job, this module only validates the values.
//!
//! The presets are Wong, *Theory of Ground Vehicles*, 4th ed. (2008),
//! Table 2.3, with Wong's kN-based moduli converted to N (times 1000). That
//! table gives n, kc, kφ, c and φ only; the shear deformation modulus K and the
//! unit weight come from elsewhere and each preset says where (most are
//! assumptions, stated as such).

use serde::Deserialize;

use crate::error::{self, ParamError};

/// Bekker-Wong parameters of one soil, SI units throughout.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Soil {
    /// Name used on the command line and in reports.
    pub name: String,
    /// Sinkage exponent n of p = (kc/b + kφ) zⁿ (dimensionless).
    pub sinkage_exponent: f64,
    /// Cohesive modulus kc in N/m^(n+1).
    pub kc_n_per_m_pow_n_plus_1: f64,
    /// Frictional modulus kφ in N/m^(n+2).
    pub kphi_n_per_m_pow_n_plus_2: f64,
    /// Cohesion c in Pa.
    pub cohesion_pa: f64,
    /// Angle of internal shearing resistance φ in degrees.
    pub friction_angle_deg: f64,
    /// Shear deformation modulus K of the Janosi-Hanamoto law, in m.
    pub shear_deformation_modulus_m: f64,
    /// Unit weight γs (weight per volume) in N/m³, for bulldozing resistance.
    pub unit_weight_n_per_m3: f64,
}

impl Soil {
    /// Checks every parameter; the field names are those of the TOML file.
    ///
    /// The sinkage exponent must stay below 3 because Bekker's rigid-wheel
    /// sinkage has a factor (3 − n) in its denominator, and the friction angle
    /// below 60° because no real soil exceeds it and tan φ grows without bound
    /// towards 90°.
    pub fn validate(&self) -> Result<(), ParamError> {
        let inner = || -> Result<(), ParamError> {
            if self.name.trim().is_empty() {
                return Err(ParamError::new("name", "must not be empty"));
            }
            if !(self.sinkage_exponent.is_finite()
                && self.sinkage_exponent > 0.0
                && self.sinkage_exponent < 3.0)
            {
                return Err(ParamError::new(
                    "sinkage_exponent",
                    format!(
                        "must be greater than 0 and less than 3, got {}",
                        self.sinkage_exponent
                    ),
                ));
            }
            error::non_negative("kc_n_per_m_pow_n_plus_1", self.kc_n_per_m_pow_n_plus_1)?;
            error::non_negative("kphi_n_per_m_pow_n_plus_2", self.kphi_n_per_m_pow_n_plus_2)?;
            if self.kc_n_per_m_pow_n_plus_1 + self.kphi_n_per_m_pow_n_plus_2 <= 0.0 {
                return Err(ParamError::new(
                    "kphi_n_per_m_pow_n_plus_2",
                    "kc and kphi cannot both be zero (the soil would carry no load)",
                ));
            }
            error::non_negative("cohesion_pa", self.cohesion_pa)?;
            error::in_range("friction_angle_deg", self.friction_angle_deg, 0.0, 60.0)?;
            error::positive(
                "shear_deformation_modulus_m",
                self.shear_deformation_modulus_m,
            )?;
            error::non_negative("unit_weight_n_per_m3", self.unit_weight_n_per_m3)?;
            Ok(())
        };
        inner().map_err(|e| e.within("soil"))
    }

    /// tan φ, used by the shear law and the thrust.
    pub fn tan_phi(&self) -> f64 {
        self.friction_angle_deg.to_radians().tan()
    }
}

/// Builds a preset from a row of Wong's Table 2.3 in his units
/// `[n, kc kN/m^(n+1), kφ kN/m^(n+2), c kPa, φ deg]`, plus K in cm and γs in
/// kN/m³, converting to SI.
fn wong(name: &str, row: [f64; 5], k_cm: f64, unit_weight_kn_per_m3: f64) -> Soil {
    let [n, kc_kn, kphi_kn, c_kpa, phi_deg] = row;
    Soil {
        name: name.to_string(),
        sinkage_exponent: n,
        kc_n_per_m_pow_n_plus_1: kc_kn * 1e3,
        kphi_n_per_m_pow_n_plus_2: kphi_kn * 1e3,
        cohesion_pa: c_kpa * 1e3,
        friction_angle_deg: phi_deg,
        shear_deformation_modulus_m: k_cm * 1e-2,
        unit_weight_n_per_m3: unit_weight_kn_per_m3 * 1e3,
    }
}

/// The eleven soils of Wong (2008) Table 2.3, with stable snake_case names.
///
/// n, kc, kφ, c and φ are Wong's Table 2.3 values. The other two columns:
///
/// - K (shear deformation modulus): Wong's guidance in the same chapter is
///   about 1 cm for firm sand, 2.5 cm for loose sand and for fresh snow and
///   0.6 cm for compacted clay. Dry sand takes the loose-sand value, the two
///   sandy loams the firm-sand value, every clay the compacted-clay value
///   (an assumption for the wet clayey soils, whose K is not tabulated), and
///   snow the fresh-snow value. LETE sand's K = 1.2 cm is Wong's measured
///   value for that sand.
/// - γs (unit weight, only used by bulldozing resistance): assumptions, from
///   typical bulk densities: 15.7 kN/m³ (1600 kg/m³) for dry sand and LETE
///   sand, 17.7 kN/m³ (1800 kg/m³) for the moist loams and clays, and
///   3.0 kN/m³ (about 300 kg/m³, settled snow) for snow.
pub fn soil_presets() -> Vec<Soil> {
    vec![
        wong("dry_sand", [1.1, 0.99, 1528.43, 1.04, 28.0], 2.5, 15.7),
        wong("sandy_loam_15", [0.7, 5.27, 1515.04, 1.72, 29.0], 1.0, 17.7),
        wong(
            "sandy_loam_11_michigan",
            [0.9, 52.53, 1127.97, 4.83, 20.0],
            1.0,
            17.7,
        ),
        wong(
            "clayey_soil_38",
            [0.5, 13.19, 692.15, 4.14, 13.0],
            0.6,
            17.7,
        ),
        wong(
            "clayey_soil_55",
            [0.7, 16.03, 1262.53, 2.07, 10.0],
            0.6,
            17.7,
        ),
        wong(
            "heavy_clay_25",
            [0.13, 12.70, 1555.95, 68.95, 34.0],
            0.6,
            17.7,
        ),
        wong("heavy_clay_40", [0.11, 1.84, 103.27, 20.69, 6.0], 0.6, 17.7),
        wong(
            "lean_clay_22",
            [0.2, 16.43, 1724.69, 68.95, 20.0],
            0.6,
            17.7,
        ),
        wong("lean_clay_32", [0.15, 1.52, 119.61, 13.79, 11.0], 0.6, 17.7),
        wong("lete_sand", [0.79, 102.0, 5301.0, 1.3, 31.1], 1.2, 15.7),
        wong("snow_us", [1.6, 4.37, 196.72, 1.03, 19.7], 2.5, 3.0),
    ]
}

/// The preset with this name, if any.
pub fn soil_by_name(name: &str) -> Option<Soil> {
    soil_presets().into_iter().find(|s| s.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_valid_and_named_uniquely() {
        let presets = soil_presets();
        assert_eq!(presets.len(), 11);
        for s in &presets {
            s.validate().unwrap();
            assert_eq!(presets.iter().filter(|o| o.name == s.name).count(), 1);
        }
    }

    #[test]
    fn presets_are_converted_to_si() {
        // LETE sand in Wong: kc 102 kN/m^1.79, kphi 5301 kN/m^2.79, c 1.3 kPa,
        // K 1.2 cm; in SI 102000, 5301000, 1300 Pa and 0.012 m.
        let s = soil_by_name("lete_sand").unwrap();
        assert_eq!(s.kc_n_per_m_pow_n_plus_1, 102_000.0);
        assert_eq!(s.kphi_n_per_m_pow_n_plus_2, 5_301_000.0);
        assert_eq!(s.cohesion_pa, 1300.0);
        assert!((s.shear_deformation_modulus_m - 0.012).abs() < 1e-15);
        assert!(soil_by_name("quicksand").is_none());
    }

    #[test]
    fn a_user_soil_parses_from_toml_and_bad_values_name_the_field() {
        let text = r#"
            name = "my_silt"
            sinkage_exponent = 0.8
            kc_n_per_m_pow_n_plus_1 = 10000.0
            kphi_n_per_m_pow_n_plus_2 = 900000.0
            cohesion_pa = 3000.0
            friction_angle_deg = 25.0
            shear_deformation_modulus_m = 0.015
            unit_weight_n_per_m3 = 17000.0
        "#;
        let mut soil: Soil = toml::from_str(text).unwrap();
        soil.validate().unwrap();
        soil.sinkage_exponent = 3.0;
        assert_eq!(soil.validate().unwrap_err().field, "soil.sinkage_exponent");
        soil.sinkage_exponent = 0.8;
        soil.friction_angle_deg = f64::NAN;
        assert_eq!(
            soil.validate().unwrap_err().field,
            "soil.friction_angle_deg"
        );
        // A misspelt field is refused rather than silently defaulted.
        assert!(toml::from_str::<Soil>(&text.replace("cohesion_pa", "cohesion_kpa")).is_err());
    }
}
