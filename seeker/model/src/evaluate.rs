//! Evaluating one candidate of a design space: build its powertrain from the
//! space's vehicle file and its design variables, run every test of the
//! space, and name each metric `test.metric` in user units.
//!
//! This is what a worker runs for each job. The vehicle file and the cycles
//! are read once, when the evaluator is made; an evaluation itself touches
//! no file and is a pure function of the design. What designs share is
//! built once per evaluator: the mission cycles, and the genset line of each
//! engine and generator pair, reused only where its inputs are equal, so a
//! shared result is the one the design would compute alone (the tests in
//! `seeker/model/tests/evaluate.rs` check it bit for bit). [`Evaluator::profile`]
//! says where a candidate's time goes (`cargo bench -p seeker --bench
//! candidate_cost`).

use std::cell::Cell;
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use sim_core::Engine;
use sim_core::machine::Machine;
use sim_core::series::GensetLine;

use sim_core::accel::{AccelTest, accelerate};
use sim_core::cycle::Cycle;
use sim_core::drive::drive;
use sim_core::powertrain::Powertrain;
use sim_core::spec::ControllerKind;
use sim_core::terrain::{Terrain, terrain_by_name};

use crate::cycle_io::load_cycle_from;
use crate::cycle_io::{load_micro_trips_from, load_mission_from};
use crate::design::PowertrainKind;
use crate::design::{self, Value};
use crate::files::{Disk, Files};
use crate::inputs::{InputError, TruckFile, load_truck_from};
use crate::metrics::{accel_metrics, cycle_metrics};
use crate::space::{Space, TestKind};
use sim_core::mission::{CycleKind, build_cycle};
use sim_core::spec::TruckSpec;

/// A test with its data loaded.
#[derive(Debug, Clone)]
enum Loaded {
    Accel(AccelTest),
    Cycle(Cycle),
}

/// A loaded test with the tire pressure it runs at.
#[derive(Debug, Clone)]
struct Test {
    name: String,
    loaded: Loaded,
    inflation_pressure_pa: Option<f64>,
}

/// Everything an evaluation needs, read once.
#[derive(Debug, Clone)]
pub struct Evaluator {
    truck: TruckFile,
    powertrain: PowertrainKind,
    controller: ControllerKind,
    tests: Vec<Test>,
    genset_lines: GensetLines,
}

/// A design's powertrain.
enum Built {
    Conventional(Box<sim_core::conventional::Conventional>),
    Series(Box<sim_core::series::Series>),
}

/// The genset lines built so far, shared by every evaluation (and every
/// thread) of one evaluator. A line is a pure function of the engine, the
/// generator and the mechanical accessory power, and the key compares all
/// three exactly, so a design gets the very line it would build alone; the
/// FMTV space has three engine and generator pairs, so 405 designs build
/// three lines instead of 405 (each about 0.9 ms).
#[derive(Debug, Clone, Default)]
struct GensetLines(Arc<Mutex<Vec<GensetEntry>>>);

#[derive(Debug)]
struct GensetEntry {
    engine: Engine,
    generator: Machine,
    mech_acc_bits: u64,
    line: GensetLine,
}

/// Distinct lines kept; a space with more engine and generator pairs than
/// this builds the rest each time (a bound on memory whatever the space).
const MAX_GENSET_LINES: usize = 256;

impl GensetLines {
    fn get(
        &self,
        engine: &Engine,
        generator: &Machine,
        mech_acc_w: f64,
    ) -> Result<GensetLine, sim_core::ParamError> {
        let bits = mech_acc_w.to_bits();
        let found = |entries: &[GensetEntry]| {
            entries
                .iter()
                .find(|e| {
                    e.mech_acc_bits == bits && e.generator == *generator && e.engine == *engine
                })
                .map(|e| e.line.clone())
        };
        if let Some(line) = found(&self.lock()) {
            return Ok(line);
        }
        // Built outside the lock, so threads do not wait on each other's
        // builds; two threads may build the same line once each.
        let line = GensetLine::build(engine, generator, mech_acc_w)?;
        let mut entries = self.lock();
        if found(&entries).is_none() && entries.len() < MAX_GENSET_LINES {
            entries.push(GensetEntry {
                engine: engine.clone(),
                generator: generator.clone(),
                mech_acc_bits: bits,
                line: line.clone(),
            });
        }
        Ok(line)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<GensetEntry>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn len(&self) -> usize {
        self.lock().len()
    }
}

/// Why an evaluator could not be made: a file, or a cycle that cannot be
/// built for the base vehicle.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("{path}: {error}")]
    Vehicle {
        path: std::path::PathBuf,
        error: sim_core::ParamError,
    },
    #[error("test {test}: {error}")]
    Mission {
        test: String,
        error: sim_core::mission::BuildError,
    },
}

/// The vehicle file with a test's tire pressure.
fn with_pressure(spec: &TruckSpec, inflation_pressure_pa: Option<f64>) -> TruckSpec {
    let mut spec = spec.clone();
    if let Some(p) = inflation_pressure_pa {
        spec.vehicle.tires.inflation_pressure_pa = p;
    }
    spec
}

#[allow(
    clippy::expect_used,
    reason = "hard_road is one of sim-core's built-in terrains, which its tests list"
)]
fn terrain(name: &str) -> Terrain {
    // Space parsing has already refused unknown terrains.
    terrain_by_name(name)
        .unwrap_or_else(|| terrain_by_name("hard_road").expect("the built-in hard road exists"))
}

impl Evaluator {
    /// Reads the space's files from disk.
    pub fn new(space: &Space) -> Result<Self, SetupError> {
        Self::from_files(space, &Disk)
    }

    /// Reads the space's files from `files`: the disk, a recording of it
    /// (to make a run's bundle), or a bundle a seeker sent.
    pub fn from_files(space: &Space, files: &dyn Files) -> Result<Self, SetupError> {
        let mut truck = load_truck_from(files, &space.vehicle)?;
        // Every design's engines are the file's rated engine scaled, and
        // rating is a bisection of full-load scans (about a tenth of a
        // candidate's time when done per design): rated once here, a design
        // gets the very engine it would rate alone (`rated_engine` copies an
        // engine it rated for the same file). A file whose rating fails
        // keeps its base engine, so each design still says why.
        if let Ok(rated) = truck.spec.rated_engine(&truck.base_engine) {
            truck.base_engine = rated;
        }
        let mut tests = vec![];
        for t in &space.tests {
            let loaded = match &t.kind {
                TestKind::Accel {
                    grade_pct,
                    terrain: name,
                } => Loaded::Accel(AccelTest::on(terrain(name), grade_pct / 100.0)),
                TestKind::Cycle {
                    path,
                    terrain: name,
                } => Loaded::Cycle(load_cycle_from(files, path, &terrain(name))?),
                TestKind::Mission {
                    mission,
                    target,
                    micro_trips,
                    seed,
                } => {
                    let profile = load_mission_from(files, mission)?;
                    let trips = match micro_trips {
                        Some(dir) => load_micro_trips_from(files, dir)?,
                        None => vec![],
                    };
                    let kind = if micro_trips.is_some() {
                        CycleKind::RealWorld {
                            trips: &trips,
                            seed: *seed,
                        }
                    } else {
                        CycleKind::Linear
                    };
                    let spec = with_pressure(&truck.spec, t.inflation_pressure_pa);
                    let vehicle_err = |error| SetupError::Vehicle {
                        path: space.vehicle.clone(),
                        error,
                    };
                    let vehicle = spec.vehicle(&truck.base_engine).map_err(vehicle_err)?;
                    let stock = spec
                        .stock_conventional(&truck.base_engine)
                        .map_err(vehicle_err)?;
                    let built = build_cycle(&vehicle, &stock, &profile, *target, kind).map_err(
                        |error| SetupError::Mission {
                            test: t.name.clone(),
                            error,
                        },
                    )?;
                    Loaded::Cycle(built.cycle)
                }
            };
            tests.push(Test {
                name: t.name.clone(),
                loaded,
                inflation_pressure_pa: t.inflation_pressure_pa,
            });
        }
        Ok(Self {
            truck,
            powertrain: space.powertrain,
            controller: space.controller,
            tests,
            genset_lines: GensetLines::default(),
        })
    }

    /// Runs every test on the design. An error is a design the models
    /// refuse (a value out of its range), said in words.
    pub fn evaluate<S: AsRef<str>>(
        &self,
        design: &[(S, Value)],
    ) -> Result<BTreeMap<String, f64>, String> {
        let (vehicles, built) = self.build(design)?;
        Ok(match &built {
            Built::Conventional(pt) => self.run(&vehicles, &**pt, |_| ()),
            Built::Series(pt) => self.run(&vehicles, &**pt, |v0| pt.initial_state(v0)),
        })
    }

    /// The design's vehicle for each test and its powertrain.
    fn build<S: AsRef<str>>(
        &self,
        design: &[(S, Value)],
    ) -> Result<(Vec<sim_core::vehicle::Vehicle>, Built), String> {
        let mut spec = self.truck.spec.clone();
        for (name, value) in design {
            design::apply(&mut spec, name.as_ref(), value).map_err(|e| e.to_string())?;
        }
        let engine = &self.truck.base_engine;
        let vehicle = spec.vehicle(engine).map_err(|e| e.to_string())?;
        // Tire pressure changes the running gear only, so each test's
        // vehicle is cheap to make and the powertrain is built once; the
        // stock truck, whose mass every vehicle carries, is not built again
        // for each pressure (it is a third of a design's build).
        let mut vehicles = Vec::with_capacity(self.tests.len());
        for t in &self.tests {
            vehicles.push(match t.inflation_pressure_pa {
                None => vehicle.clone(),
                Some(_) => with_pressure(&spec, t.inflation_pressure_pa)
                    .vehicle_with_stock_mass(vehicle.stock_powertrain_mass_kg())
                    .map_err(|e| e.to_string())?,
            });
        }
        let built = match self.powertrain {
            PowertrainKind::Conventional => Built::Conventional(Box::new(
                spec.conventional(engine).map_err(|e| e.to_string())?,
            )),
            PowertrainKind::Series => Built::Series(Box::new(
                spec.series_with(
                    engine,
                    &self.truck.machine_maps,
                    &vehicle,
                    self.controller,
                    |e, g, acc| self.genset_lines.get(e, g, acc),
                )
                .map_err(|e| e.to_string())?,
            )),
        };
        Ok((vehicles, built))
    }

    fn run<P: Powertrain>(
        &self,
        vehicles: &[sim_core::vehicle::Vehicle],
        pt: &P,
        initial: impl Fn(f64) -> P::State,
    ) -> BTreeMap<String, f64> {
        let mut out = BTreeMap::new();
        let pt = &SharedTopSpeed::new(pt);
        for (test, vehicle) in self.tests.iter().zip(vehicles) {
            for m in run_test(test, vehicle, pt, &initial, false).0 {
                out.insert(format!("{}.{}", test.name, m.name), m.value);
            }
        }
        out
    }

    /// Where one candidate's time goes: builds it as [`Evaluator::evaluate`]
    /// does, timing the build, then runs each test through a powertrain
    /// wrapper that counts the calls the drive loop makes. The metrics are
    /// those `evaluate` returns, bit for bit (the wrapper only counts).
    ///
    /// With `baseline` the tests run as they did before the drive loop was
    /// made cheaper: every feasibility check of a saturated step's
    /// bisection solves the whole step (energy management included), and an
    /// acceleration test solves every step of its timed run even once it is
    /// steady. The metrics are the same, bit for bit; only the cost differs.
    pub fn profile<S: AsRef<str>>(
        &self,
        design: &[(S, Value)],
        baseline: bool,
    ) -> Result<CandidateProfile, String> {
        let started = std::time::Instant::now();
        let (vehicles, built) = self.build(design)?;
        let build_s = started.elapsed().as_secs_f64();
        Ok(match (&built, baseline) {
            (Built::Conventional(pt), true) => {
                self.profile_tests(build_s, &vehicles, &**pt, |_| (), true)
            }
            (Built::Conventional(pt), false) => self.profile_tests(
                build_s,
                &vehicles,
                &SharedTopSpeed::new(&**pt),
                |_| (),
                false,
            ),
            (Built::Series(pt), true) => {
                self.profile_tests(build_s, &vehicles, &**pt, |v0| pt.initial_state(v0), true)
            }
            (Built::Series(pt), false) => self.profile_tests(
                build_s,
                &vehicles,
                &SharedTopSpeed::new(&**pt),
                |v0| pt.initial_state(v0),
                false,
            ),
        })
    }

    /// Genset lines built so far and reused, for tests.
    pub fn genset_lines_built(&self) -> usize {
        self.genset_lines.len()
    }

    fn profile_tests<P: Powertrain>(
        &self,
        build_s: f64,
        vehicles: &[sim_core::vehicle::Vehicle],
        pt: &P,
        initial: impl Fn(f64) -> P::State,
        baseline: bool,
    ) -> CandidateProfile {
        let mut tests = vec![];
        let mut metrics = BTreeMap::new();
        for (test, vehicle) in self.tests.iter().zip(vehicles) {
            let counted = Counted::new(pt, baseline);
            let started = std::time::Instant::now();
            let (out, time_steps, solved_steps) =
                run_test(test, vehicle, &counted, &initial, baseline);
            let time_s = started.elapsed().as_secs_f64();
            for m in out {
                metrics.insert(format!("{}.{}", test.name, m.name), m.value);
            }
            tests.push(TestProfile {
                name: test.name.clone(),
                time_steps,
                solved_steps,
                step_calls: counted.steps.get(),
                feasibility_calls: counted.feasibility.get(),
                max_force_calls: counted.max_force.get(),
                sustained_force_calls: counted.sustained.get(),
                time_s,
            });
        }
        CandidateProfile {
            build_s,
            tests,
            metrics,
        }
    }
}

/// One test of a candidate as [`Evaluator::profile`] measured it.
#[derive(Debug, Clone, PartialEq)]
pub struct TestProfile {
    pub name: String,
    /// Time steps the test advances: the cycle's intervals, or the steps of
    /// an acceleration test's timed run.
    pub time_steps: u64,
    /// Of those, the steps solved (an acceleration run that is steady
    /// repeats its last step without solving it).
    pub solved_steps: u64,
    /// Calls of the powertrain's step solver (a saturated time step tries
    /// several forces).
    pub step_calls: u64,
    /// Feasibility checks answered from the limits alone (in the baseline,
    /// each is a step solve and counted as one).
    pub feasibility_calls: u64,
    /// Calls of the powertrain's force limit for one step.
    pub max_force_calls: u64,
    /// Calls of the sustained (top-speed) force limit.
    pub sustained_force_calls: u64,
    /// Wall time of the test on this thread, s.
    pub time_s: f64,
}

/// A candidate as [`Evaluator::profile`] measured it.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateProfile {
    /// Building the design's components (the genset line included), s.
    pub build_s: f64,
    pub tests: Vec<TestProfile>,
    /// The candidate's metrics, as `evaluate` returns them.
    pub metrics: BTreeMap<String, f64>,
}

/// Runs one test; also returns how many time steps it advanced and how
/// many of those were solved. `baseline` runs the acceleration test's timed
/// run to its end even once it is steady (see [`Evaluator::profile`]).
fn run_test<P: Powertrain>(
    test: &Test,
    vehicle: &sim_core::vehicle::Vehicle,
    pt: &P,
    initial: &impl Fn(f64) -> P::State,
    baseline: bool,
) -> (Vec<crate::metrics::Metric>, u64, u64) {
    match &test.loaded {
        Loaded::Accel(t) => {
            let a = if baseline {
                let t = AccelTest {
                    stop_when_steady: false,
                    ..t.clone()
                };
                accelerate(vehicle, pt, initial(0.0), &t)
            } else {
                accelerate(vehicle, pt, initial(0.0), t)
            };
            (
                accel_metrics(&a),
                u64::from(a.steps),
                u64::from(a.steps_solved),
            )
        }
        Loaded::Cycle(c) => {
            let out = drive(vehicle, pt, initial(c.speed_mps()[0]), c, false);
            let n = c.len().saturating_sub(1) as u64;
            (cycle_metrics(&out.metrics), n, n)
        }
    }
}

/// A powertrain whose sustained wheel force, a pure function of the speed
/// that sets the top speed, is remembered by speed: the acceleration tests
/// of one design scan the same grid of speeds (each on its own grade and
/// ground), so the second and third tests reuse the first's values, which
/// are bit for bit those they would compute.
struct SharedTopSpeed<'a, P> {
    inner: &'a P,
    sustained: std::cell::RefCell<std::collections::HashMap<u64, f64>>,
}

impl<'a, P> SharedTopSpeed<'a, P> {
    fn new(inner: &'a P) -> Self {
        Self {
            inner,
            sustained: Default::default(),
        }
    }
}

impl<P: Powertrain> Powertrain for SharedTopSpeed<'_, P> {
    type State = P::State;

    fn mass_kg(&self) -> f64 {
        self.inner.mass_kg()
    }
    fn launch_state(&self, state: &Self::State) -> Self::State {
        self.inner.launch_state(state)
    }
    fn reflected_inertia_kgm2(&self) -> f64 {
        self.inner.reflected_inertia_kgm2()
    }
    fn max_wheel_force_n(&self, state: &Self::State, speed_mps: f64, dt_s: f64) -> f64 {
        self.inner.max_wheel_force_n(state, speed_mps, dt_s)
    }
    fn sustained_wheel_force_n(&self, speed_mps: f64) -> f64 {
        let key = speed_mps.to_bits();
        if let Some(f) = self.sustained.borrow().get(&key) {
            return *f;
        }
        let f = self.inner.sustained_wheel_force_n(speed_mps);
        self.sustained.borrow_mut().insert(key, f);
        f
    }
    fn step(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> Option<(sim_core::powertrain::StepPowers, Self::State)> {
        self.inner.step(state, wheel_force_n, speed_mps, dt_s)
    }
    fn max_wheel_force_and_inertia(
        &self,
        state: &Self::State,
        speed_mps: f64,
        dt_s: f64,
    ) -> (f64, f64) {
        self.inner
            .max_wheel_force_and_inertia(state, speed_mps, dt_s)
    }
    fn step_accelerating(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        accel_mps2: f64,
        dt_s: f64,
    ) -> Option<(sim_core::powertrain::StepPowers, Self::State)> {
        self.inner
            .step_accelerating(state, wheel_force_n, speed_mps, accel_mps2, dt_s)
    }
    fn can_step(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        accel_mps2: f64,
        dt_s: f64,
    ) -> bool {
        self.inner
            .can_step(state, wheel_force_n, speed_mps, accel_mps2, dt_s)
    }
    fn stored_energy_j(&self, state: &Self::State) -> f64 {
        self.inner.stored_energy_j(state)
    }
    fn soe(&self, state: &Self::State) -> Option<f64> {
        self.inner.soe(state)
    }
    fn soe_limits(&self) -> Option<(f64, f64)> {
        self.inner.soe_limits()
    }
    fn fuel_density_kgpm3(&self) -> f64 {
        self.inner.fuel_density_kgpm3()
    }
    fn fuel_per_stored_joule_kg(&self) -> f64 {
        self.inner.fuel_per_stored_joule_kg()
    }
}

/// A powertrain that counts the calls made of it and otherwise is the one
/// it wraps.
struct Counted<'a, P> {
    inner: &'a P,
    /// Answer feasibility by solving the step, as the drive loop used to.
    baseline: bool,
    steps: Cell<u64>,
    feasibility: Cell<u64>,
    max_force: Cell<u64>,
    sustained: Cell<u64>,
}

impl<'a, P> Counted<'a, P> {
    fn new(inner: &'a P, baseline: bool) -> Self {
        Self {
            inner,
            baseline,
            steps: Cell::new(0),
            feasibility: Cell::new(0),
            max_force: Cell::new(0),
            sustained: Cell::new(0),
        }
    }
}

fn bump(c: &Cell<u64>) {
    c.set(c.get() + 1);
}

impl<P: Powertrain> Powertrain for Counted<'_, P> {
    type State = P::State;

    fn mass_kg(&self) -> f64 {
        self.inner.mass_kg()
    }
    fn launch_state(&self, state: &Self::State) -> Self::State {
        self.inner.launch_state(state)
    }
    fn reflected_inertia_kgm2(&self) -> f64 {
        self.inner.reflected_inertia_kgm2()
    }
    fn max_wheel_force_n(&self, state: &Self::State, speed_mps: f64, dt_s: f64) -> f64 {
        bump(&self.max_force);
        self.inner.max_wheel_force_n(state, speed_mps, dt_s)
    }
    fn sustained_wheel_force_n(&self, speed_mps: f64) -> f64 {
        bump(&self.sustained);
        self.inner.sustained_wheel_force_n(speed_mps)
    }
    fn step(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> Option<(sim_core::powertrain::StepPowers, Self::State)> {
        bump(&self.steps);
        self.inner.step(state, wheel_force_n, speed_mps, dt_s)
    }
    fn max_wheel_force_and_inertia(
        &self,
        state: &Self::State,
        speed_mps: f64,
        dt_s: f64,
    ) -> (f64, f64) {
        bump(&self.max_force);
        self.inner
            .max_wheel_force_and_inertia(state, speed_mps, dt_s)
    }
    fn step_accelerating(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        accel_mps2: f64,
        dt_s: f64,
    ) -> Option<(sim_core::powertrain::StepPowers, Self::State)> {
        bump(&self.steps);
        self.inner
            .step_accelerating(state, wheel_force_n, speed_mps, accel_mps2, dt_s)
    }
    fn can_step(
        &self,
        state: &Self::State,
        wheel_force_n: f64,
        speed_mps: f64,
        accel_mps2: f64,
        dt_s: f64,
    ) -> bool {
        if self.baseline {
            bump(&self.steps);
            self.inner
                .step_accelerating(state, wheel_force_n, speed_mps, accel_mps2, dt_s)
                .is_some()
        } else {
            bump(&self.feasibility);
            self.inner
                .can_step(state, wheel_force_n, speed_mps, accel_mps2, dt_s)
        }
    }
    fn stored_energy_j(&self, state: &Self::State) -> f64 {
        self.inner.stored_energy_j(state)
    }
    fn soe(&self, state: &Self::State) -> Option<f64> {
        self.inner.soe(state)
    }
    fn soe_limits(&self) -> Option<(f64, f64)> {
        self.inner.soe_limits()
    }
    fn fuel_density_kgpm3(&self) -> f64 {
        self.inner.fuel_density_kgpm3()
    }
    fn fuel_per_stored_joule_kg(&self) -> f64 {
        self.inner.fuel_per_stored_joule_kg()
    }
}
