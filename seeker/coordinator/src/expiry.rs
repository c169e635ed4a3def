//! The sweeper's rule for expired leases, the rule of failures
//! (`quarantine.rs`): a lease that ran out counts against its job only when
//! the worker that held it had not failed the job before, or when every
//! present worker has failed it already (so a run with one worker, or a
//! candidate that hangs every worker, still ends), and never when that
//! worker is quarantined (its fault is not the job's). Either way the job
//! goes back to the queue, and the worker is recorded among the job's
//! failers unless it is quarantined. One stalled worker therefore cannot
//! use up the attempts of the jobs it keeps losing while others could run
//! them.

use std::collections::HashSet;

use super::Coordinator;
use seeker_store::{
    ExpireOutcome, ExpiredLease, ExpiryDecision, Store, StoreError, present_workers,
};

/// The most expired leases settled in one transaction; a sweep takes as
/// many rounds as it needs, up to [`MAX_ROUNDS`].
const SWEEP_ROWS: u32 = 4096;

/// The most rounds of one sweep; what is left waits for the next sweep.
const MAX_ROUNDS: usize = 64;

/// The last error of a job whose lease expired.
const EXPIRED: &str = "the lease expired before the worker returned a result";

/// How one expired lease is settled, by the module's rule: whether it is
/// charged, and which worker (if any) joins the job's failers.
pub(super) fn decide(
    lease: &ExpiredLease,
    quarantined: &HashSet<u64>,
    present: &[u64],
) -> ExpiryDecision {
    let (charge, failer, error) = match lease.worker_id {
        // A leased job always names its worker; one that does not is
        // charged, as every expiry was before the rule.
        None => (true, None, EXPIRED.to_string()),
        Some(w) if quarantined.contains(&w) => (
            false,
            None,
            format!("{EXPIRED}; not charged: worker {w} is quarantined"),
        ),
        Some(w) if !lease.failers.contains(&w) => (true, Some(w), EXPIRED.to_string()),
        Some(w) => {
            let everyone = present.iter().all(|p| *p == w || lease.failers.contains(p));
            let error = if everyone {
                EXPIRED.to_string()
            } else {
                format!(
                    "{EXPIRED}; not charged: worker {w} has failed this job before and \
                     another worker has not"
                )
            };
            (everyone, Some(w), error)
        }
    };
    ExpiryDecision {
        job_id: lease.job_id,
        lease_id: lease.lease_id.clone(),
        charge,
        failer,
        error,
    }
}

impl<S: Store> Coordinator<S> {
    /// Settles every lease expired before `now_ms` by the module's rule.
    pub(super) async fn expire_by_rule(&self, now_ms: i64) -> Result<ExpireOutcome, StoreError> {
        let mut total = ExpireOutcome::default();
        for _ in 0..MAX_ROUNDS {
            let expired = self.store.expired_leases(now_ms, SWEEP_ROWS).await?;
            if expired.is_empty() {
                break;
            }
            let workers = self.store.workers().await?;
            let quarantined = self.store.quarantined_workers().await?;
            let present = present_workers(&workers, &quarantined, now_ms, self.ttl_ms());
            let quarantined: HashSet<u64> = quarantined.iter().map(|q| q.worker_id).collect();
            let decisions: Vec<ExpiryDecision> = expired
                .iter()
                .map(|e| decide(e, &quarantined, &present))
                .collect();
            let outcome = self
                .store
                .settle_expired(&decisions, now_ms, self.config.max_attempts)
                .await?;
            total.requeued += outcome.requeued;
            total.failed += outcome.failed;
            if expired.len() < SWEEP_ROWS as usize {
                break;
            }
        }
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lease(worker: Option<u64>, failers: &[u64]) -> ExpiredLease {
        ExpiredLease {
            job_id: 7,
            worker_id: worker,
            lease_id: "l".into(),
            failers: failers.to_vec(),
        }
    }

    #[test]
    fn a_first_expiry_on_a_worker_is_charged_and_recorded() {
        let d = decide(&lease(Some(1), &[]), &HashSet::new(), &[1, 2]);
        assert!(d.charge);
        assert_eq!(d.failer, Some(1));
        assert_eq!(d.error, EXPIRED);
    }

    #[test]
    fn a_repeat_expiry_is_free_while_another_present_worker_has_not_failed_the_job() {
        let d = decide(&lease(Some(1), &[1]), &HashSet::new(), &[1, 2]);
        assert!(!d.charge);
        assert_eq!(d.failer, Some(1));
        assert!(d.error.contains("not charged"), "{}", d.error);
        // Once the other worker has failed it too, every present worker has.
        let d = decide(&lease(Some(1), &[1, 2]), &HashSet::new(), &[1, 2]);
        assert!(d.charge);
        // A worker alone in the run (or with nobody else present) is charged,
        // so that a run with one worker still ends.
        assert!(decide(&lease(Some(1), &[1]), &HashSet::new(), &[1]).charge);
        assert!(decide(&lease(Some(1), &[1]), &HashSet::new(), &[]).charge);
    }

    #[test]
    fn a_quarantined_workers_expiry_is_never_charged_nor_recorded() {
        let q: HashSet<u64> = [3].into_iter().collect();
        for failers in [&[][..], &[3][..]] {
            let d = decide(&lease(Some(3), failers), &q, &[1]);
            assert!(!d.charge);
            assert_eq!(d.failer, None);
            assert!(d.error.contains("quarantined"), "{}", d.error);
        }
    }

    #[test]
    fn a_lease_without_a_worker_is_charged() {
        let d = decide(&lease(None, &[]), &HashSet::new(), &[1]);
        assert!(d.charge);
        assert_eq!(d.failer, None);
    }
}
