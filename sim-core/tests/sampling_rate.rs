//! Results that do not depend on the sampling rate (issue #26): the five
//! public cycles the project first carried, resampled by linear
//! interpolation to 10, 5, 2 and 1 Hz, give the same fuel to 1 %
//! (charge-corrected for the hybrid) and the same genset starts to within
//! one, for the conventional truck and for the series hybrid under the
//! thermostat and the ECMS, and the energy ledger closes to rounding and the
//! whole distance is driven at every rate. At 10 Hz a genset start used to
//! be impossible (it had to complete within one step) and the hybrid ran its
//! storage flat and stalled with no fuel burnt.
//!
//! The seven cycles added as the controllers' test set are not in it: on
//! New York Bus and the bus route the hybrid's fuel spreads up to 2.46 %
//! and the ECMS's starts by up to four across the rates (measured
//! 2026-12-25; docs/validation.md), which is open; and the stock truck
//! cannot follow New York Bus's accelerations at any rate (1.28 % of its
//! distance missed at 1 Hz, 1.27 % at 10 Hz), past the 1 % this test
//! asks of a followed trace.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use common::{SHARED_CYCLES, Trucks, fmtv, shared_cycle};
use sim_core::cycle::Cycle;
use sim_core::drive::{DriveOutcome, drive};
use sim_core::spec::ControllerKind;

const RATES_HZ: [u32; 4] = [10, 5, 2, 1];

/// `cycle` sampled at `rate_hz` ([`Cycle::resampled`]).
fn resampled(cycle: &Cycle, rate_hz: u32) -> Cycle {
    cycle
        .resampled(rate_hz)
        .expect("a resampled cycle is valid")
}

/// Fuel (charge-corrected for the hybrid) and genset starts of a run.
fn fuel_and_starts(out: &DriveOutcome) -> (f64, u32) {
    match &out.metrics.hybrid {
        Some(h) => (h.equivalent_fuel_kg, h.genset_starts),
        None => (out.metrics.fuel_kg, 0),
    }
}

/// Runs `run` on every public cycle at every rate and checks that the
/// results agree: the starts always, the fuel if `fuel_too`.
fn check_rates(what: &str, run: impl Fn(&Cycle) -> DriveOutcome, fuel_too: bool) {
    for name in SHARED_CYCLES {
        let base = shared_cycle(name);
        let results: Vec<(f64, u32)> = RATES_HZ
            .iter()
            .map(|&hz| {
                let out = run(&resampled(&base, hz));
                let l = &out.ledger;
                let rel = l.residual_j().abs() / l.fuel_j;
                assert!(
                    rel < 1e-9,
                    "{what} {name} at {hz} Hz: ledger residual {rel:e} of fuel energy"
                );
                assert!(
                    out.metrics.distance_error_pct < 1.0,
                    "{what} {name} at {hz} Hz: {} % of the distance missed",
                    out.metrics.distance_error_pct
                );
                let (fuel, starts) = fuel_and_starts(&out);
                println!("{what} {name} at {hz:2} Hz: {fuel:.4} kg, {starts} starts");
                (fuel, starts)
            })
            .collect();
        let lo = results.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
        let hi = results.iter().map(|r| r.0).fold(0.0, f64::max);
        println!("{what} {name}: fuel {:.2} % apart", 100.0 * (hi / lo - 1.0));
        assert!(
            !fuel_too || hi <= 1.01 * lo,
            "{what} {name}: fuel {results:?} at {RATES_HZ:?} Hz differs by {:.2} %",
            100.0 * (hi / lo - 1.0)
        );
        let s_lo = results.iter().map(|r| r.1).min().unwrap();
        let s_hi = results.iter().map(|r| r.1).max().unwrap();
        assert!(
            s_hi - s_lo <= 1,
            "{what} {name}: starts {results:?} at {RATES_HZ:?} Hz differ by more than one"
        );
    }
}

fn hybrid(controller: ControllerKind) -> impl Fn(&Cycle) -> DriveOutcome {
    let t = Trucks::new(fmtv());
    move |cycle: &Cycle| {
        let pt = t.series(controller);
        let state = pt.initial_state(cycle.speed_mps()[0]);
        drive(&t.vehicle, &pt, state, cycle, false)
    }
}

#[test]
fn resampling_keeps_the_interpolated_trace() {
    // The resampler itself: 1 Hz gives the cycle back, and 10 Hz keeps its
    // samples and its distance (the trapezoid of a linear trace is exact).
    let base = shared_cycle("manhattan");
    let same = resampled(&base, 1);
    assert_eq!(same.time_s(), base.time_s());
    assert_eq!(same.speed_mps(), base.speed_mps());
    let fine = resampled(&base, 10);
    assert_eq!(fine.len(), 10 * (base.len() - 1) + 1);
    assert_eq!(fine.speed_mps()[10 * 7], base.speed_mps()[7]);
    assert!((fine.distance_m() - base.distance_m()).abs() < 1e-6 * base.distance_m());
}

#[test]
fn conventional_fuel_does_not_depend_on_the_sampling_rate() {
    let t = Trucks::new(fmtv());
    let pt = t.conventional();
    check_rates(
        "conventional",
        |c| drive(&t.vehicle, &pt, (), c, false),
        true,
    );
}

#[test]
fn thermostat_fuel_and_starts_do_not_depend_on_the_sampling_rate() {
    check_rates("thermostat", hybrid(ControllerKind::Thermostat), true);
}

#[test]
fn ecms_fuel_and_starts_do_not_depend_on_the_sampling_rate() {
    // Held to 1 % since its defaults were chosen for it (2026-12-25: at most
    // 0.49 %, UDDS-HDV); the earlier defaults spread 1.09 % on Manhattan,
    // a knife-edge start before a braking that came and went with the rate.
    check_rates("ecms", hybrid(ControllerKind::Ecms), true);
}
