//! The dynamic-programming reference (`sim_core::optimal`) and the genset
//! transients it is judged on: the optimum is never worse than the ECMS or
//! the thermostat on any public cycle, ends with at least its initial
//! stored energy, keeps the energy ledger closed, and its fuel converges as
//! the grid refines. The start cost is what keeps the controllers from
//! cycling the genset, and the minimum on and off times hold.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use common::{SHARED_CYCLES, Trucks, fmtv, shared_cycle};
use sim_core::drive::{DriveOutcome, drive};
use sim_core::optimal::{DpGrid, optimal_drive};
use sim_core::spec::{ControllerKind, TruckSpec};

fn controlled(
    spec: TruckSpec,
    name: &str,
    controller: ControllerKind,
    trace: bool,
) -> DriveOutcome {
    let t = Trucks::new(spec);
    let pt = t.series(controller);
    let cycle = shared_cycle(name);
    let state = pt.initial_state(cycle.speed_mps()[0]);
    drive(&t.vehicle, &pt, state, &cycle, trace)
}

fn optimum(name: &str, points: usize) -> DriveOutcome {
    let t = Trucks::new(fmtv());
    let pt = t.series(ControllerKind::Ecms);
    let (policy, out) = optimal_drive(
        &t.vehicle,
        &pt,
        &shared_cycle(name),
        DpGrid { soe_points: points },
        false,
    );
    assert_eq!(policy.grid().soe_points, points);
    out
}

/// Lengths of the completed on and off periods of a trace (the period the
/// cycle ends in is not complete).
fn periods(out: &DriveOutcome) -> (Vec<f64>, Vec<f64>) {
    let (mut on, mut off) = (vec![], vec![]);
    let mut state = false;
    let mut since = 0.0;
    let mut t_prev = 0.0;
    let mut first = true;
    for r in &out.trace {
        let running = r.powers.engine_speed_radps > 0.0;
        if running != state {
            // The off period before the first start is not a rest after a
            // stop.
            if !first || state {
                if state { &mut on } else { &mut off }.push(t_prev - since);
            }
            first = false;
            state = running;
            since = t_prev;
        }
        t_prev = r.time_s;
    }
    (on, off)
}

/// The SOE at the last step of each completed on period of a trace.
fn on_period_end_soe(out: &DriveOutcome) -> Vec<f64> {
    let mut ends = vec![];
    let mut last: Option<f64> = None;
    for r in &out.trace {
        let running = r.powers.engine_speed_radps > 0.0;
        if !running && let Some(soe) = last {
            ends.push(soe);
        }
        last = running.then_some(r.soe);
    }
    ends
}

#[test]
fn dp_is_never_worse_than_ecms_or_thermostat_and_ends_charged() {
    for name in SHARED_CYCLES {
        let dp = optimum(name, 101);
        let h = dp.metrics.hybrid.as_ref().expect("hybrid metrics");
        // Final stored energy at least the initial one.
        assert!(
            h.net_electricity_j <= 1e-6,
            "{name}: DP ends {} J below its start",
            h.net_electricity_j
        );
        let rel = dp.ledger.residual_j().abs() / dp.ledger.fuel_j;
        assert!(rel < 1e-9, "{name}: DP ledger residual {rel:e}");
        assert!(dp.ledger.genset_transient_loss_j >= 0.0);
        for c in [ControllerKind::Ecms, ControllerKind::Thermostat] {
            let o = controlled(fmtv(), name, c, false);
            let oh = o.metrics.hybrid.as_ref().expect("hybrid metrics");
            println!(
                "{name}: DP {:.4} kg ({} starts), {c:?} {:.4} kg charge-corrected ({} starts)",
                h.equivalent_fuel_kg, h.genset_starts, oh.equivalent_fuel_kg, oh.genset_starts
            );
            // The DP is the optimum of driving the trace; a controller that
            // falls behind it (the ECMS runs the storage down on the 55 mph
            // cycle's climbs, where the DP saw them coming) drives a shorter,
            // slower cycle, whose fuel is no comparison. The DP itself must
            // keep to the cycle's distance (a few steps at the hybrid's top
            // speed may be power-limited whatever the controller).
            assert!(
                dp.metrics.distance_error_pct.abs() <= 0.1,
                "{name}: the DP fell {} % short of the cycle's distance",
                dp.metrics.distance_error_pct
            );
            if o.metrics.distance_error_pct.abs() > 0.1 {
                println!(
                    "{name}: {c:?} fell {:.2} % short of the cycle's distance; fuel not compared",
                    o.metrics.distance_error_pct
                );
                continue;
            }
            // Charge-corrected, since the controllers may end a little
            // below their start and the DP never does.
            assert!(
                h.equivalent_fuel_kg <= oh.equivalent_fuel_kg,
                "{name}: DP {} kg against {c:?} {} kg",
                h.equivalent_fuel_kg,
                oh.equivalent_fuel_kg
            );
        }
    }
}

#[test]
fn dp_fuel_converges_as_the_grid_refines() {
    let grids = [51, 101, 201, 401, 801];
    let fuel: Vec<f64> = grids
        .iter()
        .map(|&n| {
            let out = optimum("cbdtruck", n);
            out.metrics
                .hybrid
                .expect("hybrid metrics")
                .equivalent_fuel_kg
        })
        .collect();
    println!("cbdtruck DP fuel at {grids:?} points: {fuel:?}");
    let changes: Vec<f64> = fuel.windows(2).map(|w| (w[0] - w[1]) / w[1]).collect();
    println!("relative change at each halving of the spacing: {changes:?}");
    // Each refinement halves the spacing. The fuel never rises by more than
    // rounding (a finer grid keeps more of the true optimum's options), no
    // step moves it by 0.5 %, and the last halving moves it by less than
    // 0.05 % and less than the first did: it converges (measured on
    // 2026-12-17: 0.27 %, 0.10 %, 0.21 %, then 0.008 %).
    for (i, c) in changes.iter().enumerate() {
        assert!(*c > -1e-3, "refinement {i} raised the fuel: {fuel:?}");
        assert!(*c < 0.005, "refinement {i} moved the fuel by {c}");
    }
    let last = changes[changes.len() - 1].abs();
    assert!(last < 5e-4, "the last refinement moved the fuel by {last}");
    assert!(last < changes[0].abs(), "{changes:?}");
}

#[test]
fn the_start_cost_is_what_keeps_the_ecms_from_cycling_the_genset() {
    let with_cost = controlled(fmtv(), "manhattan", ControllerKind::Ecms, true);
    let free_genset = |mut spec: TruckSpec| {
        spec.genset.start_fuel_kg = 0.0;
        spec.genset.cranking_energy_j = 0.0;
        spec.genset.inertia_kgm2 = Some(1e-6);
        spec
    };
    // The SOE bands of the target also space the starts out, so the step
    // by step weighing of the start cost is checked without them.
    let no_bands = |mut spec: TruckSpec| {
        spec.ecms.soe_band_up = 0.0;
        spec.ecms.soe_band_down = 0.0;
        spec
    };
    let free = controlled(free_genset(fmtv()), "manhattan", ControllerKind::Ecms, true);
    let banded_cost = controlled(no_bands(fmtv()), "manhattan", ControllerKind::Ecms, false);
    let banded_free = controlled(
        no_bands(free_genset(fmtv())),
        "manhattan",
        ControllerKind::Ecms,
        false,
    );
    let starts = |o: &DriveOutcome| o.metrics.hybrid.as_ref().unwrap().genset_starts;
    let start_fuel = |o: &DriveOutcome| o.metrics.hybrid.as_ref().unwrap().genset_start_fuel_kg;
    println!(
        "manhattan ECMS starts: {} with start costs, {} free; without the SOE bands {} and {}",
        starts(&with_cost),
        starts(&free),
        starts(&banded_cost),
        starts(&banded_free)
    );
    // Without the bands a free genset starts at least half as often again
    // (measured on 2026-12-25, with the shared 6 kW electric accessories and
    // the penalty slopes chosen for them: 77 against 46; 87 against 40 with
    // the earlier 5 kW and slopes).
    assert!(2 * starts(&banded_free) >= 3 * starts(&banded_cost));
    // With the bands too (measured on 2026-12-25: 22 against 14; the 28 of
    // 2026-12-17 counted six starts made only to sink a rounding of the
    // demand at the storage's charge limit, which a free start did at no
    // cost).
    assert!(2 * starts(&free) >= 3 * starts(&with_cost));
    // 2 g per start, exactly.
    assert!((start_fuel(&with_cost) - 0.002 * starts(&with_cost) as f64).abs() < 1e-12);
    assert_eq!(start_fuel(&free), 0.0);
    // The trace's own count of starts agrees with the metric.
    let traced = with_cost
        .trace
        .iter()
        .filter(|r| r.powers.genset_started)
        .count();
    assert_eq!(traced as u32, starts(&with_cost));
}

#[test]
fn minimum_on_and_off_times_hold() {
    let mut spec = fmtv();
    spec.genset.min_on_time_s = 12.0;
    spec.genset.min_off_time_s = 8.0;
    let dp = {
        let t = Trucks::new(spec.clone());
        let pt = t.series(ControllerKind::Ecms);
        let (_, out) = optimal_drive(
            &t.vehicle,
            &pt,
            &shared_cycle("manhattan"),
            DpGrid { soe_points: 101 },
            true,
        );
        out
    };
    let runs = [
        (
            "ecms",
            controlled(spec.clone(), "manhattan", ControllerKind::Ecms, true),
        ),
        (
            "thermostat",
            controlled(spec.clone(), "manhattan", ControllerKind::Thermostat, true),
        ),
        // The optimum's replay too (issue #26): it used to break them, four
        // runs of 9 s under a 10 s minimum on this cycle.
        ("dp", dp),
    ];
    for (c, out) in runs {
        let (on, off) = periods(&out);
        println!("{c:?}: on periods {on:?}, off periods {off:?}");
        assert!(!on.is_empty());
        // The physics of a step comes before the minimum: a genset whose
        // least output the storage cannot take, full at the top of its
        // window (SOE 1), stops early. Measured on 2026-12-24: the
        // thermostat, judging its thresholds at mid-step, runs one period
        // of 11 s into a full storage at the end of a stop (SOE 0.984).
        let ends = on_period_end_soe(&out);
        assert_eq!(ends.len(), on.len());
        for (&t, &soe) in on.iter().zip(&ends) {
            assert!(t >= 12.0 - 1e-9 || soe > 0.98, "{c:?}: {on:?}, {ends:?}");
        }
        assert!(off.iter().all(|&t| t >= 8.0 - 1e-9), "{c:?}: {off:?}");
        let rel = out.ledger.residual_j().abs() / out.ledger.fuel_j;
        assert!(rel < 1e-9);
    }
}
