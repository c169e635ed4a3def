//! The public cycles of the repository's `data/cycles`, read the simple way
//! for the controller examples (the files are known to be well formed; the
//! seeker's reader is the one tested on malformed ones), and their split
//! into the set the controllers' defaults are tuned on and the set they are
//! judged on.

#![allow(
    dead_code,
    reason = "each example that includes this module uses a part of it"
)]

use sim_core::cycle::Cycle;
use sim_core::terrain::terrain_by_name;

/// The urban cycles the ECMS's defaults are chosen on (`ecms_sweep`).
pub const TUNING: [&str; 4] = ["uddshdv", "manhattan", "cbdtruck", "epa_ph2_transient"];

/// The urban cycles no default was chosen on: the controllers are judged on
/// them (`hybrid_table`), and a change tuned on them would void the split.
pub const TEST_URBAN: [&str; 5] = ["wvucity", "newyorkbus", "cbdbus", "busrte", "ukbus6"];

/// The faster cycles, reported beside the urban ones and used for no
/// choice: suburban, interstate, and the 55 mph cruise with grades.
pub const OTHER: [&str; 3] = ["wvusub", "wvuinter", "epa_ph2_urban_55mph"];

/// A public cycle on hard road.
pub fn cycle(name: &str) -> Cycle {
    let path = format!("{}/../data/cycles/{name}.csv", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let (mut t, mut v, mut g) = (vec![], vec![], vec![]);
    for line in text.lines().skip(1) {
        let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        t.push(f[0]);
        v.push(f[1]);
        g.push(f[2]);
    }
    Cycle::new(t, v, g, terrain_by_name("hard_road").unwrap()).unwrap()
}
