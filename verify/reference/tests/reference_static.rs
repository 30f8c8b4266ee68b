//! The rapier reference on a hand-derived case: a disk held at rest by the
//! second links of both fingers with the static torques of
//! `common::disk_hold` (derived by hand there), for 1 s.
//!
//! Tolerances, from measurements at the default settings (the disk as
//! rapier's ball, 4 substeps, 120 Hz / ζ 5; the tests print the figures): the
//! verifier's rollout holds the disk to round-off (1e-17 m: it integrates the
//! exact static equilibrium), bound 1e-6 m. rapier's soft contacts settle
//! 2.4e-5 m into the links and the open-loop hand, force-controlled, drifts to
//! a new equilibrium: 2.1e-5 m (largest over the second) and 0.004° after 1 s,
//! bound 2e-4 m and 0.05° (with the disk as a 256-gon: 2.3e-4 m and 0.11°;
//! with rapier's own 30 Hz / ζ 10 contacts and a 128-gon: 1.5e-3 m).
//! With PD tracking rapier drifts 1.6e-5 m, bound 1e-4 m.

#[path = "../../tests/common/mod.rs"]
mod common;

use common::{constant_plan, disk_hold};
use wholearm_formats::plan::Plan;
use wholearm_reference::{ReferenceSettings, Tracking, lemke_rollout, rapier_rollout};
use wholearm_verify::verifier::{VerifySettings, rollout};

fn hold_plan() -> Plan {
    let (mut sc, state, tau, _) = disk_hold();
    sc.task.duration_s = 1.0;
    constant_plan(&sc, &state, &tau)
}

fn drift(plan: &Plan, object: [f64; 3]) -> (f64, f64) {
    let q0 = plan.initial_state.object;
    let dp = ((object[0] - q0[0]).powi(2) + (object[1] - q0[1]).powi(2)).sqrt();
    (dp, (object[2] - q0[2]).to_degrees())
}

#[test]
fn static_hold_keeps_the_disk_in_both_simulators() {
    let plan = hold_plan();
    let lemke = rollout(
        &plan.scenario,
        &plan.initial_state,
        &plan.tau,
        plan.dt_s,
        &VerifySettings::default(),
    );
    assert_eq!(lemke.states.len(), plan.tau.len() + 1);
    let (lp, la) = drift(&plan, lemke.states.last().unwrap().object);
    let rapier = rapier_rollout(&plan, &ReferenceSettings::default(), None);
    assert_eq!(rapier.steps.len(), plan.tau.len() + 1);
    let mut rmax = 0.0f64;
    for s in &rapier.steps {
        rmax = rmax.max(drift(&plan, s.object).0);
    }
    let last = rapier.steps.last().unwrap();
    let (rp, ra) = drift(&plan, last.object);
    eprintln!(
        "static hold 1 s: lemke drift {lp:.3e} m {la:+.2e}°; rapier drift {rp:.3e} m (max {rmax:.3e}) {ra:+.2e}°, \
         contacts {:?}, max penetration {:.2e} m",
        last.contacts
            .iter()
            .map(|c| (c.finger, c.link, c.f_n, c.friction_ratio, c.v_t))
            .collect::<Vec<_>>(),
        rapier.max_penetration_m
    );
    assert!(lp < 1e-6, "lemke drift {lp} m");
    assert!(la.abs() < 1e-4, "lemke angle drift {la}°");
    assert!(rmax < 2e-4, "rapier drift {rmax} m");
    assert!(ra.abs() < 0.05, "rapier angle drift {ra}°");
    // Both fingers carry the disk at the end, with forces near the hand-derived f_N.
    let (_, _, _, f_n) = disk_hold();
    assert_eq!(last.contacts.len(), 2, "two contacts: {:?}", last.contacts);
    for c in &last.contacts {
        assert!((c.f_n - f_n).abs() < 0.05 * f_n, "f_N {} vs {f_n}", c.f_n);
    }
}

#[test]
fn tracked_static_hold_keeps_the_disk() {
    let plan = hold_plan();
    let gains = Tracking::default();
    let lemke = lemke_rollout(&plan, &VerifySettings::default(), Some(&gains));
    let (lp, _) = drift(&plan, lemke.states.last().unwrap().object);
    let rapier = rapier_rollout(&plan, &ReferenceSettings::default(), Some(&gains));
    let (rp, ra) = drift(&plan, rapier.steps.last().unwrap().object);
    eprintln!("tracked static hold 1 s: lemke drift {lp:.3e} m; rapier drift {rp:.3e} m {ra:+.2e}°");
    assert!(lp < 1e-6, "lemke drift {lp} m");
    assert!(rp < 1e-4, "rapier drift {rp} m");
}

#[test]
fn untracked_lemke_rollout_is_the_verifier_rollout() {
    let mut plan = hold_plan();
    // A non-trivial input: the static torques plus a ramp, so the disk moves.
    for (k, row) in plan.tau.iter_mut().enumerate().take(300) {
        row[1] += 0.5 * k as f64 / 300.0;
    }
    plan.tau.truncate(300);
    plan.scenario.task.duration_s = 0.3;
    let v = VerifySettings::default();
    let a = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, &v);
    let b = lemke_rollout(&plan, &v, None);
    assert_eq!(a.states, b.states);
    assert_eq!(a.modes, b.modes);
    assert!(
        (a.states.last().unwrap().object[0] - plan.initial_state.object[0]).abs() > 1e-4,
        "the input moves the disk"
    );
}
