//! Refinement after the search (issue 15) on the paper scenario: it never
//! raises the cost, it keeps the touch rule, its plan is the one written
//! and verifies, and turning it off gives the search's choice.

use wholearm_formats::scenario::Scenario;
use wholearm_planner::contact_mode::Mode;
use wholearm_planner::initial_grasp::{initial_grasps, placed_grasp};
use wholearm_planner::model::Model;
use wholearm_planner::pipeline::{PlanRequest, plan_scenario};
use wholearm_planner::planner::{Chosen, chosen_plan, plan};
use wholearm_planner::refine::{
    Bracket, GRASP_BUDGET_DIVISOR, Rejection, TIMING_BUDGET_DIVISOR, evaluate, evaluate_with, refine, refine_grasp,
};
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
    // The merge, grasp and switching-time moves share `refine_evaluations`;
    // the structure moves (a few here) and the continuous grasp and
    // time-law moves bring their own budgets.
    let n = scenario.planner.refine_evaluations;
    let budgets = n + n / GRASP_BUDGET_DIVISOR + n / TIMING_BUDGET_DIVISOR;
    assert!(
        r.evaluations <= budgets,
        "{} evaluations, budgets {budgets}",
        r.evaluations
    );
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
            moved: None,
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

#[test]
fn placing_a_ranked_grasp_again_gives_it_back() {
    // The ranked family is built with place_finger; placing each member from
    // its own placements reproduces it bit for bit (theta, forces, margin).
    for scenario in [Scenario::paper(), three_links()] {
        let model = Model::new(&scenario);
        let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
        for g in &grasps {
            assert_eq!(g.placements.len(), g.links.len());
            assert_eq!(placed_grasp(&model, &scenario, g, &g.placements).as_ref(), Some(g));
        }
    }
}

fn three_links() -> Scenario {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/three_links.json")).unwrap();
    Scenario::from_json(&text).unwrap()
}

#[test]
fn a_moved_grasp_keeps_every_check_of_the_family() {
    // Moving a contact along the boundary keeps it on the object (zero gap)
    // with the other links clear and the static margin required; a move
    // off the reachable set is refused, not clamped.
    let scenario = Scenario::paper();
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, 24).unwrap();
    let g = &grasps[5];
    let mut p = g.placements.clone();
    p[0].psi += 0.5f64.to_radians();
    let moved = placed_grasp(&model, &scenario, g, &p).expect("a half-degree move stays a grasp");
    assert_ne!(moved.theta, g.theta);
    assert!(moved.friction_margin >= 1.0 - scenario.planner.rolling_friction_margin);
    let q = scenario.task.start.to_q();
    for (&l, &s) in moved.links.iter().zip(&moved.contact_s) {
        assert!(wholearm_planner::geometry::link_object_distance(&model, l, q, &moved.theta).abs() < 1e-9);
        assert!(s > 0.0);
    }
    // Half a turn away the link would have to reach through the object.
    p[0].psi += std::f64::consts::PI;
    assert_eq!(placed_grasp(&model, &scenario, g, &p), None);
}

#[test]
fn the_grasp_move_never_raises_the_cost_and_reruns_exactly() {
    let scenario = Scenario::paper();
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, 24).unwrap();
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let start = evaluate(&model, &scenario, &nominal, &grasps[5], &two_segments(&model, 1200)).unwrap();
    let r = refine_grasp(&model, &scenario, &grasps[5], &start.segments, start.cost, 12, None);
    assert!(r.evaluations <= 12);
    assert!(r.cost <= start.cost, "{} > {}", r.cost, start.cost);
    let moved = r.grasp.expect("the paper's grasp 5 moves to a cheaper start");
    assert!(r.cost < start.cost);
    // The touch is re-found from the moved grasp, and both brackets agree.
    for bracket in [Bracket::Bisect, Bracket::Gallop] {
        let e = evaluate_with(
            &model,
            &scenario,
            &nominal,
            &moved,
            &two_segments(&model, 1200),
            bracket,
        )
        .unwrap();
        assert_eq!(e.segments, r.segments);
        assert_eq!(e.cost, r.cost);
    }
}

#[test]
fn issue_15_targets_of_the_exact_paper_task() {
    // The exact model (no uncertainty block): default settings at most the
    // grid's best 80.24, friction margin 1.0 at most 75.5; both plans reach
    // the goal with every check but the mode verdict (issue 14: the palm
    // touch before the planned arrival) passing.
    let mut scenario = Scenario::paper();
    scenario.uncertainty = None;
    for (margin, target) in [(0.9, 80.24), (1.0, 75.5)] {
        scenario.planner.rolling_friction_margin = margin;
        let planned = plan_scenario(&scenario, PlanRequest::Search, |_| {}).unwrap();
        let cost = planned.plan.cost.value;
        assert!(cost <= target, "margin {margin}: cost {cost} > {target}");
        let r = planned.plan.search.as_ref().unwrap().refinement.clone().unwrap();
        assert_eq!(r.cost_after, cost);
        let v = verify_plan(&planned.plan, &VerifySettings::default());
        assert!(
            v.reached && v.failures.iter().all(|f| f.is_mode()),
            "margin {margin}: {:?}",
            v.failures
        );
    }
}

#[test]
fn the_library_plan_is_the_cli_plan_with_the_moved_grasp() {
    // `planner::plan` + `chosen_plan` (library callers) and `plan_scenario`
    // (`wholearm plan`) share one path, the continuous grasp move included:
    // the same plan file, byte for byte, from the moved grasp.
    let mut scenario = Scenario::paper();
    scenario.uncertainty = None;
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
    let (report, chosen) = plan(&model, &scenario, &grasps, |_| {});
    let chosen = chosen.expect("the exact paper task plans");
    let moved = chosen
        .moved
        .clone()
        .expect("the exact paper task's grasp is moved (issue 15)");
    assert_ne!(moved.theta, grasps[chosen.grasp].theta);
    let library = chosen_plan(&model, &scenario, &grasps, &report, &chosen).unwrap();
    let cli = plan_scenario(&scenario, PlanRequest::Search, |_| {}).unwrap();
    assert!(cli.moved);
    assert_eq!(cli.grasp, moved);
    assert_eq!(
        serde_json::to_string(&library).unwrap(),
        serde_json::to_string(&cli.plan).unwrap(),
        "the library's plan differs from the CLI's"
    );
    let joints = &library.initial_grasp.as_ref().unwrap().joint_angles_deg;
    let from_moved: Vec<f64> = moved.theta.iter().map(|t| t.to_degrees()).collect();
    assert_eq!(joints, &from_moved);
    assert_eq!(library.cost.value, report.refinement.as_ref().unwrap().cost_after);
}
