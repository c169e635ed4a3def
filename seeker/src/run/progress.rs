//! How `seeker start` reports its progress: the rate of this start, the
//! live bar at a terminal (drawn by `indicatif`), the plain line or the log
//! event elsewhere, and the announcements beside them.

use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use seeker_store::Counts;

use super::Progress;

/// Jobs per second since this start, counting only the jobs it settled.
struct Rate {
    settled_at_start: u64,
    since: Instant,
}

impl Rate {
    fn new(counts: &Counts) -> Self {
        Self {
            settled_at_start: counts.settled(),
            since: Instant::now(),
        }
    }

    /// The rate at `now`, once there is one: at least a job settled by this
    /// start, and a second of it gone by.
    fn per_s(&self, counts: &Counts, now: Instant) -> Option<f64> {
        let elapsed = now.saturating_duration_since(self.since).as_secs_f64();
        let settled = counts.settled().saturating_sub(self.settled_at_start);
        (settled > 0 && elapsed >= 1.0).then(|| settled as f64 / elapsed)
    }
}

/// The progress of one start, reported in its style: at a terminal a live
/// bar redrawn by `indicatif`, into a file or a pipe a plain line every ten
/// seconds, to a log collector an event as often.
pub(super) struct Reporter {
    style: Progress,
    rate: Rate,
    /// How often a report is due.
    every: Duration,
    last: Option<Instant>,
    /// The live bar, for [`Progress::Line`] only.
    bar: Option<ProgressBar>,
    /// The jobs the run will have in all: a guided search's budget (or the
    /// space, if smaller) while the table holds only what it proposed so
    /// far, a grid's candidates while it is still being enumerated.
    planned: u64,
}

/// The bar's look: the bar, then the same text a plain line has, cut at
/// the terminal's edge rather than wrapped onto a second line.
const BAR_TEMPLATE: &str = "{bar:20} {wide_msg}";

impl Reporter {
    /// A reporter whose rate starts from `counts`: after a resume, the jobs
    /// settled before this start were not done in this process's time.
    /// `planned` is the jobs the run will have in all, if the table does
    /// not hold them yet.
    pub(super) fn new(style: Progress, counts: &Counts, planned: u64) -> Self {
        // `stderr()` draws nothing when standard error is not a terminal,
        // so that a `Line` style sent to a file by mistake writes no
        // escape codes into it.
        Self::with_target(style, counts, planned, ProgressDrawTarget::stderr())
    }

    fn with_target(
        style: Progress,
        counts: &Counts,
        planned: u64,
        target: ProgressDrawTarget,
    ) -> Self {
        let bar = (style == Progress::Line).then(|| {
            let bar = ProgressBar::with_draw_target(Some(counts.total().max(planned)), target);
            // The template is a constant the tests draw; were it refused,
            // the default bar would still show the counts.
            bar.set_style(
                ProgressStyle::with_template(BAR_TEMPLATE)
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar
        });
        let every = match style {
            Progress::Log | Progress::Lines => Duration::from_secs(10),
            Progress::Line | Progress::Off => Duration::from_secs(1),
        };
        Self {
            style,
            rate: Rate::new(counts),
            every,
            last: None,
            bar,
            planned,
        }
    }

    /// Whether a report is due now (never when off).
    pub(super) fn due(&self) -> bool {
        self.style != Progress::Off && self.last.is_none_or(|t| t.elapsed() >= self.every)
    }

    /// Reports `c` and `survivors`.
    pub(super) fn report(&mut self, c: &Counts, survivors: u64) {
        self.last = Some(Instant::now());
        let settled = c.settled();
        let total = c.total().max(self.planned);
        let per_s = self.rate.per_s(c, Instant::now());
        let left = total.saturating_sub(settled);
        let eta_s = per_s.filter(|_| left > 0).map(|r| left as f64 / r);
        let text = progress_text(c, total, survivors, per_s, eta_s);
        match self.style {
            Progress::Line => {
                if let Some(bar) = &self.bar {
                    // The text first, then the bar in one update, so that
                    // no frame shows a bar ahead of its figures for long.
                    bar.set_message(text);
                    bar.update(|state| {
                        state.set_len(total);
                        state.set_pos(settled);
                    });
                }
            }
            Progress::Lines => crate::say!("seeker: {text}"),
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

    /// The last report, the bar left drawn as it ends: against the jobs
    /// the run had when it `finished` (a search that ran out of candidates
    /// before its budget ends at 100 %), else against those it would have.
    pub(super) fn finish(&mut self, c: &Counts, survivors: u64, finished: bool) {
        if finished {
            self.planned = 0;
        }
        self.report(c, survivors);
        if let Some(bar) = &self.bar {
            // Abandoned, not finished: `finish` would fill the bar of a run
            // stopped halfway.
            bar.abandon();
            // The bar leaves the cursor at the end of its line; what is
            // printed next starts on a line of its own.
            if !bar.is_hidden() {
                crate::say!();
            }
        }
    }

    /// Says `text` beside the progress: above the bar at a terminal, as a
    /// line into a file, as an event to a log collector, and as an event
    /// too when the progress is off.
    pub(super) fn say(&self, text: &str) {
        match (self.style, &self.bar) {
            (Progress::Line, Some(bar)) => bar.suspend(|| crate::say!("seeker: {text}")),
            (Progress::Line | Progress::Lines, _) => crate::say!("seeker: {text}"),
            (Progress::Log | Progress::Off, _) => tracing::info!("{text}"),
        }
    }
}

/// The progress in words: `12/405 jobs (3 %), 4.2 jobs/s, ETA 1 min 33 s,
/// 7 survivors, 1 rejected, 0 failed`. No ETA before there is a rate.
fn progress_text(
    c: &Counts,
    total: u64,
    survivors: u64,
    per_s: Option<f64>,
    eta_s: Option<f64>,
) -> String {
    let settled = c.settled();
    let percent = 100.0 * settled as f64 / total.max(1) as f64;
    let speed = match (per_s, eta_s) {
        (Some(r), Some(eta)) => format!("{r:.1} jobs/s, ETA {}", duration_text(eta)),
        (Some(r), None) => format!("{r:.1} jobs/s"),
        (None, _) => "measuring the rate".to_string(),
    };
    format!(
        "{settled}/{total} jobs ({percent:.0} %), {speed}, {survivors} survivors, {} rejected, {} failed",
        c.rejected, c.failed
    )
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
        Progress::Line | Progress::Lines => crate::say!("seeker: {text}"),
        Progress::Log => tracing::info!("{text}"),
        Progress::Off => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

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

    /// A terminal that keeps what is written to it.
    #[derive(Debug, Clone, Default)]
    struct Screen(Arc<Mutex<String>>);

    impl Screen {
        fn text(&self) -> String {
            self.0.lock().unwrap().clone()
        }
    }

    impl indicatif::TermLike for Screen {
        fn width(&self) -> u16 {
            120
        }
        fn move_cursor_up(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_down(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn write_line(&self, s: &str) -> std::io::Result<()> {
            self.0.lock().unwrap().push_str(&format!("{s}\n"));
            Ok(())
        }
        fn write_str(&self, s: &str) -> std::io::Result<()> {
            self.0.lock().unwrap().push_str(s);
            Ok(())
        }
        fn clear_line(&self) -> std::io::Result<()> {
            self.0.lock().unwrap().push_str("<clear>");
            Ok(())
        }
        fn flush(&self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_terminal_gets_a_bar_with_the_counts_left_as_the_run_ends() {
        let screen = Screen::default();
        let target = ProgressDrawTarget::term_like(Box::new(screen.clone()));
        let mut reporter = Reporter::with_target(Progress::Line, &counts(0, 4), 4, target);
        let c = Counts {
            done: 1,
            rejected: 1,
            pending: 2,
            ..Counts::default()
        };
        reporter.report(&c, 1);
        let drawn = screen.text();
        assert!(
            drawn
                .contains("2/4 jobs (50 %), measuring the rate, 1 survivors, 1 rejected, 0 failed"),
            "{drawn:?}"
        );
        // Half the bar is full: 10 of its 20 cells.
        assert!(drawn.contains(&"█".repeat(10)), "{drawn:?}");
        assert!(!drawn.contains(&"█".repeat(11)), "{drawn:?}");
        // A run stopped at three of four jobs ends with the bar at three
        // quarters, not full.
        reporter.finish(&counts(3, 1), 2, false);
        let drawn = screen.text();
        let last = drawn.rsplit("<clear>").next().unwrap_or("");
        assert!(last.contains(&"█".repeat(15)), "{drawn:?}");
        assert!(!last.contains(&"█".repeat(16)), "{drawn:?}");
        assert!(last.contains("3/4 jobs (75 %)"), "{drawn:?}");
        assert!(last.contains("2 survivors"), "{drawn:?}");
    }

    /// A guided search's table holds only what it proposed so far (issue
    /// #32): the bar counts to its budget, and a search that ran out of
    /// candidates first ends full.
    #[test]
    fn a_search_counts_to_its_budget_and_ends_full_when_done() {
        let screen = Screen::default();
        let target = ProgressDrawTarget::term_like(Box::new(screen.clone()));
        let mut reporter = Reporter::with_target(Progress::Line, &counts(0, 100), 1_000, target);
        reporter.report(&counts(50, 50), 7);
        let drawn = screen.text();
        assert!(drawn.contains("50/1000 jobs (5 %)"), "{drawn:?}");
        reporter.finish(&counts(980, 0), 9, true);
        let last = screen.text();
        let last = last.rsplit("<clear>").next().unwrap_or("");
        assert!(last.contains("980/980 jobs (100 %)"), "{last:?}");
        assert!(last.contains(&"█".repeat(20)), "{last:?}");
    }

    #[test]
    fn only_a_terminal_gets_a_bar_and_reports_come_as_often_as_their_style_says() {
        for (style, bar, every_s) in [
            (Progress::Line, true, 1),
            (Progress::Lines, false, 10),
            (Progress::Log, false, 10),
            (Progress::Off, false, 1),
        ] {
            let reporter = Reporter::new(style, &counts(0, 1), 1);
            assert_eq!(reporter.bar.is_some(), bar, "{style:?}");
            assert_eq!(reporter.every, Duration::from_secs(every_s), "{style:?}");
            assert_eq!(reporter.due(), style != Progress::Off, "{style:?}");
        }
    }

    #[test]
    fn the_text_gives_an_eta_only_with_a_rate_and_jobs_left() {
        let c = Counts {
            done: 10,
            failed: 2,
            pending: 88,
            ..Counts::default()
        };
        assert_eq!(
            progress_text(&c, 100, 3, None, None),
            "12/100 jobs (12 %), measuring the rate, 3 survivors, 0 rejected, 2 failed"
        );
        assert_eq!(
            progress_text(&c, 100, 3, Some(2.0), Some(44.0)),
            "12/100 jobs (12 %), 2.0 jobs/s, ETA 44 s, 3 survivors, 0 rejected, 2 failed"
        );
        assert_eq!(
            progress_text(&counts(100, 0), 100, 3, Some(2.0), None),
            "100/100 jobs (100 %), 2.0 jobs/s, 3 survivors, 0 rejected, 0 failed"
        );
    }
}
