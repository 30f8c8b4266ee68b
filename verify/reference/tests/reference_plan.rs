//! A real plan replayed in rapier beside the verifier's Lemke rollout.
//!
//! Fixture `data/lift_only_plan.json`: written in this worktree by
//! `cargo run --release -- plan data/lift_only.json --sequence 0:2:R1R2 --out verify/reference/tests/data/lift_only_plan.json`
//! (the paper's hand and ellipse lifted 0.10 m toward the palm in 2 s, one
//! rolling segment R1R2; cost 96.57 N²m²s, friction margin 0.100: finger 1's
//! contact rides at |f_T| = 0.9 μ f_N the whole time). The file dates from
//! before the scenario's uncertainty block and `planner.refine_evaluations`
//! existed and is kept as it was: it also guards that such plans still load
//! with their digest.
//!
//! Bounds, from measurements at the default settings (256-gon, 4 substeps,
//! 120 Hz / ζ 5; figures printed by the tests):
//! - tracked execution (kp 20, kd 1): rapier's final object error 2.3e-4 m,
//!   0.10°; bound 1e-3 m, 0.25°.
//! - open loop: rapier's final error 2.2e-3 m, 0.34°. Not reproducible in
//!   the small: across neighbouring settings it spreads from 0.4 to 2.9 mm
//!   (200–512 vertices at 120 Hz), and with rapier's own defaults (30 Hz /
//!   ζ 10) and a 128-gon finger 1 reaches the friction cone at t ≈ 0.2 s, slips
//!   and the object is dropped. Asserted only: the rollout completes, both
//!   contacts stay closed, the final error is below 1 cm.

use wholearm_formats::plan::Plan;
use wholearm_reference::{ReferenceSettings, SweepAxes, Tracking, compare, rapier_rollout, sensitivity_sweep};
use wholearm_verify::verifier::VerifySettings;

fn plan() -> Plan {
    Plan::from_json(include_str!("data/lift_only_plan.json")).expect("the fixture plan is valid")
}

#[test]
fn tracked_execution_reaches_the_goal_in_rapier_and_contacts_agree() {
    let plan = plan();
    let report = compare(&plan, &VerifySettings::default(), &ReferenceSettings::default());
    eprintln!("{report}");
    let t = &report.tracked;
    assert!(t.rapier.completed && t.lemke.completed);
    assert!(
        t.rapier.final_position_error_m < 1e-3,
        "tracked rapier final error {} m",
        t.rapier.final_position_error_m
    );
    assert!(
        t.rapier.final_angle_error_deg.abs() < 0.25,
        "tracked rapier final angle error {}°",
        t.rapier.final_angle_error_deg
    );
    // The verifier's own tracked execution follows the plan to well under the verifier's tolerance.
    assert!(
        t.lemke.final_position_error_m < 1e-4,
        "{}",
        t.lemke.final_position_error_m
    );
    // Both fingers' second links stay closed in the plan, in Lemke and in rapier.
    for exec in [&report.open_loop, &report.tracked] {
        assert!(exec.stays_closed_agree, "contacts staying closed disagree:\n{exec}");
        let closed: Vec<&str> = exec
            .contacts
            .iter()
            .filter(|c| c.lemke_stays_closed)
            .map(|c| c.body.as_str())
            .collect();
        assert_eq!(closed, ["finger 1 link 2", "finger 2 link 2"], "{exec}");
        assert!(exec.rapier.contacts_lost.is_empty() && exec.rapier.contacts_gained.is_empty());
    }
    // The open-loop figure: reported; asserted only as far as it is reproducible.
    let o = &report.open_loop;
    assert!(o.rapier.completed);
    assert!(
        o.rapier.final_position_error_m < 1e-2,
        "open-loop rapier final error {} m",
        o.rapier.final_position_error_m
    );
    // The report serialises (the CLI writes it as JSON).
    let json = serde_json::to_value(&report).expect("serialisable");
    assert!(json["tracked"]["rapier"]["final_position_error_m"].is_f64());
    // The series is subsampled at the plan's samples, starting at t = 0.
    assert_eq!(t.series.len(), plan.states.len());
    assert_eq!(t.series[0].rapier_vs_lemke_position_m, 0.0);
}

#[test]
fn small_sensitivity_sweep_stiffer_contacts_penetrate_less() {
    let plan = plan();
    let axes = SweepAxes {
        polygon_vertices: vec![128, 512],
        substeps: vec![2, 8],
        contact_softness: vec![(30.0, 10.0), (60.0, 5.0), (240.0, 5.0)],
    };
    let base = ReferenceSettings::default();
    let report = sensitivity_sweep(&plan, &VerifySettings::default(), &base, &axes, Some(&base.tracking));
    eprintln!("{report}");
    assert_eq!(report.points.len(), 1 + 2 + 2 + 3);
    for p in &report.points {
        assert!(p.completed, "{p:?}");
        // Tracked execution stays within 1 cm of the Lemke rollout at every setting tried.
        assert!(p.max_position_deviation_m < 1e-2, "{p:?}");
    }
    let soft: Vec<f64> = report
        .points
        .iter()
        .filter(|p| p.varied == "softness")
        .map(|p| p.max_penetration_m)
        .collect();
    assert!(
        soft.windows(2).all(|w| w[1] < w[0]),
        "penetration {soft:?} must shrink with stiffer contacts"
    );
}

/// The rapier verdict on the fixture: the tracked replay reaches the goal
/// within the envelope, every contact's closed fraction is the plan's and the
/// mode verdict on rapier's modes passes.
#[test]
fn the_rapier_verdict_passes_the_fixture() {
    let report = compare(&plan(), &VerifySettings::default(), &ReferenceSettings::default());
    assert!(report.verdict.passed, "{report}");
    assert!(report.verdict.modes.mode_agreement >= 0.99);
    // Slip is counted in plan steps: at most one per step.
    let r = &report.tracked.rapier;
    assert_eq!(r.planned_rolling_steps, plan().tau.len());
    assert!(r.slip_steps_where_plan_rolls <= r.planned_rolling_steps);
    assert!(report.open_loop_sensitivity_m_per_permille > 0.0);
}

/// A torque limit at 80 % of joint 1.1's planned peak: rapier's applied
/// torques stay within it, tracked and open loop, and the saturation is
/// reported; the tracked replay then leaves the envelope or keeps it, as
/// the verdict says.
#[test]
fn the_rapier_replay_saturates_at_the_torque_limit() {
    let mut p = plan();
    let peak = p.tau.iter().map(|r| r[0].abs()).fold(0.0, f64::max);
    let max = 0.8 * peak;
    p.scenario.fingers[0].links[0].max_torque_n_m = Some(max);
    p.scenario_digest = wholearm_formats::plan::scenario_digest(&p.scenario);
    p.validate().unwrap();
    for tracking in [None, Some(Tracking::default())] {
        let traj = rapier_rollout(&p, &ReferenceSettings::default(), tracking.as_ref());
        assert!(
            traj.steps.iter().skip(1).all(|s| s.tau[0].abs() <= max),
            "applied torque beyond the limit"
        );
        assert_eq!(traj.saturation.len(), 1);
        let s = &traj.saturation[0];
        assert_eq!(s.joint, "joint 1.1");
        assert!(s.peak_ratio > 1.0 && s.saturated_fraction > 0.0, "{s:?}");
        if tracking.is_none() {
            assert!(
                (s.peak_ratio - 1.25).abs() < 1e-9,
                "open loop commands the plan's torques: {}",
                s.peak_ratio
            );
        }
    }
    let free = rapier_rollout(&plan(), &ReferenceSettings::default(), None);
    assert!(free.saturation.is_empty());
    assert!(serde_json::to_value(&free).unwrap().get("saturation").is_none());
}

#[test]
fn an_open_loop_execution_in_the_plans_own_world_is_the_open_loop_replay() {
    // `closed_loop::rapier_execute` (the Monte Carlo's and the closed loop's
    // rapier execution) without a controller in the plan's own world applies
    // the plan's torques as `rapier_rollout` does: the same states, step by
    // step, and the same realised modes, now recorded for the mode verdict.
    use wholearm_reference::closed_loop::{rapier_execute, rapier_judging};
    use wholearm_verify::monte_carlo::judge_world;
    use wholearm_verify::world_sampling::nominal_world;
    let plan = plan();
    let settings = ReferenceSettings::default();
    let world = nominal_world(&plan);
    let executed = rapier_execute(&plan, &world, None, &settings);
    let replayed = rapier_rollout(&plan, &settings, None);
    assert_eq!(executed.states.len(), replayed.steps.len());
    for (a, b) in executed.states.iter().zip(&replayed.steps) {
        assert_eq!(a.object, b.object);
        assert_eq!(a.joint_angles_rad, b.joint_angles_rad);
    }
    let modes = wholearm_reference::rapier_modes(&replayed, &plan.links_per_finger());
    assert!(!modes.is_empty());
    assert_eq!(executed.raw_modes, modes);
    // Judged at the plan step's resolution, the execution's mode verdict is
    // the verdict of rapier's modes over the whole task.
    let settings = rapier_judging(&VerifySettings::default());
    assert_eq!(settings.substeps, 1);
    let outcome = judge_world(&plan, &world, &executed, &settings);
    let verdict = outcome.report.modes.expect("rapier's modes are judged");
    let expected = wholearm_verify::mode_verdict::mode_verdict(&plan, &modes, plan.dt_s, &settings.modes);
    assert_eq!(verdict, expected);
    assert_eq!(modes.last().unwrap().t1_s, plan.tau.len() as f64 * plan.dt_s);
}
