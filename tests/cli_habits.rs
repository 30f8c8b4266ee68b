//! What a new user tripped over (issue 16), through the real binary in a
//! temporary folder: one numbering (0-based) for grasps and sequences in
//! stdout, files and the graph; the grasp's true criterion; short flags;
//! `--quiet` on every subcommand; `--out -`; one meaning of `--report`;
//! scenario/plan mix-ups named; costs with units; a diagnosis of an
//! infeasible plan; the rollout exported as CSV and in `verify --series`.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod binary;
use binary::{data, run, text};

/// The default (paper) plan made once: its folder, stdout and file.
struct Default {
    dir: tempfile::TempDir,
    stdout: String,
    plan: serde_json::Value,
}

fn default_plan() -> &'static Default {
    static PLAN: OnceLock<Default> = OnceLock::new();
    PLAN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let o = run(&["plan", "--out", "plan.json", "--render", "render"], dir.path());
        assert!(o.status.success(), "{}", text(&o.stderr));
        let plan = serde_json::from_str(&std::fs::read_to_string(dir.path().join("plan.json")).unwrap()).unwrap();
        Default {
            stdout: text(&o.stdout),
            dir,
            plan,
        }
    })
}

/// A quick plan of a given sequence (no search), written into `dir`.
const LIFT: [&str; 5] = ["--sequence", "0:1:R1R2,1:2:R1R2", "--grasp", "3", "--seed"];

fn lift_plan(dir: &Path) -> PathBuf {
    let o = run(
        &[
            &["plan", data("lift_only.json").to_str().unwrap()],
            &LIFT[..],
            &["1", "--out", "lift.json"],
        ]
        .concat(),
        dir,
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    dir.join("lift.json")
}

#[test]
fn grasps_and_sequences_are_numbered_from_zero_everywhere() {
    let d = default_plan();
    let search = &d.plan["search"];
    let chosen = search["chosen"].as_u64().unwrap() as usize;
    let grasp_of_chosen = search["sequences"][chosen]["grasp"].as_u64().unwrap();
    // stdout names the chosen sequence by its index in the file, with its grasp.
    let line = format!("sequence {chosen} (grasp {grasp_of_chosen}, chosen by the search)");
    assert!(d.stdout.contains(&line), "no `{line}` in:\n{}", d.stdout);
    assert_eq!(d.stdout.matches("chosen by the search").count(), 1);
    // The plan line states the grasp the written plan starts from.
    let plan_grasp = search["refinement"]["grasp"].as_u64().unwrap_or(grasp_of_chosen);
    assert!(
        d.stdout.contains(&format!("from initial grasp {plan_grasp}, cost")),
        "{}",
        d.stdout
    );
    // The graph numbers them alike: the chosen header line, one root per grasp.
    let graph = std::fs::read_to_string(d.dir.path().join("render/graph.svg")).unwrap();
    assert!(graph.contains(&format!(">sequence {chosen}: ")), "graph header");
    let chosen_line = graph.lines().find(|l| l.contains("class=\"sequence chosen\"")).unwrap();
    assert!(chosen_line.contains(&format!(">sequence {chosen}: ")), "{chosen_line}");
    for node in search["graph"]["nodes"].as_array().unwrap() {
        if node["parent"].is_null() {
            let root = format!(">grasp {} · 0 s<", node["grasp"]);
            assert!(graph.contains(&root), "graph lacks root label {root}");
        }
    }
}

#[test]
fn the_grasp_line_comes_after_the_search_and_states_the_real_criterion() {
    let d = default_plan();
    let out = &d.stdout;
    let last_sequence = out.rfind("\nsequence ").unwrap();
    let grasp_line = out.find("\ninitial grasp ").expect("an initial grasp line");
    assert!(
        grasp_line > last_sequence,
        "the grasp line is printed before the search:\n{out}"
    );
    let criterion = d.plan["initial_grasp"]["criterion"].as_str().unwrap();
    let rank = d.plan["search"]["refinement"]["grasp"].as_u64().unwrap();
    // The chosen plan's grasp is not rank 0 (the largest margin), and the
    // file says why it was chosen instead of claiming the largest margin.
    assert_ne!(rank, 0);
    assert!(criterion.starts_with(&format!("rank {rank} (0-based)")), "{criterion}");
    assert!(criterion.contains("cheapest"), "{criterion}");
    assert!(out.contains(&format!("why this grasp: {criterion}")));
}

/// Every number printed after the word `cost` is followed by its unit.
fn assert_costs_have_units(out: &str) {
    let mut seen = 0;
    for line in out.lines() {
        for (i, _) in line.match_indices("cost ") {
            let rest = &line[i + 5..];
            if rest.starts_with(|c: char| c.is_ascii_digit()) {
                seen += 1;
                let number_end = rest.find(' ').unwrap_or(rest.len());
                assert!(
                    rest[number_end..].starts_with(" N²·m²·s"),
                    "a cost without its unit: {line}"
                );
            }
        }
    }
    assert!(seen > 0, "no cost printed:\n{out}");
}

#[test]
fn costs_carry_units_and_no_empty_switching_list() {
    let d = default_plan();
    assert_costs_have_units(&d.stdout);
    let dir = tempfile::tempdir().unwrap();
    let o = run(
        &[
            "plan",
            data("lift_only.json").to_str().unwrap(),
            "--sequence",
            "0:2:R1R2",
            "-g",
            "3",
            "-o",
            "p.json",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(!out.contains("[]"), "{out}");
    assert!(out.contains("one segment, no switch"), "{out}");
    assert_costs_have_units(&out);
}

#[test]
fn short_flags_mean_the_long_ones() {
    let dir = tempfile::tempdir().unwrap();
    let long = lift_plan(dir.path());
    let o = run(
        &[
            "plan",
            data("lift_only.json").to_str().unwrap(),
            "--sequence",
            "0:1:R1R2,1:2:R1R2",
            "-g",
            "3",
            "-s",
            "1",
            "-o",
            "short.json",
            "-q",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(o.stdout.is_empty() && o.stderr.is_empty());
    assert_eq!(
        std::fs::read(long).unwrap(),
        std::fs::read(dir.path().join("short.json")).unwrap()
    );
}

#[test]
fn quiet_silences_every_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    let plan = lift_plan(dir.path());
    let plan = plan.to_str().unwrap();
    let lcp = data("bench/lcp_neg_n8.txt");
    let lift = data("lift_only.json");
    let cases: Vec<Vec<&str>> = vec![
        [
            &["plan", lift.to_str().unwrap()],
            &LIFT[..],
            &["1", "-o", "q.json", "-q"],
        ]
        .concat(),
        vec!["verify", plan, "-q"],
        vec!["verify", plan, "--quiet", "--report", "r.json"],
        vec!["render", plan, "-o", "render", "-q"],
        vec!["export", plan, "--csv", "csv", "--mjcf", "mj", "-q"],
        vec!["-q", "bench", "lemke", lcp.to_str().unwrap()],
    ];
    for args in cases {
        let o = run(&args, dir.path());
        assert!(o.status.success(), "{args:?}: {}", text(&o.stderr));
        assert!(o.stdout.is_empty(), "{args:?} printed: {}", text(&o.stdout));
    }
    assert!(dir.path().join("r.json").exists() && dir.path().join("render/graph.svg").exists());
    assert!(dir.path().join("csv/rollout.csv").exists() && dir.path().join("mj/scene.xml").exists());
}

#[test]
fn out_dash_writes_the_plan_and_nothing_else_on_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let file = lift_plan(dir.path());
    let o = run(
        &[
            &["plan", data("lift_only.json").to_str().unwrap()],
            &LIFT[..],
            &["1", "--out", "-"],
        ]
        .concat(),
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(
        o.stdout,
        std::fs::read(file).unwrap(),
        "stdout is exactly the plan file"
    );
    assert!(
        text(&o.stderr).contains("plan: R1R2 -> R1R2"),
        "the human text went to stderr"
    );
    assert!(!dir.path().join("-").exists());
}

#[test]
fn report_means_the_verifier_report_in_plan_and_verify() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(
        &[
            &["plan", data("lift_only.json").to_str().unwrap()],
            &LIFT[..],
            &["1", "-o", "p.json", "--report", "plan-report.json"],
        ]
        .concat(),
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("p.json: PASSED") && out.contains("realised modes:"),
        "plan --report prints the verdict:\n{out}"
    );
    let o = run(
        &["verify", "p.json", "--report", "verify-report.json", "-q"],
        dir.path(),
    );
    assert!(o.status.success());
    let a: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("plan-report.json")).unwrap()).unwrap();
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("verify-report.json")).unwrap()).unwrap();
    assert_eq!(a, b, "plan --report and verify --report write the same report");
    // `--report -` puts the report on stdout and the verdict on stderr.
    let o = run(&["verify", "p.json", "--report", "-"], dir.path());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("stdout is the JSON report");
    assert_eq!(v, b);
    assert!(text(&o.stderr).contains("PASSED"));
    // The old meaning (a folder of pictures) is refused with the new flag's name.
    std::fs::create_dir(dir.path().join("pics")).unwrap();
    let o = run(
        &[
            &["plan", data("lift_only.json").to_str().unwrap()],
            &LIFT[..],
            &["1", "--report", "pics"],
        ]
        .concat(),
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("--render DIR"), "{}", text(&o.stderr));
}

#[test]
fn a_scenario_given_as_plan_and_a_plan_given_as_scenario_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["verify", data("disk.json").to_str().unwrap()], dir.path());
    assert_eq!(o.status.code(), Some(2));
    let e = text(&o.stderr);
    assert!(
        e.contains("this is a scenario, not a plan") && !e.contains("unknown field"),
        "{e}"
    );
    let plan = lift_plan(dir.path());
    for args in [
        vec!["plan", plan.to_str().unwrap()],
        vec!["render", data("disk.json").to_str().unwrap()],
    ] {
        let o = run(&args, dir.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = text(&o.stderr);
        assert!(
            e.contains("not a scenario") || e.contains("not a plan"),
            "{args:?}: {e}"
        );
    }
}

#[test]
fn an_infeasible_plan_says_what_to_change() {
    // The paper task with a smaller object, 0.26 × 0.20 m: the fingers run
    // into each other.
    let mut scenario: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("paper_2002.json")).unwrap()).unwrap();
    scenario["object"]["shape"]["semi_axes_m"] = serde_json::json!([0.13, 0.10]);
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("small.json"), scenario.to_string()).unwrap();
    let o = run(&["plan", "small.json", "-o", "small.plan.json"], dir.path());
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    assert!(!dir.path().join("small.plan.json").exists());
    let e = text(&o.stderr);
    let stuck = e
        .lines()
        .find(|l| l.contains("stuck: the furthest subgoal is t = "))
        .unwrap_or_else(|| panic!("{e}"));
    assert!(
        stuck.contains("grasp ") && stuck.contains(" to "),
        "time, grasp and segments: {stuck}"
    );
    let cause = e
        .lines()
        .find(|l| l.contains("dominant cause: "))
        .unwrap_or_else(|| panic!("{e}"));
    // The dominant cause is the table's largest row.
    let out = text(&o.stdout);
    let top = out
        .lines()
        .nth(2)
        .unwrap()
        .split_whitespace()
        .skip(1)
        .collect::<Vec<_>>()
        .join(" ");
    assert!(cause.contains(&top), "{cause} vs the table's top row {top}");
    assert!(e.contains("what to change: a larger object"), "{e}");
    assert!(e.contains("budget: "), "{e}");
    assert!(e.contains("the table counts failed runs, not tries"), "{e}");
    // With --quiet only the error line remains.
    let o = run(&["plan", "small.json", "-q"], dir.path());
    assert_eq!(o.status.code(), Some(1));
    assert!(o.stdout.is_empty());
    assert_eq!(text(&o.stderr).lines().count(), 1, "{}", text(&o.stderr));
}

#[test]
fn export_csv_and_verify_series_give_the_rollout_with_units() {
    let dir = tempfile::tempdir().unwrap();
    let plan_path = lift_plan(dir.path());
    let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
    let o = run(&["export", "lift.json", "--csv", "csv"], dir.path());
    assert!(o.status.success(), "{}", text(&o.stderr));
    let csv = std::fs::read_to_string(dir.path().join("csv/rollout.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "t_s",
        "object_x_m",
        "object_z_m",
        "object_phi_rad",
        "theta_1.1_rad",
        "tau_2.2_n_m",
        "f_n_1.2_n",
        "mode",
    ] {
        assert!(header.contains(&col), "no column {col}: {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let steps = plan["tau"].as_array().unwrap().len();
    assert_eq!(rows.len(), steps + 1, "one row per state");
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    // The first row is the plan's initial state, its forces the planned ones.
    let theta0 = plan["initial_state"]["joint_angles_rad"][0].as_f64().unwrap();
    assert_eq!(rows[0][col("theta_1.1_rad")].parse::<f64>().unwrap(), theta0);
    let c0 = &plan["states"][0]["contacts"][0];
    let body = format!(
        "{}.{}",
        c0["finger"].as_u64().unwrap() + 1,
        c0["link"].as_u64().unwrap() + 1
    );
    let f_n: f64 = rows[0][col(&format!("f_n_{body}_n"))].parse().unwrap();
    let planned = c0["f_n"].as_f64().unwrap();
    assert!(
        (f_n - planned).abs() <= 1e-6 * planned.abs(),
        "rollout f_N {f_n} vs planned {planned}"
    );
    // Times on the step grid, increasing.
    let dt = plan["dt_s"].as_f64().unwrap();
    for (k, r) in rows.iter().enumerate() {
        let t: f64 = r[col("t_s")].parse().unwrap();
        assert!((t - k as f64 * dt).abs() < 1e-9);
    }
    // verify --series carries the same series in the JSON report.
    let o = run(&["verify", "lift.json", "--series", "--json"], dir.path());
    assert!(o.status.success());
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let samples = report["series"]["samples"].as_array().unwrap();
    assert_eq!(samples.len(), steps + 1);
    let last = samples.last().unwrap();
    let last_row = rows.last().unwrap();
    assert_eq!(
        last["object"][0].as_f64().unwrap(),
        last_row[col("object_x_m")].parse::<f64>().unwrap()
    );
    // Without --series the report stays as it was.
    let o = run(&["verify", "lift.json", "--json"], dir.path());
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(report.get("series").is_none());
}
