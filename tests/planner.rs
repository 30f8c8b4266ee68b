//! The randomized planner on the paper scenario: determinism, every planned
//! instant re-checked against (12) and (22)–(28) by this test's own code,
//! honest infeasibility, and the graph's serde round trip.
#![allow(non_snake_case)]

use std::path::Path;
use std::process::Command;

use nalgebra::{DMatrix, DVector, Vector3};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Scenario;
use wholearm_planner::contact_mode::ContactKind;
use wholearm_planner::geometry::{contact_kinematics, contact_side};
use wholearm_planner::initial_grasp::initial_grasps;
use wholearm_planner::model::Model;
use wholearm_planner::planner::{SearchReport, plan};
use wholearm_planner::sequence::run_sequence;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wholearm"))
}

fn plan_with_threads(dir: &Path, out: &str, threads: &str) -> Vec<u8> {
    let o = bin()
        .args(["plan", "--quiet", "--out", out])
        .env("RAYON_NUM_THREADS", threads)
        .current_dir(dir)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(dir.join(out)).unwrap()
}

#[test]
fn same_seed_same_plan_bytes_whatever_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    let a = plan_with_threads(dir.path(), "a.json", "1");
    let b = plan_with_threads(dir.path(), "b.json", "2");
    assert!(a == b, "the plan depends on the thread count");
    let p = Plan::from_json(std::str::from_utf8(&a).unwrap()).unwrap();
    let report: SearchReport = p.search.clone().expect("the plan holds its search report");
    // Round trip: the typed plan, search report included, writes the file's bytes again.
    let again = serde_json::to_string_pretty(&p).unwrap() + "\n";
    assert!(
        again.as_bytes() == a.as_slice(),
        "the plan does not keep its bytes through the formats"
    );
    let chosen = report.chosen.expect("a sequence was chosen");
    // The plan is the refined sequence (refinement is on by default).
    let refined = report.refinement.as_ref().expect("refinement ran");
    assert_eq!(
        refined.modes,
        p.segments.iter().map(|s| s.mode.clone()).collect::<Vec<_>>()
    );
    assert_eq!(refined.cost_before, report.sequences[chosen].cost);
    assert!(report.sequences.iter().all(|s| s.cost >= report.sequences[chosen].cost));
    assert_eq!(report.graph.nodes.len(), report.graph.edges.len() + report.grasps_tried);
    for e in &report.graph.edges {
        assert_eq!(report.graph.nodes[e.to].parent, Some(e.from));
    }
}

/// Every principal minor of `a`, by its own determinant.
fn min_principal_minor(a: &DMatrix<f64>) -> f64 {
    let n = a.nrows();
    let mut best = f64::INFINITY;
    for mask in 1u32..(1 << n) {
        let idx: Vec<usize> = (0..n).filter(|i| mask & (1 << i) != 0).collect();
        let sub = DMatrix::from_fn(idx.len(), idx.len(), |r, c| a[(idx[r], idx[c])]);
        best = best.min(sub.determinant());
    }
    best
}

fn relative_rank_margin(m: &DMatrix<f64>, want: usize) -> f64 {
    let mut s: Vec<f64> = m.singular_values().iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    if s.len() < want { 0.0 } else { s[want - 1] / s[0] }
}

#[test]
fn every_planned_instant_satisfies_the_conditions() {
    let scenario = Scenario::paper();
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
    let (_, chosen) = plan(&model, &scenario, &grasps, |_| {});
    let chosen = chosen.expect("the paper task is planned");
    let run = run_sequence(&model, &scenario, chosen.start(&grasps), &chosen.segments).unwrap();
    let mu = scenario.friction;
    let mu_r = scenario.planner.rolling_friction_margin * mu;
    let mo = model.object_mass_matrix();
    let go = model.object_gravity();
    let mut worst_minor = f64::INFINITY;
    for step in &run.steps {
        // The instant is solved at mid-step (the planner's `inverse` module):
        // its forces and accelerations are those of the mid-step state.
        let st = &step.mid;
        let nr = step.contacts.iter().filter(|c| c.kind == ContactKind::Rolling).count();
        let ns = step.contacts.len() - nr;
        let k = 2 * nr + ns;
        // (22), (23) in 2D.
        assert!(
            nr + ns <= model.n_joints && (3..=model.n_joints).contains(&k),
            "t = {}: counts",
            step.t
        );
        let mut G_A = DMatrix::zeros(3, k);
        let mut G_Amu = DMatrix::zeros(3, k);
        let mut J_A = DMatrix::zeros(k, model.n_joints);
        let mut J_Amu = DMatrix::zeros(k, model.n_joints);
        let mut f = DVector::zeros(k);
        let mut row = 0;
        for c in &step.contacts {
            let side = contact_side(&model, c.link, st.q, &st.theta);
            let kc = contact_kinematics(&model, c.link, side, st.q, st.q_dot, &st.theta, &st.theta_dot);
            let len = model.link(c.link).length;
            assert!(
                kc.s >= 0.0 && kc.s <= len,
                "t = {}: contact off link {:?}",
                step.t,
                c.link
            );
            assert!(kc.gap.abs() < 1e-4, "t = {}: gap {}", step.t, kc.gap);
            assert!(c.f_n >= 0.0, "t = {}: tensile contact", step.t);
            G_A.set_column(row, &kc.g_n);
            J_A.set_row(row, &kc.j_n.transpose());
            f[row] = c.f_n;
            match c.kind {
                ContactKind::Rolling => {
                    assert!(
                        c.f_t.abs() <= mu_r * c.f_n * (1.0 + 1e-9) + 1e-12,
                        "t = {}: outside the cone: {} vs {}",
                        step.t,
                        c.f_t.abs(),
                        mu_r * c.f_n
                    );
                    G_Amu.set_column(row, &kc.g_n);
                    J_Amu.set_row(row, &kc.j_n.transpose());
                    G_A.set_column(row + 1, &kc.g_t);
                    G_Amu.set_column(row + 1, &kc.g_t);
                    J_A.set_row(row + 1, &kc.j_t.transpose());
                    J_Amu.set_row(row + 1, &kc.j_t.transpose());
                    f[row + 1] = c.f_t;
                    row += 2;
                }
                ContactKind::Sliding => {
                    assert!(
                        (c.f_t.abs() - mu * c.f_n).abs() < 1e-9 * (1.0 + c.f_n),
                        "t = {}: sliding off the cone",
                        step.t
                    );
                    // f_T opposes the relative sliding velocity where it is clear of zero.
                    if kc.v_t.abs() > 1e-6 {
                        assert!(c.f_t * kc.v_t < 0.0, "t = {}: friction does not oppose sliding", step.t);
                    }
                    let u = if c.f_n > 0.0 { c.f_t / c.f_n } else { 0.0 };
                    G_Amu.set_column(row, &(kc.g_n + kc.g_t * u));
                    J_Amu.set_row(row, &(&kc.j_n + &kc.j_t * u).transpose());
                    row += 1;
                }
            }
        }
        // (12): the object's planned acceleration is produced by the forces.
        let residual = mo * Vector3::from(step.q_ddot) - go - &G_Amu * &f;
        assert!(
            residual.norm() < 1e-8 * (1.0 + (go.norm())),
            "t = {}: (12) residual {}",
            step.t,
            residual.norm()
        );
        // (24)–(27).
        for (name, m, want) in [
            ("J_A", &J_A, k),
            ("J_Amu", &J_Amu, k),
            ("G_A", &G_A, 3),
            ("G_Amu", &G_Amu, 3),
        ] {
            let margin = relative_rank_margin(m, want);
            assert!(margin > 1e-6, "t = {}: rank of {name}: {margin:e}", step.t);
        }
        // (28): A is a P-matrix.
        let ma_inv = model.mass_matrix(&st.theta).try_inverse().unwrap();
        let mo_inv = DMatrix::from_diagonal(&DVector::from_vec(vec![
            1.0 / mo[(0, 0)],
            1.0 / mo[(1, 1)],
            1.0 / mo[(2, 2)],
        ]));
        let a = G_A.transpose() * mo_inv * &G_Amu + &J_A * ma_inv * J_Amu.transpose();
        let minor = min_principal_minor(&a);
        worst_minor = worst_minor.min(minor);
        assert!(minor > 0.0, "t = {}: A not a P-matrix (minor {minor:e})", step.t);
    }
    eprintln!(
        "{} instants re-checked; smallest principal minor of A {worst_minor:.3e}",
        run.steps.len()
    );
    assert_eq!(run.steps.len(), scenario.n_steps());
}

#[test]
fn frictionless_task_exits_1_with_a_failure_table_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut s: serde_json::Value = serde_json::from_str(wholearm_formats::scenario::PAPER_SCENARIO_JSON).unwrap();
    s["friction"] = serde_json::json!(0.0);
    let path = dir.path().join("mu0.json");
    std::fs::write(&path, s.to_string()).unwrap();
    let o = bin()
        .args(["plan", path.to_str().unwrap(), "--out", "p.json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stdout.contains("failure table") && stdout.contains("friction cones"),
        "{stdout}"
    );
    assert!(
        stderr.contains("infeasible") && stderr.contains("furthest time"),
        "{stderr}"
    );
    assert!(!dir.path().join("p.json").exists());
}

#[test]
fn tiny_budget_exits_1_with_the_furthest_time() {
    let dir = tempfile::tempdir().unwrap();
    let mut s: serde_json::Value = serde_json::from_str(wholearm_formats::scenario::PAPER_SCENARIO_JSON).unwrap();
    s["planner"]["max_expansions"] = serde_json::json!(1);
    s["planner"]["max_draws"] = serde_json::json!(1);
    s["planner"]["grasp_candidates"] = serde_json::json!(1);
    s["planner"]["goal_bias"] = serde_json::json!(1.0);
    let path = dir.path().join("tiny.json");
    std::fs::write(&path, s.to_string()).unwrap();
    let o = bin()
        .args(["plan", path.to_str().unwrap(), "--out", "p.json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    // One draw straight to the goal from the best grasp fails (a first link comes to touch the object).
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stdout));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("failure table (failed runs by cause, bisection runs included; 3 segment tries, 1 expansions, 1 initial grasps)"),
        "{stdout}"
    );
    // The diagnosis names the exhausted budget as the limit.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("budget: exhausted (1 expansions over 1 initial grasps"),
        "{stderr}"
    );
    assert!(!dir.path().join("p.json").exists());
}
