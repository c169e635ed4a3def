//! Evaluating one candidate of a design space: build its powertrain from the
//! space's vehicle file and its design variables, run every test of the
//! space, and name each metric `test.metric` in user units.
//!
//! This is what a worker runs for each job. The vehicle file and the cycles
//! are read once, when the evaluator is made; an evaluation itself touches
//! no file and is a pure function of the design.

use std::collections::BTreeMap;

use sim_core::accel::{AccelTest, accelerate};
use sim_core::cycle::Cycle;
use sim_core::drive::drive;
use sim_core::powertrain::Powertrain;
use sim_core::spec::ControllerKind;
use sim_core::terrain::{Terrain, terrain_by_name};

use crate::cycle_io::{load_micro_trips_from, load_mission_from};
use crate::design::{self, Value};
use crate::files::{Disk, Files};
use crate::inputs::{InputError, TruckFile, load_cycle_from, load_truck_from};
use crate::metrics::{accel_metrics, cycle_metrics};
use crate::simulate::PowertrainKind;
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
        let truck = load_truck_from(files, &space.vehicle)?;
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
        })
    }

    /// Runs every test on the design. An error is a design the models
    /// refuse (a value out of its range), said in words.
    pub fn evaluate<S: AsRef<str>>(
        &self,
        design: &[(S, Value)],
    ) -> Result<BTreeMap<String, f64>, String> {
        let mut spec = self.truck.spec.clone();
        for (name, value) in design {
            design::apply(&mut spec, name.as_ref(), value).map_err(|e| e.to_string())?;
        }
        let engine = &self.truck.base_engine;
        let vehicle = spec.vehicle(engine).map_err(|e| e.to_string())?;
        // Tire pressure changes the running gear only, so each test's
        // vehicle is cheap to make and the powertrain is built once.
        let mut vehicles = Vec::with_capacity(self.tests.len());
        for t in &self.tests {
            vehicles.push(match t.inflation_pressure_pa {
                None => vehicle.clone(),
                Some(_) => with_pressure(&spec, t.inflation_pressure_pa)
                    .vehicle(engine)
                    .map_err(|e| e.to_string())?,
            });
        }
        match self.powertrain {
            PowertrainKind::Conventional => {
                let pt = spec.conventional(engine).map_err(|e| e.to_string())?;
                Ok(self.run(&vehicles, &pt, |_| ()))
            }
            PowertrainKind::Series => {
                let pt = spec
                    .series_with_maps(engine, &self.truck.machine_maps, &vehicle, self.controller)
                    .map_err(|e| e.to_string())?;
                Ok(self.run(&vehicles, &pt, |v0| pt.initial_state(v0)))
            }
        }
    }

    fn run<P: Powertrain>(
        &self,
        vehicles: &[sim_core::vehicle::Vehicle],
        pt: &P,
        initial: impl Fn(f64) -> P::State,
    ) -> BTreeMap<String, f64> {
        let mut out = BTreeMap::new();
        for (test, vehicle) in self.tests.iter().zip(vehicles) {
            let metrics = match &test.loaded {
                Loaded::Accel(t) => accel_metrics(&accelerate(vehicle, pt, initial(0.0), t)),
                Loaded::Cycle(c) => {
                    cycle_metrics(&drive(vehicle, pt, initial(c.speed_mps()[0]), c, false).metrics)
                }
            };
            for m in metrics {
                out.insert(format!("{}.{}", test.name, m.name), m.value);
            }
        }
        out
    }
}
