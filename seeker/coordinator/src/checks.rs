//! Spot checks, the coordinator's rules. The simulator is deterministic, so
//! a result evaluated again by another worker must come back bit for bit
//! the same; a worker that computes the wrong thing under the right names
//! (another build, another copy of a vehicle file, a bench evaluator in
//! disguise, a fault) is caught by that, and by nothing else.
//!
//! - Which results: a share of all results, drawn by a hash of the job id
//!   (so the same jobs in every run of a space), and, by default, every
//!   result that enters the surviving set, since a wrong result matters
//!   most there. A lie that flatters a design puts it on the front and is
//!   checked for sure; a lie that hides a design is caught only by the
//!   share.
//! - Who: a check is leased before the jobs, to any worker but the one
//!   whose result it is.
//! - A mismatch asks a third worker, neither of the two. The worker whose
//!   result the third contradicts is quarantined, and every result it
//!   returned is withdrawn and evaluated again; the archive is rebuilt from
//!   the results that remain, so the front ends as a clean run's.
//! - A run is not over while a check is open, unless no worker present may
//!   make it (a run with one worker): then it is closed as unchecked and
//!   `status` says so.

use std::collections::{BTreeSet, HashSet};

use super::{Coordinator, SeekerError, lock, now_ms};
use seeker_model::job::{Metrics, design_to_proto};
use seeker_proto as proto;
use seeker_store::{CheckOutcome, CheckReason, CheckSummary, Counts, Store, present_workers};

/// Which results are checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckPolicy {
    /// The share of all results checked, from 0 (none) to 1 (all).
    pub share: f64,
    /// Whether every result that enters the surviving set is checked too.
    pub front: bool,
}

impl Default for CheckPolicy {
    fn default() -> Self {
        Self {
            share: 0.01,
            front: true,
        }
    }
}

impl CheckPolicy {
    /// No checks at all.
    pub fn off() -> Self {
        Self {
            share: 0.0,
            front: false,
        }
    }

    /// Whether `job_id` is in the drawn share: a fixed hash of the id
    /// (SplitMix64's finalizer) against the share, so that the choice is
    /// the same in every run and after a restart.
    pub fn drawn(&self, job_id: u64) -> bool {
        if self.share <= 0.0 {
            return false;
        }
        let mut z = job_id.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64) / ((1u64 << 53) as f64) < self.share
    }
}

/// The check leases this coordinator has handed out: only it knows that a
/// lease id is a check's (a seeker that takes the run over opens every
/// leased check again), so a completion is routed by this set.
pub(super) type CheckLeases = std::sync::Mutex<HashSet<String>>;

impl<S: Store> Coordinator<S> {
    /// Whether `lease_id` is a check lease of this coordinator.
    pub(super) fn is_check_lease(&self, lease_id: &str) -> bool {
        lock(&self.check_leases).contains(lease_id)
    }

    /// Chooses checks among the results `worker_id` just had accepted:
    /// the drawn share of `accepted`, and `entered` (those that entered
    /// the surviving set) when the policy says so.
    pub(super) async fn choose_checks(
        &self,
        worker_id: u64,
        accepted: &[u64],
        entered: &[u64],
    ) -> Result<(), SeekerError> {
        let policy = self.config.spot_checks;
        let front: HashSet<u64> = if policy.front {
            entered.iter().copied().collect()
        } else {
            HashSet::new()
        };
        let chosen: Vec<(u64, CheckReason)> = accepted
            .iter()
            .filter_map(|&id| {
                if policy.drawn(id) {
                    Some((id, CheckReason::Sample))
                } else if front.contains(&id) {
                    Some((id, CheckReason::Front))
                } else {
                    None
                }
            })
            .collect();
        if !chosen.is_empty() {
            self.store.add_checks(worker_id, &chosen, now_ms()).await?;
        }
        Ok(())
    }

    /// Leases up to `max` checks `worker_id` may make, in wire form.
    pub(super) async fn lease_checks(
        &self,
        worker_id: u64,
        max: u32,
    ) -> Result<Vec<proto::Job>, SeekerError> {
        if self.config.spot_checks == CheckPolicy::off() {
            return Ok(Vec::new());
        }
        let lease = self
            .store
            .lease_checks(worker_id, max, now_ms(), self.ttl_ms())
            .await?;
        if lease.jobs.is_empty() {
            return Ok(Vec::new());
        }
        lock(&self.check_leases).insert(lease.lease_id.clone());
        Ok(lease
            .jobs
            .iter()
            .map(|j| proto::Job {
                job_id: j.job_id,
                lease_id: lease.lease_id.clone(),
                design: design_to_proto(&j.design),
                tests: self.tests.clone(),
            })
            .collect())
    }

    /// Records check evaluations (already validated as any result is):
    /// how many were taken, and the refusals.
    pub(super) async fn complete_checks(
        &self,
        worker_id: u64,
        results: &[&proto::JobResult],
    ) -> Result<(u32, Vec<proto::Refusal>), SeekerError> {
        let mut taken = 0u32;
        let mut refused = Vec::new();
        for r in results {
            let metrics: Metrics = r.metrics.iter().map(|(k, v)| (k.clone(), *v)).collect();
            match self
                .store
                .complete_check(worker_id, r.job_id, &r.lease_id, &metrics)
                .await?
            {
                CheckOutcome::Agreed => taken += 1,
                CheckOutcome::Disputed {
                    first_worker,
                    second_worker,
                } => {
                    taken += 1;
                    tracing::warn!(
                        job_id = r.job_id,
                        first_worker,
                        second_worker,
                        "a spot check disagreed with the result it checked; a third worker will decide"
                    );
                }
                CheckOutcome::Convicted { liar, note } => {
                    taken += 1;
                    self.convict(liar, &note).await?;
                }
                CheckOutcome::Unresolved { note } => {
                    taken += 1;
                    tracing::warn!(%note, "a spot check is unresolved");
                }
                CheckOutcome::Refused => refused.push(proto::Refusal {
                    job_id: r.job_id,
                    reason: "the check is not held under this lease: it expired, or the result it checked was withdrawn".into(),
                }),
            }
        }
        Ok((taken, refused))
    }

    /// Quarantines a worker a check has found wrong and has every result
    /// it returned evaluated again.
    async fn convict(&self, liar: u64, note: &str) -> Result<(), SeekerError> {
        let reason = format!("a spot check found its result wrong ({note})");
        if let SeekerError::Store(e) = self.quarantine(liar, reason).await {
            return Err(SeekerError::Store(e));
        }
        self.withdraw(liar).await
    }

    /// Withdraws every result of a quarantined worker and rebuilds the
    /// surviving set without them.
    pub(super) async fn withdraw(&self, worker_id: u64) -> Result<(), SeekerError> {
        let withdrawn = self.store.withdraw_results_of(worker_id).await?;
        tracing::warn!(
            worker_id,
            withdrawn = withdrawn.len(),
            "every result of the quarantined worker is withdrawn and will be evaluated again"
        );
        self.rebuild_front().await
    }

    /// Rebuilds the archive from every stored feasible result and makes the
    /// stored survivors exactly its members: at the start of a run that
    /// resumes (a result and the survivor change it causes are two writes,
    /// and a seeker killed between them leaves the table behind), and after
    /// results are withdrawn.
    pub async fn rebuild_front(&self) -> Result<(), SeekerError> {
        let Some(archive) = &self.archive else {
            return Ok(());
        };
        let mut archive = archive.lock().await;
        archive.reset();
        let mut after = None;
        let mut offered = 0usize;
        loop {
            let page = self.store.results_page(after, 10_000).await?;
            let Some(last) = page.last() else { break };
            after = Some(last.job_id);
            let batch: Vec<(u64, Metrics)> = page
                .into_iter()
                .filter(|r| r.state == seeker_store::JobState::Done)
                .map(|r| (r.job_id, r.metrics))
                .collect();
            offered += batch.len();
            archive.offer(&batch);
        }
        let front: BTreeSet<u64> = archive.members().into_iter().collect();
        if offered > 0 {
            tracing::info!(
                results = offered,
                survivors = front.len(),
                "the archive is rebuilt from the stored results"
            );
        }
        let stored: BTreeSet<u64> = self
            .store
            .survivors()
            .await?
            .iter()
            .map(|r| r.job_id)
            .collect();
        let insert: Vec<u64> = front.difference(&stored).copied().collect();
        let delete: Vec<u64> = stored.difference(&front).copied().collect();
        if !insert.is_empty() || !delete.is_empty() {
            tracing::info!(
                added = insert.len(),
                removed = delete.len(),
                "the stored survivors follow the rebuilt archive"
            );
            self.store.update_survivors(&insert, &delete).await?;
        }
        Ok(())
    }

    /// Once every job is settled: whether every check is closed, after
    /// closing as unchecked those no present worker may make.
    pub(super) async fn checks_closed(&self, counts: &Counts) -> Result<bool, SeekerError> {
        if !counts.all_settled() {
            return Ok(false);
        }
        if self.store.open_checks().await? == 0 {
            return Ok(true);
        }
        let workers = self.store.workers().await?;
        let quarantined = self.store.quarantined_workers().await?;
        let present = present_workers(&workers, &quarantined, now_ms(), self.ttl_ms());
        let waived = self.store.waive_checks(&present).await?;
        if waived > 0 {
            tracing::warn!(
                waived,
                "spot checks closed unchecked: no worker present may make them"
            );
        }
        Ok(self.store.open_checks().await? == 0)
    }

    /// The checks so far, for `Status`.
    pub(super) async fn check_status(&self) -> Result<proto::SpotCheckStatus, SeekerError> {
        let s = self.store.check_summary().await?;
        Ok(spot_check_status(s, Some(self.config.spot_checks)))
    }
}

/// The checks in wire form; `policy` is the running seeker's, which a read
/// of the database alone does not know (then share 0, front off).
pub fn spot_check_status(s: CheckSummary, policy: Option<CheckPolicy>) -> proto::SpotCheckStatus {
    let policy = policy.unwrap_or(CheckPolicy::off());
    proto::SpotCheckStatus {
        share: policy.share,
        front: policy.front,
        chosen: s.chosen,
        agreed: s.agreed,
        open: s.open,
        disputed: s.disputed,
        convicted: s.convicted,
        unresolved: s.unresolved,
        unchecked: s.unchecked,
        notes: s.notes,
    }
}

#[cfg(test)]
mod tests {
    use super::CheckPolicy;

    #[test]
    fn the_drawn_share_is_near_the_policy_and_fixed() {
        let p = CheckPolicy {
            share: 0.01,
            front: false,
        };
        let drawn = (0..100_000u64).filter(|&id| p.drawn(id)).count();
        // Binomial(100000, 0.01): sd about 31.
        assert!((850..=1150).contains(&drawn), "{drawn}");
        let again = (0..100_000u64).filter(|&id| p.drawn(id)).count();
        assert_eq!(drawn, again);
        assert_eq!(
            (0..1000u64)
                .filter(|&id| CheckPolicy::off().drawn(id))
                .count(),
            0
        );
        let all = CheckPolicy {
            share: 1.0,
            front: false,
        };
        assert!((0..1000u64).all(|id| all.drawn(id)));
    }
}
