//! Criterion benchmarks of the numerical kernels and the paper workload:
//! one Lemke solve by size (the shared LCP sets, skipped when absent), the
//! P-matrix test by size, one inverse-problem instant, one forward verifier
//! step, a whole verify of the paper plan and a whole plan of the paper
//! scenario. `cargo bench --bench kernels`.
use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use wholearm::bench::parse_lcp_set;
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{PAPER_SCENARIO_JSON, Scenario};
use wholearm_planner::initial_grasp::{GraspCandidate, initial_grasps};
use wholearm_planner::model::Model;
use wholearm_planner::planner;
use wholearm_planner::sequence::{SegmentSpec, run_one};
use wholearm_planner::trajectory::NominalTrajectory;
use wholearm_verify::forward::{Forward, ForwardOptions, StateRef};
use wholearm_verify::lemke::Lemke;
use wholearm_verify::pmatrix::pmatrix_test;
use wholearm_verify::{VerifySettings, verify_plan};

/// Where the shared LCP sets live, relative to the crate.
const LCP_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/bench");

fn lemke(c: &mut Criterion) {
    let mut group = c.benchmark_group("lemke");
    for n in [4, 8, 16, 32] {
        let path = format!("{LCP_DIR}/lcp_neg_n{n}.txt");
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e} (the set ships in data/bench)"));
        let (_, problems) = parse_lcp_set(&text).expect("a well-formed LCP set");
        let mut solver = Lemke::new(n);
        let mut i = 0;
        group.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| {
                let (m, q) = &problems[i % problems.len()];
                i += 1;
                black_box(solver.solve(black_box(m), black_box(q)))
            })
        });
    }
    group.finish();
}

fn pmatrix(c: &mut Criterion) {
    let mut group = c.benchmark_group("pmatrix");
    for n in [2, 4, 6, 8, 12] {
        // Diagonally dominant with a skew part: a P-matrix, every minor visited.
        let a = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                2.0 + i as f64 * 0.1
            } else {
                0.3 * ((i * 7 + j * 3) % 5) as f64 / 5.0 - 0.1 * (i as f64 - j as f64).signum()
            }
        });
        group.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| black_box(pmatrix_test(black_box(&a))))
        });
    }
    group.finish();
}

/// The paper scenario, its grasps and its plan (planned once).
struct Paper {
    scenario: Scenario,
    model: Model,
    grasps: Vec<GraspCandidate>,
    segments: Vec<SegmentSpec>,
    grasp: usize,
    plan: Plan,
}

fn paper() -> Paper {
    let scenario = Scenario::from_json(PAPER_SCENARIO_JSON).expect("valid");
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).expect("a grasp");
    let (report, chosen) = planner::plan(&model, &scenario, &grasps, |_| {});
    let chosen = chosen.expect("the paper task plans");
    let plan = planner::chosen_plan(&model, &scenario, &grasps, &report, &chosen).expect("reruns");
    Paper {
        scenario,
        model,
        grasps,
        segments: chosen.segments,
        grasp: chosen.grasp,
        plan,
    }
}

fn workload(c: &mut Criterion) {
    let p = paper();
    let nominal = NominalTrajectory::new(&p.scenario.task, p.scenario.planner.nominal);
    let start = p.grasps[p.grasp].state(p.scenario.task.start.to_q());
    let first = &p.segments[0];
    // One instant: a one-step segment at the start of the first segment
    // (pass 1 and pass 2 of the inverse problem for one step).
    let steps = 100;
    let spec = SegmentSpec::new(first.k0, first.k0 + steps, first.mode.clone());
    c.bench_function("inverse/instant (100-step segment / 100)", |b| {
        b.iter_custom(|iters| {
            let t = std::time::Instant::now();
            for _ in 0..iters {
                black_box(run_one(&p.model, &p.scenario, &nominal, &spec, &start).expect("feasible"));
            }
            t.elapsed() / steps as u32
        })
    });

    let mut fw = Forward::new(wholearm_verify::world::Model::new(&p.scenario));
    let s = &p.plan.initial_state;
    let opts = ForwardOptions {
        gap_omega_rad_s: 50.0,
        slip_gain_per_s: 1.0 / p.plan.dt_s,
        ..ForwardOptions::default()
    };
    c.bench_function("verify/forward step", |b| {
        b.iter(|| black_box(fw.instant(StateRef::of(s), &p.plan.tau[0], &opts, &[], Some(p.plan.dt_s))))
    });

    c.bench_function("verify/paper plan", |b| {
        b.iter(|| black_box(verify_plan(black_box(&p.plan), &VerifySettings::default())))
    });

    let mut slow = c.benchmark_group("plan");
    slow.sample_size(10).measurement_time(Duration::from_secs(20));
    slow.bench_function("paper scenario", |b| {
        b.iter(|| black_box(planner::plan(&p.model, &p.scenario, &p.grasps, |_| {})))
    });
    slow.finish();
}

criterion_group!(benches, lemke, pmatrix, workload);
criterion_main!(benches);
