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

    /// The most samples [`Cycle::resampled`] makes: a day at 1 kHz, past
    /// any logged drive, so that a typing slip in the rate cannot ask for
    /// more memory than the machine has.
    pub const MAX_RESAMPLED_LEN: usize = 86_400_000;

    /// This cycle sampled at `rate_hz` from its first time on, by linear
    /// interpolation of speed and grade, each sample on the terrain of the
    /// sample at or before it: how logged data at another rate looks to the
    /// simulator. Times are `t0 + j / rate_hz` (not a running sum, so that
    /// they end exactly), up to the last time rounded to the rate; a cycle
    /// given at 1 Hz from 0 s comes back unchanged at 1 Hz.
    pub fn resampled(&self, rate_hz: u32) -> Result<Cycle, ParamError> {
        if rate_hz == 0 {
            return Err(ParamError::new("cycle.rate_hz", "must be at least 1 Hz"));
        }
        let (t, v, g) = (&self.time_s, &self.speed_mps, &self.grade);
        let rate = f64::from(rate_hz);
        let t0 = t[0];
        let steps = (self.duration_s() * rate).round();
        if steps + 1.0 > Self::MAX_RESAMPLED_LEN as f64 {
            return Err(ParamError::new(
                "cycle.rate_hz",
                format!(
                    "{rate_hz} Hz over {} s would make more than {} samples",
                    self.duration_s(),
                    Self::MAX_RESAMPLED_LEN
                ),
            ));
        }
        // Within the bound just checked.
        let n = steps as usize;
        let (mut ts, mut vs, mut gs, mut ti) = (
            Vec::with_capacity(n + 1),
            Vec::with_capacity(n + 1),
            Vec::with_capacity(n + 1),
            Vec::with_capacity(n + 1),
        );
        let mut k = 0;
        for j in 0..=n {
            let time = t0 + j as f64 / rate;
            while k + 2 < t.len() && t[k + 1] <= time {
                k += 1;
            }
            let f = ((time - t[k]) / (t[k + 1] - t[k])).clamp(0.0, 1.0);
            ts.push(time);
            vs.push(v[k] + f * (v[k + 1] - v[k]));
            // `with_terrains` takes the grade in percent.
            gs.push(100.0 * (g[k] + f * (g[k + 1] - g[k])));
            ti.push(if f >= 1.0 {
                self.terrain_index[k + 1]
            } else {
                self.terrain_index[k]
            });
        }
        Self::with_terrains(ts, vs, gs, ti, self.terrains.clone())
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "a failed unwrap is how a test fails")]

    use super::*;
    use crate::terrain::terrain_by_name;

    fn two_terrains() -> Cycle {
        let road = terrain_by_name("hard_road").unwrap();
        let mud = terrain_by_name("secondary_mud").unwrap();
        Cycle::with_terrains(
            vec![10.0, 11.0, 13.0],
            vec![0.0, 2.0, 6.0],
            vec![0.0, 10.0, 0.0],
            vec![0, 1, 1],
            vec![road, mud],
        )
        .unwrap()
    }

    #[test]
    fn resampling_interpolates_from_the_first_time_and_keeps_the_terrains() {
        let c = two_terrains().resampled(2).unwrap();
        assert_eq!(c.time_s(), &[10.0, 10.5, 11.0, 11.5, 12.0, 12.5, 13.0]);
        assert_eq!(c.speed_mps(), &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert!((c.grade()[1] - 0.05).abs() < 1e-12);
        // A sample takes the terrain of the sample at or before it.
        assert_eq!(c.terrain_index(), &[0, 0, 1, 1, 1, 1, 1]);
        // A linear trace keeps its distance exactly.
        assert!((c.distance_m() - two_terrains().distance_m()).abs() < 1e-9);
    }

    #[test]
    fn a_rate_of_zero_or_past_the_bound_is_refused() {
        let c = two_terrains();
        assert_eq!(c.resampled(0).unwrap_err().field, "cycle.rate_hz");
        let e = c.resampled(u32::MAX).unwrap_err();
        assert!(e.reason.contains("more than 86400000 samples"), "{e}");
    }
}
