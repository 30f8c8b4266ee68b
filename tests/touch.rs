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
