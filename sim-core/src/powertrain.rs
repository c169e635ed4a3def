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
    // Engine inertia and wheel slip in the ledger.
    /// Power into the kinetic energy of the engine's rotating parts
    /// (negative as they slow): a store, not a loss, that returns to zero
    /// over a cycle from idle to idle.
    pub engine_inertia_w: f64,
    /// Power lost in wheel slip on deformable soil, set by the drive loop:
    /// thrust times the slip speed.
    pub slip_loss_w: f64,
    // Genset transients (series hybrid only; see `crate::genset`).
    /// Rate of increase of the genset shaft's kinetic energy: a store.
    pub genset_kinetic_increase_w: f64,
    /// Cranking, fuel to fire and coast-down after a stop: a loss.
    pub genset_transient_loss_w: f64,
    /// The genset started in this step.
    pub genset_started: bool,
    /// The part of `fuel_rate_kgps` burnt to fire a start.
    pub genset_start_fuel_rate_kgps: f64,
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
            + self.engine_inertia_w
            + self.slip_loss_w
            + self.genset_kinetic_increase_w
            + self.genset_transient_loss_w
    }
}

/// A powertrain block as the drive loop sees it.
pub trait Powertrain {
    /// Per-step state carried from one step to the next (storage energy,
    /// controller memory). Comparable, so that a loop can tell a step that
    /// changed nothing (see [`crate::accel::accelerate`]).
    type State: Copy + PartialEq;

    fn mass_kg(&self) -> f64;

    /// The state an acceleration test starts from, given the state a cycle
    /// would start from: with the engine running, as a standing start is
    /// made. No default, so that a wrapper cannot forget to forward it.
    fn launch_state(&self, state: &Self::State) -> Self::State;

    /// Rotating inertia of the powertrain, reflected to the wheels.
    fn reflected_inertia_kgm2(&self) -> f64;

    /// The most force the powertrain can deliver at the wheels at a speed,
    /// in the given state, for a step of `dt_s`.
    fn max_wheel_force_n(&self, state: &Self::State, speed_mps: f64, dt_s: f64) -> f64;

    /// [`Powertrain::max_wheel_force_n`] and the rotating inertia, seen at
    /// the wheels (kg·m², to divide by the wheel radius squared), that
    /// accelerating at that force also accelerates beyond
    /// [`Powertrain::reflected_inertia_kgm2`]: the forward path's estimate
    /// of a saturated step uses it. Default: none.
    fn max_wheel_force_and_inertia(
        &self,
        state: &Self::State,
        speed_mps: f64,
        dt_s: f64,
    ) -> (f64, f64) {
        (self.max_wheel_force_n(state, speed_mps, dt_s), 0.0)
    }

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

    /// [`Powertrain::step`] knowing the vehicle's acceleration over the
    /// step, for powertrains whose rotating inertia is not a fixed inertia
    /// at the wheels (the conventional truck's engine, geared by the gear
    /// in use). The drive loop calls this one.
    fn step_accelerating(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        _accel_mps2: f64,
        dt_s: f64,
    ) -> Option<(StepPowers, Self::State)> {
        self.step(state, wheel_force_n, speed_mps, dt_s)
    }

    /// Whether [`Powertrain::step_accelerating`] would succeed, without
    /// necessarily solving the step: exactly `step_accelerating(..).is_some()`,
    /// which is the default. A saturated step of the drive loop asks this of
    /// the trial speeds above its first guess, which are expected to fail,
    /// so a powertrain whose energy management is costly refuses what its
    /// limits alone refuse.
    fn can_step(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        accel_mps2: f64,
        dt_s: f64,
    ) -> bool {
        self.step_accelerating(state, wheel_force_n, speed_mps, accel_mps2, dt_s)
            .is_some()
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
