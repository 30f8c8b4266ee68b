//! Every scenario in `data/` is planned and verified, and its outcome is the
//! expected one.

use std::path::Path;

use wholearm::initial_grasp::initial_grasps;
use wholearm::model::Model;
use wholearm::planner::{chosen_plan, plan};
use wholearm_verify::scenario::Scenario;
use wholearm_verify::{VerifySettings, verify_plan};

/// What a scenario is expected to give.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Expect {
    /// Planned, and the plan passes verification.
    Verified,
    /// Planned, but the open-loop replay fails verification with this reason
    /// (a known weakness, kept visible rather than hidden by another seed).
    FailsVerification(&'static str),
}

/// (file, expected outcome)
const LIBRARY: &[(&str, Expect)] = &[
    ("paper_2002.json", Expect::Verified),
    ("lift_only.json", Expect::Verified),
    ("heavy_low_friction.json", Expect::Verified),
    ("disk.json", Expect::Verified),
    // Seed 1 picks a sequence with a sliding segment; in open loop the
    // redundant 6-joint hand drifts after it (its null-space motion is
    // undamped in the forward dynamics), and the verifier says so.
    (
        "three_links.json",
        Expect::FailsVerification("leaves the planned trajectory"),
    ),
    ("three_fingers.json", Expect::Verified),
    ("turn_back.json", Expect::Verified),
];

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
    assert!(LIBRARY.iter().filter(|(_, e)| *e == Expect::Verified).count() >= 6);
    listed.sort();
    assert_eq!(names, listed, "data/ and the scenario table differ");
}

#[test]
fn library_scenarios_plan_and_verify() {
    for &(file, expect) in LIBRARY {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(file);
        let scenario =
            Scenario::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(!scenario.description.is_empty(), "{file}: no description");
        let model = Model::new(&scenario);
        let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates)
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        let started = std::time::Instant::now();
        let (report, chosen) = plan(&model, &scenario, &grasps, |_| {});
        let chosen = chosen.unwrap_or_else(|| panic!("{file}: no plan; failures {:?}", report.failures));
        let p = chosen_plan(&model, &scenario, &grasps, &report, &chosen).expect("the chosen sequence reruns");
        let r = verify_plan(&p, &VerifySettings::default());
        eprintln!(
            "{file}: {} in {:.2} s, cost {:.2}; verify {}: final error {:.2e} m, {:.2e} deg",
            p.segments
                .iter()
                .map(|s| s.mode.as_str())
                .collect::<Vec<_>>()
                .join(" -> "),
            started.elapsed().as_secs_f64(),
            p.cost.value,
            if r.passed { "passed" } else { "FAILED" },
            r.final_position_error_m,
            r.final_angle_error_deg
        );
        match expect {
            Expect::Verified => assert!(r.passed, "{file}: verification {:?}", r.failures),
            Expect::FailsVerification(why) => {
                assert!(!r.passed, "{file}: expected to fail verification, passed");
                assert!(r.failures.iter().any(|f| f.contains(why)), "{file}: {:?}", r.failures);
            }
        }
    }
}
