//! Whole-cycle checks of both powertrains on every public cycle: the energy
//! balance closes, the ECMS is charge-sustaining and beats the thermostat,
//! and the hybrid saves fuel where a hybrid should.

mod common;

use common::{SHARED_CYCLES, Trucks, fmtv, shared_cycle};
use sim_core::drive::{DriveOutcome, drive};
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
fn ecms_is_charge_sustaining_and_no_worse_than_the_thermostat() {
    for name in SHARED_CYCLES {
        let e = series(name, ControllerKind::Ecms);
        let t = series(name, ControllerKind::Thermostat);
        let eh = e.metrics.hybrid.as_ref().expect("hybrid metrics");
        let th = t.metrics.hybrid.as_ref().expect("hybrid metrics");
        println!(
            "{name}: ecms soe {:.4} -> {:.4}, eq fuel {:.4} kg; thermostat eq fuel {:.4} kg (soe {:.4} -> {:.4})",
            eh.soe_initial,
            eh.soe_final,
            eh.equivalent_fuel_kg,
            th.equivalent_fuel_kg,
            th.soe_initial,
            th.soe_final
        );
        assert!(
            (eh.soe_final - eh.soe_initial).abs() <= 0.02,
            "{name}: ECMS ends at SOE {} from {}",
            eh.soe_final,
            eh.soe_initial
        );
        assert!(
            eh.equivalent_fuel_kg <= th.equivalent_fuel_kg,
            "{name}: ECMS {} kg against thermostat {} kg",
            eh.equivalent_fuel_kg,
            th.equivalent_fuel_kg
        );
    }
}

#[test]
fn the_hybrid_saves_fuel_on_urban_cycles() {
    for name in ["uddshdv", "manhattan", "cbdtruck"] {
        let c = conventional(name).metrics;
        let h = series(name, ControllerKind::Ecms).metrics;
        let eq = h
            .hybrid
            .as_ref()
            .expect("hybrid metrics")
            .equivalent_fuel_kg;
        println!(
            "{name}: conventional {:.4} kg, hybrid {:.4} kg (charge-corrected {eq:.4})",
            c.fuel_kg, h.fuel_kg
        );
        assert!(
            eq < c.fuel_kg,
            "{name}: hybrid {eq} kg against conventional {} kg",
            c.fuel_kg
        );
        assert!(h.fuel_kg < c.fuel_kg);
    }
}
