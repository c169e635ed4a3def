//! The spot checks' store tests (`checks.rs`), run against SQLite and
//! PostgreSQL as the main suite is: who may lease a check, agreement bit for
//! bit, a dispute decided by a third worker, the withdrawal of a convicted
//! worker's results, waiving, expiry and failing checks.

use super::suite::{PgTestDb, completion, metrics, setup, suite};
use super::*;

/// Four jobs, all evaluated by a first worker; returns the three workers.
async fn evaluated_by_one<S: Store>(s: &S) -> (u64, u64, u64) {
    setup(s, 4).await;
    let w1 = s.register_worker("first", 1, 0).await.expect("register");
    let w2 = s.register_worker("second", 1, 0).await.expect("register");
    let w3 = s.register_worker("third", 1, 0).await.expect("register");
    let lease = s.lease(w1, 10, 0, 1000).await.expect("lease");
    let done: Vec<Completion> = lease
        .jobs
        .iter()
        .map(|j| completion(j.job_id, &lease.lease_id))
        .collect();
    let outcome = s.complete(w1, &done, 0).await.expect("complete");
    assert_eq!(outcome.accepted.len(), 4);
    s.update_survivors(&[0, 1], &[]).await.expect("survivors");
    (w1, w2, w3)
}

fn wrong(i: u64) -> Metrics {
    let mut m = metrics(i);
    m.insert("fuel_l".into(), 10.0 + i as f64 + 1e-12);
    m
}

async fn a_mismatch_is_decided_by_a_third_worker_and_the_liars_results_withdrawn<S: Store>(s: &S) {
    let (w1, w2, w3) = evaluated_by_one(s).await;
    let added = s
        .add_checks(w1, &[(0, CheckReason::Front), (1, CheckReason::Sample)], 1)
        .await
        .expect("add");
    assert_eq!(added, 2);
    // A second choice of the same job keeps the first row.
    assert_eq!(
        s.add_checks(w1, &[(0, CheckReason::Sample)], 2)
            .await
            .expect("again"),
        0
    );
    // Never by the worker whose result it is.
    assert!(
        s.lease_checks(w1, 10, 3, 1000)
            .await
            .expect("lease")
            .jobs
            .is_empty()
    );
    let lease = s.lease_checks(w2, 10, 3, 1000).await.expect("lease");
    let ids: Vec<u64> = lease.jobs.iter().map(|j| j.job_id).collect();
    assert_eq!(ids, [0, 1]);
    assert_eq!(lease.jobs[0].design, super::suite::design(0));
    // Held: no one else gets them, and a heartbeat keeps the lease.
    assert!(
        s.lease_checks(w3, 10, 3, 1000)
            .await
            .expect("lease")
            .jobs
            .is_empty()
    );
    let lost = s
        .heartbeat(w2, std::slice::from_ref(&lease.lease_id), 4, 1000)
        .await
        .expect("heartbeat");
    assert!(lost.is_empty(), "{lost:?}");
    assert_eq!(s.open_checks().await.expect("open"), 2);

    let agreed = s
        .complete_check(w2, 0, &lease.lease_id, &metrics(0))
        .await
        .expect("check");
    assert_eq!(agreed, CheckOutcome::Agreed);
    // A difference in the twelfth decimal is a mismatch.
    let disputed = s
        .complete_check(w2, 1, &lease.lease_id, &wrong(1))
        .await
        .expect("check");
    assert_eq!(
        disputed,
        CheckOutcome::Disputed {
            first_worker: w1,
            second_worker: w2
        }
    );
    // Twice is refused: the lease is spent.
    assert_eq!(
        s.complete_check(w2, 0, &lease.lease_id, &metrics(0))
            .await
            .expect("again"),
        CheckOutcome::Refused
    );
    // The third opinion comes from neither of the two.
    assert!(
        s.lease_checks(w2, 10, 5, 1000)
            .await
            .expect("lease")
            .jobs
            .is_empty()
    );
    assert!(
        s.lease_checks(w1, 10, 5, 1000)
            .await
            .expect("lease")
            .jobs
            .is_empty()
    );
    let third = s.lease_checks(w3, 10, 5, 1000).await.expect("lease");
    assert_eq!(third.jobs.len(), 1);
    assert_eq!(third.jobs[0].job_id, 1);
    match s
        .complete_check(w3, 1, &third.lease_id, &wrong(1))
        .await
        .expect("third")
    {
        CheckOutcome::Convicted { liar, note } => {
            assert_eq!(liar, w1);
            assert!(note.contains(&format!("agreed with worker {w2}")), "{note}");
        }
        other => panic!("expected a conviction, got {other:?}"),
    }
    let summary = s.check_summary().await.expect("summary");
    assert_eq!(
        (
            summary.chosen,
            summary.agreed,
            summary.convicted,
            summary.open
        ),
        (2, 1, 1, 0)
    );
    assert_eq!(summary.notes.len(), 1);

    // Every result of the liar is withdrawn: the jobs are pending again,
    // uncharged, with no result and no survivor; the conviction stays.
    let withdrawn = s.withdraw_results_of(w1).await.expect("withdraw");
    assert_eq!(withdrawn, [0, 1, 2, 3]);
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            pending: 4,
            ..Counts::default()
        }
    );
    assert!(s.results_page(None, 100).await.expect("results").is_empty());
    assert_eq!(s.survivor_count().await.expect("survivors"), 0);
    let summary = s.check_summary().await.expect("summary");
    assert_eq!((summary.chosen, summary.convicted), (1, 1));
    let again = s.lease(w2, 10, 6, 1000).await.expect("lease");
    assert_eq!(again.jobs.len(), 4);
}

async fn a_check_no_present_worker_may_make_is_waived<S: Store>(s: &S) {
    let (w1, w2, _) = evaluated_by_one(s).await;
    s.add_checks(w1, &[(2, CheckReason::Sample)], 1)
        .await
        .expect("add");
    assert_eq!(s.waive_checks(&[w1]).await.expect("waive"), 1);
    assert_eq!(s.open_checks().await.expect("open"), 0);
    let summary = s.check_summary().await.expect("summary");
    assert_eq!(summary.unchecked, 1);
    // A check another present worker may make stays open.
    s.add_checks(w1, &[(3, CheckReason::Sample)], 1)
        .await
        .expect("add");
    assert_eq!(s.waive_checks(&[w1, w2]).await.expect("waive"), 0);
    assert_eq!(s.open_checks().await.expect("open"), 1);
}

async fn expired_and_failed_checks_open_again_until_the_attempts_run_out<S: Store>(s: &S) {
    let (w1, w2, w3) = evaluated_by_one(s).await;
    s.add_checks(w1, &[(2, CheckReason::Sample)], 1)
        .await
        .expect("add");
    let lease = s.lease_checks(w2, 10, 10, 100).await.expect("lease");
    assert_eq!(lease.jobs.len(), 1);
    assert_eq!(s.expire_check_leases(50).await.expect("expire"), 0);
    assert_eq!(s.expire_check_leases(111).await.expect("expire"), 1);
    // The expired lease is lost to a heartbeat and refused on completion.
    let lost = s
        .heartbeat(w2, std::slice::from_ref(&lease.lease_id), 112, 100)
        .await
        .expect("heartbeat");
    assert_eq!(lost, std::slice::from_ref(&lease.lease_id));
    assert_eq!(
        s.complete_check(w2, 2, &lease.lease_id, &metrics(2))
            .await
            .expect("late"),
        CheckOutcome::Refused
    );
    for attempt in 1..=3 {
        let lease = s.lease_checks(w3, 10, 200, 100).await.expect("lease");
        assert_eq!(lease.jobs.len(), 1, "attempt {attempt}");
        assert!(
            s.fail_check(w3, 2, &lease.lease_id, "boom", 3)
                .await
                .expect("fail"),
            "attempt {attempt}"
        );
    }
    assert_eq!(s.open_checks().await.expect("open"), 0);
    assert_eq!(s.check_summary().await.expect("summary").unchecked, 1);
    // A seeker that takes the run over opens what was leased.
    s.add_checks(w1, &[(3, CheckReason::Sample)], 1)
        .await
        .expect("add");
    assert_eq!(
        s.lease_checks(w2, 10, 300, 100)
            .await
            .expect("lease")
            .jobs
            .len(),
        1
    );
    assert_eq!(s.release_check_leases().await.expect("release"), 1);
    assert_eq!(
        s.lease_checks(w3, 10, 300, 100)
            .await
            .expect("lease")
            .jobs
            .len(),
        1
    );
}

suite!(
    a_mismatch_is_decided_by_a_third_worker_and_the_liars_results_withdrawn,
    a_check_no_present_worker_may_make_is_waived,
    expired_and_failed_checks_open_again_until_the_attempts_run_out,
);
