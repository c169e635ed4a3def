//! Worker isolation, the coordinator's rules: a worker whose results do not
//! fit the run's metrics is misconfigured (the wrong evaluator, another
//! space), so it is quarantined: its leases go back to the queue with no
//! attempt charged, and every later call of it is refused with
//! `PERMISSION_DENIED`, so it receives no more jobs. One odd result of a
//! worker whose other results fit is that job's failure instead, as before:
//! a worker is quarantined only when every result of a completion misfits
//! and none of its results has fitted since this seeker started.
//!
//! A failure report counts against the job only when the job has not
//! failed on that worker before, or when every worker present has failed it
//! already (so a run with one worker still ends): one broken worker cannot
//! use up a job's attempts.

use std::collections::{HashMap, HashSet};

use super::{
    Coordinator, MAX_LEASE_ID_BYTES, MAX_METRIC_NAME_BYTES, SeekerError, error::clip, now_ms,
};
use seeker_proto as proto;
use seeker_store::{FailureOutcome, Store, present_workers};

/// How many characters of a quoted metric name a quarantine reason keeps.
const NAME_CHARS: usize = 64;

/// What the coordinator keeps in memory for isolation.
#[derive(Debug, Default)]
pub(super) struct IsolationState {
    /// The quarantine table: worker id to reason.
    quarantined: HashMap<u64, String>,
    /// Workers that have sent a result fitting the run's metrics.
    fitting: HashSet<u64>,
}

/// The isolation state behind its lock.
pub(super) type QuarantineCache = std::sync::RwLock<IsolationState>;

impl<S: Store> Coordinator<S> {
    /// Refuses a worker the run has quarantined.
    pub(super) fn refuse_quarantined(&self, worker_id: u64) -> Result<(), SeekerError> {
        let cache = self.quarantined.read().unwrap_or_else(|e| e.into_inner());
        match cache.quarantined.get(&worker_id) {
            Some(reason) => Err(SeekerError::Quarantined {
                worker_id,
                reason: reason.clone(),
            }),
            None => Ok(()),
        }
    }

    /// Loads the quarantine table, for a coordinator starting on a run that
    /// has quarantined workers before.
    pub(super) async fn load_quarantine(&self) -> Result<(), SeekerError> {
        let rows = self.store.quarantined_workers().await?;
        let mut cache = self.quarantined.write().unwrap_or_else(|e| e.into_inner());
        for q in rows {
            cache.quarantined.insert(q.worker_id, q.reason);
        }
        Ok(())
    }

    /// Why `worker_id` is to be quarantined for this completion, if it is:
    /// every result misfits the run's metrics (a name the run does not
    /// define, or one it defines missing) and none of the worker's has
    /// fitted before. Only a run that names its metrics can tell; other
    /// defects of a batch are the validation's.
    pub(super) fn misfit(&self, worker_id: u64, results: &[proto::JobResult]) -> Option<String> {
        if self.metric_names.is_empty() || results.len() > self.config.max_complete_batch {
            return None;
        }
        // A batch past the bounds on names and lease ids says nothing about
        // the worker's evaluator: the validation refuses it and says why.
        let out_of_bounds = |r: &proto::JobResult| {
            r.lease_id.is_empty()
                || r.lease_id.len() > MAX_LEASE_ID_BYTES
                || r.metrics.keys().any(|n| n.len() > MAX_METRIC_NAME_BYTES)
        };
        if results.iter().any(out_of_bounds) {
            return None;
        }
        let mut first = None;
        for r in results {
            match self.result_misfit(r) {
                Some(why) => {
                    first.get_or_insert(why);
                }
                None => {
                    let mut cache = self.quarantined.write().unwrap_or_else(|e| e.into_inner());
                    cache.fitting.insert(worker_id);
                    return None;
                }
            }
        }
        let cache = self.quarantined.read().unwrap_or_else(|e| e.into_inner());
        if cache.fitting.contains(&worker_id) {
            return None;
        }
        first
    }

    /// Why one result does not fit the run's metrics, if it does not.
    fn result_misfit(&self, r: &proto::JobResult) -> Option<String> {
        if let Some(name) = r.metrics.keys().find(|n| !self.metric_names.contains(*n)) {
            return Some(format!(
                "its result for job {} has metric `{}`, which the run does not define \
                 (the run's {} metrics include `{}`): is it evaluating another space?",
                r.job_id,
                clip(name, NAME_CHARS),
                self.metric_names.len(),
                self.metric_names.first().map_or("", String::as_str),
            ));
        }
        let missing = self
            .metric_names
            .iter()
            .find(|m| !r.metrics.contains_key(*m))?;
        Some(format!(
            "its result for job {} lacks metric `{missing}` of the run's {}: \
             is it evaluating another space?",
            r.job_id,
            self.metric_names.len()
        ))
    }

    /// Quarantines `worker_id` for `reason`: its leased jobs go back to the
    /// queue uncharged. Returns the error its call is answered with.
    pub(super) async fn quarantine(&self, worker_id: u64, reason: String) -> SeekerError {
        let released = match self
            .store
            .quarantine_worker(worker_id, &reason, now_ms())
            .await
        {
            Ok(n) => n,
            Err(e) => return SeekerError::Store(e),
        };
        tracing::warn!(
            worker_id,
            released,
            reason = %reason,
            "worker quarantined; its leased jobs are back in the queue"
        );
        self.quarantined
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .quarantined
            .insert(worker_id, reason.clone());
        SeekerError::Quarantined { worker_id, reason }
    }

    /// Hands back what a lease just gave a worker that was quarantined while
    /// the lease was being made, so that no job waits for its lease to
    /// expire (and be charged an attempt) with a worker that will not
    /// evaluate it.
    pub(super) async fn release_if_quarantined(&self, worker_id: u64) -> Result<(), SeekerError> {
        let reason = {
            let cache = self.quarantined.read().unwrap_or_else(|e| e.into_inner());
            cache.quarantined.get(&worker_id).cloned()
        };
        match reason {
            Some(reason) => Err(self.quarantine(worker_id, reason).await),
            None => Ok(()),
        }
    }

    /// Records a failed attempt of a job leased to `worker_id`, charging it
    /// to the job only by the rule of the module comment.
    pub(super) async fn record_failure(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
    ) -> Result<FailureOutcome, SeekerError> {
        let failers = self.store.job_failers(job_id).await?;
        let charge = if failers.contains(&worker_id) {
            let workers = self.store.workers().await?;
            let quarantined = self.store.quarantined_workers().await?;
            present_workers(&workers, &quarantined, now_ms(), self.ttl_ms())
                .iter()
                .all(|w| *w == worker_id || failers.contains(w))
        } else {
            true
        };
        let outcome = if !charge
            && self
                .store
                .requeue_uncharged(worker_id, job_id, lease_id, error)
                .await?
        {
            FailureOutcome::Requeued
        } else {
            // Charged, or not held under this lease any more: the store's
            // report then refuses it and says why.
            self.store
                .report_failure(worker_id, job_id, lease_id, error, self.config.max_attempts)
                .await?
        };
        if !matches!(outcome, FailureOutcome::Refused(_)) {
            self.store.record_failer(job_id, worker_id).await?;
        }
        Ok(outcome)
    }

    /// Why each quarantined worker is, for `Status`.
    pub(super) fn quarantine_reasons(&self) -> HashMap<u64, String> {
        self.quarantined
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .quarantined
            .clone()
    }
}
