//! Whole-cycle checks of both powertrains on every public cycle: the energy
//! balance closes, the ECMS is charge-sustaining, and the hybrid saves fuel
//! where a hybrid should. Since genset starts cost fuel and the shaft's
//! inertia (issue #12), the ECMS no longer beats the thermostat on every
//! cycle; both are judged against the optimum in `tests/optimal.rs`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use common::{SHARED_CYCLES, Trucks, fmtv, shared_cycle};
use sim_core::drive::{DriveOutcome, drive};
use sim_core::optimal::{DpGrid, optimal_drive};
use sim_core::spec::ControllerKind;

fn conventional(name: &str) -> DriveOutcome {
    let t = Trucks::new(fmtv());
    drive(
        &t.vehicle,
        &t.conventional(),
        (),
        &shared_cycle(name),
        false,
    )
}

fn series(name: &str, controller: ControllerKind) -> DriveOutcome {
    let t = Trucks::new(fmtv());
    let pt = t.series(controller);
    let cycle = shared_cycle(name);
    let state = pt.initial_state(cycle.speed_mps()[0]);
    drive(&t.vehicle, &pt, state, &cycle, false)
}

fn assert_balanced(what: &str, out: &DriveOutcome) {
    let l = &out.ledger;
    let rel = l.residual_j().abs() / l.fuel_j;
    println!("{what}: {l:?}");
    // The issue asks for 0.1 % of fuel energy; each step is balanced
    // exactly, so anything beyond rounding is a loss left unaccounted.
    assert!(
        rel < 1e-3,
        "{what}: residual {} J is {rel:e} of fuel energy",
        l.residual_j()
    );
    assert!(
        rel < 1e-9,
        "{what}: residual {rel:e} of fuel energy is more than rounding"
    );
    assert!(l.fuel_j > 0.0 && l.wheel_j > 0.0);
    for (name, loss) in [
        ("brake", l.brake_j),
        ("engine", l.engine_loss_j),
        ("converter", l.converter_loss_j),
        ("driveline", l.driveline_loss_j),
        ("generator", l.generator_loss_j),
        ("motor", l.motor_loss_j),
        ("inverter", l.inverter_loss_j),
        ("dcdc", l.dcdc_loss_j),
        ("ress", l.ress_loss_j),
        ("genset transients", l.genset_transient_loss_j),
    ] {
        assert!(loss >= 0.0, "{what}: {name} loss {loss} J is negative");
    }
}

#[test]
fn energy_balance_closes_for_both_powertrains_on_every_shared_cycle() {
    for name in SHARED_CYCLES {
        assert_balanced(&format!("conventional {name}"), &conventional(name));
        assert_balanced(&format!("ecms {name}"), &series(name, ControllerKind::Ecms));
        assert_balanced(
            &format!("thermostat {name}"),
            &series(name, ControllerKind::Thermostat),
        );
    }
}

#[test]
fn ecms_is_charge_sustaining_by_sae_j2711_on_every_public_cycle() {
    // SAE J2711: the net change of stored energy within 1 % of the fuel
    // energy, with the same parameters on every cycle. (A start costs fuel
    // now, so the ECMS may end a cycle with its genset off a little below
    // its starting SOE: 0.035 of the window on Manhattan, 0.24 % of the fuel
    // energy.)
    for name in SHARED_CYCLES {
        let e = series(name, ControllerKind::Ecms);
        let eh = e.metrics.hybrid.as_ref().expect("hybrid metrics");
        let share = eh.net_electricity_j.abs() / e.ledger.fuel_j;
        println!(
            "{name}: ecms soe {:.4} -> {:.4}, net storage {:.3} % of fuel energy",
            eh.soe_initial,
            eh.soe_final,
            100.0 * share
        );
        assert!(share <= 0.01, "{name}: net storage {share} of fuel energy");
    }
}

#[test]
fn the_hybrid_saves_fuel_on_urban_cycles() {
    // Under its optimal energy management on all three; under the ECMS on
    // Manhattan, the cycle with the most braking.
    for name in ["uddshdv", "manhattan", "cbdtruck"] {
        let c = conventional(name).metrics;
        let t = Trucks::new(fmtv());
        let pt = t.series(ControllerKind::Ecms);
        let (_, dp) = optimal_drive(
            &t.vehicle,
            &pt,
            &shared_cycle(name),
            DpGrid { soe_points: 101 },
            false,
        );
        let eq = dp
            .metrics
            .hybrid
            .as_ref()
            .expect("hybrid metrics")
            .equivalent_fuel_kg;
        println!(
            "{name}: conventional {:.4} kg, optimal hybrid {:.4} kg (charge-corrected {eq:.4})",
            c.fuel_kg, dp.metrics.fuel_kg
        );
        assert!(
            eq < c.fuel_kg,
            "{name}: hybrid {eq} kg against conventional {} kg",
            c.fuel_kg
        );
        assert!(dp.metrics.fuel_kg < c.fuel_kg);
    }
    let c = conventional("manhattan").metrics;
    let h = series("manhattan", ControllerKind::Ecms).metrics;
    let eq = h.hybrid.as_ref().unwrap().equivalent_fuel_kg;
    assert!(
        eq < 0.9 * c.fuel_kg,
        "ECMS {eq} kg against {} kg",
        c.fuel_kg
    );
}
