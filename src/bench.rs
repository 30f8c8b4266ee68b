//! Figures for `wholearm bench`: Lemke's method on the shared LCP sets, and
//! the paper workload (plan, inverse instants, verify, memory).
//!
//! No file I/O and no printing: [`bench_lemke_text`] takes the text of an
//! LCP set, [`bench_paper`] runs the built-in paper scenario; both return
//! figures, which the CLI prints. The one thing read from the system is the
//! peak resident set size (`VmHWM` of `/proc/self/status`, Linux only).
//!
//! LCP set format (`data/bench/lcp_*.txt`): first line `n count`, then
//! per problem one line with `M` row by row (n² numbers) and one line with
//! `q` (n numbers).

use std::fmt;
use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector};
use wholearm_formats::scenario::Scenario;
use wholearm_planner::pipeline::{PlanFailure, PlanRequest, plan_scenario};
use wholearm_verify::lemke::{LcpStatus, Lemke};
use wholearm_verify::{VerifySettings, verify_plan};

/// Timing target per problem: repeat a solve until this much time has passed
/// (so that sub-microsecond solves are resolved by `Instant`).
const MIN_SAMPLE: Duration = Duration::from_micros(50);

/// Figures of one LCP set.
#[derive(Debug, Clone, PartialEq)]
pub struct LemkeFigures {
    /// Problem size n.
    pub n: usize,
    /// Number of problems.
    pub count: usize,
    /// Median µs per solve over the problems.
    pub median_us: f64,
    /// 10th percentile µs per solve.
    pub p10_us: f64,
    /// 90th percentile µs per solve.
    pub p90_us: f64,
    /// Largest `Σ |zᵢ wᵢ|` of a returned solution.
    pub worst_complementarity: f64,
    /// Problems not `Solved` (every `Solved` one passed the solution check).
    pub unsolved: usize,
}

impl fmt::Display for LemkeFigures {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "n = {:>2}: {} problems, median {:.3} us, p10 {:.3} us, p90 {:.3} us per solve; worst complementarity {:.2e}; unsolved {}",
            self.n, self.count, self.median_us, self.p10_us, self.p90_us, self.worst_complementarity, self.unsolved
        )
    }
}

/// One problem of an LCP set: `(M, q)`.
pub type LcpProblem = (DMatrix<f64>, DVector<f64>);

/// Parse an LCP set (see the module doc): `(n, problems)`.
pub fn parse_lcp_set(text: &str) -> Result<(usize, Vec<LcpProblem>), String> {
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    let header = lines.next().ok_or("empty LCP set")?;
    let head: Vec<usize> = header
        .split_whitespace()
        .map(|t| {
            t.parse()
                .map_err(|_| format!("header '{header}': '{t}' is not a count"))
        })
        .collect::<Result<_, _>>()?;
    let [n, count] = head[..] else {
        return Err(format!("header '{header}': expected 'n count'"));
    };
    let numbers = |line: Option<&str>, want: usize, what: &str, i: usize| -> Result<Vec<f64>, String> {
        let line = line.ok_or_else(|| format!("problem {}: missing {what} line", i + 1))?;
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|t| {
                t.parse()
                    .map_err(|_| format!("problem {}: {what}: '{t}' is not a number", i + 1))
            })
            .collect::<Result<_, _>>()?;
        if v.len() != want {
            return Err(format!(
                "problem {}: {what} has {} numbers, expected {want}",
                i + 1,
                v.len()
            ));
        }
        Ok(v)
    };
    let mut problems = Vec::with_capacity(count);
    for i in 0..count {
        let m = numbers(lines.next(), n * n, "M", i)?;
        let q = numbers(lines.next(), n, "q", i)?;
        problems.push((DMatrix::from_row_slice(n, n, &m), DVector::from_vec(q)));
    }
    Ok((n, problems))
}

/// The `p`-th percentile (0–100) of sorted `v` by linear interpolation.
fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let x = p / 100.0 * (v.len() - 1) as f64;
    let (i, frac) = (x.floor() as usize, x - x.floor());
    if i + 1 < v.len() {
        v[i] * (1.0 - frac) + v[i + 1] * frac
    } else {
        v[i]
    }
}

/// Solve every problem of an LCP set with one reused [`Lemke`] solver
/// ([`Lemke::solve_in_place`], the call the verifier makes: every solution
/// checked, `z` and `w` left in the solver), timing each solve (repeated
/// until [`MIN_SAMPLE`] has passed). Errors name the malformed line.
pub fn bench_lemke_text(text: &str) -> Result<LemkeFigures, String> {
    let (n, problems) = parse_lcp_set(text)?;
    let mut lemke = Lemke::new(n);
    let mut times = Vec::with_capacity(problems.len());
    let (mut worst, mut unsolved) = (0.0_f64, 0);
    for (M, q) in &problems {
        let sol = lemke.solve(M, q);
        if sol.status == LcpStatus::Solved {
            worst = worst.max(sol.residual.complementarity);
        } else {
            unsolved += 1;
        }
        let started = Instant::now();
        let mut reps = 0u32;
        while started.elapsed() < MIN_SAMPLE || reps == 0 {
            std::hint::black_box(lemke.solve_in_place(std::hint::black_box(M), std::hint::black_box(q)));
            std::hint::black_box(lemke.z());
            reps += 1;
        }
        times.push(started.elapsed().as_secs_f64() * 1e6 / f64::from(reps));
    }
    times.sort_by(f64::total_cmp);
    Ok(LemkeFigures {
        n,
        count: problems.len(),
        median_us: percentile(&times, 50.0),
        p10_us: percentile(&times, 10.0),
        p90_us: percentile(&times, 90.0),
        worst_complementarity: worst,
        unsolved,
    })
}

/// Figures of the paper workload.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperFigures {
    /// Initial-grasp search plus planner search plus the rerun of the chosen
    /// sequence into a plan (what `wholearm plan` does, without file I/O), s.
    pub plan_s: f64,
    /// Segment tries of the search per second of search.
    pub segments_per_s: f64,
    /// Segment tries of the search.
    pub segment_tries: usize,
    /// Inverse-problem instants per second, measured on running the chosen
    /// sequence into its plan.
    pub inverse_instants_per_s: f64,
    /// Wall time of `verify_plan` on the plan, s.
    pub verify_s: f64,
    /// Verifier µs per step.
    pub verify_us_per_step: f64,
    /// Steps of the plan.
    pub steps: usize,
    /// Whether the plan verified.
    pub verified: bool,
    /// Wall time of the closed loop alone over 200 Monte Carlo worlds of the
    /// paper scenario's declared uncertainty (`verify --monte-carlo 200`
    /// without its open-loop half), s.
    pub monte_carlo_closed_s: f64,
    /// Wall time of the whole `--monte-carlo 200` verdict (sampling, open
    /// and closed loop), s.
    pub monte_carlo_s: f64,
    /// Closed-loop success rate of those 200 worlds.
    pub monte_carlo_closed_success: f64,
    /// Peak resident set size, KiB (`None` where `/proc` is unavailable).
    pub peak_kib: Option<u64>,
    /// Set when no plan was found (then the later figures are zero).
    pub error: Option<String>,
}

impl fmt::Display for PaperFigures {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(e) = &self.error {
            writeln!(f, "error: {e}")?;
        }
        writeln!(f, "plan wall time:          {:.3} s", self.plan_s)?;
        writeln!(
            f,
            "segment evaluations:     {:.0} /s ({} tries)",
            self.segments_per_s, self.segment_tries
        )?;
        writeln!(f, "inverse instants:        {:.0} /s", self.inverse_instants_per_s)?;
        writeln!(
            f,
            "verify wall time:        {:.3} ms ({} steps, {})",
            self.verify_s * 1e3,
            self.steps,
            if self.verified { "passed" } else { "FAILED" }
        )?;
        writeln!(f, "verify per step:         {:.3} us", self.verify_us_per_step)?;
        writeln!(
            f,
            "monte carlo 200 closed:  {:.3} s (success {:.3}); with open loop {:.3} s",
            self.monte_carlo_closed_s, self.monte_carlo_closed_success, self.monte_carlo_s
        )?;
        match self.peak_kib {
            Some(k) => write!(f, "peak memory (VmHWM):     {:.1} MiB", k as f64 / 1024.0),
            None => write!(f, "peak memory (VmHWM):     unavailable"),
        }
    }
}

/// Peak resident set size of this process, KiB, from `/proc/self/status`.
fn peak_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

impl PaperFigures {
    /// Figures of a run that stopped at `error`, with the peak memory.
    fn stopped(error: String) -> PaperFigures {
        PaperFigures {
            plan_s: 0.0,
            segments_per_s: 0.0,
            segment_tries: 0,
            inverse_instants_per_s: 0.0,
            verify_s: 0.0,
            verify_us_per_step: 0.0,
            steps: 0,
            verified: false,
            monte_carlo_closed_s: 0.0,
            monte_carlo_s: 0.0,
            monte_carlo_closed_success: 0.0,
            peak_kib: peak_kib(),
            error: Some(error),
        }
    }
}

/// Run the paper workload on the built-in scenario (the pipeline of
/// `wholearm plan`, then `verify_plan`, then the Monte Carlo verdict) and
/// time its stages.
pub fn bench_paper() -> PaperFigures {
    let scenario = Scenario::paper();
    let planned = match plan_scenario(&scenario, PlanRequest::Search, |_| {}) {
        Ok(planned) => planned,
        Err(PlanFailure::NoSequence(report)) => {
            let mut fig = PaperFigures::stopped("no complete sequence found".into());
            fig.segment_tries = report.segment_tries;
            return fig;
        }
        Err(e) => return PaperFigures::stopped(e.to_string()),
    };
    let times = planned.times;
    let search = planned
        .plan
        .search
        .as_ref()
        .expect("a searched plan holds its search report");
    let started = Instant::now();
    let verdict = verify_plan(&planned.plan, &VerifySettings::default());
    let verify_s = started.elapsed().as_secs_f64();
    let mut fig = PaperFigures {
        plan_s: times.grasps_s + times.search_s + times.run_s,
        segments_per_s: search.segment_tries as f64 / times.search_s,
        segment_tries: search.segment_tries,
        inverse_instants_per_s: planned.run.steps.len() as f64 / times.run_s,
        verify_s,
        verify_us_per_step: verify_s * 1e6 / verdict.steps.max(1) as f64,
        steps: verdict.steps,
        verified: verdict.passed,
        monte_carlo_closed_s: 0.0,
        monte_carlo_s: 0.0,
        monte_carlo_closed_success: 0.0,
        peak_kib: None,
        error: None,
    };
    bench_monte_carlo(&planned.plan, &mut fig);
    fig.peak_kib = peak_kib();
    fig
}

/// The Monte Carlo figures of [`PaperFigures`]: 200 worlds of the plan's
/// declared uncertainty, closed loop alone, then the whole verdict.
fn bench_monte_carlo(plan: &wholearm_formats::plan::Plan, fig: &mut PaperFigures) {
    use wholearm_verify::monte_carlo::{execute_all, monte_carlo, sample_worlds};
    let Some(uncertainty) = plan.scenario.uncertainty.clone() else {
        return;
    };
    let Ok(factory) = crate::robust::planner_controller(plan, Default::default()) else {
        return;
    };
    let settings = VerifySettings {
        substeps: wholearm_verify::monte_carlo::MONTE_CARLO_SUBSTEPS,
        ..VerifySettings::default()
    };
    let started = Instant::now();
    let worlds = sample_worlds(plan, &uncertainty, 200, 1);
    let closed = execute_all(plan, &worlds, Some(&factory), &settings);
    fig.monte_carlo_closed_s = started.elapsed().as_secs_f64();
    fig.monte_carlo_closed_success = closed.iter().filter(|o| o.success).count() as f64 / closed.len() as f64;
    let started = Instant::now();
    let _ = monte_carlo(plan, &uncertainty, 200, 1, Some(&factory), &settings);
    fig.monte_carlo_s = started.elapsed().as_secs_f64();
}
