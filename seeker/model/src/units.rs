//! Conversions from sim-core's SI units to the engineering units users read
//! (mph, US gallons, hp, kWh). They live here, at the edge, and nowhere else.

/// Metres per second in one mile per hour (exact by definition of the mile).
pub const MPS_PER_MPH: f64 = 0.44704;
/// Cubic metres in one US gallon (231 cubic inches, exact).
pub const M3_PER_GAL: f64 = 3.785_411_784e-3;
/// Watts in one mechanical horsepower (550 ft·lbf/s).
pub const W_PER_HP: f64 = 745.699_871_582_270_2;
pub const J_PER_KWH: f64 = 3.6e6;
pub const M_PER_MI: f64 = 1609.344;

pub fn mph(speed_mps: f64) -> f64 {
    speed_mps / MPS_PER_MPH
}

pub fn gal(volume_m3: f64) -> f64 {
    volume_m3 / M3_PER_GAL
}

pub fn gal_per_h(rate_m3ps: f64) -> f64 {
    rate_m3ps * 3600.0 / M3_PER_GAL
}

pub fn hp_to_w(power_hp: f64) -> f64 {
    power_hp * W_PER_HP
}

pub fn w_to_hp(power_w: f64) -> f64 {
    power_w / W_PER_HP
}

pub fn kwh(energy_j: f64) -> f64 {
    energy_j / J_PER_KWH
}

pub fn mi(distance_m: f64) -> f64 {
    distance_m / M_PER_MI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_match_their_definitions() {
        assert!((mph(26.8224) - 60.0).abs() < 1e-12);
        assert!((gal(1.0) - 264.172_052_358_148_4).abs() < 1e-9);
        // 330 hp is the FMTV's 246 kW engine.
        assert!((hp_to_w(330.0) - 246_080.96).abs() < 0.01);
        assert!((mi(1609.344) - 1.0).abs() < 1e-15);
    }
}
