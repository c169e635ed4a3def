//! What every powertrain block hands back to the shared drive loop: its
//! limits, and the power flows of one solved step.
//!
//! The drive loop (the vehicle-load block) is generic over [`Powertrain`], so
//! both powertrains share the forward path, the metrics and the energy
//! ledger, and each is monomorphized into a tight loop.

/// The power flows of one quasi-static step, all in W, positive in the
/// direction of traction. Fields that a powertrain does not have stay zero.
/// The energy balance of a cycle is the sum of these times the step length:
/// `fuel + stored decrease = wheel + brake + every loss + accessories`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepPowers {
    pub fuel_rate_kgps: f64,
    pub fuel_power_w: f64,
    pub wheel_power_w: f64,
    pub brake_power_w: f64,
    pub engine_loss_w: f64,
    pub converter_loss_w: f64,
    /// Gearboxes, final drive and axles.
    pub driveline_loss_w: f64,
    pub generator_loss_w: f64,
    pub motor_loss_w: f64,
    pub inverter_loss_w: f64,
    pub dcdc_loss_w: f64,
    pub ress_loss_w: f64,
    pub accessory_power_w: f64,
    /// Rate at which stored RESS energy falls (negative while charging).
    pub stored_decrease_w: f64,
    /// Electrical power the traction motors return to the bus while braking.
    pub regen_to_bus_w: f64,
    pub genset_power_w: f64,
    pub ress_terminal_power_w: f64,
    pub engine_speed_radps: f64,
    pub engine_torque_nm: f64,
    /// 1-based gear; 0 when uncoupled.
    pub gear: u8,
    pub motor_speed_radps: f64,
    pub motor_torque_nm: f64,
    pub motor_rated_torque_nm: f64,
    /// Loss of one traction motor had it run at its rated torque at this
    /// step's speed: the denominator of the thermal stress factor.
    pub motor_rated_loss_w: f64,
}

impl StepPowers {
    /// Every sink of energy: what the balance sets against fuel and storage.
    pub fn sinks_w(&self) -> f64 {
        self.wheel_power_w
            + self.brake_power_w
            + self.engine_loss_w
            + self.converter_loss_w
            + self.driveline_loss_w
            + self.generator_loss_w
            + self.motor_loss_w
            + self.inverter_loss_w
            + self.dcdc_loss_w
            + self.ress_loss_w
            + self.accessory_power_w
    }
}

/// A powertrain block as the drive loop sees it.
pub trait Powertrain {
    /// Per-step state carried from one step to the next (storage energy,
    /// controller memory). Comparable, so that a loop can tell a step that
    /// changed nothing (see [`crate::accel::accelerate`]).
    type State: Copy + PartialEq;

    fn mass_kg(&self) -> f64;

    /// Rotating inertia of the powertrain, reflected to the wheels.
    fn reflected_inertia_kgm2(&self) -> f64;

    /// The most force the powertrain can deliver at the wheels at a speed,
    /// in the given state, for a step of `dt_s`.
    fn max_wheel_force_n(&self, state: &Self::State, speed_mps: f64, dt_s: f64) -> f64;

    /// The most force the powertrain can hold at the wheels indefinitely at
    /// a speed: without drawing down storage. This sets the top speed.
    fn sustained_wheel_force_n(&self, speed_mps: f64) -> f64;

    /// Solves a step from `state`. `None` when the force cannot be
    /// delivered; the caller then saturates the trace. On success, returns
    /// the power flows and the state at the end of the step.
    fn step(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> Option<(StepPowers, Self::State)>;

    /// Whether [`Powertrain::step`] would succeed, without solving the
    /// step: exactly `step(..).is_some()`, which is the default. A saturated
    /// step of the drive loop bisects on this, about 40 times, so a
    /// powertrain whose energy management is costly answers it from its
    /// limits alone.
    fn can_step(&self, state: &Self::State, wheel_force_n: f64, speed_mps: f64, dt_s: f64) -> bool {
        self.step(state, wheel_force_n, speed_mps, dt_s).is_some()
    }

    /// Stored energy in the RESS, for the ledger (zero without one).
    fn stored_energy_j(&self, state: &Self::State) -> f64;

    /// State of energy, if there is storage.
    fn soe(&self, state: &Self::State) -> Option<f64>;

    /// The allowed SOE window, if there is storage.
    fn soe_limits(&self) -> Option<(f64, f64)>;

    fn fuel_density_kgpm3(&self) -> f64;

    /// Fuel that puts one joule into storage (zero without storage); it
    /// prices net electricity in charge-corrected fuel.
    fn fuel_per_stored_joule_kg(&self) -> f64;
}
