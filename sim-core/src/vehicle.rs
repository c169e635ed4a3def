//! The vehicle-load block: mass, aerodynamic drag, grade, terrain resistance,
//! rotating inertia, and the force the wheels must deliver to follow a trace.
//!
//! Both powertrains share this block, as in the paper's Fig. 3. The terrain
//! enters only through a [`GroundContact`]: a traction limit and a motion
//! resistance for the current normal force, so that friction-limited pavement
//! and Bekker soils plug in the same way.

use crate::error::{ParamError, non_negative, positive};
use crate::terrain::{GroundContact, RunningGear, Terrain};

/// Standard gravity.
pub const GRAVITY_MPS2: f64 = 9.80665;

/// Parameters of the vehicle that do not depend on the powertrain.
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    glider_mass_kg: f64,
    payload_kg: f64,
    stock_powertrain_mass_kg: f64,
    drag_coefficient: f64,
    frontal_area_m2: f64,
    air_density_kgpm3: f64,
    wheel_radius_m: f64,
    rotating_inertia_kgm2: f64,
    running_gear: RunningGear,
}

/// Plain values for [`Vehicle::new`], so that the caller can fill them from a
/// file and get every field checked at once.
#[derive(Debug, Clone)]
pub struct VehicleParams {
    /// Curb mass of the stock conventional truck, its powertrain included.
    pub curb_mass_kg: f64,
    pub payload_kg: f64,
    /// Mass of the stock conventional powertrain, which the glider (the truck
    /// without powertrain) is found by subtracting from the curb mass.
    pub stock_powertrain_mass_kg: f64,
    pub drag_coefficient: f64,
    pub frontal_area_m2: f64,
    pub air_density_kgpm3: f64,
    /// Rolling radius of the driven wheels.
    pub wheel_radius_m: f64,
    /// Inertia of every wheel, axle shaft and hub together, about the axles.
    pub rotating_inertia_kgm2: f64,
    pub running_gear: RunningGear,
}

/// The forces at the wheels at one operating point, split by cause.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadLoad {
    /// What the wheels must push with (negative: what they must hold back).
    pub tractive_force_n: f64,
    pub inertial_force_n: f64,
    pub grade_force_n: f64,
    pub aero_force_n: f64,
    pub motion_resistance_n: f64,
}

impl Vehicle {
    pub fn new(p: VehicleParams) -> Result<Self, ParamError> {
        positive("vehicle.curb_mass_kg", p.curb_mass_kg)?;
        non_negative("vehicle.payload_kg", p.payload_kg)?;
        non_negative(
            "vehicle.stock_powertrain_mass_kg",
            p.stock_powertrain_mass_kg,
        )?;
        if p.stock_powertrain_mass_kg >= p.curb_mass_kg {
            return Err(ParamError::new(
                "vehicle.stock_powertrain_mass_kg",
                format!(
                    "must be less than the curb mass {} kg, got {}",
                    p.curb_mass_kg, p.stock_powertrain_mass_kg
                ),
            ));
        }
        non_negative("vehicle.drag_coefficient", p.drag_coefficient)?;
        non_negative("vehicle.frontal_area_m2", p.frontal_area_m2)?;
        non_negative("vehicle.air_density_kgpm3", p.air_density_kgpm3)?;
        positive("vehicle.wheel_radius_m", p.wheel_radius_m)?;
        non_negative("vehicle.rotating_inertia_kgm2", p.rotating_inertia_kgm2)?;
        Ok(Self {
            glider_mass_kg: p.curb_mass_kg - p.stock_powertrain_mass_kg,
            payload_kg: p.payload_kg,
            stock_powertrain_mass_kg: p.stock_powertrain_mass_kg,
            drag_coefficient: p.drag_coefficient,
            frontal_area_m2: p.frontal_area_m2,
            air_density_kgpm3: p.air_density_kgpm3,
            wheel_radius_m: p.wheel_radius_m,
            rotating_inertia_kgm2: p.rotating_inertia_kgm2,
            running_gear: p.running_gear,
        })
    }

    /// Total mass with a powertrain of the given mass.
    pub fn mass_kg(&self, powertrain_mass_kg: f64) -> f64 {
        self.glider_mass_kg + self.payload_kg + powertrain_mass_kg
    }

    /// Mass plus the translational equivalent of the rotating parts, which is
    /// what an acceleration acts on.
    pub fn equivalent_mass_kg(&self, mass_kg: f64, extra_inertia_kgm2: f64) -> f64 {
        mass_kg + (self.rotating_inertia_kgm2 + extra_inertia_kgm2) / self.wheel_radius_m.powi(2)
    }

    pub fn glider_mass_kg(&self) -> f64 {
        self.glider_mass_kg
    }

    pub fn payload_kg(&self) -> f64 {
        self.payload_kg
    }

    pub fn stock_powertrain_mass_kg(&self) -> f64 {
        self.stock_powertrain_mass_kg
    }

    pub fn wheel_radius_m(&self) -> f64 {
        self.wheel_radius_m
    }

    pub fn running_gear(&self) -> &RunningGear {
        &self.running_gear
    }

    /// The same vehicle with another payload; a design variable.
    pub fn with_payload(&self, payload_kg: f64) -> Result<Self, ParamError> {
        non_negative("vehicle.payload_kg", payload_kg)?;
        Ok(Self {
            payload_kg,
            ..self.clone()
        })
    }

    /// Normal force on the ground on a grade (rise over run).
    pub fn normal_force_n(&self, mass_kg: f64, grade: f64) -> f64 {
        mass_kg * GRAVITY_MPS2 * cos_of_grade(grade)
    }

    /// Ground contact on a terrain at a grade.
    pub fn contact(&self, terrain: &Terrain, mass_kg: f64, grade: f64) -> GroundContact {
        terrain.contact(&self.running_gear, self.normal_force_n(mass_kg, grade))
    }

    /// The force the wheels must deliver at `speed_mps` while accelerating at
    /// `accel_mps2` on `grade`, given the ground contact there. Motion
    /// resistance opposes motion, so it vanishes when standing still and not
    /// about to move.
    pub fn road_load(
        &self,
        mass_kg: f64,
        equivalent_mass_kg: f64,
        speed_mps: f64,
        accel_mps2: f64,
        grade: f64,
        contact: &GroundContact,
    ) -> RoadLoad {
        let inertial_force_n = equivalent_mass_kg * accel_mps2;
        let grade_force_n = mass_kg * GRAVITY_MPS2 * sin_of_grade(grade);
        let aero_force_n = 0.5
            * self.air_density_kgpm3
            * self.drag_coefficient
            * self.frontal_area_m2
            * speed_mps
            * speed_mps;
        let moving = speed_mps > 0.0 || accel_mps2 > 0.0;
        let motion_resistance_n = if moving {
            contact.motion_resistance_n
        } else {
            0.0
        };
        RoadLoad {
            tractive_force_n: inertial_force_n + grade_force_n + aero_force_n + motion_resistance_n,
            inertial_force_n,
            grade_force_n,
            aero_force_n,
            motion_resistance_n,
        }
    }

    /// Force the wheels need to hold `speed_mps` steadily; used by the
    /// top-speed search.
    pub fn steady_force_n(
        &self,
        mass_kg: f64,
        speed_mps: f64,
        grade: f64,
        contact: &GroundContact,
    ) -> f64 {
        self.road_load(mass_kg, mass_kg, speed_mps, 0.0, grade, contact)
            .tractive_force_n
    }
}

/// cos(atan(g)) without the trigonometry.
#[inline]
pub fn cos_of_grade(grade: f64) -> f64 {
    1.0 / (1.0 + grade * grade).sqrt()
}

/// sin(atan(g)) without the trigonometry.
#[inline]
pub fn sin_of_grade(grade: f64) -> f64 {
    grade / (1.0 + grade * grade).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::{WheelSet, terrain_by_name};

    fn truck_params() -> VehicleParams {
        VehicleParams {
            curb_mass_kg: 11280.0,
            payload_kg: 4536.0,
            stock_powertrain_mass_kg: 1500.0,
            drag_coefficient: 0.7,
            frontal_area_m2: 7.486,
            air_density_kgpm3: 1.225,
            wheel_radius_m: 0.59,
            rotating_inertia_kgm2: 200.0,
            running_gear: RunningGear::wheels(WheelSet {
                count: 6,
                driven: 6,
                diameter_m: 1.18,
                width_m: 0.395,
                section_height_m: 0.336,
                inflation_pressure_pa: 414e3,
                carcass_pressure_pa: 30e3,
            })
            .unwrap(),
        }
    }

    fn truck() -> Vehicle {
        Vehicle::new(truck_params()).unwrap()
    }

    #[test]
    fn constant_speed_road_load_on_the_flat_is_rolling_plus_aero() {
        let v = truck();
        let road = terrain_by_name("hard_road").unwrap();
        let crr = road.rolling_resistance_coeff;
        let m = v.mass_kg(1500.0);
        assert_eq!(m, 15816.0);
        let contact = v.contact(&road, m, 0.0);
        for speed in [1.0, 13.4, 25.0] {
            let load = v.road_load(m, v.equivalent_mass_kg(m, 0.0), speed, 0.0, 0.0, &contact);
            let expected =
                (m * GRAVITY_MPS2 * crr + 0.5 * 1.225 * 0.7 * 7.486 * speed * speed) * speed;
            let got = load.tractive_force_n * speed;
            assert!(
                (got - expected).abs() <= 1e-9 * expected,
                "{got} vs {expected}"
            );
        }
    }

    #[test]
    fn grade_and_inertia_add_their_closed_forms() {
        let v = truck();
        let road = terrain_by_name("hard_road").unwrap();
        let m = v.mass_kg(1500.0);
        // A 60 % grade: sin = 0.6 / sqrt(1.36) = 0.514496, cos = 0.857493.
        let contact = v.contact(&road, m, 0.6);
        let load = v.road_load(m, m, 0.0, 0.0, 0.6, &contact);
        assert!((load.grade_force_n - m * GRAVITY_MPS2 * 0.514_495_755).abs() < 1e-3);
        assert!((v.normal_force_n(m, 0.6) - m * GRAVITY_MPS2 * 0.857_492_926).abs() < 1e-3);
        // The wheels' 200 kg m^2 at 0.59 m weigh like 574.55 kg more.
        assert!((v.equivalent_mass_kg(m, 0.0) - (m + 200.0 / 0.3481)).abs() < 1e-9);
    }

    #[test]
    fn bad_vehicle_values_name_their_field() {
        let mut p = VehicleParams {
            curb_mass_kg: -1.0,
            ..truck_params()
        };
        assert_eq!(
            Vehicle::new(p.clone()).unwrap_err().field,
            "vehicle.curb_mass_kg"
        );
        p.curb_mass_kg = 1000.0;
        p.stock_powertrain_mass_kg = 1200.0;
        assert_eq!(
            Vehicle::new(p).unwrap_err().field,
            "vehicle.stock_powertrain_mass_kg"
        );
    }
}
