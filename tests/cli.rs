//! The command line driven through its real binary in a temporary folder:
//! bad input exits 2 naming the field, infeasible plans exit 1 writing
//! nothing, feasible ones write a valid, deterministic plan file.

use std::path::Path;
use std::process::Output;

use wholearm_formats::plan::Plan;

mod binary;
use binary::{bin, data, run};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn paper_json() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(data("paper_2002.json")).unwrap()).unwrap()
}

/// Every case: (what is wrong, how to break the paper scenario, the field the
/// message must name).
#[allow(clippy::type_complexity)]
fn bad_cases() -> Vec<(&'static str, Box<dyn Fn(&mut serde_json::Value)>, &'static str)> {
    use serde_json::json;
    vec![
        (
            "missing field",
            Box::new(|s| {
                s.as_object_mut().unwrap().remove("friction");
            }),
            "friction",
        ),
        ("wrong type", Box::new(|s| s["friction"] = json!("high")), "friction"),
        ("unknown field", Box::new(|s| s["colour"] = json!("red")), "colour"),
        (
            "unknown nested field",
            Box::new(|s| s["fingers"][1]["links"][0]["mas_kg"] = json!(1.0)),
            "fingers[1].links[0]",
        ),
        (
            "negative mass",
            Box::new(|s| s["fingers"][1]["links"][0]["mass_kg"] = json!(-0.5)),
            "fingers[1].links[0].mass_kg",
        ),
        (
            "via-pose after the end",
            Box::new(|s| s["task"]["via_poses"] = json!([{"t_s": 2.5, "x_m": 0.0, "z_m": 0.25, "angle_deg": 10.0}])),
            "task.via_poses[0].t_s",
        ),
        (
            "via-poses out of order",
            Box::new(|s| {
                s["task"]["via_poses"] = json!([
                    {"t_s": 1.2, "x_m": 0.0, "z_m": 0.25, "angle_deg": 10.0},
                    {"t_s": 0.8, "x_m": 0.0, "z_m": 0.25, "angle_deg": 10.0}
                ])
            }),
            "task.via_poses[1].t_s",
        ),
        (
            "via-pose in the palm",
            Box::new(|s| s["task"]["via_poses"] = json!([{"t_s": 1.0, "x_m": 0.0, "z_m": 0.05, "angle_deg": 0.0}])),
            "task.via_poses[0]",
        ),
        (
            "via-pose without its angle",
            Box::new(|s| s["task"]["via_poses"] = json!([{"t_s": 1.0, "x_m": 0.0, "z_m": 0.25}])),
            "task.via_poses[0]",
        ),
        (
            "via-pose x not a number",
            Box::new(|s| s["task"]["via_poses"] = json!([{"t_s": 1.0, "x_m": "a", "z_m": 0.25, "angle_deg": 1.0}])),
            "task.via_poses[0].x_m",
        ),
        (
            "zero torque limit",
            Box::new(|s| s["fingers"][1]["links"][1]["max_torque_n_m"] = json!(0.0)),
            "fingers[1].links[1].max_torque_n_m",
        ),
        (
            "negative torque limit",
            Box::new(|s| s["fingers"][0]["links"][0]["max_torque_n_m"] = json!(-2.0)),
            "fingers[0].links[0].max_torque_n_m",
        ),
        (
            "zero link length",
            Box::new(|s| s["fingers"][0]["links"][1]["length_m"] = json!(0.0)),
            "fingers[0].links[1].length_m",
        ),
        (
            "zero inertia",
            Box::new(|s| s["object"]["inertia_kg_m2"] = json!(0.0)),
            "object.inertia_kg_m2",
        ),
        (
            "zero object mass",
            Box::new(|s| s["object"]["mass_kg"] = json!(0)),
            "object.mass_kg",
        ),
        (
            "negative friction",
            Box::new(|s| s["friction"] = json!(-0.2)),
            "friction",
        ),
        (
            "negative semi-axis",
            Box::new(|s| s["object"]["shape"]["semi_axes_m"][1] = json!(-0.15)),
            "object.shape.semi_axes_m[1]",
        ),
        (
            "unknown shape",
            Box::new(|s| s["object"]["shape"] = json!({"type": "torus", "radius_m": 0.1})),
            "object.shape",
        ),
        (
            "start pose penetrating the palm",
            Box::new(|s| s["task"]["start"]["z_m"] = json!(0.05)),
            "task.start",
        ),
        (
            "goal pose penetrating the palm",
            Box::new(|s| s["task"]["goal"]["z_m"] = json!(-0.3)),
            "task.goal",
        ),
        (
            "zero duration",
            Box::new(|s| s["task"]["duration_s"] = json!(0.0)),
            "task.duration_s",
        ),
        (
            "negative duration",
            Box::new(|s| s["task"]["duration_s"] = json!(-2.0)),
            "task.duration_s",
        ),
        (
            "step longer than the duration",
            Box::new(|s| s["planner"]["dt_s"] = json!(5.0)),
            "planner.dt_s",
        ),
        (
            "touch looser than the verifier's contacts",
            Box::new(|s| s["planner"]["touch_tolerance_m"] = json!(1e-3)),
            "planner.touch_tolerance_m",
        ),
        (
            "negative least normal force",
            Box::new(|s| s["planner"]["min_normal_force_n"] = json!(-0.1)),
            "planner.min_normal_force_n",
        ),
        (
            "no transition graph wanted",
            Box::new(|s| s["planner"]["graphs"] = json!(0)),
            "planner.graphs",
        ),
        (
            "stabilisation too stiff for the step",
            Box::new(|s| {
                s["planner"]["dt_s"] = json!(0.01);
                s["planner"]["stabilisation_omega"] = json!(120.0);
            }),
            "planner.stabilisation_omega",
        ),
        (
            "duration not a whole number of steps",
            Box::new(|s| s["planner"]["dt_s"] = json!(0.0007)),
            "planner.dt_s",
        ),
        (
            "contact on a missing finger",
            Box::new(|s| s["task"]["initial_contacts"][1]["finger"] = json!(5)),
            "task.initial_contacts[1].finger",
        ),
        (
            "contact on a missing link",
            Box::new(|s| s["task"]["initial_contacts"][0]["link"] = json!(7)),
            "task.initial_contacts[0].link",
        ),
        (
            "links that cannot reach the object",
            Box::new(|s| {
                s["fingers"][0]["links"][0]["length_m"] = json!(0.01);
                s["fingers"][0]["links"][1]["length_m"] = json!(0.01);
            }),
            "task.initial_contacts[0]",
        ),
        ("no fingers", Box::new(|s| s["fingers"] = json!([])), "fingers"),
        (
            "wrong number of initial angles",
            Box::new(|s| s["task"]["initial_joint_angles_deg"] = json!([1.0, 2.0])),
            "task.initial_joint_angles_deg",
        ),
        (
            "format from the future",
            Box::new(|s| s["format"] = json!(99)),
            "format",
        ),
        (
            "radius thicker than the link",
            Box::new(|s| s["fingers"][0]["links"][0]["radius_m"] = json!(0.2)),
            "fingers[0].links[0].radius_m",
        ),
        (
            "joint limits reversed",
            Box::new(|s| s["fingers"][0]["links"][0]["joint_limits_deg"] = json!([90.0, -90.0])),
            "fingers[0].links[0].joint_limits_deg",
        ),
    ]
}

#[test]
fn bad_scenarios_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = bad_cases();
    assert!(cases.len() >= 15);
    for (what, breaker, field) in cases {
        let mut s = paper_json();
        breaker(&mut s);
        let path = dir.path().join("bad.json");
        std::fs::write(&path, serde_json::to_string(&s).unwrap()).unwrap();
        let o = run(
            &[
                "plan",
                path.to_str().unwrap(),
                "--sequence",
                "0:2:R1R2",
                "--out",
                "p.json",
            ],
            dir.path(),
        );
        assert_eq!(
            o.status.code(),
            Some(2),
            "{what}: exit {:?}, stderr {}",
            o.status.code(),
            stderr(&o)
        );
        assert!(
            stderr(&o).contains(field),
            "{what}: message does not name {field}: {}",
            stderr(&o)
        );
        assert!(!stderr(&o).contains("panicked"), "{what}: {}", stderr(&o));
        assert!(!dir.path().join("p.json").exists(), "{what}: a plan was written");
    }
}

#[test]
fn malformed_json_and_non_finite_numbers_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(data("paper_2002.json")).unwrap();
    for (what, broken) in [
        ("truncated", text[..text.len() / 2].to_string()),
        ("NaN literal", text.replace("\"friction\": 0.2", "\"friction\": NaN")),
        (
            "infinite number",
            text.replace("\"friction\": 0.2", "\"friction\": 1e999"),
        ),
        ("not JSON", "hello".to_string()),
    ] {
        let path = dir.path().join("bad.json");
        std::fs::write(&path, broken).unwrap();
        let o = run(&["plan", path.to_str().unwrap(), "--sequence", "0:2:R1R2"], dir.path());
        assert_eq!(o.status.code(), Some(2), "{what}: {}", stderr(&o));
        assert!(stderr(&o).starts_with("error: "), "{what}: {}", stderr(&o));
    }
    let o = run(&["plan", "no/such/file.json"], dir.path());
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn bad_sequences_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    for spec in [
        "0:1:R1R2",
        "0:1:R1R2,1.5:2:R1R2",
        "0:2:X1",
        "0:2",
        "0:2:R1R3",
        "0:0.0005:R1R2,0.0005:2:R1R2",
        "1:2:R1R2",
        "0:2:R1R2:400:0",
        "0:2:R1R2:4",
        "0:2:R1R2:x:0",
        "0:2:R1R2:NaN:0",
    ] {
        let o = run(&["plan", "--sequence", spec, "--out", "p.json"], dir.path());
        assert_eq!(o.status.code(), Some(2), "{spec}: {}", stderr(&o));
        assert!(stderr(&o).contains("--sequence"), "{spec}: {}", stderr(&o));
        assert!(!dir.path().join("p.json").exists());
    }
}

/// A search that finds nothing from the scenario's initial-grasp family
/// searches a family twice as wide along the scenario's own path, and says
/// so when that fails too: the paper task (default uncertainty) from a 40°
/// start, generated paths off (they fail here as well, slowly).
#[test]
fn infeasible_search_exits_1_saying_the_wider_family_failed_too_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = paper_json();
    s["task"]["start"]["angle_deg"] = serde_json::json!(40.0);
    s["planner"]["generated_paths"] = serde_json::json!(0);
    std::fs::write(dir.path().join("s.json"), s.to_string()).unwrap();
    let o = run(&["plan", "s.json", "--out", "p.json"], dir.path());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("a family of 48 initial grasps (planner.grasp_candidates × 2) was searched too"),
        "{out}"
    );
    assert!(
        stderr(&o).contains("infeasible: no complete sequence"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.path().join("p.json").exists());
}

#[test]
fn infeasible_sequence_exits_1_naming_cause_and_time_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // The paper task in one rolling segment: the first link of finger 1 comes to touch the object.
    let o = run(&["plan", "--sequence", "0:2:R1R2", "--out", "p.json"], dir.path());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("segment 1 (R1R2)") && err.contains("at t = "), "{err}");
    assert!(!dir.path().join("p.json").exists());
}

#[test]
fn feasible_sequence_writes_a_valid_deterministic_plan() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = data("lift_only.json");
    let args = |out: &'static str| {
        vec![
            "plan".to_string(),
            scenario.display().to_string(),
            "--sequence".into(),
            "0:2:R1R2".into(),
            "--out".into(),
            out.into(),
            "--quiet".into(),
        ]
    };
    let o = bin().args(args("a.json")).current_dir(dir.path()).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = bin().args(args("b.json")).current_dir(dir.path()).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let a = std::fs::read(dir.path().join("a.json")).unwrap();
    let b = std::fs::read(dir.path().join("b.json")).unwrap();
    assert!(a == b, "two runs differ");
    let plan = Plan::from_json(std::str::from_utf8(&a).unwrap()).expect("the plan file is valid");
    assert_eq!(plan.tau.len(), 2000);
    assert_eq!(plan.segments.len(), 1);
    assert_eq!(plan.segments[0].mode, "R1R2");
    let last = plan.states.last().unwrap();
    let goal = plan.scenario.task.goal.to_q();
    for i in 0..3 {
        assert!(
            (last.state.object[i] - goal[i]).abs() < 1e-9,
            "planned end {:?} vs goal {goal:?}",
            last.state.object
        );
    }
    assert!(plan.cost.value > 0.0 && plan.cost.value.is_finite());
    let grasp = plan.initial_grasp.expect("the grasp is reported");
    assert!(grasp.friction_margin > 0.1 && grasp.friction_margin <= 1.0);
}

#[test]
fn help_is_complete() {
    let o = bin().args(["plan", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    for flag in ["--out", "--seed", "--sequence", "--quiet", "--grasp", "[SCENARIO]"] {
        assert!(text.contains(flag), "plan --help lacks {flag}");
    }
}

/// A fresh plan of `lift_only` (one rolling segment) in `dir`.
fn lift_plan(dir: &Path) -> serde_json::Value {
    let o = run(
        &[
            "plan",
            data("lift_only.json").to_str().unwrap(),
            "--sequence",
            "0:2:R1R2",
            "--out",
            "lift.json",
            "--quiet",
        ],
        dir,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(dir.join("lift.json")).unwrap()).unwrap()
}

#[test]
fn verify_passes_a_good_plan_and_writes_its_report() {
    let dir = tempfile::tempdir().unwrap();
    lift_plan(dir.path());
    let o = run(&["verify", "lift.json", "--report", "report.json"], dir.path());
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        stderr(&o)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(report["reached"], true);
    assert_eq!(report["pmatrix_held"], true);
    assert_eq!(report["lcp_failures"], 0);
    let o = run(&["verify", "lift.json", "--json"], dir.path());
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).expect("--json prints JSON");
    assert_eq!(printed["final_position_error_m"], report["final_position_error_m"]);
}

#[test]
fn verify_fails_a_sabotaged_plan_with_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let mut plan = lift_plan(dir.path());
    for row in plan["tau"].as_array_mut().unwrap() {
        let t = row[2].as_f64().unwrap();
        row[2] = serde_json::json!(t * 1.1);
    }
    std::fs::write(dir.path().join("bad.json"), plan.to_string()).unwrap();
    let o = run(&["verify", "bad.json"], dir.path());
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(String::from_utf8_lossy(&o.stdout).contains("failure:"));
}

#[test]
fn bad_plan_files_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let good = lift_plan(dir.path());
    #[allow(clippy::type_complexity)]
    let mut cases: Vec<(&str, Box<dyn Fn(&mut serde_json::Value)>, &str)> = vec![
        (
            "torque row too short",
            Box::new(|p| {
                p["tau"][7].as_array_mut().unwrap().pop();
            }),
            "tau[7]",
        ),
        (
            "rows missing",
            Box::new(|p| {
                p["tau"].as_array_mut().unwrap().truncate(1500);
            }),
            "tau",
        ),
        (
            "NaN-like torque",
            Box::new(|p| p["tau"][3][1] = serde_json::json!("NaN")),
            "tau[3][1]",
        ),
        (
            "unknown field",
            Box::new(|p| p["extra"] = serde_json::json!(1)),
            "extra",
        ),
        (
            "wrong joint count",
            Box::new(|p| {
                p["initial_state"]["joint_angles_rad"].as_array_mut().unwrap().pop();
            }),
            "initial_state.joint_angles_rad",
        ),
        (
            "bad embedded scenario",
            Box::new(|p| p["scenario"]["object"]["mass_kg"] = serde_json::json!(-3.0)),
            "scenario.object.mass_kg",
        ),
        (
            "future format",
            Box::new(|p| p["format"] = serde_json::json!(7)),
            "format",
        ),
        ("zero step", Box::new(|p| p["dt_s"] = serde_json::json!(0.0)), "dt_s"),
        (
            "tampered scenario",
            Box::new(|p| p["scenario"]["object"]["mass_kg"] = serde_json::json!(3.5)),
            "scenario_digest",
        ),
        (
            "plan for another scenario",
            Box::new(|p| p["scenario"]["task"]["goal"]["z_m"] = serde_json::json!(0.25)),
            "scenario_digest",
        ),
    ];
    cases.extend(bad_states_and_segments());
    for (what, breaker, field) in cases {
        let mut p = good.clone();
        breaker(&mut p);
        std::fs::write(dir.path().join("bad.json"), p.to_string()).unwrap();
        let o = run(&["verify", "bad.json", "--report", "r.json"], dir.path());
        assert_eq!(o.status.code(), Some(2), "{what}: {}", stderr(&o));
        assert!(stderr(&o).contains(field), "{what}: {}", stderr(&o));
        assert!(!dir.path().join("r.json").exists(), "{what}: a report was written");
    }
    for args in [
        &["verify", "missing.json"][..],
        &["verify", "lift.json", "--substeps", "0"],
        &["verify", "lift.json", "--position-tolerance-m", "-1"],
    ] {
        let o = run(args, dir.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
}

/// Plan files whose planned states, segments, cost or search block are
/// inconsistent: (what is wrong, how to break the plan, the field named).
#[allow(clippy::type_complexity)]
fn bad_states_and_segments() -> Vec<(&'static str, Box<dyn Fn(&mut serde_json::Value)>, &'static str)> {
    use serde_json::json;
    vec![
        (
            "a planned state with 2 joint angles",
            Box::new(|p| p["states"][5]["state"]["joint_angles_rad"] = json!([0.1, 0.2])),
            "states[5].state.joint_angles_rad",
        ),
        (
            "a planned object pose with 2 entries",
            Box::new(|p| p["states"][3]["state"]["object"] = json!([0.0, 0.3])),
            "states[3].state.object",
        ),
        (
            "a planned state off the dt grid",
            Box::new(|p| p["states"][2]["t_s"] = json!(0.0205)),
            "states[2].t_s",
        ),
        (
            "planned states out of order",
            Box::new(|p| p["states"][2]["t_s"] = json!(0.0)),
            "states[2].t_s",
        ),
        (
            "a planned state after the end",
            Box::new(|p| {
                let last = p["states"].as_array().unwrap().len() - 1;
                assert_eq!(last, 200);
                p["states"][last]["t_s"] = json!(2.5);
            }),
            "states[200].t_s",
        ),
        ("no planned states", Box::new(|p| p["states"] = json!([])), "states"),
        (
            "a contact on a link the hand lacks",
            Box::new(|p| p["states"][1]["contacts"][0]["link"] = json!(7)),
            "states[1].contacts[0].link",
        ),
        (
            "a contact neither rolling nor sliding",
            Box::new(|p| p["states"][1]["contacts"][0]["mode"] = json!("X")),
            "states[1].contacts[0].mode",
        ),
        (
            "a segment that ends early",
            Box::new(|p| p["segments"][0]["t1_s"] = json!(1.5)),
            "segments[0].t1_s",
        ),
        (
            "a time law that stops the object inside its segment",
            Box::new(|p| p["segments"][0]["timing_law"] = json!([400.0, 0.0])),
            "segments[0].timing_law",
        ),
        (
            "a segment that starts late",
            Box::new(|p| p["segments"][0]["t0_s"] = json!(0.5)),
            "segments[0].t0_s",
        ),
        (
            "a malformed mode label",
            Box::new(|p| p["segments"][0]["mode"] = json!("R1X")),
            "segments[0].mode",
        ),
        (
            "a mode naming a finger the hand lacks",
            Box::new(|p| p["segments"][0]["mode"] = json!("R1R3")),
            "segments[0].mode",
        ),
        (
            "the two steps disagree",
            Box::new(|p| p["dt_s"] = json!(0.002)),
            "dt_s: 0.002 s differs from scenario.planner.dt_s",
        ),
        (
            "an unknown cost kind",
            Box::new(|p| p["cost"]["kind"] = json!("joules")),
            "cost.kind",
        ),
        (
            "a cost kind other than the scenario's",
            Box::new(|p| p["cost"]["kind"] = json!("abs_power")),
            "cost.kind",
        ),
        (
            "a search block that is not a search report",
            Box::new(|p| p["search"] = json!({"graph": 3})),
            "search",
        ),
    ]
}

#[test]
fn render_of_a_plan_with_a_short_state_exits_2_naming_the_field_and_writes_nothing() {
    // Once `render` panicked (exit 101) on this plan while `verify` accepted it.
    let dir = tempfile::tempdir().unwrap();
    let mut plan = lift_plan(dir.path());
    plan["states"][5]["state"]["joint_angles_rad"] = serde_json::json!([0.1, 0.2]);
    std::fs::write(dir.path().join("short.json"), plan.to_string()).unwrap();
    for args in [
        &["render", "short.json", "--out", "pictures"][..],
        &["verify", "short.json"],
    ] {
        let o = run(args, dir.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("states[5].state.joint_angles_rad"),
            "{args:?}: {}",
            stderr(&o)
        );
    }
    assert!(!dir.path().join("pictures").exists(), "render wrote into its folder");
}

/// `--time-limit` must be a positive, finite number of seconds.
#[test]
fn bad_time_limits_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    for bad in ["0", "-1", "inf", "NaN"] {
        let flag = format!("--time-limit={bad}");
        let o = run(&["plan", &flag, "--out", "p.json"], dir.path());
        assert_eq!(o.status.code(), Some(2), "--time-limit {bad}: {}", stderr(&o));
        assert!(stderr(&o).contains("--time-limit"), "{bad}: {}", stderr(&o));
        assert!(!dir.path().join("p.json").exists());
    }
}

/// Issue 15: a searched plan whose grasp refinement moved off the ranked
/// family is reproduced by the options `plan` prints (`--sequence … --grasp
/// N --grasp-psi ψ,ψ`), to the same cost; bad placements exit 2 naming the
/// option.
#[test]
fn the_printed_grasp_psi_reproduces_a_moved_grasp() {
    let dir = tempfile::tempdir().unwrap();
    let mut exact = paper_json();
    exact.as_object_mut().unwrap().remove("uncertainty");
    std::fs::write(dir.path().join("exact.json"), exact.to_string()).unwrap();
    let o = run(&["plan", "exact.json", "--out", "searched.json"], dir.path());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("reproduce: "))
        .unwrap_or_else(|| panic!("no reproduce line in {stdout}"));
    assert!(line.contains("--grasp-psi"), "the paper plan's grasp is moved: {line}");
    let mut args = vec!["plan", "exact.json", "--out", "given.json", "--quiet"];
    args.extend(line.split_whitespace());
    let o = run(&args, dir.path());
    assert_eq!(o.status.code(), Some(0), "{line}: {}", stderr(&o));
    let read = |f: &str| Plan::from_json(&std::fs::read_to_string(dir.path().join(f)).unwrap()).unwrap();
    let (searched, given) = (read("searched.json"), read("given.json"));
    let (a, b) = (searched.cost.value, given.cost.value);
    assert!((a - b).abs() <= 1e-9 * a, "searched {a} vs reproduced {b}");
    assert_eq!(
        searched
            .segments
            .iter()
            .map(|s| (s.t0_s, &s.mode, s.timing_law))
            .collect::<Vec<_>>(),
        given
            .segments
            .iter()
            .map(|s| (s.t0_s, &s.mode, s.timing_law))
            .collect::<Vec<_>>()
    );
    assert!(
        searched.segments.iter().any(|s| s.timing_law != [0.0, 0.0]),
        "refinement moves the exact paper plan's time laws: {line}"
    );
    let angles = |p: &Plan| p.initial_grasp.as_ref().unwrap().joint_angles_deg.clone();
    for (x, y) in angles(&searched).iter().zip(angles(&given)) {
        assert!(
            (x - y).abs() < 1e-9,
            "joint angles {:?} vs {:?}",
            angles(&searched),
            angles(&given)
        );
    }
    let criterion = &given.initial_grasp.as_ref().unwrap().criterion;
    assert!(criterion.contains("placed by --grasp-psi"), "{criterion}");
    // Bad placements: wrong count, not a number, an earlier joint the
    // placement lacks, a grasp that fails the family's checks, no sequence.
    let sequence = line.split_whitespace().nth(1).unwrap();
    for psi in ["134", "134,x", "134,11/3", "134,inf", "0,0"] {
        let o = run(
            &[
                "plan",
                "exact.json",
                "--sequence",
                sequence,
                "--grasp",
                "5",
                "--grasp-psi",
                psi,
                "--out",
                "bad.json",
            ],
            dir.path(),
        );
        assert_eq!(o.status.code(), Some(2), "{psi}: {}", stderr(&o));
        assert!(stderr(&o).contains("--grasp-psi"), "{psi}: {}", stderr(&o));
        assert!(!dir.path().join("bad.json").exists());
    }
    let o = run(
        &["plan", "exact.json", "--grasp-psi", "134,11", "--out", "bad.json"],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--grasp-psi"), "{}", stderr(&o));
}
