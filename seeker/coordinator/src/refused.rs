//! The registrations a run refused because the worker evaluates with
//! another evaluator than the run's, kept for `Status` so that an operator
//! sees a misconfigured worker without reading the seeker's log. Bounded:
//! the names and reasons are the peers' to choose.

use std::collections::HashMap;

use seeker_proto as proto;

/// The most (name, reason) pairs kept; past it the oldest is forgotten.
pub const MAX_REFUSED_KEPT: usize = 64;

/// The refusals, by worker name and reason.
#[derive(Debug, Default)]
pub struct RefusedWorkers {
    by_key: HashMap<(String, String), (u64, i64)>,
}

impl RefusedWorkers {
    /// Counts one refusal of `name` for `reason` at `now_ms`.
    pub fn record(&mut self, name: &str, reason: &str, now_ms: i64) {
        let key = (name.to_string(), reason.to_string());
        if !self.by_key.contains_key(&key)
            && self.by_key.len() >= MAX_REFUSED_KEPT
            && let Some(oldest) = self
                .by_key
                .iter()
                .min_by_key(|(_, (_, last))| *last)
                .map(|(k, _)| k.clone())
        {
            self.by_key.remove(&oldest);
        }
        let entry = self.by_key.entry(key).or_insert((0, now_ms));
        entry.0 += 1;
        entry.1 = now_ms;
    }

    /// The refusals, most recent first.
    pub fn list(&self) -> Vec<proto::RefusedWorker> {
        let mut out: Vec<proto::RefusedWorker> = self
            .by_key
            .iter()
            .map(|((name, reason), (times, last_ms))| proto::RefusedWorker {
                name: name.clone(),
                reason: reason.clone(),
                times: *times,
                last_ms: *last_ms,
            })
            .collect();
        out.sort_by(|a, b| b.last_ms.cmp(&a.last_ms).then(a.name.cmp(&b.name)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_are_counted_by_name_and_reason_and_bounded() {
        let mut r = RefusedWorkers::default();
        r.record("a", "bench", 1);
        r.record("a", "bench", 5);
        r.record("b", "model", 3);
        let list = r.list();
        assert_eq!(list.len(), 2);
        assert_eq!(
            (list[0].name.as_str(), list[0].times, list[0].last_ms),
            ("a", 2, 5)
        );
        assert_eq!((list[1].name.as_str(), list[1].times), ("b", 1));
        for i in 0..1000 {
            r.record(&format!("w{i}"), "bench", 10 + i);
        }
        let list = r.list();
        assert_eq!(list.len(), MAX_REFUSED_KEPT);
        // The newest are kept.
        assert_eq!(list[0].name, "w999");
        assert!(
            list.iter()
                .all(|w| w.last_ms >= 1010 - MAX_REFUSED_KEPT as i64)
        );
    }
}
