//! The adaptive part of the ECMS (issue #26): the time integral of the
//! SOE's shortfall that scales its equivalence is the same integral at any
//! sampling rate, stops growing at its limit, and changes the decisions
//! only when it is turned on.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test fails"
)]

mod common;

use common::{Trucks, fmtv, shared_cycle};
use sim_core::control::{Controller, EcmsParams};
use sim_core::drive::drive;
use sim_core::series::SeriesState;
use sim_core::spec::ControllerKind;

fn adaptive(gain_per_s: f64, limit: f64) -> EcmsParams {
    EcmsParams {
        adapt_gain_per_s: gain_per_s,
        adapt_limit: limit,
        ..EcmsParams::default()
    }
}

#[test]
fn the_shortfall_integral_does_not_depend_on_the_step() {
    let t = Trucks::new(fmtv());
    let pt = t.series(ControllerKind::Ecms);
    let ress = pt.ress();
    let (lo, hi) = ress.soe_limits();
    let controller = Controller::Ecms(adaptive(1e-3, 0.5));
    let target = controller.target_soe(ress, 0.0, pt.vehicle_mass_kg());
    // The integral after a step from `soe` with `shortfall_s` kept so far.
    let after = |controller: &Controller, shortfall_s: f64, soe: f64, soe_after: f64, dt_s: f64| {
        let state = SeriesState {
            soe_shortfall_s: shortfall_s,
            ..SeriesState::settled(ress.stored_at_soe(soe), 0)
        };
        controller.soe_shortfall_after(&pt, &state, ress.stored_at_soe(soe_after), 0.0, dt_s)
    };
    // Standing still for 10 s while the SOE falls linearly by a tenth of
    // the window from the target: the mean shortfall is a twentieth of the
    // window, a tenth of a half-window, over 10 s.
    let drop = 0.1 * (hi - lo);
    let closed_form = 0.1 * 10.0;
    let one_step = after(&controller, 0.0, target, target - drop, 10.0);
    assert!((one_step - closed_form).abs() < 1e-9, "{one_step}");
    let mut many = 0.0;
    for k in 0..100 {
        let soe = |j: f64| target - drop * j / 100.0;
        many = after(&controller, many, soe(k as f64), soe(k as f64 + 1.0), 0.1);
    }
    assert!((many - closed_form).abs() < 1e-9, "{many}");
    // The integral stops where the adaptive part reaches its limit: 0.5 of
    // the penalty's scale at 1e-3 per second is 500 s of a whole half-window.
    let mut wound = 0.0;
    for _ in 0..2000 {
        wound = after(&controller, wound, lo, lo, 1.0);
    }
    assert!((wound - 500.0).abs() < 1e-9, "{wound}");
    // Off, it is not kept at all.
    let off = Controller::Ecms(adaptive(0.0, 0.5));
    assert_eq!(after(&off, 0.0, lo, lo, 1.0), 0.0);
}

#[test]
fn the_adaptive_part_acts_only_when_turned_on() {
    let c = shared_cycle("uddshdv");
    let run = |ecms: EcmsParams| {
        let mut spec = fmtv();
        spec.ecms = ecms;
        let t = Trucks::new(spec);
        let pt = t.series(ControllerKind::Ecms);
        let out = drive(&t.vehicle, &pt, pt.initial_state(0.0), &c, true);
        let rel = out.ledger.residual_j().abs() / out.ledger.fuel_j;
        assert!(rel < 1e-9, "ledger residual {rel:e} of the fuel energy");
        let decisions: Vec<f64> = out.trace.iter().map(|r| r.powers.genset_power_w).collect();
        (decisions, out.metrics.hybrid.unwrap().equivalent_fuel_kg)
    };
    let (plain, plain_kg) = run(EcmsParams::default());
    // A limit without a gain changes nothing.
    let (limited, limited_kg) = run(adaptive(0.0, 0.1));
    assert_eq!(plain, limited);
    assert_eq!(plain_kg, limited_kg);
    // A strong gain does: the SOE's history moves the genset.
    let (strong, strong_kg) = run(adaptive(0.03, 0.5));
    assert_ne!(plain, strong);
    println!(
        "UDDS-HDV equivalent fuel: {plain_kg:.4} kg plain, {strong_kg:.4} kg with gain 0.03/s"
    );
}
