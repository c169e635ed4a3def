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

use crate::design::{self, Value};
use crate::inputs::{InputError, TruckFile, load_cycle, load_truck};
use crate::metrics::{accel_metrics, cycle_metrics};
use crate::simulate::PowertrainKind;
use crate::space::{Space, TestKind};

/// A test with its data loaded.
#[derive(Debug, Clone)]
enum Loaded {
    Accel(AccelTest),
    Cycle(Cycle),
}

/// Everything an evaluation needs, read once.
#[derive(Debug, Clone)]
pub struct Evaluator {
    truck: TruckFile,
    powertrain: PowertrainKind,
    controller: ControllerKind,
    tests: Vec<(String, Loaded)>,
}

fn terrain(name: &str) -> Terrain {
    // Space parsing has already refused unknown terrains.
    terrain_by_name(name)
        .unwrap_or_else(|| terrain_by_name("hard_road").expect("the built-in hard road exists"))
}

impl Evaluator {
    pub fn new(space: &Space) -> Result<Self, InputError> {
        let truck = load_truck(&space.vehicle)?;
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
                } => Loaded::Cycle(load_cycle(path, &terrain(name))?),
            };
            tests.push((t.name.clone(), loaded));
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
        match self.powertrain {
            PowertrainKind::Conventional => {
                let pt = spec.conventional(engine).map_err(|e| e.to_string())?;
                Ok(self.run(&vehicle, &pt, |_| ()))
            }
            PowertrainKind::Series => {
                let pt = spec
                    .series(engine, &vehicle, self.controller)
                    .map_err(|e| e.to_string())?;
                Ok(self.run(&vehicle, &pt, |v0| pt.initial_state(v0)))
            }
        }
    }

    fn run<P: Powertrain>(
        &self,
        vehicle: &sim_core::vehicle::Vehicle,
        pt: &P,
        initial: impl Fn(f64) -> P::State,
    ) -> BTreeMap<String, f64> {
        let mut out = BTreeMap::new();
        for (name, test) in &self.tests {
            let metrics = match test {
                Loaded::Accel(t) => accel_metrics(&accelerate(vehicle, pt, initial(0.0), t)),
                Loaded::Cycle(c) => {
                    cycle_metrics(&drive(vehicle, pt, initial(c.speed_mps()[0]), c, false).metrics)
                }
            };
            for m in metrics {
                out.insert(format!("{name}.{}", m.name), m.value);
            }
        }
        out
    }
}
