//! A budget of heartbeats per worker, so that a peer that heartbeats in a
//! tight loop (each naming up to 1,024 leases, each a database statement)
//! cannot starve the honest workers' completions: four such clients once
//! cut an honest worker's results by 78 % (issue #27). The rule is the
//! generic cell rate algorithm: a worker may heartbeat once every tenth of
//! the lease lifetime on average, with a burst of five, where an honest
//! worker heartbeats once every third of it. A heartbeat past the budget
//! is refused (RESOURCE_EXHAUSTED) before it reaches the database, after
//! being held until the next one would be admitted (the coordinator's
//! `heartbeat`), so that a client looping on its answers is slowed to the
//! budget; the worker's leases stay as they were, and its next heartbeat
//! on schedule goes through.

use std::collections::HashMap;
use std::time::{Duration, Instant};

/// Heartbeats a worker may send back to back before the rate applies.
pub const HEARTBEAT_BURST: u32 = 5;

/// How many workers' budgets are kept before those that have recovered
/// in full are forgotten (a forgotten one starts again with a full burst,
/// as it would have by then).
const PRUNE_PAST: usize = 4096;

/// The budgets of every worker that has heartbeaten.
#[derive(Debug)]
pub struct HeartbeatBudget {
    /// The mean time allowed between two heartbeats.
    interval: Duration,
    /// How far ahead of now a worker's theoretical arrival time may run.
    tolerance: Duration,
    /// Each worker's theoretical arrival time.
    tat: HashMap<u64, Instant>,
}

impl HeartbeatBudget {
    /// The budget for leases that live `lease_ttl`.
    pub fn new(lease_ttl: Duration) -> Self {
        let interval = (lease_ttl / 10).max(Duration::from_millis(1));
        Self {
            interval,
            tolerance: interval * (HEARTBEAT_BURST - 1),
            tat: HashMap::new(),
        }
    }

    /// The mean time allowed between two heartbeats of one worker.
    pub fn interval(&self) -> Duration {
        self.interval
    }

    /// Counts a heartbeat of `worker` at `now`, or says how long until one
    /// would be admitted.
    pub fn admit(&mut self, worker: u64, now: Instant) -> Result<(), Duration> {
        if self.tat.len() >= PRUNE_PAST {
            self.tat.retain(|_, tat| *tat > now);
        }
        let tat = self.tat.get(&worker).copied().unwrap_or(now).max(now);
        let allowed_from = tat.checked_sub(self.tolerance).unwrap_or(now);
        if allowed_from > now {
            return Err(allowed_from - now);
        }
        self.tat.insert(worker, tat + self.interval);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_then_the_rate_and_an_honest_schedule_never_refused() {
        let start = Instant::now();
        let ttl = Duration::from_secs(30);
        let mut b = HeartbeatBudget::new(ttl);
        assert_eq!(b.interval(), Duration::from_secs(3));
        // Five back to back, the sixth refused with the time until the next.
        for _ in 0..HEARTBEAT_BURST {
            assert!(b.admit(1, start).is_ok());
        }
        assert_eq!(b.admit(1, start), Err(Duration::from_secs(3)));
        // Another worker has its own budget.
        assert!(b.admit(2, start).is_ok());
        // A flood at 1 kHz for a minute gets through at the rate: the burst
        // and one every 3 s.
        let mut admitted = 0;
        for ms in 0..60_000 {
            if b.admit(3, start + Duration::from_millis(ms)).is_ok() {
                admitted += 1;
            }
        }
        assert_eq!(admitted, HEARTBEAT_BURST + 19, "{admitted}");
        // An honest worker, every third of the lease lifetime, for an hour.
        for k in 0..360 {
            assert!(b.admit(4, start + (ttl / 3) * k).is_ok(), "heartbeat {k}");
        }
    }

    #[test]
    fn the_kept_budgets_are_bounded() {
        let start = Instant::now();
        let mut b = HeartbeatBudget::new(Duration::from_secs(30));
        for w in 0..10 * PRUNE_PAST as u64 {
            // Each worker recovered in full a minute later.
            let at = start + Duration::from_secs(60 * (w / PRUNE_PAST as u64));
            assert!(b.admit(w, at).is_ok());
        }
        assert!(b.tat.len() <= PRUNE_PAST + 1, "{}", b.tat.len());
    }
}
