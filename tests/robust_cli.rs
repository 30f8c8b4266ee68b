//! `verify --monte-carlo` and `verify --world` and the `uncertainty` block,
//! through the real binary in a temporary folder.

use std::path::Path;
use std::process::Output;
use std::sync::OnceLock;

mod binary;
use binary::{bin, data, run, text};

/// A folder holding `paper.plan.json`, planned once from data/paper_2002.json.
fn planned() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let o = run(
            &[
                "plan",
                data("paper_2002.json").to_str().unwrap(),
                "--out",
                "paper.plan.json",
            ],
            dir.path(),
        );
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert!(
            text(&o.stdout).contains("uncertainty: object mass ±5 %"),
            "{}",
            text(&o.stdout)
        );
        dir
    })
    .path()
}

fn paper_json() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(data("paper_2002.json")).unwrap()).unwrap()
}

fn write_json(dir: &Path, name: &str, v: &serde_json::Value) -> String {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn monte_carlo_json_is_deterministic_at_any_thread_count() {
    let dir = planned();
    let args = [
        "verify",
        "paper.plan.json",
        "--monte-carlo",
        "6",
        "--seed",
        "3",
        "--json",
    ];
    let runs: Vec<Output> = ["1", "2"]
        .iter()
        .map(|threads| {
            bin()
                .args(args)
                .current_dir(dir)
                .env("RAYON_NUM_THREADS", threads)
                .output()
                .unwrap()
        })
        .collect();
    assert_eq!(runs[0].stdout, runs[1].stdout);
    let v: serde_json::Value = serde_json::from_slice(&runs[0].stdout).unwrap();
    let mc = &v["monte_carlo"];
    assert_eq!(mc["samples"], 6);
    assert_eq!(mc["seed"], 3);
    for mode in ["open_loop", "closed_loop"] {
        for key in [
            "success_rate",
            "drops",
            "worst_final_position_error_m",
            "worst_final_angle_error_deg",
        ] {
            assert!(mc[mode][key].is_number(), "{mode}.{key} missing: {}", mc[mode]);
        }
        // Every execution's mode verdict, summarised (reported, not judged).
        let modes = &mc[mode]["modes"];
        assert_eq!(modes["judged"], 6, "{mode}: {modes}");
        let (median, worst) = (
            modes["median_mode_agreement"].as_f64().unwrap(),
            modes["worst_mode_agreement"].as_f64().unwrap(),
        );
        assert!(0.0 <= worst && worst <= median && median <= 1.0, "{mode}: {modes}");
        assert!(modes["beyond_window"].as_u64().unwrap() <= 6);
    }
    // The nominal verdict is still the report's top level.
    assert!(v["passed"].is_boolean());
    // Exit 0 or 1 by the closed-loop rate against --min-success and the
    // nominal verdict (which includes the mode verdict).
    let rate = mc["closed_loop"]["success_rate"].as_f64().unwrap();
    let nominal = v["passed"].as_bool().unwrap();
    assert_eq!(runs[0].status.code(), Some(if rate >= 0.95 && nominal { 0 } else { 1 }));
}

#[test]
fn closed_loop_rate_below_min_success_exits_1() {
    let dir = planned();
    // A declared torque noise of 100 % of the RMS torque every step: no
    // controller keeps the object within the tolerances. (At 50 % the
    // controller kept 8 of 8 worlds once sliding modes could use the
    // nominal world's rolling cone, crate::robust.)
    let mut s = paper_json();
    s["uncertainty"]["torque_noise_rel"] = serde_json::json!(1.0);
    let scenario = write_json(dir, "noisy.json", &s);
    let o = run(&["plan", &scenario, "--out", "noisy.plan.json", "--quiet"], dir);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o = run(&["verify", "noisy.plan.json", "--monte-carlo", "8", "--json"], dir);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rate = v["monte_carlo"]["closed_loop"]["success_rate"].as_f64().unwrap();
    assert!(rate < 0.95, "closed-loop success {rate} under 50 % torque noise");
    assert_eq!(o.status.code(), Some(1));
    // The same plan clears a bar of 0: then only the nominal verdict decides.
    let o = run(
        &[
            "verify",
            "noisy.plan.json",
            "--monte-carlo",
            "8",
            "--min-success",
            "0",
            "--json",
        ],
        dir,
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let nominal = v["passed"].as_bool().unwrap();
    assert_eq!(
        o.status.code(),
        Some(if nominal { 0 } else { 1 }),
        "{}",
        text(&o.stderr)
    );
}

#[test]
fn bad_monte_carlo_flags_exit_2_naming_the_flag() {
    let dir = planned();
    for (args, flag) in [
        (vec!["--monte-carlo", "0"], "--monte-carlo"),
        (vec!["--monte-carlo", "3", "--min-success", "1.5"], "--min-success"),
        (vec!["--monte-carlo", "3", "--min-success", "NaN"], "--min-success"),
        (vec!["--monte-carlo", "3", "--reference", "bullet"], "--reference"),
        (vec!["--monte-carlo", "3", "--world", "paper.plan.json"], "--world"),
    ] {
        let mut all = vec!["verify", "paper.plan.json"];
        all.extend(&args);
        let o = run(&all, dir);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o.stderr));
        assert!(text(&o.stderr).contains(flag), "{args:?}: {}", text(&o.stderr));
    }
    let o = run(&["verify", "paper.plan.json", "--monte-carlo", "-3"], dir);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn world_with_another_topology_is_bad_input() {
    let dir = planned();
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|s| {
                s["fingers"].as_array_mut().unwrap().pop();
                s["task"]["initial_contacts"].as_array_mut().unwrap().pop();
            }),
            "fingers",
        ),
        (
            Box::new(|s| {
                let link = s["fingers"][1]["links"][0].clone();
                s["fingers"][1]["links"].as_array_mut().unwrap().push(link);
            }),
            "fingers[1].links",
        ),
        (
            Box::new(|s| s["object"]["shape"] = serde_json::json!({"type": "disk", "radius_m": 0.15})),
            "object.shape.type",
        ),
        (
            Box::new(|s| s["object"]["mass_kg"] = serde_json::json!(-1.0)),
            "object.mass_kg",
        ),
    ];
    for (i, (edit, field)) in cases.iter().enumerate() {
        let mut s = paper_json();
        edit(&mut s);
        let world = write_json(dir, &format!("bad_world_{i}.json"), &s);
        let o = run(&["verify", "paper.plan.json", "--world", &world], dir);
        assert_eq!(o.status.code(), Some(2), "{field}: {}", text(&o.stderr));
        assert!(text(&o.stderr).contains(field), "{field}: {}", text(&o.stderr));
    }
}

#[test]
fn given_world_reports_open_and_closed_loop() {
    let dir = planned();
    let mut s = paper_json();
    s["object"]["mass_kg"] = serde_json::json!(3.15);
    s["friction"] = serde_json::json!(0.17);
    s["task"]["start"]["x_m"] = serde_json::json!(0.0005);
    let world = write_json(dir, "heavier.json", &s);
    let o = run(&["verify", "paper.plan.json", "--world", &world, "--json"], dir);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let w = &v["world"];
    assert!((w["parameters"]["object_mass_factor"].as_f64().unwrap() - 1.05).abs() < 1e-12);
    assert!((w["parameters"]["initial_offset"][0].as_f64().unwrap() - 0.0005).abs() < 1e-12);
    let closed = w["closed_loop"]["success"].as_bool().unwrap();
    assert!(w["open_loop"]["success"].is_boolean());
    let nominal = v["passed"].as_bool().unwrap();
    assert_eq!(o.status.code(), Some(if closed && nominal { 0 } else { 1 }));
    // With `--reference rapier` the closed loop in rapier is judged alike and
    // reports rapier's realised modes.
    let o = run(
        &[
            "verify",
            "paper.plan.json",
            "--world",
            &world,
            "--reference",
            "rapier",
            "--json",
        ],
        dir,
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rapier = &v["world"]["rapier_closed_loop"]["report"];
    assert!(rapier["mode_agreement"].as_f64().is_some(), "{rapier}");
    assert!(!rapier["realised_modes"].as_array().unwrap().is_empty());
    assert_eq!(v["world"]["closed_loop"]["success"].as_bool(), Some(closed));
    let o = run(
        &["verify", "paper.plan.json", "--world", &world, "--reference", "rapier"],
        dir,
    );
    assert!(
        text(&o.stdout).contains("rapier closed loop modes (reported, not judged): agreement "),
        "{}",
        text(&o.stdout)
    );
}

#[test]
fn bad_uncertainty_block_exits_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    for (key, value, field) in [
        ("friction_rel", serde_json::json!(1.2), "uncertainty.friction_rel"),
        (
            "torque_noise_rel",
            serde_json::json!(-0.01),
            "uncertainty.torque_noise_rel",
        ),
        (
            "actuation_delay_s",
            serde_json::json!("soon"),
            "uncertainty.actuation_delay_s",
        ),
        ("mass_rel", serde_json::json!(0.1), "uncertainty"),
    ] {
        let mut s = paper_json();
        s["uncertainty"][key] = value;
        let p = write_json(dir.path(), "bad.json", &s);
        let o = run(&["plan", &p, "--out", "x.plan.json"], dir.path());
        assert_eq!(o.status.code(), Some(2), "{key}: {}", text(&o.stderr));
        assert!(text(&o.stderr).contains(field), "{key}: {}", text(&o.stderr));
        assert!(!dir.path().join("x.plan.json").exists());
    }
}

#[test]
fn scenario_without_uncertainty_plans_for_the_exact_model() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = paper_json();
    s.as_object_mut().unwrap().remove("uncertainty");
    let p = write_json(dir.path(), "exact.json", &s);
    let o = run(&["plan", &p, "--out", "exact.plan.json"], dir.path());
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("planned for the exact model only"),
        "{}",
        text(&o.stdout)
    );
    let o = run(&["verify", "exact.plan.json", "--monte-carlo", "2"], dir.path());
    assert!(
        text(&o.stdout).contains("every world is the exact model"),
        "{}",
        text(&o.stdout)
    );
}
