//! Actuator limits (issue 14): `max_torque_n_m` per joint is a constraint of
//! the inverse problem (32)/(13); a plan respects it or `plan` exits 1
//! naming the joint.

use std::path::Path;
use std::process::Command;

use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Scenario;
use wholearm_planner::pipeline::{PlanRequest, plan_scenario};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wholearm"))
}

fn paper() -> Scenario {
    Scenario::paper()
}

/// The per-joint limits of `scenario` (`+∞` where absent).
fn limits(scenario: &Scenario) -> Vec<f64> {
    scenario
        .fingers
        .iter()
        .flat_map(|f| f.links.iter().map(|l| l.max_torque_n_m.unwrap_or(f64::INFINITY)))
        .collect()
}

/// Peak |τ| per joint of a plan.
fn peaks(plan: &Plan) -> Vec<f64> {
    let n = plan.tau[0].len();
    (0..n)
        .map(|j| plan.tau.iter().map(|row| row[j].abs()).fold(0.0, f64::max))
        .collect()
}

fn plan(scenario: &Scenario) -> Option<Plan> {
    plan_scenario(scenario, PlanRequest::Search, |_| {})
        .ok()
        .map(|p| p.plan)
}

/// Every planned torque of `plan` within its joint's limit.
fn assert_within_limits(plan: &Plan, what: &str) {
    let lim = limits(&plan.scenario);
    for (k, row) in plan.tau.iter().enumerate() {
        for (j, (t, m)) in row.iter().zip(&lim).enumerate() {
            assert!(
                t.abs() <= *m,
                "{what}: step {k}, joint {}: |tau| = {} > {m}",
                j + 1,
                t.abs()
            );
        }
    }
}

/// The scenario of tests/data: each joint limited to 80 % of its peak in
/// today's paper plan. The planner either plans within the limits or exits
/// 1 naming a joint whose limit binds, and writes no plan.
#[test]
fn paper_at_80_percent_of_its_peak_torques_plans_within_them_or_names_the_joint() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/paper_torque_limited.json");
    let scenario = Scenario::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let unlimited = plan(&paper()).expect("the paper task plans");
    for (j, (m, p)) in limits(&scenario).iter().zip(peaks(&unlimited)).enumerate() {
        assert!(
            (m - 0.8 * p).abs() <= 1e-3,
            "joint {}: limit {m} is not 80 % of the paper plan's peak {p}",
            j + 1
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["plan", path.to_str().unwrap(), "--out", "p.json", "--quiet"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    match o.status.code() {
        Some(0) => {
            let text = std::fs::read_to_string(dir.path().join("p.json")).unwrap();
            assert_within_limits(&Plan::from_json(&text).unwrap(), "80 % plan");
        }
        Some(1) => {
            assert!(stderr.contains("torque limit of joint"), "{stderr}");
            assert!(!dir.path().join("p.json").exists());
        }
        c => panic!("exit {c:?}: {stderr}"),
    }
}

/// One joint limited just below its peak in the unlimited plan (joint 4 at
/// 97 %): the search plans around it, and every planned torque of that joint
/// stays within the limit while the unlimited plan exceeds it.
#[test]
fn a_binding_limit_on_one_joint_is_respected_by_the_plan() {
    let unlimited = plan(&paper()).expect("the paper task plans");
    let peak = peaks(&unlimited)[3];
    let mut scenario = paper();
    scenario.fingers[1].links[1].max_torque_n_m = Some(0.97 * peak);
    let limited = plan(&scenario).expect("plans with joint 4 limited to 97 % of its peak");
    assert_within_limits(&limited, "joint 4 at 97 %");
    assert_ne!(limited.tau, unlimited.tau, "the limit binds on the unlimited plan");
}

/// Limits that never bind (twice every peak) leave the torques bit for bit
/// as without limits: the limited QP runs only where the unlimited optimum
/// exceeds a limit.
#[test]
fn limits_that_do_not_bind_leave_the_plan_unchanged() {
    let unlimited = plan(&paper()).expect("the paper task plans");
    let mut scenario = paper();
    let p = peaks(&unlimited);
    let mut j = 0;
    for f in &mut scenario.fingers {
        for l in &mut f.links {
            l.max_torque_n_m = Some(2.0 * p[j]);
            j += 1;
        }
    }
    let limited = plan(&scenario).expect("plans");
    assert_eq!(limited.tau, unlimited.tau);
    assert_eq!(limited.segments, unlimited.segments);
}

/// A bad limit is bad input: exit 2 naming the field.
#[test]
fn a_non_positive_limit_is_rejected_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let mut s: serde_json::Value = serde_json::from_str(wholearm_formats::scenario::PAPER_SCENARIO_JSON).unwrap();
    s["fingers"][0]["links"][1]["max_torque_n_m"] = serde_json::json!(-1.0);
    let path = dir.path().join("bad.json");
    std::fs::write(&path, s.to_string()).unwrap();
    let o = bin()
        .args(["plan", path.to_str().unwrap(), "--out", "p.json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("max_torque_n_m"), "{stderr}");
}
