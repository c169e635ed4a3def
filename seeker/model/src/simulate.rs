//! `seeker simulate`: one design, one test, every metric with its unit.
//!
//! The vehicle file gives the stock truck and a default hybrid design;
//! `--design` overrides design variables by the same names a design space
//! uses. A driving-cycle test prints the cycle metrics (and writes the
//! per-step trace on request); an acceleration test prints top speed, the
//! 0–30 and 0–50 mph times, the distance in 10 s and the ability to move.

use std::io::Write;
use std::path::PathBuf;

use sim_core::accel::{AccelTest, accelerate};
use sim_core::drive::{DriveOutcome, drive};
use sim_core::powertrain::Powertrain;
use sim_core::spec::ControllerKind;
use sim_core::terrain::terrain_by_name;

use crate::assumptions::{self, Assumption};
use crate::cycle_io::load_cycle;
use crate::design::{self, DesignError, PowertrainKind, Value};
use crate::inputs::{InputError, load_truck};
use crate::metrics::{Metric, accel_metrics, cycle_metrics};

/// Which test to run.
#[derive(Debug, Clone)]
pub enum TestSpec {
    Cycle(PathBuf),
    Accel { grade_pct: f64 },
}

/// A validated `seeker simulate` request.
#[derive(Debug, Clone)]
pub struct SimulateConfig {
    pub vehicle: PathBuf,
    pub powertrain: PowertrainKind,
    pub test: TestSpec,
    /// Terrain for a cycle without a terrain column, and for the
    /// acceleration test.
    pub terrain: String,
    pub design: Vec<(String, Value)>,
    /// The tires' pressure instead of the vehicle file's, Pa.
    pub inflation_pressure_pa: Option<f64>,
    pub controller: ControllerKind,
    /// Drive a series hybrid's cycle by the dynamic-programming optimum on
    /// this grid instead of `controller`.
    pub optimal: Option<sim_core::optimal::DpGrid>,
    pub trace: Option<PathBuf>,
    pub json: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Design(#[from] DesignError),
    #[error("{path}: {error}")]
    Param {
        path: PathBuf,
        error: sim_core::ParamError,
    },
    #[error("unknown terrain {0:?}")]
    UnknownTerrain(String),
    #[error("cannot write {path}: {error}")]
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
}

/// What a simulation produced, ready to print.
#[derive(Debug, Clone)]
pub struct Report {
    pub title: String,
    pub metrics: Vec<Metric>,
    /// Every default applied that the vehicle file did not choose.
    pub assumptions: Vec<Assumption>,
}

impl Report {
    pub fn table(&self) -> String {
        let mut out = format!("{}\n", self.title);
        let width = self.metrics.iter().map(|m| m.name.len()).max().unwrap_or(0);
        for m in &self.metrics {
            out.push_str(&format!(
                "  {:<width$}  {:>14}  {}\n",
                m.name,
                format_value(m.value),
                m.unit
            ));
        }
        if !self.assumptions.is_empty() {
            out.push_str("assumptions (defaults the vehicle file did not set):\n");
            for a in &self.assumptions {
                out.push_str(&format!("  {} = {} ({})\n", a.name, a.value, a.source));
            }
        }
        out
    }

    pub fn json(&self) -> String {
        let mut map = serde_json::Map::new();
        for m in &self.metrics {
            map.insert(m.name.to_string(), serde_json::json!(m.value));
        }
        map.insert(
            "assumptions".to_string(),
            serde_json::json!(self.assumptions),
        );
        serde_json::Value::Object(map).to_string()
    }
}

fn format_value(x: f64) -> String {
    if x == 0.0 || (x.abs() >= 0.01 && x.abs() < 1e6) {
        format!("{x:.4}")
    } else {
        format!("{x:.4e}")
    }
}

/// Runs the request and returns its report.
pub fn simulate(cfg: &SimulateConfig) -> Result<Report, SimulateError> {
    let mut truck = load_truck(&cfg.vehicle)?;
    for (name, value) in &cfg.design {
        design::apply(&mut truck.spec, name, value)?;
    }
    if let Some(p) = cfg.inflation_pressure_pa {
        truck.spec.vehicle.tires.inflation_pressure_pa = p;
    }
    let param = |error| SimulateError::Param {
        path: cfg.vehicle.clone(),
        error,
    };
    let terrain = terrain_by_name(&cfg.terrain)
        .ok_or_else(|| SimulateError::UnknownTerrain(cfg.terrain.clone()))?;
    let vehicle = truck.spec.vehicle(&truck.base_engine).map_err(param)?;
    let applied = assumptions::applied(
        &truck.raw,
        &truck.spec,
        &truck.machine_maps,
        cfg.powertrain,
        cfg.controller,
    );
    let report = match cfg.powertrain {
        PowertrainKind::Conventional => {
            let pt = truck.spec.conventional(&truck.base_engine).map_err(param)?;
            run(cfg, &vehicle, &pt, |_| (), &terrain, "conventional truck")
        }
        PowertrainKind::Series => {
            let pt = truck
                .spec
                .series_with_maps(
                    &truck.base_engine,
                    &truck.machine_maps,
                    &vehicle,
                    cfg.controller,
                )
                .map_err(param)?;
            if let (Some(grid), TestSpec::Cycle(path)) = (cfg.optimal, &cfg.test) {
                return optimal(cfg, &vehicle, &pt, &terrain, path, grid).map(|report| Report {
                    assumptions: applied,
                    ..report
                });
            }
            let name = match cfg.controller {
                ControllerKind::Ecms => "series hybrid (ECMS)",
                ControllerKind::Thermostat => "series hybrid (thermostat)",
            };
            run(
                cfg,
                &vehicle,
                &pt,
                |v0| pt.initial_state(v0),
                &terrain,
                name,
            )
        }
    }?;
    Ok(Report {
        assumptions: applied,
        ..report
    })
}

fn run<P: Powertrain>(
    cfg: &SimulateConfig,
    vehicle: &sim_core::vehicle::Vehicle,
    pt: &P,
    initial: impl Fn(f64) -> P::State,
    terrain: &sim_core::terrain::Terrain,
    name: &str,
) -> Result<Report, SimulateError> {
    match &cfg.test {
        TestSpec::Cycle(path) => {
            let cycle = load_cycle(path, terrain)?;
            let state = initial(cycle.speed_mps()[0]);
            let out = drive(vehicle, pt, state, &cycle, cfg.trace.is_some());
            if let Some(trace) = &cfg.trace {
                write_trace(trace, &out).map_err(|error| SimulateError::Write {
                    path: trace.clone(),
                    error,
                })?;
            }
            Ok(Report {
                title: format!("{name} on {}", path.display()),
                metrics: cycle_metrics(&out.metrics),
                assumptions: vec![],
            })
        }
        TestSpec::Accel { grade_pct } => {
            let test = AccelTest::on(terrain.clone(), grade_pct / 100.0);
            let a = accelerate(vehicle, pt, initial(0.0), &test);
            Ok(Report {
                title: format!(
                    "{name}, acceleration test on {} at {grade_pct} % grade",
                    terrain.name
                ),
                metrics: accel_metrics(&a),
                assumptions: vec![],
            })
        }
    }
}

/// A series hybrid's cycle driven by the dynamic-programming optimum: the
/// cycle metrics, and the grid it was solved on.
fn optimal(
    cfg: &SimulateConfig,
    vehicle: &sim_core::vehicle::Vehicle,
    pt: &sim_core::series::Series,
    terrain: &sim_core::terrain::Terrain,
    path: &std::path::Path,
    grid: sim_core::optimal::DpGrid,
) -> Result<Report, SimulateError> {
    let cycle = load_cycle(path, terrain)?;
    let (policy, out) =
        sim_core::optimal::optimal_drive(vehicle, pt, &cycle, grid, cfg.trace.is_some());
    if let Some(trace) = &cfg.trace {
        write_trace(trace, &out).map_err(|error| SimulateError::Write {
            path: trace.clone(),
            error,
        })?;
    }
    let mut metrics = cycle_metrics(&out.metrics);
    metrics.extend(crate::metrics::dp_grid_metrics(
        policy.grid().soe_points,
        policy.speed_classes(),
    ));
    Ok(Report {
        title: format!(
            "series hybrid (dynamic-programming optimum, {} SOE points x {} genset speed classes) on {}",
            policy.grid().soe_points,
            policy.speed_classes(),
            path.display()
        ),
        metrics,
        assumptions: vec![],
    })
}

/// The per-step time series, SI units in every column name.
fn write_trace(path: &std::path::Path, out: &DriveOutcome) -> std::io::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(
        w,
        "time_s,speed_demand_mps,speed_mps,grade_pct,terrain,wheel_force_n,force_limit_n,saturated,soe,\
fuel_rate_kgps,wheel_power_w,brake_power_w,engine_speed_radps,engine_torque_nm,gear,genset_power_w,\
ress_terminal_power_w,motor_speed_radps,motor_torque_nm,engine_loss_w,converter_loss_w,driveline_loss_w,\
generator_loss_w,motor_loss_w,inverter_loss_w,dcdc_loss_w,ress_loss_w,accessory_power_w,\
engine_inertia_w,slip_loss_w,genset_started,genset_kinetic_increase_w,genset_transient_loss_w"
    )?;
    for r in &out.trace {
        let p = &r.powers;
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.time_s,
            r.speed_demand_mps,
            r.speed_mps,
            r.grade * 100.0,
            r.terrain,
            r.wheel_force_n,
            r.force_limit_n,
            r.saturated as u8,
            r.soe,
            p.fuel_rate_kgps,
            p.wheel_power_w,
            p.brake_power_w,
            p.engine_speed_radps,
            p.engine_torque_nm,
            p.gear,
            p.genset_power_w,
            p.ress_terminal_power_w,
            p.motor_speed_radps,
            p.motor_torque_nm,
            p.engine_loss_w,
            p.converter_loss_w,
            p.driveline_loss_w,
            p.generator_loss_w,
            p.motor_loss_w,
            p.inverter_loss_w,
            p.dcdc_loss_w,
            p.ress_loss_w,
            p.accessory_power_w,
            p.engine_inertia_w,
            p.slip_loss_w,
            p.genset_started as u8,
            p.genset_kinetic_increase_w,
            p.genset_transient_loss_w
        )?;
    }
    w.flush()
}
