//! Shared fixtures of the sim-core integration tests: the FMTV example
//! vehicle of this repository and the public cycles of its `data/`.

#![allow(dead_code)]

use sim_core::Engine;
use sim_core::conventional::Conventional;
use sim_core::cycle::Cycle;
use sim_core::series::Series;
use sim_core::spec::{ControllerKind, TruckSpec};
use sim_core::terrain::{Terrain, terrain_by_name};
use sim_core::vehicle::Vehicle;

pub const SHARED_CYCLES: [&str; 5] = [
    "uddshdv",
    "manhattan",
    "cbdtruck",
    "epa_ph2_transient",
    "epa_ph2_urban_55mph",
];

pub fn fmtv() -> TruckSpec {
    toml::from_str(include_str!("../../../examples/fmtv.toml")).expect("examples/fmtv.toml parses")
}

pub fn road() -> Terrain {
    terrain_by_name("hard_road").expect("built-in terrain")
}

/// A public cycle from the repository's `data/cycles`, parsed the simple
/// way: the files are known to be well formed (the seeker's reader is tested on
/// malformed ones).
pub fn shared_cycle(name: &str) -> Cycle {
    let path = format!(
        "{}/../data/cycles/{name}.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let (mut t, mut v, mut g) = (vec![], vec![], vec![]);
    for line in text.lines().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().expect("number"))
            .collect();
        t.push(f[0]);
        v.push(f[1]);
        g.push(f[2]);
    }
    Cycle::new(t, v, g, road()).expect("shared cycle is valid")
}

pub struct Trucks {
    pub spec: TruckSpec,
    pub engine: Engine,
    pub vehicle: Vehicle,
}

impl Trucks {
    pub fn new(spec: TruckSpec) -> Self {
        let engine = Engine::default_diesel();
        let vehicle = spec.vehicle(&engine).expect("vehicle builds");
        Self {
            spec,
            engine,
            vehicle,
        }
    }

    pub fn conventional(&self) -> Conventional {
        self.spec
            .conventional(&self.engine)
            .expect("conventional builds")
    }

    pub fn series(&self, controller: ControllerKind) -> Series {
        self.spec
            .series(&self.engine, &self.vehicle, controller)
            .expect("series builds")
    }
}

/// Micro-trips of every public cycle in the repository's `data/cycles`, in
/// file name order.
pub fn shared_micro_trips() -> Vec<sim_core::mission::MicroTrip> {
    let mut trips = vec![];
    for name in SHARED_CYCLES_SORTED {
        let c = shared_cycle(name);
        let grade_pct: Vec<f64> = c.grade().iter().map(|g| g * 100.0).collect();
        trips.extend(sim_core::mission::split_micro_trips(
            name,
            c.time_s(),
            c.speed_mps(),
            &grade_pct,
        ));
    }
    trips
}

pub const SHARED_CYCLES_SORTED: [&str; 5] = [
    "cbdtruck",
    "epa_ph2_transient",
    "epa_ph2_urban_55mph",
    "manhattan",
    "uddshdv",
];

/// The FMTV file with its central tire inflation set to `pressure_pa`.
pub fn fmtv_at(pressure_pa: f64) -> TruckSpec {
    let mut spec = fmtv();
    spec.vehicle.tires.inflation_pressure_pa = pressure_pa;
    spec
}
