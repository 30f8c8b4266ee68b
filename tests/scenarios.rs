//! Every scenario in `data/` is planned and verified, and its outcome is the
//! expected one.

use std::path::Path;

use wholearm::initial_grasp::initial_grasps;
use wholearm::model::Model;
use wholearm::planner::plan;
use wholearm::sequence::{build_plan, run_sequence};
use wholearm_verify::scenario::Scenario;
use wholearm_verify::{VerifySettings, verify_plan};

/// (file, expected to be planned and to pass verification)
const LIBRARY: &[(&str, bool)] = &[
    ("paper_2002.json", true),
    ("lift_only.json", true),
    ("heavy_low_friction.json", true),
    ("disk.json", true),
    ("three_links.json", true),
    ("three_fingers.json", true),
    ("turn_back.json", true),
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
    listed.sort();
    assert_eq!(names, listed, "data/ and the scenario table differ");
}

#[test]
fn library_scenarios_plan_and_verify() {
    for &(file, solvable) in LIBRARY {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(file);
        let scenario =
            Scenario::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(!scenario.description.is_empty(), "{file}: no description");
        let model = Model::new(&scenario);
        let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates)
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        let started = std::time::Instant::now();
        let (report, chosen) = plan(&model, &scenario, &grasps, |_| {});
        let Some(chosen) = chosen else {
            assert!(!solvable, "{file}: no plan; failures {:?}", report.failures);
            continue;
        };
        let run = run_sequence(&model, &scenario, &grasps[chosen.grasp], &chosen.segments).unwrap();
        let p = build_plan(
            &model,
            &scenario,
            &grasps[chosen.grasp],
            grasps.len(),
            &run,
            "test".into(),
            serde_json::Value::Null,
        );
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
        assert_eq!(r.passed, solvable, "{file}: verification {:?}", r.failures);
    }
}
