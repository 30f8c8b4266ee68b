//! Every scenario in `data/` is planned and verified, and its outcome is the
//! expected one.

use std::path::Path;

use wholearm_formats::scenario::Scenario;
use wholearm_planner::contact_mode::{Mode, allowed_modes};
use wholearm_planner::initial_grasp::initial_grasps;
use wholearm_planner::inverse::Failure;
use wholearm_planner::model::Model;
use wholearm_planner::planner::{chosen_plan, plan, search_along};
use wholearm_planner::sequence::{SegmentSpec, run_one};
use wholearm_planner::trajectory::NominalTrajectory;
use wholearm_verify::{VerifySettings, verify_plan};

/// What the chosen plan must contain.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Feature {
    /// Nothing in particular.
    Any,
    /// A segment with a whole-arm contact: more contacts than the task
    /// starts with.
    WholeArm,
    /// A segment with a sliding contact.
    Sliding,
    /// Planned along a generated path (the straight one fails): the
    /// search report names a generated path and the plan's scenario
    /// carries its via-poses.
    GeneratedPath,
}

/// Every scenario is planned and its plan passes verification:
/// (file, feature of the chosen plan)
const LIBRARY: &[(&str, Feature)] = &[
    ("paper_2002.json", Feature::WholeArm),
    ("lift_only.json", Feature::Any),
    ("heavy_low_friction.json", Feature::WholeArm),
    ("disk.json", Feature::Any),
    ("spin_disk.json", Feature::Sliding),
    ("three_links.json", Feature::Any),
    ("three_fingers.json", Feature::Any),
    ("turn_back.json", Feature::Any),
    ("upright_turn.json", Feature::GeneratedPath),
    ("upright_turn_mu03.json", Feature::GeneratedPath),
];

/// The README's "Known failures": plans that fail the mode verdict alone.
/// None since the plans are solved at mid-step and verified at 32 substeps
/// (three_links, the last, passes from 32: at 16 the verifier's own error
/// made the object touch the palm 10.9 ms early).
const KNOWN_MODE_FAILURES: &[&str] = &[];

fn load(file: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(file);
    Scenario::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap_or_else(|e| panic!("{file}: {e}"))
}

#[test]
fn every_data_file_is_listed() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json"))
        .collect();
    names.sort();
    let mut listed: Vec<String> = LIBRARY.iter().map(|(n, _)| n.to_string()).collect();
    assert!(LIBRARY.len() >= 6);
    listed.sort();
    assert_eq!(names, listed, "data/ and the scenario table differ");
}

/// Issue 13: every data/ scenario declares its uncertainty explicitly.
#[test]
fn every_data_file_declares_an_uncertainty() {
    for &(file, _) in LIBRARY {
        assert!(load(file).uncertainty.is_some(), "{file}: no uncertainty block");
    }
}

#[test]
fn library_scenarios_plan_and_verify() {
    for &(file, feature) in LIBRARY {
        let scenario = load(file);
        assert!(!scenario.description.is_empty(), "{file}: no description");
        plans_and_verifies(file, feature, &scenario);
    }
}

/// Issue 15's targets are set on the exact model: each data file without
/// its `uncertainty` block plans and verifies too (the exact `spin_disk`
/// plan once failed the verifier: a whole-finger slide R1S2.1S2, unstable
/// open loop, where a slide of finger 2's tip avoids the touch).
#[test]
fn library_scenarios_plan_and_verify_for_the_exact_model() {
    for &(file, feature) in LIBRARY {
        let mut scenario = load(file);
        scenario.uncertainty = None;
        plans_and_verifies(&format!("{file} (exact model)"), feature, &scenario);
    }
}

fn plans_and_verifies(file: &str, feature: Feature, scenario: &Scenario) {
    let model = Model::new(scenario);
    let grasps =
        initial_grasps(&model, scenario, scenario.planner.grasp_candidates).unwrap_or_else(|e| panic!("{file}: {e}"));
    let started = std::time::Instant::now();
    let (report, chosen) = plan(&model, scenario, &grasps, |_| {});
    let chosen = chosen.unwrap_or_else(|| panic!("{file}: no plan; failures {:?}", report.failures));
    let p = chosen_plan(&model, scenario, &grasps, &report, &chosen).expect("the chosen sequence reruns");
    let r = verify_plan(&p, &VerifySettings::default());
    eprintln!(
        "{file}: {} in {:.2} s, cost {:.2}; verify {}: final error {:.2e} m, {:.2e} deg",
        p.segments
            .iter()
            .map(|s| s.mode.to_string())
            .collect::<Vec<_>>()
            .join(" -> "),
        started.elapsed().as_secs_f64(),
        p.cost.value,
        if r.passed { "passed" } else { "FAILED" },
        r.final_position_error_m,
        r.final_angle_error_deg
    );
    // The README's "Known failures" (issue 14): these plans fail the mode
    // verdict and nothing else; every other plan passes in full. A known
    // failure that starts to pass must leave this list (and the README).
    if KNOWN_MODE_FAILURES.contains(&file) {
        assert!(
            !r.passed && r.failures.iter().all(|f| f.is_mode()),
            "{file}: verification {:?}",
            r.failures
        );
    } else {
        assert!(r.passed, "{file}: verification {:?}", r.failures);
    }
    segments_keep_segment_min(file, scenario, &p, &report);
    let modes: Vec<Mode> = p
        .segments
        .iter()
        .map(|s| Mode::from_label(&s.mode, &model).unwrap())
        .collect();
    match feature {
        Feature::Any => {}
        Feature::WholeArm => assert!(
            modes
                .iter()
                .any(|m| m.contacts.len() > scenario.task.initial_contacts.len()),
            "{file}: no whole-arm contact in the chosen plan"
        ),
        Feature::Sliding => assert!(
            modes.iter().any(|m| m.n_sliding() > 0),
            "{file}: no sliding in the chosen plan"
        ),
        Feature::GeneratedPath => {
            let path = report.path.as_ref().expect("a path block");
            assert!(path.attempt >= 1, "{file}: planned along the scenario's own path");
            assert!(!path.via_poses.is_empty());
            assert_eq!(
                p.scenario.task.via_poses, chosen.via_poses,
                "{file}: the plan carries its path"
            );
            assert!(
                report.graph.nodes.iter().all(|n| n.pose.is_some()),
                "{file}: subgoal poses"
            );
        }
    }
}

/// Issue 14: every segment the planner writes — in the plan and in every
/// complete sequence of its search report — lasts at least
/// `planner.segment_min_s` (three_links once wrote R1R2 [1.999, 2.000]).
fn segments_keep_segment_min(
    file: &str,
    scenario: &Scenario,
    p: &wholearm_formats::plan::Plan,
    report: &wholearm_formats::search::SearchReport,
) {
    let min = scenario.planner.segment_min_s - 1e-9;
    for s in &p.segments {
        assert!(
            s.t1_s - s.t0_s >= min,
            "{file}: plan segment {} [{}, {}] shorter than segment_min_s",
            s.mode,
            s.t0_s,
            s.t1_s
        );
    }
    let end = scenario.task.duration_s;
    for (i, q) in report.sequences.iter().enumerate() {
        let starts = std::iter::once(0.0).chain(q.switching_times_s.iter().copied());
        let ends = q.switching_times_s.iter().copied().chain(std::iter::once(end));
        for (a, b) in starts.zip(ends) {
            assert!(b - a >= min, "{file}: search sequence {i} has a segment [{a}, {b}]");
        }
    }
}

/// The spin needs sliding: rolling from any member of the initial-grasp
/// family fails on the geometry of the path alone. (In the plane, rolling is
/// holonomic: with the contact set fixed the hand's configuration follows
/// from the object's pose, so every all-rolling sequence along the nominal
/// path meets the same failure, and a new contact leaves three contacts,
/// whose modes all slide.)
#[test]
fn spin_disk_cannot_be_done_by_rolling() {
    let scenario = load("spin_disk.json");
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
    assert!(grasps.len() >= 10, "{} grasps", grasps.len());
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let spec = SegmentSpec::new(0, scenario.n_steps(), Mode::parse("R1R2", &model).unwrap());
    for (g, grasp) in grasps.iter().enumerate() {
        let start = grasp.state(scenario.task.start.to_q());
        let f = run_one(&model, &scenario, &nominal, &spec, &start)
            .err()
            .unwrap_or_else(|| panic!("grasp {g}: rolling reaches the goal"));
        assert!(
            matches!(
                f.failure,
                Failure::ContactOffLink { .. }
                    | Failure::Penetration { .. }
                    | Failure::NewContact { .. }
                    | Failure::JointLimit { .. }
            ),
            "grasp {g}: rolling fails on {f}, not on the geometry"
        );
        if let Failure::NewContact { link } = f.failure {
            let mut links = grasp.links.clone();
            links.push(link);
            links.sort();
            let three = allowed_modes(&model, &links);
            assert!(
                three.iter().all(|m| m.n_sliding() > 0),
                "grasp {g}: a 3-contact mode rolls"
            );
        }
    }
}

/// The upright turns cannot be done along the straight path: halfway, at
/// 90°, the ellipse's lowest point lies below the palm (the straight path
/// passes through a pose the geometry check rejects, whatever the grasp or
/// the modes), and the search along it, from every member of the
/// initial-grasp family, finds no complete sequence.
#[test]
fn upright_turns_fail_along_the_straight_path_for_every_grasp() {
    for file in ["upright_turn.json", "upright_turn_mu03.json"] {
        let scenario = load(file);
        assert!(scenario.task.via_poses.is_empty());
        let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
        let [_, z, phi] = nominal.at(0.5 * scenario.task.duration_s);
        let (a, b) = scenario.object.shape.semi_axes();
        let lowest = z - (a * a * phi.sin().powi(2) + b * b * phi.cos().powi(2)).sqrt();
        assert!(
            lowest < -5e-4,
            "{file}: halfway the object is {lowest} m above the palm"
        );
        let model = Model::new(&scenario);
        let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
        let (report, complete) = search_along(&model, &scenario, &grasps, None, None, |_| {});
        assert!(
            complete.is_empty() && report.chosen.is_none(),
            "{file}: a straight sequence"
        );
        assert_eq!(report.grasps_tried, grasps.len().min(scenario.planner.grasp_candidates));
        assert!(report.furthest_time_s < scenario.task.duration_s);
    }
}
