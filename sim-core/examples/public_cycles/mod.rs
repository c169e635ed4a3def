//! The public cycles of the repository's `data/cycles`, read the simple way
//! for the controller examples (the files are known to be well formed; the
//! seeker's reader is the one tested on malformed ones).

use sim_core::cycle::Cycle;
use sim_core::terrain::terrain_by_name;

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
