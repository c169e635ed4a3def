//! How `seeker start` reports its progress: the rate of this start, the
//! progress line or event, and the announcements beside it.

use std::time::Instant;

use super::Progress;

/// Jobs per second since this start, counting only the jobs it settled.
pub(super) struct Rate {
    settled_at_start: u64,
    since: Instant,
}

impl Rate {
    pub(super) fn new(counts: &seeker_store::Counts) -> Self {
        Self {
            settled_at_start: counts.settled(),
            since: Instant::now(),
        }
    }

    /// The rate at `now`, once there is one: at least a job settled by this
    /// start, and a second of it gone by.
    fn per_s(&self, counts: &seeker_store::Counts, now: Instant) -> Option<f64> {
        let elapsed = now.saturating_duration_since(self.since).as_secs_f64();
        let settled = counts.settled().saturating_sub(self.settled_at_start);
        (settled > 0 && elapsed >= 1.0).then(|| settled as f64 / elapsed)
    }
}

pub(super) fn report_progress(
    style: Progress,
    c: &seeker_store::Counts,
    survivors: u64,
    rate: &Rate,
) {
    let settled = c.settled();
    let total = c.total();
    let per_s = rate.per_s(c, Instant::now());
    let left = total.saturating_sub(settled);
    let eta_s = per_s.filter(|_| left > 0).map(|r| left as f64 / r);
    let percent = 100.0 * settled as f64 / total.max(1) as f64;
    let speed = match (per_s, eta_s) {
        (Some(r), Some(eta)) => format!("{r:.1} jobs/s, ETA {}", duration_text(eta)),
        (Some(r), None) => format!("{r:.1} jobs/s"),
        (None, _) => "measuring the rate".to_string(),
    };
    let text = format!(
        "{settled}/{total} jobs ({percent:.0} %), {speed}, {survivors} survivors, {} rejected, {} failed",
        c.rejected, c.failed
    );
    match style {
        Progress::Line => eprint!("\r{text}   "),
        Progress::Lines => eprintln!("seeker: {text}"),
        Progress::Log => tracing::info!(
            settled,
            total,
            pending = c.pending,
            leased = c.leased,
            done = c.done,
            rejected = c.rejected,
            failed = c.failed,
            survivors,
            rate_per_s = per_s,
            eta_s,
            "progress"
        ),
        Progress::Off => {}
    }
}

/// A duration for people: `42 s`, `7 min 5 s`, `3 h 20 min`.
fn duration_text(s: f64) -> String {
    let s = s.round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {} s", s / 60, s % 60),
        _ => format!("{} h {} min", s / 3600, (s % 3600) / 60),
    }
}

/// Says `text` the way the start reports its progress.
pub(super) fn announce(progress: Progress, text: &str) {
    match progress {
        Progress::Line | Progress::Lines => eprintln!("seeker: {text}"),
        Progress::Log => tracing::info!("{text}"),
        Progress::Off => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_store::Counts;
    use std::time::Duration;

    fn counts(done: u64, pending: u64) -> Counts {
        Counts {
            done,
            pending,
            ..Counts::default()
        }
    }

    #[test]
    fn the_rate_counts_only_what_this_start_settled() {
        // A resumed run: 1,000 jobs settled before this start.
        let rate = Rate::new(&counts(1000, 500));
        let at = |s: u64| rate.since + Duration::from_secs(s);
        // Nothing settled since: no rate, however long it has been.
        assert_eq!(rate.per_s(&counts(1000, 500), at(30)), None);
        // Settled, but within the first second: no rate yet.
        assert_eq!(rate.per_s(&counts(1010, 490), rate.since), None);
        // 50 jobs in 10 s is 5 jobs/s, not 105.
        let r = rate.per_s(&counts(1050, 450), at(10)).unwrap();
        assert!((r - 5.0).abs() < 1e-9, "{r}");
    }

    #[test]
    fn durations_read_as_people_write_them() {
        assert_eq!(duration_text(42.4), "42 s");
        assert_eq!(duration_text(425.0), "7 min 5 s");
        assert_eq!(duration_text(12_000.0), "3 h 20 min");
    }
}
