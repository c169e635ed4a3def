//! Driving cycles: the demanded speed, the grade and the terrain over time.
//!
//! This is the paper's driving-cycle block. A cycle is data handed in by the
//! caller (read from a CSV at the edge, or built by the cycle generator); it is
//! validated once here, so that the simulator can index it without checks.
//! Each sample names its terrain by index into the cycle's own terrain list,
//! so the vehicle-load block applies the right traction limit and motion
//! resistance step by step.

use crate::error::ParamError;
use crate::terrain::Terrain;

/// A validated, time-based driving cycle.
#[derive(Debug, Clone)]
pub struct Cycle {
    time_s: Vec<f64>,
    speed_mps: Vec<f64>,
    /// Grade as rise over run (0.6 is the 60 % gradability test).
    grade: Vec<f64>,
    terrain_index: Vec<u16>,
    terrains: Vec<Terrain>,
}

impl Cycle {
    /// Builds a cycle on a single terrain from columns as they come from a
    /// `time_s,speed_mps,grade_pct` file. Errors name the column and row.
    pub fn new(
        time_s: Vec<f64>,
        speed_mps: Vec<f64>,
        grade_pct: Vec<f64>,
        terrain: Terrain,
    ) -> Result<Self, ParamError> {
        let n = time_s.len();
        Self::with_terrains(time_s, speed_mps, grade_pct, vec![0; n], vec![terrain])
    }

    /// Builds a cycle whose samples each name a terrain of `terrains`.
    pub fn with_terrains(
        time_s: Vec<f64>,
        speed_mps: Vec<f64>,
        grade_pct: Vec<f64>,
        terrain_index: Vec<u16>,
        terrains: Vec<Terrain>,
    ) -> Result<Self, ParamError> {
        let n = time_s.len();
        if n < 2 {
            return Err(ParamError::new(
                "cycle.time_s",
                format!("needs at least 2 samples, got {n}"),
            ));
        }
        for (name, len) in [
            ("cycle.speed_mps", speed_mps.len()),
            ("cycle.grade_pct", grade_pct.len()),
            ("cycle.terrain", terrain_index.len()),
        ] {
            if len != n {
                return Err(ParamError::new(
                    name,
                    format!("has {len} samples but time_s has {n}"),
                ));
            }
        }
        for i in 0..n {
            let t = time_s[i];
            if !t.is_finite() {
                return Err(ParamError::new(
                    format!("cycle.time_s[{i}]"),
                    format!("must be finite, got {t}"),
                ));
            }
            if i > 0 && t <= time_s[i - 1] {
                return Err(ParamError::new(
                    format!("cycle.time_s[{i}]"),
                    format!(
                        "time must be strictly increasing, but {t} follows {}",
                        time_s[i - 1]
                    ),
                ));
            }
            let v = speed_mps[i];
            if !v.is_finite() || v < 0.0 {
                return Err(ParamError::new(
                    format!("cycle.speed_mps[{i}]"),
                    format!("must be a finite speed of zero or more, got {v}"),
                ));
            }
            let g = grade_pct[i];
            // Beyond 100 % (45 degrees) no road vehicle model here is meaningful.
            if !g.is_finite() || g.abs() > 100.0 {
                return Err(ParamError::new(
                    format!("cycle.grade_pct[{i}]"),
                    format!("must be a finite grade between -100 and 100 %, got {g}"),
                ));
            }
            let k = terrain_index[i] as usize;
            if k >= terrains.len() {
                return Err(ParamError::new(
                    format!("cycle.terrain[{i}]"),
                    format!(
                        "names terrain {k} but the cycle has {} terrains",
                        terrains.len()
                    ),
                ));
            }
        }
        for (k, t) in terrains.iter().enumerate() {
            t.validate()
                .map_err(|e| e.within(&format!("cycle.terrains[{k}]")))?;
        }
        Ok(Self {
            time_s,
            speed_mps,
            grade: grade_pct.iter().map(|g| g / 100.0).collect(),
            terrain_index,
            terrains,
        })
    }

    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// Always false: a valid cycle has at least two samples.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    pub fn time_s(&self) -> &[f64] {
        &self.time_s
    }

    pub fn speed_mps(&self) -> &[f64] {
        &self.speed_mps
    }

    /// Grade as rise over run at each sample.
    pub fn grade(&self) -> &[f64] {
        &self.grade
    }

    pub fn terrain_index(&self) -> &[u16] {
        &self.terrain_index
    }

    pub fn terrains(&self) -> &[Terrain] {
        &self.terrains
    }

    pub fn duration_s(&self) -> f64 {
        self.time_s[self.len() - 1] - self.time_s[0]
    }

    /// Demanded distance by the trapezoidal rule, which is what a
    /// quasi-static step of constant acceleration covers.
    pub fn distance_m(&self) -> f64 {
        self.time_s
            .windows(2)
            .zip(self.speed_mps.windows(2))
            .map(|(t, v)| 0.5 * (v[0] + v[1]) * (t[1] - t[0]))
            .sum()
    }
}
