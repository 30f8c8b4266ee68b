//! `wholearm verify` through its real binary: the mode verdict (a plan
//! edited to claim a contact that never closes, or to leave out one that is
//! closed, exits 1 naming the contact), the torque saturation report, and
//! the rapier verdict's exit code.

use std::path::Path;
use std::process::Output;

use wholearm_formats::plan::{Plan, scenario_digest};

mod binary;
use binary::{data, run, text};

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A fresh plan of `lift_only` with the one rolling segment R1R2, as `lift.json` in `dir`.
fn lift_plan(dir: &Path) -> Plan {
    let scenario = data("lift_only.json");
    let args = [
        "plan",
        scenario.to_str().unwrap(),
        "--sequence",
        "0:2:R1R2",
        "--out",
        "lift.json",
        "--quiet",
    ];
    let o = run(&args, dir);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    Plan::from_json(&std::fs::read_to_string(dir.join("lift.json")).unwrap()).unwrap()
}

fn write(plan: &Plan, dir: &Path, name: &str) {
    std::fs::write(dir.join(name), serde_json::to_string(plan).unwrap()).unwrap();
}

#[test]
fn the_true_plan_passes_and_prints_its_mode_agreement() {
    let dir = tempfile::tempdir().unwrap();
    lift_plan(dir.path());
    let o = run(&["verify", "lift.json"], dir.path());
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert!(stdout(&o).contains("mode agreement: "), "{}", stdout(&o));
    let o = run(&["verify", "lift.json", "--json"], dir.path());
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(r["mode_agreement"].as_f64().unwrap() >= 0.99);
    assert!(r.get("saturation").is_none(), "no limits, no saturation field");
}

#[test]
fn sabotaged_modes_exit_1_naming_the_contact() {
    let dir = tempfile::tempdir().unwrap();
    let mut plan = lift_plan(dir.path());
    plan.segments[0].mode = "R1.1R1R2".parse().unwrap();
    write(&plan, dir.path(), "claims.json");
    plan.segments[0].mode = "R1".parse().unwrap();
    write(&plan, dir.path(), "omits.json");
    let o = run(&["verify", "claims.json"], dir.path());
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("failure: planned contact of link 1.1 lost at 0.000–2.000 s"),
        "{}",
        stdout(&o)
    );
    let o = run(&["verify", "omits.json", "--json"], dir.path());
    assert_eq!(o.status.code(), Some(1));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let unplanned: Vec<_> = r["failures"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["kind"] == "unplanned_contact")
        .collect();
    assert_eq!(unplanned.len(), 1, "{r}");
    assert_eq!(unplanned[0]["body"], "link 2.2");
    assert!(unplanned[0]["message"].as_str().unwrap().contains("link 2.2"));
}

#[test]
fn a_torque_limit_below_the_peak_is_reported_saturated_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let mut plan = lift_plan(dir.path());
    let peak = plan.tau.iter().map(|r| r[1].abs()).fold(0.0, f64::max);
    plan.scenario.fingers[0].links[1].max_torque_n_m = Some(0.8 * peak);
    plan.scenario_digest = scenario_digest(&plan.scenario);
    write(&plan, dir.path(), "limited.json");
    let o = run(&["verify", "limited.json"], dir.path());
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("torque limit of joint 1.2: ") && stdout(&o).contains("peak |τ|/max 1.250"),
        "{}",
        stdout(&o)
    );
    let o = run(&["verify", "limited.json", "--json"], dir.path());
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["saturation"][0]["joint"], "joint 1.2");
    assert!(r["saturation"][0]["saturated_fraction"].as_f64().unwrap() > 0.0);
}

#[test]
fn the_rapier_verdict_sets_the_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    lift_plan(dir.path());
    // lift_only: the verifier and rapier agree.
    let o = run(&["verify", "lift.json", "--reference", "rapier"], dir.path());
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert!(stdout(&o).contains("rapier verdict: PASSED"), "{}", stdout(&o));
    assert!(stdout(&o).contains("slip where the plan rolls: rapier "));
    // heavy_low_friction (seed 1): the verifier passes it, but in rapier
    // (tracked) link 1.1 closes some 20 ms after its planned touch at rest
    // (measured 1.192–1.215 s): a rapier disagreement, exit 1, named. The
    // planner's closed loop in rapier is reported beside it and does not
    // change the verdict.
    let scenario = data("heavy_low_friction.json");
    let o = run(
        &["plan", scenario.to_str().unwrap(), "--out", "heavy.json", "--quiet"],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(0));
    let o = run(&["verify", "heavy.json"], dir.path());
    assert_eq!(o.status.code(), Some(0), "the verifier passes it: {}", stdout(&o));
    let o = run(&["verify", "heavy.json", "--reference", "rapier", "--json"], dir.path());
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["passed"], true);
    let verdict = &r["reference"]["verdict"];
    assert_eq!(verdict["passed"], false, "{verdict}");
    assert_eq!(o.status.code(), Some(1));
    let messages: Vec<&str> = verdict["failures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["message"].as_str().unwrap())
        .collect();
    assert!(
        messages
            .iter()
            .any(|m| m.starts_with("rapier (tracked): planned contact of link 1.1 lost at ")),
        "{messages:?}"
    );
    // In the closed loop the contacts are the planned ones (README, "The
    // planner's closed loop in rapier"): no interval beyond the window.
    let closed = &r["reference"]["closed_loop"];
    assert_eq!(closed["success"], true, "{closed}");
    assert!(closed["report"]["mode_agreement"].as_f64().unwrap() > 0.98, "{closed}");
    for list in ["unplanned_contacts", "lost_contacts"] {
        let intervals = closed["report"][list].as_array().unwrap();
        assert!(
            intervals.iter().all(|i| i["beyond_window"] == false),
            "{list}: {intervals:?}"
        );
    }
    let o = run(&["verify", "heavy.json", "--reference", "rapier"], dir.path());
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stdout(&o).contains("heavy.json: PASSED") && stdout(&o).contains("rapier verdict: FAILED"),
        "{}",
        stdout(&o)
    );
    assert!(
        stdout(&o).contains(
            "rapier closed loop (the planner's controller, the plan's own world; reported, not judged): PASSED"
        ) && stdout(&o).contains("rapier closed loop modes (reported, not judged): agreement "),
        "{}",
        stdout(&o)
    );
}

#[test]
fn a_plan_the_controller_cannot_take_keeps_the_replay_verdict() {
    // A plan claiming a palm contact inside a segment is a valid plan file
    // (the verifier judges it: the palm never closes), but the planner's
    // closed-loop controller plans no palm contacts: the closed loop in
    // rapier is "not run", named, and the replay's verdict and exit 1 stand
    // (not bad input).
    let dir = tempfile::tempdir().unwrap();
    let mut plan = serde_json::to_value(lift_plan(dir.path())).unwrap();
    plan["segments"][0]["mode"] = serde_json::json!("R1R2RP");
    std::fs::write(dir.path().join("palm.json"), plan.to_string()).unwrap();
    let o = run(&["verify", "palm.json", "--reference", "rapier", "--json"], dir.path());
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["reference"]["verdict"]["passed"], false);
    let reason = r["reference"]["closed_loop"]["not_run"].as_str().unwrap();
    assert!(
        reason.contains("segments[0].mode") && reason.contains("palm"),
        "{reason}"
    );
    let o = run(&["verify", "palm.json", "--reference", "rapier"], dir.path());
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stdout(&o).contains("reported, not judged): not run: segments[0].mode"),
        "{}",
        stdout(&o)
    );
}
