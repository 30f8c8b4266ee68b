//! Scaling driver (ignored by default; speed is measured, not asserted):
//! plan and verify time of the paper task against the horizon, the step, the
//! number of fingers and of links per finger.
//! `cargo test --release --test scaling -- --ignored --nocapture`

use std::time::Instant;

use wholearm_formats::scenario::{LinkRef, PAPER_SCENARIO_JSON, Scenario};
use wholearm_planner::pipeline::{PlanFailure, PlanRequest, plan_scenario};
use wholearm_verify::{VerifySettings, verify_plan};

/// `(plan s, steps, verify ms, verified)` or why there is no plan.
fn run(scenario: &Scenario) -> Result<(f64, usize, f64, bool, usize), String> {
    scenario.validate().map_err(|e| format!("invalid: {e}"))?;
    let t = Instant::now();
    let planned = plan_scenario(scenario, PlanRequest::Search, |_| {}).map_err(|e| match e {
        PlanFailure::NoSequence(report) => format!(
            "no plan ({} tries, furthest {:.3} s)",
            report.segment_tries, report.furthest_time_s
        ),
        e => e.to_string(),
    })?;
    let plan = planned.plan;
    let segment_tries = plan.search.as_ref().map_or(0, |r| r.segment_tries);
    let plan_s = t.elapsed().as_secs_f64();
    let v = Instant::now();
    let verdict = verify_plan(&plan, &VerifySettings::default());
    Ok((
        plan_s,
        verdict.steps,
        v.elapsed().as_secs_f64() * 1e3,
        verdict.passed,
        segment_tries,
    ))
}

fn row(label: &str, scenario: &Scenario) {
    match run(scenario) {
        Ok((p, n, v, ok, tries)) => println!(
            "| {label} | {n} | {p:.2} | {tries} | {v:.1} | {:.2} | {} |",
            v * 1e3 / n as f64,
            if ok { "passed" } else { "FAILED" }
        ),
        Err(e) => println!("| {label} | - | - | - | - | - | {e} |"),
    }
}

#[test]
#[ignore]
fn scaling_table() {
    let paper = Scenario::from_json(PAPER_SCENARIO_JSON).expect("valid");
    println!("| case | steps | plan s | segment tries | verify ms | verify us/step | verdict |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for duration in [1.0, 2.0, 4.0] {
        let mut s = paper.clone();
        s.task.duration_s = duration;
        row(&format!("horizon {duration} s, dt 1 ms"), &s);
    }
    for dt in [2e-3, 5e-4] {
        let mut s = paper.clone();
        s.planner.dt_s = dt;
        row(&format!("horizon 2 s, dt {} ms", dt * 1e3), &s);
    }
    // Extra fingers based past the palm's ends (the palm is extended to
    // them), free of the object: 3 and 4 fingers, 6 and 8 joints.
    for extra in [&[0.3][..], &[-0.3, 0.3][..]] {
        let mut s = paper.clone();
        for &x in extra {
            let mut f = paper.fingers[0].clone();
            f.base_m = [x, 0.0];
            s.fingers.push(f);
        }
        s.fingers.sort_by(|a, b| a.base_m[0].total_cmp(&b.base_m[0]));
        s.palm.from_m = s.fingers[0].base_m;
        s.palm.to_m = s.fingers[s.fingers.len() - 1].base_m;
        // The initial contacts stay the paper fingers' last links.
        let first = s
            .fingers
            .iter()
            .position(|f| f.base_m[0] == -0.1)
            .expect("the paper's left finger");
        s.task.initial_contacts = vec![
            LinkRef { finger: first, link: 1 },
            LinkRef {
                finger: first + 1,
                link: 1,
            },
        ];
        row(&format!("{} fingers x 2 links", s.fingers.len()), &s);
    }
    let mut s = paper.clone();
    for f in &mut s.fingers {
        let mut l = f.links[0].clone();
        l.length_m = 0.2;
        l.mass_kg = 0.333;
        l.inertia_kg_m2 = 1.11e-3;
        f.links = vec![l.clone(), l.clone(), l];
    }
    s.task.initial_contacts = vec![LinkRef { finger: 0, link: 2 }, LinkRef { finger: 1, link: 2 }];
    row("2 fingers x 3 links (0.2 m each)", &s);
}

#[test]
#[ignore]
fn bench_figures() {
    for n in [4, 8, 16, 32] {
        let path = format!("{}/data/bench/lcp_neg_n{n}.txt", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        println!("{}", wholearm::bench::bench_lemke_text(&text).expect("well-formed"));
    }
    println!("{}", wholearm::bench::bench_paper());
}
