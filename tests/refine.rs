//! Refinement after the search (issue 15) on the paper scenario: it never
//! raises the cost, it keeps the touch rule, its plan is the one written
//! and verifies, and turning it off gives the search's choice.

use wholearm_formats::scenario::Scenario;
use wholearm_planner::contact_mode::Mode;
use wholearm_planner::initial_grasp::initial_grasps;
use wholearm_planner::model::Model;
use wholearm_planner::planner::{Chosen, chosen_plan, plan};
use wholearm_planner::refine::{Rejection, evaluate, refine};
use wholearm_planner::sequence::SegmentSpec;
use wholearm_planner::trajectory::NominalTrajectory;
use wholearm_verify::{VerifySettings, verify_plan};

#[test]
fn the_refined_paper_plan_is_no_dearer_and_verifies() {
    let scenario = Scenario::paper();
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
    let (report, chosen) = plan(&model, &scenario, &grasps, |_| {});
    let chosen = chosen.expect("the paper scenario plans");
    let r = report.refinement.clone().expect("refinement is on by default");
    let searched = report.sequences[report.chosen.unwrap()].cost;
    assert_eq!(r.cost_before, searched);
    assert!(r.cost_after <= r.cost_before, "{} > {}", r.cost_after, r.cost_before);
    assert!(r.evaluations <= scenario.planner.refine_evaluations);
    let p = chosen_plan(&model, &scenario, &grasps, &report, &chosen).unwrap();
    // The written plan is the refined one, with the refined cost, and it
    // states why it starts from its grasp (not only how grasps are ranked).
    assert_eq!(p.cost.value, r.cost_after);
    let criterion = &p.initial_grasp.as_ref().unwrap().criterion;
    assert!(
        criterion.starts_with(&format!("rank {} (0-based)", chosen.grasp)),
        "{criterion}"
    );
    assert!(
        criterion.contains("refinement found it cheaper")
            == (r.grasp != report.sequences[report.chosen.unwrap()].grasp),
        "{criterion}"
    );
    assert_eq!(p.segments.iter().map(|s| s.mode.clone()).collect::<Vec<_>>(), r.modes);
    let v = verify_plan(&p, &VerifySettings::default());
    assert!(v.passed, "the refined plan fails verification: {:?}", v.failures);
}

#[test]
fn refinement_off_writes_the_search_choice() {
    let mut scenario = Scenario::paper();
    scenario.planner.refine_evaluations = 0;
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
    let (report, chosen) = plan(&model, &scenario, &grasps, |_| {});
    assert!(report.refinement.is_none());
    let p = chosen_plan(&model, &scenario, &grasps, &report, &chosen.unwrap()).unwrap();
    assert_eq!(p.cost.value, report.sequences[report.chosen.unwrap()].cost);
}

fn two_segments(model: &Model, k: usize) -> Vec<SegmentSpec> {
    let a = Mode::parse("R1R2", model).unwrap();
    let b = Mode::parse("S1.1S1R2", model).unwrap();
    vec![SegmentSpec::new(0, k, a), SegmentSpec::new(k, 2000, b)]
}

#[test]
fn a_whole_arm_contact_is_added_only_at_its_touch() {
    // Grasp 5, R1R2 then S1.1S1R2: link 1.1 touches near 1 s. Any proposed
    // switching time past the touch is brought back to it; a segment that
    // ends before the touch leaves a gap the next mode may not close.
    let scenario = Scenario::paper();
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, 24).unwrap();
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let late = evaluate(&model, &scenario, &nominal, &grasps[5], &two_segments(&model, 1600)).unwrap();
    let touch = late.segments[0].k1;
    assert!(touch < 1600);
    let again = evaluate(&model, &scenario, &nominal, &grasps[5], &two_segments(&model, touch)).unwrap();
    assert_eq!(again, late);
    match evaluate(&model, &scenario, &nominal, &grasps[5], &two_segments(&model, 600)) {
        Err(Rejection::TouchGap { segment: 1, gap_m, .. }) => assert!(gap_m > scenario.planner.touch_tolerance_m),
        Ok(e) => assert_eq!(e.segments[0].k1, touch, "a touch is re-found, not skipped"),
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn refinement_from_any_start_never_raises_the_cost() {
    let scenario = Scenario::paper();
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, 24).unwrap();
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    for (g, k) in [(3, 1664), (5, 1200), (10, 1050)] {
        let Ok(start) = evaluate(&model, &scenario, &nominal, &grasps[g], &two_segments(&model, k)) else {
            continue;
        };
        let c = Chosen {
            grasp: g,
            segments: start.segments.clone(),
            via_poses: Vec::new(),
        };
        let r = refine(
            &model,
            &scenario,
            &grasps,
            &[(c.clone(), start.cost)],
            &c,
            start.cost,
            None,
        );
        assert!(
            r.cost_after <= start.cost,
            "grasp {g}: {} > {}",
            r.cost_after,
            start.cost
        );
        // The refined sequence reruns to exactly its reported cost.
        let e = evaluate(&model, &scenario, &nominal, &grasps[r.chosen.grasp], &r.chosen.segments).unwrap();
        assert_eq!(e.cost, r.cost_after);
    }
}
