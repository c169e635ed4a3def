//! Mission profiles and the cycles built from them (the paper's "Driving
//! cycles" section, Table 1 and Figs. 1-2).
//!
//! A [`MissionProfile`] gives the share of the cycle on each terrain. The
//! builder ([`build_cycle`]) sizes one segment per terrain to a target
//! duration or distance, finds what the truck can attain there (an
//! [`Envelope`] over the segment's grades) and fills the segment either with
//! a linear-mode trip or with measured micro-trips, never demanding more speed,
//! acceleration or braking than the envelope allows. The result is a
//! [`Cycle`] whose samples carry their terrain and grade.
//!
//! Shares are shares of the target quantity: of time for a cycle built to a
//! duration, of distance for one built to a distance. Both kinds meet them to
//! rounding, well inside the 1 % of the total the issue asks for.
//!
//! Micro-trips (kinematic sequences: an idle period followed by movement until
//! the next stop) come in as data, split from measured cycles by
//! [`split_micro_trips`]; reading the files is the caller's business.
//!
//! Choices, each of which the tests hold the builder to:
//! - The limits of a segment are those of the worst grade its terrain can
//!   show (the hilly profile's steepest climb, or the steepest grade of the
//!   micro-trips on a terrain without a profile), so a demand is attainable
//!   wherever on the profile a sample lands. A truck that cannot climb the
//!   steepest grade of the hills therefore stands through them.
//! - Micro-trips are *clipped* to the envelope (top speed, then braking, then
//!   acceleration, see [`clip_to_envelope`]) and *rejected* when clipping
//!   would cost them more than [`MAX_CLIP_DISTANCE_LOSS`] of their distance;
//!   the summary counts both. What the drawn trips cannot fill exactly is
//!   filled by one linear-mode trip.
//! - On a terrain where the truck is immobilized a segment built to a
//!   duration stands still for its share; one built to a distance cannot
//!   exist and is refused with [`BuildError::Immobilized`].
//! - Segments meet at rest; the sample they share sits on level ground.

use serde::Deserialize;

use crate::attainable::Envelope;
use crate::cycle::Cycle;
use crate::error::{ParamError, positive};
use crate::powertrain::Powertrain;
use crate::terrain::{GradeProfile, Terrain, table1_terrains, terrain_by_name};
use crate::vehicle::Vehicle;

/// How far the shares may sum from 1.
pub const SHARE_SUM_TOLERANCE: f64 = 1e-6;
/// Idle at the start of every linear-mode trip, s (the paper: five seconds).
pub const LINEAR_IDLE_S: f64 = 5.0;
/// Share of the attainable top speed a linear-mode trip cruises at. The last
/// tenth of the top speed is approached only asymptotically at full power,
/// so a constant acceleration that must hold all the way up to it would be
/// very slow; cruising at 90 % keeps the acceleration phase near the
/// truck's real capability.
pub const LINEAR_CRUISE_SHARE: f64 = 0.9;
/// Sample period of generated trips, s; every breakpoint of a linear-mode
/// trip is a sample too, so steps can be shorter.
pub const SAMPLE_PERIOD_S: f64 = 1.0;
/// Longest duration a cycle, or one segment of a cycle built to a distance,
/// may have, s (about 11.6 days, a million samples): a bound on memory
/// whatever distance is asked on however slow a terrain.
pub const MAX_CYCLE_DURATION_S: f64 = 1e6;
/// A measured micro-trip that clipping to the envelope would rob of more
/// than this share of its distance no longer resembles the driving it was
/// measured in, and is rejected rather than clipped.
pub const MAX_CLIP_DISTANCE_LOSS: f64 = 0.3;
/// Speed at or below which a measured sample counts as standing, m/s.
pub const STOP_SPEED_MPS: f64 = 0.01;
/// Grid points of the sampling closer than this to a breakpoint are left
/// out, s, so that no step is vanishingly short.
const MIN_STEP_S: f64 = 0.05;

/// One line of a mission file: a terrain by name and its share.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionEntry {
    /// Name of a built-in terrain (see [`table1_terrains`]).
    pub terrain: String,
    /// Share of the cycle, 0 to 1.
    pub share: f64,
}

/// A mission file: `[[segment]]` tables, one per terrain.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionFile {
    pub segment: Vec<MissionEntry>,
}

/// A terrain of the mission with its share.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionSegment {
    pub terrain: Terrain,
    pub share: f64,
}

/// A validated mission profile: known, distinct terrains with positive
/// shares summing to 1 within [`SHARE_SUM_TOLERANCE`].
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "MissionFile")]
pub struct MissionProfile {
    segments: Vec<MissionSegment>,
}

impl TryFrom<MissionFile> for MissionProfile {
    type Error = ParamError;

    fn try_from(f: MissionFile) -> Result<Self, ParamError> {
        Self::new(f.segment)
    }
}

impl MissionProfile {
    pub fn new(entries: Vec<MissionEntry>) -> Result<Self, ParamError> {
        if entries.is_empty() {
            return Err(ParamError::new(
                "mission.segment",
                "needs at least one terrain",
            ));
        }
        let mut segments: Vec<MissionSegment> = Vec::with_capacity(entries.len());
        for (i, e) in entries.into_iter().enumerate() {
            let field = format!("mission.segment[{i}]");
            let terrain = terrain_by_name(&e.terrain).ok_or_else(|| {
                let known: Vec<String> = table1_terrains().into_iter().map(|t| t.name).collect();
                ParamError::new(
                    format!("{field}.terrain"),
                    format!(
                        "unknown terrain {:?}; known: {}",
                        e.terrain,
                        known.join(", ")
                    ),
                )
            })?;
            if segments.iter().any(|s| s.terrain.name == terrain.name) {
                return Err(ParamError::new(
                    format!("{field}.terrain"),
                    format!("{:?} is listed twice", e.terrain),
                ));
            }
            if !(e.share.is_finite() && e.share > 0.0 && e.share <= 1.0) {
                return Err(ParamError::new(
                    format!("{field}.share"),
                    format!("must be a share above 0 and at most 1, got {}", e.share),
                ));
            }
            segments.push(MissionSegment {
                terrain,
                share: e.share,
            });
        }
        let sum: f64 = segments.iter().map(|s| s.share).sum();
        if (sum - 1.0).abs() > SHARE_SUM_TOLERANCE {
            return Err(ParamError::new(
                "mission.segment",
                format!("shares sum to {sum}, they must sum to 1 within {SHARE_SUM_TOLERANCE}"),
            ));
        }
        Ok(Self { segments })
    }

    /// The paper's Table 1 on the six built-in terrains. Table 1 prints
    /// 0.2, 0.166, 0.166, 0.166, 0.15, 0.15, which sums to 0.998: the three
    /// secondary-road shares are read as 1/6 each, truncated to three
    /// decimals in print, which makes the profile sum to exactly 1
    /// (0.2 + 3 × 1/6 + 0.3) and moves each of them by 0.00067 at most.
    pub fn table1() -> Self {
        let shares = [0.2, 1.0 / 6.0, 1.0 / 6.0, 1.0 / 6.0, 0.15, 0.15];
        Self {
            segments: table1_terrains()
                .into_iter()
                .zip(shares)
                .map(|(terrain, share)| MissionSegment { terrain, share })
                .collect(),
        }
    }

    pub fn segments(&self) -> &[MissionSegment] {
        &self.segments
    }
}

/// What a cycle is built to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    DurationS(f64),
    DistanceM(f64),
}

/// A measured kinematic sequence: an idle period followed by movement
/// until the next stop, with the grade it was driven on. Time starts at 0.
#[derive(Debug, Clone, PartialEq)]
pub struct MicroTrip {
    /// Where it was cut from (file name and start time), for reports.
    pub source: String,
    pub time_s: Vec<f64>,
    pub speed_mps: Vec<f64>,
    pub grade_pct: Vec<f64>,
}

impl MicroTrip {
    pub fn duration_s(&self) -> f64 {
        self.time_s.last().copied().unwrap_or(0.0)
    }

    pub fn distance_m(&self) -> f64 {
        trapezoid_distance(&self.time_s, &self.speed_mps)
    }

    /// Checks what the builder relies on: equal columns of at least two
    /// samples, time from 0 strictly increasing, finite speeds of zero or
    /// more that start and end at rest, finite grades within ±100 %.
    pub fn validate(&self) -> Result<(), ParamError> {
        let n = self.time_s.len();
        let f = |name: &str| name.to_string();
        if n < 2 || self.speed_mps.len() != n || self.grade_pct.len() != n {
            return Err(ParamError::new(
                f("time_s"),
                format!(
                    "needs equal columns of at least 2 samples, got {n} times, {} speeds, {} grades",
                    self.speed_mps.len(),
                    self.grade_pct.len()
                ),
            ));
        }
        if self.time_s[0] != 0.0 {
            return Err(ParamError::new(f("time_s"), "must start at 0"));
        }
        for k in 1..n {
            let (a, b) = (self.time_s[k - 1], self.time_s[k]);
            if !(b.is_finite() && b > a) {
                return Err(ParamError::new(
                    format!("{}[{k}]", f("time_s")),
                    format!("time must be finite and strictly increasing, but {b} follows {a}"),
                ));
            }
        }
        for (k, v) in self.speed_mps.iter().enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(ParamError::new(
                    format!("{}[{k}]", f("speed_mps")),
                    format!("must be a finite speed of zero or more, got {v}"),
                ));
            }
        }
        if self.speed_mps[0] > STOP_SPEED_MPS || self.speed_mps[n - 1] > STOP_SPEED_MPS {
            return Err(ParamError::new(
                f("speed_mps"),
                "must start and end at rest",
            ));
        }
        for (k, g) in self.grade_pct.iter().enumerate() {
            crate::error::in_range(&format!("{}[{k}]", f("grade_pct")), *g, -100.0, 100.0)?;
        }
        Ok(())
    }
}

/// Cuts a measured cycle into micro-trips. Each begins where the truck
/// comes to rest (or at the first sample if it starts at rest), holds the
/// idle period, and ends at the first sample back at rest after moving.
/// Movement before the first stop and after the last one is not a complete
/// kinematic sequence and is dropped; so is a cycle that never stops.
/// Columns of unequal length are cut to the shortest.
pub fn split_micro_trips(
    source: &str,
    time_s: &[f64],
    speed_mps: &[f64],
    grade_pct: &[f64],
) -> Vec<MicroTrip> {
    let n = time_s.len().min(speed_mps.len()).min(grade_pct.len());
    let at_rest = |k: usize| speed_mps[k] <= STOP_SPEED_MPS;
    let mut trips = vec![];
    // Start of the current idle period, if the truck is at rest or has been
    // since the last stop.
    let mut start: Option<usize> = None;
    let mut moved = false;
    for k in 0..n {
        if at_rest(k) {
            if moved {
                if let Some(s) = start {
                    let t0 = time_s[s];
                    trips.push(MicroTrip {
                        source: format!("{source}@{t0}s"),
                        time_s: time_s[s..=k].iter().map(|t| t - t0).collect(),
                        speed_mps: speed_mps[s..=k]
                            .iter()
                            .map(|&v| if v <= STOP_SPEED_MPS { 0.0 } else { v })
                            .collect(),
                        grade_pct: grade_pct[s..=k].to_vec(),
                    });
                }
                start = Some(k);
                moved = false;
            } else if start.is_none() {
                start = Some(k);
            }
        } else if start.is_some() {
            moved = true;
        }
    }
    trips.retain(|t| t.time_s.len() >= 2 && t.time_s.windows(2).all(|w| w[1] > w[0]));
    trips
}

/// Which kind of segments to build.
#[derive(Debug, Clone, Copy)]
pub enum CycleKind<'a> {
    /// 5 s idle, linear acceleration, cruise, linear deceleration.
    Linear,
    /// Micro-trips drawn from `trips` by a PRNG seeded with `seed`.
    RealWorld { trips: &'a [MicroTrip], seed: u64 },
}

/// What the builder did on one terrain.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentSummary {
    pub terrain: String,
    pub target_share: f64,
    /// Achieved share of the target quantity (time or distance).
    pub share: f64,
    pub duration_s: f64,
    pub distance_m: f64,
    /// The envelope's limits on this terrain over its grades.
    pub attainable_top_speed_mps: f64,
    pub attainable_peak_accel_mps2: f64,
    pub attainable_max_decel_mps2: f64,
    pub min_grade_pct: f64,
    pub max_grade_pct: f64,
    pub immobilized: bool,
    /// Highest speed and acceleration the segment demands.
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    /// Measured micro-trips placed, and how many of those were clipped to
    /// the envelope.
    pub micro_trips_used: usize,
    pub micro_trips_clipped: usize,
    /// Database micro-trips rejected on this terrain: clipping would have
    /// cost them more than [`MAX_CLIP_DISTANCE_LOSS`] of their distance.
    pub micro_trips_rejected: usize,
    /// Whether a linear-mode trip filled what the micro-trips could not.
    pub linear_filler: bool,
}

/// A built cycle and what went into it.
#[derive(Debug, Clone)]
pub struct BuiltCycle {
    pub cycle: Cycle,
    pub segments: Vec<SegmentSummary>,
}

/// Why no cycle could be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Param(#[from] ParamError),
    /// No distance can be covered on a terrain: the truck is bogged down
    /// there, or cannot climb a grade of its profile.
    #[error(
        "the truck cannot move on {terrain} {at} (bogged down, or the grade is beyond its \
         reach), so no distance can be covered there; lower the tire pressure or leave the \
         terrain out of the mission"
    )]
    Immobilized { terrain: String, at: String },
    #[error(
        "covering the distance on {terrain} would take more than {MAX_CYCLE_DURATION_S} s; \
         ask for a shorter distance"
    )]
    TooLong { terrain: String },
    #[error("a real-world cycle needs micro-trips, and none were given")]
    NoMicroTrips,
}

/// A stretch of samples relative to its own start (time and distance 0).
#[derive(Debug, Clone, Default)]
struct Piece {
    time_s: Vec<f64>,
    speed_mps: Vec<f64>,
    /// Measured grade, for micro-trips on terrains without a profile.
    grade_pct: Option<Vec<f64>>,
}

/// What a piece must fill.
#[derive(Debug, Clone, Copy)]
enum Budget {
    Time(f64),
    Distance(f64),
}

/// The grades a segment can see: its terrain's profile, or else the
/// measured grades of the micro-trips, and level ground always.
fn grade_range_pct(terrain: &Terrain, trips: &[MicroTrip]) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0_f64, 0.0_f64);
    match &terrain.grade {
        GradeProfile::ByDistance { grade_pct, .. } => {
            for g in grade_pct.y() {
                lo = lo.min(*g);
                hi = hi.max(*g);
            }
        }
        GradeProfile::Level => {
            for g in trips.iter().flat_map(|t| t.grade_pct.iter()) {
                if g.is_finite() {
                    lo = lo.min(*g);
                    hi = hi.max(*g);
                }
            }
        }
    }
    (lo.max(-100.0), hi.min(100.0))
}

/// Builds a cycle for `vehicle` with powertrain `pt` (whose sustained
/// limits bound the demands) over `profile`, to `target`.
pub fn build_cycle<P: Powertrain>(
    vehicle: &Vehicle,
    pt: &P,
    profile: &MissionProfile,
    target: Target,
    kind: CycleKind<'_>,
) -> Result<BuiltCycle, BuildError> {
    let total = match target {
        Target::DurationS(d) => {
            let d = positive("target.duration_s", d)?;
            if d > MAX_CYCLE_DURATION_S {
                return Err(ParamError::new(
                    "target.duration_s",
                    format!("must be at most {MAX_CYCLE_DURATION_S} s, got {d}"),
                )
                .into());
            }
            d
        }
        Target::DistanceM(x) => positive("target.distance_m", x)?,
    };
    let trips: &[MicroTrip] = match kind {
        CycleKind::Linear => &[],
        CycleKind::RealWorld { trips, .. } => {
            if trips.is_empty() {
                return Err(BuildError::NoMicroTrips);
            }
            for (i, trip) in trips.iter().enumerate() {
                trip.validate()
                    .map_err(|e| e.within(&format!("micro_trips[{i}] ({})", trip.source)))?;
            }
            trips
        }
    };
    let mut rng = SplitMix64::new(match kind {
        CycleKind::RealWorld { seed, .. } => seed,
        CycleKind::Linear => 0,
    });
    let (mut t, mut v, mut g, mut ti) = (vec![], vec![], vec![], vec![]);
    let mut summaries = vec![];
    let mut consumed = 0.0;
    let n_seg = profile.segments.len();
    for (j, seg) in profile.segments.iter().enumerate() {
        // Segment boundaries from the cumulative shares, so that the last
        // one ends exactly at the target.
        let end = if j + 1 == n_seg {
            total
        } else {
            total
                * profile.segments[..=j]
                    .iter()
                    .map(|s| s.share)
                    .sum::<f64>()
                    .min(1.0)
        };
        let amount = (end - consumed).max(0.0);
        consumed = end;
        let (lo, hi) = grade_range_pct(&seg.terrain, trips);
        let env = Envelope::build(vehicle, pt, &seg.terrain, lo, hi);
        let budget = match target {
            Target::DurationS(_) => Budget::Time(amount),
            Target::DistanceM(_) => Budget::Distance(amount),
        };
        let mut summary = SegmentSummary {
            terrain: seg.terrain.name.clone(),
            target_share: seg.share,
            share: 0.0,
            duration_s: 0.0,
            distance_m: 0.0,
            attainable_top_speed_mps: env.top_speed_mps,
            attainable_peak_accel_mps2: env.peak_accel_mps2,
            attainable_max_decel_mps2: env.max_decel_mps2,
            min_grade_pct: lo,
            max_grade_pct: hi,
            immobilized: env.immobilized,
            max_speed_mps: 0.0,
            max_accel_mps2: 0.0,
            micro_trips_used: 0,
            micro_trips_clipped: 0,
            micro_trips_rejected: 0,
            linear_filler: false,
        };
        let pieces = match kind {
            CycleKind::Linear => vec![linear_piece(&env, budget)?],
            CycleKind::RealWorld { .. } => {
                real_pieces(&env, budget, trips, &mut rng, &mut summary)?
            }
        };
        // Lay the pieces end to end; they meet at rest, so each piece's
        // first sample is the previous one's last. The grade follows the
        // terrain's profile by distance from the segment start, or the
        // measured grade on a terrain without a profile.
        let t0 = t.last().copied().unwrap_or(0.0);
        let first_sample = t.len();
        let (mut seg_t, mut seg_x) = (0.0, 0.0);
        for p in &pieces {
            let skip = usize::from(!t.is_empty());
            for k in skip..p.time_s.len() {
                if k > 0 {
                    seg_x += 0.5
                        * (p.speed_mps[k - 1] + p.speed_mps[k])
                        * (p.time_s[k] - p.time_s[k - 1]);
                }
                let grade = match (&seg.terrain.grade, &p.grade_pct) {
                    (GradeProfile::ByDistance { .. }, _) => seg.terrain.grade.grade_pct_at(seg_x),
                    (GradeProfile::Level, Some(gr)) => gr[k],
                    (GradeProfile::Level, None) => 0.0,
                };
                let time = t0 + seg_t + p.time_s[k];
                // A step shorter than the clock can resolve this late in the
                // cycle (a filler piece of almost no length) adds nothing
                // and would repeat a time: leave its sample out.
                if t.last().is_some_and(|&last| time <= last) {
                    continue;
                }
                t.push(time);
                v.push(p.speed_mps[k]);
                g.push(grade);
                ti.push(j as u16);
            }
            seg_t += p.time_s.last().copied().unwrap_or(0.0);
        }
        // The sample where this segment begins already belongs to it; the
        // one it shares with the previous segment sits at rest on level
        // ground, so the step across the boundary sees no foreign grade.
        if first_sample > 0 {
            g[first_sample - 1] = 0.0;
            ti[first_sample - 1] = j as u16;
        }
        summary.duration_s = seg_t;
        summary.distance_m = seg_x;
        let lo_k = first_sample.saturating_sub(1);
        for k in lo_k..t.len() {
            summary.max_speed_mps = summary.max_speed_mps.max(v[k]);
            if k + 1 < t.len() {
                let a = (v[k + 1] - v[k]) / (t[k + 1] - t[k]);
                summary.max_accel_mps2 = summary.max_accel_mps2.max(a);
            }
        }
        summaries.push(summary);
    }
    let total_time = t.last().copied().unwrap_or(0.0);
    let total_distance: f64 = summaries.iter().map(|s| s.distance_m).sum();
    for s in &mut summaries {
        s.share = match target {
            Target::DurationS(_) => s.duration_s / total_time.max(f64::MIN_POSITIVE),
            Target::DistanceM(_) => s.distance_m / total_distance.max(f64::MIN_POSITIVE),
        };
    }
    let terrains = profile.segments.iter().map(|s| s.terrain.clone()).collect();
    let cycle = Cycle::with_terrains(t, v, g, ti, terrains)?;
    Ok(BuiltCycle {
        cycle,
        segments: summaries,
    })
}

/// A linear-mode trip filling `budget` within the envelope: idle, constant
/// acceleration to a peak speed, cruise, constant deceleration to rest. The
/// peak is [`LINEAR_CRUISE_SHARE`] of the top speed, or less if the budget
/// is too short to reach it; the acceleration is the least the envelope
/// allows from rest to the peak, the deceleration its braking limit.
fn linear_piece(env: &Envelope, budget: Budget) -> Result<Piece, BuildError> {
    let d = env.max_decel_mps2;
    let mobile = !env.immobilized && env.top_speed_mps > 0.0 && d > 0.0;
    match budget {
        Budget::Time(s) => {
            let moving = s - LINEAR_IDLE_S;
            // Less than a sample period of movement would be a blip of
            // vanishing steps; the truck idles through such a remainder.
            if !mobile || moving < SAMPLE_PERIOD_S {
                return Ok(sample(&[(0.0, 0.0), (s, 0.0)]));
            }
            let time_for = |vp: f64| {
                let a = env.linear_accel_mps2(vp);
                if a > 0.0 {
                    vp / a + vp / d
                } else {
                    f64::INFINITY
                }
            };
            let vp = peak_speed(env.top_speed_mps * LINEAR_CRUISE_SHARE, |vp| {
                time_for(vp) <= moving
            });
            if vp <= 0.0 {
                return Ok(sample(&[(0.0, 0.0), (s, 0.0)]));
            }
            let a = env.linear_accel_mps2(vp);
            let (ta, td) = (vp / a, vp / d);
            let tc = (moving - ta - td).max(0.0);
            let t1 = LINEAR_IDLE_S;
            Ok(sample(&[
                (0.0, 0.0),
                (t1, 0.0),
                (t1 + ta, vp),
                (t1 + ta + tc, vp),
                (s, 0.0),
            ]))
        }
        Budget::Distance(x) => {
            if x <= 0.0 {
                return Ok(sample(&[(0.0, 0.0), (LINEAR_IDLE_S, 0.0)]));
            }
            if !mobile {
                return Err(cannot_move(env));
            }
            let dist_for = |vp: f64| {
                let a = env.linear_accel_mps2(vp);
                if a > 0.0 {
                    vp * vp / (2.0 * a) + vp * vp / (2.0 * d)
                } else {
                    f64::INFINITY
                }
            };
            let vp = peak_speed(env.top_speed_mps * LINEAR_CRUISE_SHARE, |vp| {
                dist_for(vp) <= x
            });
            if vp <= 0.0 {
                return Err(cannot_move(env));
            }
            let a = env.linear_accel_mps2(vp);
            let (ta, td) = (vp / a, vp / d);
            let tc = ((x - dist_for(vp)) / vp).max(0.0);
            let t1 = LINEAR_IDLE_S;
            if t1 + ta + tc + td > MAX_CYCLE_DURATION_S {
                return Err(BuildError::TooLong {
                    terrain: env.terrain.clone(),
                });
            }
            Ok(sample(&[
                (0.0, 0.0),
                (t1, 0.0),
                (t1 + ta, vp),
                (t1 + ta + tc, vp),
                (t1 + ta + tc + td, 0.0),
            ]))
        }
    }
}

fn cannot_move(env: &Envelope) -> BuildError {
    BuildError::Immobilized {
        terrain: env.terrain.clone(),
        at: if env.max_grade_pct > env.min_grade_pct {
            format!(
                "at grades from {} to {} %",
                env.min_grade_pct, env.max_grade_pct
            )
        } else {
            format!("at {} % grade", env.min_grade_pct)
        },
    }
}

/// The highest speed up to `cap` that `fits`, by bisection (`fits` holds
/// for small enough speeds and fails beyond some speed); 0 if none does.
fn peak_speed(cap: f64, fits: impl Fn(f64) -> bool) -> f64 {
    if fits(cap) {
        return cap;
    }
    let (mut lo, mut hi) = (0.0, cap);
    for _ in 0..60 {
        let m = 0.5 * (lo + hi);
        if fits(m) {
            lo = m;
        } else {
            hi = m;
        }
    }
    lo
}

/// Samples a piecewise-linear speed trace given by its breakpoints (time,
/// speed) every [`SAMPLE_PERIOD_S`], with every breakpoint a sample too, so
/// that the trapezoidal distance of the samples is the trace's exact
/// distance and no step accelerates harder than the steepest piece.
fn sample(breaks: &[(f64, f64)]) -> Piece {
    let mut pts: Vec<(f64, f64)> = vec![];
    for w in breaks.windows(2) {
        let ((ta, va), (tb, vb)) = (w[0], w[1]);
        if tb <= ta {
            continue;
        }
        if pts.last().is_none_or(|p| p.0 < ta) {
            pts.push((ta, va));
        }
        let mut k = (ta / SAMPLE_PERIOD_S).floor() + 1.0;
        while k * SAMPLE_PERIOD_S < tb - MIN_STEP_S {
            let tk = k * SAMPLE_PERIOD_S;
            if tk > ta + MIN_STEP_S {
                pts.push((tk, va + (vb - va) * (tk - ta) / (tb - ta)));
            }
            k += 1.0;
        }
        pts.push((tb, vb));
    }
    if pts.len() < 2 {
        pts = vec![(0.0, 0.0), (SAMPLE_PERIOD_S, 0.0)];
    }
    Piece {
        time_s: pts.iter().map(|p| p.0).collect(),
        speed_mps: pts.iter().map(|p| p.1.max(0.0)).collect(),
        grade_pct: None,
    }
}

/// Fills `budget` with micro-trips clipped to the envelope, drawn at random
/// among those that still fit, then fills what is left with a linear-mode
/// trip (or, on a time budget too short for one, idle).
fn real_pieces(
    env: &Envelope,
    budget: Budget,
    trips: &[MicroTrip],
    rng: &mut SplitMix64,
    summary: &mut SegmentSummary,
) -> Result<Vec<Piece>, BuildError> {
    // Clip every trip once: the envelope does not depend on where in the
    // segment a trip lands.
    let mut pool: Vec<(Piece, bool, f64, f64)> = vec![];
    for trip in trips {
        let (speed, changed) = clip_to_envelope(env, &trip.time_s, &trip.speed_mps);
        let distance = trapezoid_distance(&trip.time_s, &speed);
        let original = trip.distance_m();
        if distance <= 0.0 || distance < (1.0 - MAX_CLIP_DISTANCE_LOSS) * original {
            summary.micro_trips_rejected += 1;
            continue;
        }
        pool.push((
            Piece {
                time_s: trip.time_s.clone(),
                speed_mps: speed,
                grade_pct: Some(trip.grade_pct.clone()),
            },
            changed,
            trip.duration_s(),
            distance,
        ));
    }
    let mut pieces = vec![];
    let mut left = match budget {
        Budget::Time(s) | Budget::Distance(s) => s,
    };
    let mut spent_s = 0.0;
    loop {
        if spent_s > MAX_CYCLE_DURATION_S {
            return Err(BuildError::TooLong {
                terrain: env.terrain.clone(),
            });
        }
        let fits: Vec<usize> = (0..pool.len())
            .filter(|&i| match budget {
                Budget::Time(_) => pool[i].2 <= left,
                Budget::Distance(_) => pool[i].3 <= left,
            })
            .collect();
        if fits.is_empty() {
            break;
        }
        let pick = fits[rng.below(fits.len())];
        let (piece, changed, duration, distance) = &pool[pick];
        spent_s += duration;
        summary.micro_trips_used += 1;
        summary.micro_trips_clipped += usize::from(*changed);
        left -= match budget {
            Budget::Time(_) => *duration,
            Budget::Distance(_) => *distance,
        };
        pieces.push(piece.clone());
    }
    let rest = match budget {
        Budget::Time(_) => Budget::Time(left.max(0.0)),
        Budget::Distance(_) => Budget::Distance(left.max(0.0)),
    };
    // Leftovers below a microsecond or a micrometre are rounding.
    let needed = match rest {
        Budget::Time(s) => s > 1e-6,
        Budget::Distance(x) => x > 1e-6,
    };
    if needed || pieces.is_empty() {
        summary.linear_filler = true;
        pieces.push(linear_piece(env, rest)?);
    }
    Ok(pieces)
}

/// Clips a measured speed trace to the envelope: first to the top speed,
/// then a backward pass so that no step brakes harder than the envelope's
/// braking limit (lowering speeds before a stop), then a forward pass so
/// that no step accelerates harder than the envelope allows between its two
/// speeds. The forward pass only lowers speeds that follow an
/// acceleration, which never makes a later deceleration harder, so both
/// limits hold at the end. Returns the speeds and whether any changed.
pub fn clip_to_envelope(env: &Envelope, time_s: &[f64], speed_mps: &[f64]) -> (Vec<f64>, bool) {
    let n = time_s.len().min(speed_mps.len());
    let mut v: Vec<f64> = speed_mps[..n]
        .iter()
        .map(|&x| x.clamp(0.0, env.top_speed_mps.max(0.0)))
        .collect();
    if n > 0 {
        v[n - 1] = 0.0;
        v[0] = 0.0;
    }
    for k in (0..n.saturating_sub(1)).rev() {
        let dt = time_s[k + 1] - time_s[k];
        v[k] = v[k].min(v[k + 1] + env.max_decel_mps2 * dt);
    }
    for k in 0..n.saturating_sub(1) {
        let dt = time_s[k + 1] - time_s[k];
        let want = v[k + 1];
        if want > v[k] {
            let a = env.accel_limit_mps2(v[k], want);
            v[k + 1] = want.min(v[k] + a * dt);
        }
    }
    let changed = v
        .iter()
        .zip(&speed_mps[..n])
        .any(|(a, b)| (a - b).abs() > 1e-9);
    (v, changed)
}

fn trapezoid_distance(time_s: &[f64], speed_mps: &[f64]) -> f64 {
    time_s
        .windows(2)
        .zip(speed_mps.windows(2))
        .map(|(t, v)| 0.5 * (v[0] + v[1]) * (t[1] - t[0]))
        .sum()
}

/// Vigna's splitmix64: a small, well-mixed generator, so that a seed gives
/// the same cycle on every platform without a dependency.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform index below `n` (0 when `n` is 0), by Lemire's
    /// multiply-shift; its bias for the database sizes here is below 1e-15.
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            return 0;
        }
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_reference_sequence() {
        // Reference outputs of splitmix64 seeded with 1234567 (from the
        // published C implementation).
        let mut r = SplitMix64::new(1234567);
        assert_eq!(r.next_u64(), 6457827717110365317);
        assert_eq!(r.next_u64(), 3203168211198807973);
    }

    #[test]
    fn table1_sums_to_one_and_keeps_its_order() {
        let p = MissionProfile::table1();
        let sum: f64 = p.segments().iter().map(|s| s.share).sum();
        assert!((sum - 1.0).abs() < 1e-15);
        assert_eq!(p.segments()[0].terrain.name, "hard_road");
        assert_eq!(p.segments()[5].share, 0.15);
        // Each 1/6 is within 0.00067 of the printed 0.166.
        assert!((p.segments()[2].share - 0.166).abs() < 6.7e-4);
    }

    #[test]
    fn bad_profiles_name_their_field() {
        let e = |t: &str, s: f64| MissionEntry {
            terrain: t.into(),
            share: s,
        };
        let err = MissionProfile::new(vec![e("hard_road", 0.5), e("moon", 0.5)]).unwrap_err();
        assert_eq!(err.field, "mission.segment[1].terrain");
        let err = MissionProfile::new(vec![e("hard_road", 0.5), e("hard_road", 0.5)]).unwrap_err();
        assert_eq!(err.field, "mission.segment[1].terrain");
        let err = MissionProfile::new(vec![e("hard_road", f64::NAN)]).unwrap_err();
        assert_eq!(err.field, "mission.segment[0].share");
        // The paper's printed shares sum to 0.998: refused, with the sum.
        let printed = [
            "hard_road",
            "secondary_gravel",
            "secondary_dirt",
            "secondary_mud",
        ]
        .iter()
        .zip([0.2, 0.166, 0.166, 0.166])
        .map(|(t, s)| e(t, s))
        .chain([
            e("level_cross_country", 0.15),
            e("hilly_cross_country", 0.15),
        ])
        .collect();
        let err = MissionProfile::new(printed).unwrap_err();
        assert!(err.reason.contains("0.998"), "{err}");
        assert!(MissionProfile::new(vec![]).is_err());
    }

    #[test]
    fn micro_trips_run_from_a_stop_to_the_next() {
        // Moving at the start (dropped), a stop at 2-3 s, a run, a stop at
        // 6-7 s, a run, a stop at 9 s, then moving off again (dropped).
        let t: Vec<f64> = (0..12).map(f64::from).collect();
        let v = [5.0, 3.0, 0.0, 0.0, 2.0, 4.0, 0.0, 0.0, 1.0, 0.0, 2.0, 3.0];
        let g = [0.0; 12];
        let trips = split_micro_trips("c", &t, &v, &g);
        assert_eq!(trips.len(), 2);
        assert_eq!(trips[0].time_s, [0.0, 1.0, 2.0, 3.0, 4.0]);
        assert_eq!(trips[0].speed_mps, [0.0, 0.0, 2.0, 4.0, 0.0]);
        assert_eq!(trips[0].source, "c@2s");
        // 0.5×(0+0)+0.5×(0+2)+0.5×(2+4)+0.5×(4+0) = 0 + 1 + 3 + 2 = 6 m.
        assert!((trips[0].distance_m() - 6.0).abs() < 1e-12);
        assert_eq!(trips[1].speed_mps, [0.0, 0.0, 1.0, 0.0]);
        assert!(split_micro_trips("c", &t, &[3.0; 12], &g).is_empty());
    }

    #[test]
    fn malformed_micro_trips_are_refused_by_name() {
        let good = MicroTrip {
            source: "c@0s".into(),
            time_s: vec![0.0, 1.0, 2.0],
            speed_mps: vec![0.0, 1.0, 0.0],
            grade_pct: vec![0.0; 3],
        };
        good.validate().unwrap();
        let short = MicroTrip {
            grade_pct: vec![0.0; 2],
            ..good.clone()
        };
        assert_eq!(short.validate().unwrap_err().field, "time_s");
        let nan = MicroTrip {
            speed_mps: vec![0.0, f64::NAN, 0.0],
            ..good.clone()
        };
        assert_eq!(nan.validate().unwrap_err().field, "speed_mps[1]");
        let back = MicroTrip {
            time_s: vec![0.0, 2.0, 1.0],
            ..good.clone()
        };
        assert_eq!(back.validate().unwrap_err().field, "time_s[2]");
        let steep = MicroTrip {
            grade_pct: vec![0.0, 150.0, 0.0],
            ..good
        };
        assert_eq!(steep.validate().unwrap_err().field, "grade_pct[1]");
    }

    #[test]
    fn sampling_keeps_breakpoints_and_exact_distance() {
        // Idle 5 s, 0→10 m/s in 4 s, cruise 2.5 s, stop in 5 s: distance
        // 20 + 25 + 25 = 70 m.
        let p = sample(&[
            (0.0, 0.0),
            (5.0, 0.0),
            (9.0, 10.0),
            (11.5, 10.0),
            (16.5, 0.0),
        ]);
        assert!((trapezoid_distance(&p.time_s, &p.speed_mps) - 70.0).abs() < 1e-9);
        assert!(p.time_s.contains(&11.5) && p.time_s.contains(&16.5));
        assert!(
            p.time_s
                .windows(2)
                .all(|w| w[1] - w[0] >= MIN_STEP_S - 1e-12)
        );
    }
}
