//! Whole-arm touches are closed exactly (issue 14): where a segment adds a
//! link contact, the link meets the object within 1 nm at the switching
//! time (the subgoal pose moved along the nominal path by a fraction of a
//! step, `segments[].pose_shift_s`), in the search's plans and in a
//! sequence the user gives; the verifier then realises the planned modes.

use wholearm_formats::scenario::Scenario;
use wholearm_planner::geometry::link_object_distance;
use wholearm_planner::model::Model;
use wholearm_planner::pipeline::{PlanRequest, Planned, plan_scenario};
use wholearm_verify::{VerifySettings, verify_plan};

/// The gap of every link that a segment adds, at its start (the planned
/// step at that time, from the run), with the link's name and the time.
fn touch_gaps(planned: &Planned) -> Vec<(String, f64, f64)> {
    let plan = &planned.plan;
    let model = Model::new(&plan.scenario);
    let mut out = Vec::new();
    for pair in planned.run.segments.windows(2) {
        let before = pair[0].mode.links();
        let step = &planned.run.steps[pair[1].k0];
        for l in pair[1].mode.links().into_iter().filter(|l| !before.contains(l)) {
            let gap = link_object_distance(&model, l, step.state.q, &step.state.theta);
            out.push((format!("{}.{}", l.finger + 1, l.link + 1), step.t, gap));
        }
    }
    out
}

fn assert_touches_closed(what: &str, planned: &Planned) {
    let gaps = touch_gaps(planned);
    assert!(!gaps.is_empty(), "{what}: no whole-arm touch to check");
    for (link, t, gap) in gaps {
        assert!(
            gap > 0.0 && gap <= 1e-9,
            "{what}: link {link} at {t} s is {gap:e} m from the object"
        );
    }
}

#[test]
fn the_paper_plan_closes_its_touch_and_realises_its_modes() {
    let planned = plan_scenario(&Scenario::paper(), PlanRequest::Search, |_| {}).expect("plans");
    assert_touches_closed("paper plan", &planned);
    let p = planned.plan;
    assert!(
        p.segments.iter().any(|s| s.pose_shift_s != [0.0; 2]),
        "no pose shift written"
    );
    let r = verify_plan(&p, &VerifySettings::default());
    assert!(r.passed, "{:?}", r.failures);
    let m = r.modes.expect("the plan has segments: a mode verdict");
    assert!(m.mode_agreement >= 0.99, "mode agreement {}", m.mode_agreement);
    assert!(
        m.unplanned_contacts
            .iter()
            .chain(&m.lost_contacts)
            .all(|c| !c.beyond_window)
    );
}

#[test]
fn a_given_sequence_has_its_touch_closed_too() {
    // The paper plan's sequence, given by hand: from grasp 5, link 1.1
    // touches within the touch tolerance at 1.003 s.
    let request = PlanRequest::Sequence {
        spec: "0:1.003:R1R2,1.003:2:S1.1S1R2",
        grasp: 5,
        grasp_psi: None,
    };
    let planned = plan_scenario(&Scenario::paper(), request, |_| {}).expect("the sequence runs");
    assert_touches_closed("given sequence", &planned);
    let r = verify_plan(&planned.plan, &VerifySettings::default());
    assert!(r.passed, "{:?}", r.failures);
}

/// A contact planned with no normal force carries nothing, and the rollout
/// may open it (issue 14): on the paper task with the goal at x −0.05 m,
/// z 0.20 m, −8°, the QP (32) with the paper's `f_N ≥ 0` puts link 1.1 at
/// 0 N after its touch, and the verifier loses that contact for most of the
/// rest of the task. With the default `planner.min_normal_force_n` every
/// planned link contact presses with at least that force, and the plan
/// realises its modes.
#[test]
fn planned_contacts_press_and_stay_closed() {
    let mut scenario = Scenario::paper();
    scenario.task.goal.x_m = -0.05;
    scenario.task.goal.z_m = 0.20;
    scenario.task.goal.angle_deg = -8.0;
    let floor = scenario.planner.min_normal_force_n;
    assert!(floor > 0.0, "the default floor is {floor}");

    let pressed = plan_scenario(&scenario, PlanRequest::Search, |_| {}).expect("plans");
    let link_forces: Vec<f64> = pressed
        .plan
        .states
        .iter()
        .flat_map(|s| s.contacts.iter().filter(|c| c.body.is_none()).map(|c| c.f_n))
        .collect();
    assert!(!link_forces.is_empty());
    let least = link_forces.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(least >= floor * (1.0 - 1e-9), "a planned link contact at {least} N");
    assert!(
        pressed
            .plan
            .segments
            .iter()
            .any(|s| s.mode.to_string().contains("S1.1")),
        "no whole-arm contact of link 1.1 to check: {:?}",
        pressed.plan.segments
    );
    let r = verify_plan(&pressed.plan, &VerifySettings::default());
    assert!(r.passed, "with the floor: {:?}", r.failures);

    scenario.planner.min_normal_force_n = 0.0;
    let unpressed = plan_scenario(&scenario, PlanRequest::Search, |_| {}).expect("plans");
    let r = verify_plan(&unpressed.plan, &VerifySettings::default());
    assert!(!r.passed, "without the floor the plan was expected to lose link 1.1");
    let m = r.modes.expect("a mode verdict");
    let lost: Vec<_> = m.lost_contacts.iter().filter(|c| c.beyond_window).collect();
    assert!(
        lost.iter().any(|c| c.body == "link 1.1" && c.duration_s > 0.1),
        "lost contacts: {:?}",
        m.lost_contacts
    );
}

/// A grasp that holds the object well at rest may still fail on the way:
/// the paper task (exact model) at μ = 0.6 fails from every member of its
/// 24-member initial-grasp family, whose best-ranked members (by static
/// friction margin) all fail along the path, and plans from the family
/// widened to 48 (`pipeline::WIDEN_FAMILY`). The plan records the wider
/// family in its scenario and search report, its grasp rank reproduces
/// there, and it verifies.
#[test]
fn a_wider_grasp_family_is_searched_when_the_first_finds_nothing() {
    let mut scenario = Scenario::paper();
    scenario.uncertainty = None;
    scenario.friction = 0.6;
    // The scenario's own path only (generated paths fail here too, slowly).
    scenario.planner.generated_paths = 0;
    let family = scenario.planner.grasp_candidates;
    let planned = plan_scenario(&scenario, PlanRequest::Search, |_| {}).expect("plans from the wider family");
    let plan = &planned.plan;
    let report = plan.search.as_ref().expect("a searched plan");
    assert_eq!(report.widened_family, Some(2 * family));
    assert_eq!(plan.scenario.planner.grasp_candidates, 2 * family);
    assert!(
        planned.grasp_rank < 2 * family,
        "grasp rank {} of the wider family",
        planned.grasp_rank
    );
    let r = verify_plan(plan, &VerifySettings::default());
    assert!(r.passed, "{:?}", r.failures);
    // What `plan` prints to reproduce it, in the plan's own scenario.
    let sequence = wholearm_planner::pipeline::sequence_arg(plan);
    let psi = wholearm_planner::pipeline::grasp_psi_arg(&planned.grasp).filter(|_| planned.moved);
    let again = plan_scenario(
        &plan.scenario,
        PlanRequest::Sequence {
            spec: &sequence,
            grasp: planned.grasp_rank,
            grasp_psi: psi.as_deref(),
        },
        |_| {},
    )
    .expect("the rank reproduces in the plan's scenario");
    let (a, b) = (again.plan.cost.value, plan.cost.value);
    assert!((a - b).abs() <= 1e-9 * b, "reproduced cost {a} against {b}");
}
