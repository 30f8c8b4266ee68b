//! The planner's paper plan (seed 1) replayed in the rapier2d reference:
//! tracked execution reaches the goal in both simulators, and the two agree
//! on which contacts stay closed; the open-loop figures are reported and
//! asserted only as far as they are reproducible (completion, contacts).

use wholearm_formats::scenario::Scenario;
use wholearm_planner::initial_grasp::initial_grasps;
use wholearm_planner::model::Model;
use wholearm_planner::planner::{chosen_plan, plan};
use wholearm_reference::{ReferenceSettings, compare};
use wholearm_verify::VerifySettings;

#[test]
fn paper_plan_tracked_in_rapier_reaches_the_goal_and_contacts_agree() {
    let scenario = Scenario::paper();
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
    let (report, chosen) = plan(&model, &scenario, &grasps, |_| {});
    let chosen = chosen.expect("the paper task is planned");
    let p = chosen_plan(&model, &scenario, &grasps, &report, &chosen).expect("the chosen sequence reruns");
    let c = compare(&p, &VerifySettings::default(), &ReferenceSettings::default());
    eprintln!("{c}");
    // Tracked: within the verifier's own goal tolerance in rapier (measured 0.44 mm, 0.13°).
    let t = &c.tracked;
    assert!(t.rapier.completed && t.lemke.completed);
    assert!(
        t.rapier.final_position_error_m < 2e-3,
        "rapier tracked: {} m",
        t.rapier.final_position_error_m
    );
    assert!(
        t.rapier.final_angle_error_deg.abs() < 0.5,
        "rapier tracked: {}°",
        t.rapier.final_angle_error_deg
    );
    assert!(t.lemke.final_position_error_m < 2e-3 && t.lemke.final_angle_error_deg.abs() < 0.5);
    assert!(
        t.stays_closed_agree,
        "tracked: the simulators disagree on contacts: {:?}",
        t.contacts
    );
    // Open loop (measured 8.5 mm in rapier): both complete and keep both fingers on the object.
    let o = &c.open_loop;
    assert!(o.rapier.completed && o.lemke.completed);
    assert!(
        o.stays_closed_agree,
        "open loop: the simulators disagree on contacts: {:?}",
        o.contacts
    );
    for body in o.contacts.iter().filter(|b| b.planned_stays_closed) {
        assert!(
            body.rapier_stays_closed && body.lemke_stays_closed,
            "{} lost in open loop",
            body.body
        );
    }
}
