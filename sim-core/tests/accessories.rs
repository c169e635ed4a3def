//! One accessory demand for both trucks (issue #26): the stock truck
//! carries all of it on its engine at every step; the hybrid carries the
//! electrified part on its bus at every step and the engine's own part only
//! while its genset runs, so that the two are compared like for like.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test fails"
)]

mod common;

use common::{Trucks, fmtv, shared_cycle};
use sim_core::drive::drive;
use sim_core::spec::{AccessorySpec, ControllerKind};

#[test]
fn both_trucks_carry_the_same_accessory_demand() {
    let t = Trucks::new(fmtv());
    let d = AccessorySpec::default();
    assert_eq!(
        t.spec.accessories, d,
        "the example file states the defaults"
    );
    let total_w = d.electric_w + d.engine_w;
    let c = shared_cycle("manhattan");
    let conv = drive(&t.vehicle, &t.conventional(), (), &c, true);
    for row in &conv.trace {
        assert!(
            (row.powers.accessory_power_w - total_w).abs() < 1e-9,
            "conventional at {} s: {} W",
            row.time_s,
            row.powers.accessory_power_w
        );
    }
    let duration_s = c.time_s()[c.time_s().len() - 1] - c.time_s()[0];
    assert!((conv.ledger.accessory_j - total_w * duration_s).abs() < 1e-6 * total_w * duration_s);

    let pt = t.series(ControllerKind::Ecms);
    let hybrid = drive(&t.vehicle, &pt, pt.initial_state(0.0), &c, true);
    let (mut running, mut resting) = (0, 0);
    for row in &hybrid.trace {
        let p = &row.powers;
        if p.engine_speed_radps > 0.0 {
            running += 1;
            // The engine's part whole, even where the genset trims its
            // output to what the storage can take: its pumps still turn.
            assert!(
                (p.accessory_power_w - total_w).abs() < 1e-9,
                "running at {} s: {} W",
                row.time_s,
                p.accessory_power_w
            );
        } else {
            resting += 1;
            assert!(
                (p.accessory_power_w - d.electric_w).abs() < 1e-9,
                "resting at {} s: {} W",
                row.time_s,
                p.accessory_power_w
            );
        }
    }
    assert!(
        running > 0 && resting > 0,
        "{running} running, {resting} resting"
    );
}

#[test]
fn a_powertrains_own_accessory_key_overrides_the_shared_demand() {
    let mut spec = fmtv();
    spec.conventional.accessory_power_w = Some(9000.0);
    spec.series.electric_accessory_power_w = Some(4000.0);
    let t = Trucks::new(spec);
    let c = shared_cycle("cbdtruck");
    let conv = drive(&t.vehicle, &t.conventional(), (), &c, true);
    assert!(
        conv.trace
            .iter()
            .all(|r| (r.powers.accessory_power_w - 9000.0).abs() < 1e-9)
    );
    let pt = t.series(ControllerKind::Ecms);
    let hybrid = drive(&t.vehicle, &pt, pt.initial_state(0.0), &c, true);
    // At rest the bus carries the override alone.
    assert!(
        hybrid
            .trace
            .iter()
            .filter(|r| r.powers.engine_speed_radps == 0.0)
            .all(|r| (r.powers.accessory_power_w - 4000.0).abs() < 1e-9)
    );
}
