//! The mode verdict and the actuator saturation on a real plan, through the
//! library: the lift_only fixture (one rolling segment R1R2, both second
//! links closed all the way) passes; edited to claim a contact that never
//! closes, or to leave out one that is closed, it fails naming the contact.
//! Torque limits below the plan's peak saturate, are reported, and the plan
//! misses; limits above it change nothing but the saturation record. A
//! Monte Carlo world failed only by the drop says so.

mod common;

use wholearm_formats::mode::ModeLabel;
use wholearm_formats::plan::{Plan, scenario_digest};
use wholearm_verify::verifier::{VerifyFailure, VerifySettings, verify_plan};

fn plan() -> Plan {
    Plan::from_json(include_str!("../reference/tests/data/lift_only_plan.json")).expect("the fixture plan is valid")
}

/// The plan with its single segment's mode replaced by `label`.
fn relabelled(label: &str) -> Plan {
    let mut p = plan();
    assert_eq!(p.segments.len(), 1);
    p.segments[0].mode = label.parse::<ModeLabel>().unwrap();
    p.validate().expect("the edited plan is still valid");
    p
}

fn mode_failures(failures: &[VerifyFailure]) -> Vec<&VerifyFailure> {
    failures.iter().filter(|f| f.is_mode()).collect()
}

#[test]
fn the_true_modes_agree_and_nothing_is_unplanned_or_lost() {
    let r = verify_plan(&plan(), &VerifySettings::default());
    let m = r.modes.as_ref().expect("the rollout records modes");
    assert!(m.mode_agreement >= 0.99, "{}", m.mode_agreement);
    assert!(
        m.unplanned_contacts
            .iter()
            .chain(&m.lost_contacts)
            .all(|i| !i.beyond_window),
        "{m:?}"
    );
    assert!(r.passed, "{:?}", r.failures);
}

#[test]
fn a_claimed_contact_that_does_not_happen_fails_naming_it() {
    let r = verify_plan(&relabelled("R1.1R1R2"), &VerifySettings::default());
    assert!(!r.passed);
    let lost: Vec<_> = mode_failures(&r.failures)
        .into_iter()
        .filter_map(|f| match f {
            VerifyFailure::LostContact { interval, .. } => Some(interval),
            _ => None,
        })
        .collect();
    assert_eq!(lost.len(), 1, "{:?}", r.failures);
    assert_eq!(lost[0].body, "link 1.1");
    assert!(
        lost[0].t0_s == 0.0 && (lost[0].t1_s - 2.0).abs() < 1e-9,
        "{:?}",
        lost[0]
    );
    let text = r.failures.iter().map(|f| f.to_string()).collect::<Vec<_>>().join("\n");
    assert!(
        text.contains("planned contact of link 1.1 lost at 0.000–2.000 s"),
        "{text}"
    );
    // The goal is still reached: only the mode verdict fails.
    assert!(r.reached);
}

#[test]
fn a_contact_left_out_of_the_plan_fails_as_unplanned_naming_it() {
    let r = verify_plan(&relabelled("R2"), &VerifySettings::default());
    assert!(!r.passed);
    let text = r.failures.iter().map(|f| f.to_string()).collect::<Vec<_>>().join("\n");
    assert!(
        text.contains("unplanned contact of link 1.2 at 0.000–2.000 s"),
        "{text}"
    );
    assert!(
        r.failures
            .iter()
            .any(|f| matches!(f, VerifyFailure::ModeDisagreement { mode_agreement, .. } if *mode_agreement == 0.0)),
        "{text}"
    );
}

#[test]
fn a_slide_label_where_the_plan_does_not_slip_is_stick_for_slide() {
    // The plan's own kinematics roll link 1.2 (|v_T| at round-off), so an `S`
    // label there, realised as `R`, is stick for slide at zero planned slip
    // speed: it agrees (the rule of the mode verdict, module docs).
    let r = verify_plan(&relabelled("S1R2"), &VerifySettings::default());
    let m = r.modes.as_ref().unwrap();
    assert!(m.unplanned_contacts.is_empty() && m.lost_contacts.is_empty());
    assert_eq!(m.mode_agreement, 1.0);
    // With the threshold at zero nothing is stick for slide: no agreement.
    let mut settings = VerifySettings::default();
    settings.modes.stick_for_slide_speed_m_s = 0.0;
    let r = verify_plan(&relabelled("S1R2"), &settings);
    assert_eq!(r.modes.as_ref().unwrap().mode_agreement, 0.0);
    assert!(!r.passed);
}

/// The plan with joint `j`'s limit at `max` N·m (the digest recomputed).
fn limited(j: (usize, usize), max: f64) -> Plan {
    let mut p = plan();
    p.scenario.fingers[j.0].links[j.1].max_torque_n_m = Some(max);
    p.scenario_digest = scenario_digest(&p.scenario);
    p.validate().expect("the limited plan is valid");
    p
}

fn peak(p: &Plan, joint: usize) -> f64 {
    p.tau.iter().map(|row| row[joint].abs()).fold(0.0, f64::max)
}

#[test]
fn torques_beyond_a_limit_saturate_are_reported_and_the_plan_misses() {
    let base = plan();
    let peak_11 = peak(&base, 0);
    let p = limited((0, 0), 0.8 * peak_11);
    let r = verify_plan(&p, &VerifySettings::default());
    assert_eq!(r.saturation.len(), 1);
    let s = &r.saturation[0];
    assert_eq!(s.joint, "joint 1.1");
    assert!(
        (s.peak_ratio - 1.25).abs() < 1e-9,
        "open loop: the commanded peak is the plan's: {}",
        s.peak_ratio
    );
    assert!(
        s.saturated_fraction > 0.0 && s.saturated_fraction < 1.0,
        "{}",
        s.saturated_fraction
    );
    assert!(!r.passed);
    assert!(
        r.failures.iter().any(|f| matches!(
            f,
            VerifyFailure::GoalNotReached { .. } | VerifyFailure::LeftPlannedTrajectory { .. }
        )),
        "{:?}",
        r.failures
    );
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["saturation"][0]["joint"], "joint 1.1");
}

#[test]
fn limits_above_the_peak_change_nothing_but_the_record() {
    let base = plan();
    let free = verify_plan(&base, &VerifySettings::default());
    let r = verify_plan(&limited((1, 1), 2.0 * peak(&base, 3)), &VerifySettings::default());
    assert_eq!(r.saturation.len(), 1);
    assert!((r.saturation[0].peak_ratio - 0.5).abs() < 1e-9);
    assert_eq!(r.saturation[0].saturated_fraction, 0.0);
    let mut json = serde_json::to_value(&r).unwrap();
    json.as_object_mut().unwrap().remove("saturation");
    assert_eq!(json, serde_json::to_value(&free).unwrap());
    assert!(
        serde_json::to_value(&free).unwrap().get("saturation").is_none(),
        "absent without limits"
    );
}

#[test]
fn a_dropped_worlds_example_failure_is_the_drop_not_its_modes() {
    // Success in a world does not require the mode verdict, so a world that
    // failed with only mode failures in its report failed by the drop: the
    // Monte Carlo's example names that, and otherwise the first failure that
    // decides (the checks come before the mode verdict).
    use wholearm_verify::monte_carlo::{WorldOutcome, summarise};
    use wholearm_verify::world_sampling::nominal_world;
    let (sc, state, tau, _) = common::disk_hold();
    let plan = common::constant_plan(&sc, &state, &tau);
    let world = nominal_world(&plan);
    let mut report = verify_plan(&plan, &VerifySettings::default());
    let mode = VerifyFailure::ModeDisagreement {
        mode_agreement: 0.5,
        min_agreement: 0.99,
    };
    report.failures = vec![mode.clone()];
    let dropped = WorldOutcome {
        success: false,
        dropped: true,
        report: report.clone(),
    };
    let s = summarise(std::slice::from_ref(&world), std::slice::from_ref(&dropped));
    assert_eq!(s.example_failures, vec![(0, "the object was dropped".to_string())]);
    // The summary of the executions' mode verdicts (here one, the held
    // disk's, which agrees throughout).
    let verdict = report.modes.clone().expect("the verifier records modes");
    let modes = s.modes.expect("a mode summary");
    assert_eq!(
        (modes.judged, modes.median_mode_agreement, modes.worst_mode_agreement),
        (1, verdict.mode_agreement, verdict.mode_agreement)
    );
    let beyond = verdict
        .unplanned_contacts
        .iter()
        .chain(&verdict.lost_contacts)
        .any(|i| i.beyond_window);
    assert_eq!(modes.beyond_window, usize::from(beyond));
    let goal = VerifyFailure::GoalNotReached {
        position_error_m: 0.01,
        position_tolerance_m: 0.002,
        angle_error_deg: 0.0,
        angle_tolerance_deg: 0.5,
    };
    report.failures = vec![mode, goal.clone()];
    let missed = WorldOutcome {
        success: false,
        dropped: false,
        report,
    };
    let s = summarise(std::slice::from_ref(&world), std::slice::from_ref(&missed));
    assert_eq!(s.example_failures, vec![(0, goal.to_string())]);
}
