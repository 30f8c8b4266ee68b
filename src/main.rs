//! The `wholearm` command line. Only this file reads and writes files, prints,
//! and chooses exit codes: 0 success, 1 the plan or verification failed,
//! 2 bad input.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{PAPER_SCENARIO_JSON, Scenario};
use wholearm_formats::search::SearchReport;
use wholearm_planner::initial_grasp::GraspError;
use wholearm_planner::pipeline::{PlanFailure, PlanRequest, Planned, plan_scenario_within};
use wholearm_verify::{ModeSpan, VerifyReport, VerifySettings, verify_plan};

/// The planner allocates small per-step vectors by the million; mimalloc
/// serves them in fewer instructions than the system allocator (measured on
/// the exact paper task, one thread: 9.2 % fewer instructions, the plan
/// byte-identical: an allocator changes no number).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Plan and verify whole-arm manipulation with switching contact modes.
#[derive(Parser)]
#[command(name = "wholearm", version, about, long_about = None)]
struct Cli {
    /// Print nothing but errors (and what `--out -`, `--report -` or
    /// `--json` asks for on stdout); the exit code tells the outcome.
    #[arg(long, short = 'q', global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan a joint torque trajectory and contact-mode sequence for a scenario.
    ///
    /// Writes the plan (torques, segments, planned states, cost, initial
    /// grasp) as JSON. Exit 0 when a plan was written, 1 when no feasible
    /// plan was found (nothing is written), 2 on bad input.
    Plan(PlanArgs),
    /// Verify a plan with the independent forward simulation (Lemke's method
    /// on the contact LCP every step, P-matrix test of A along the way).
    ///
    /// Exit 0 when the object reaches the goal within tolerance with A a
    /// P-matrix throughout and no LCP failure, 1 when verification fails,
    /// 2 on bad input.
    Verify(VerifyArgs),
    /// Render a plan: snapshots.svg, graph.svg/.dot, plots.svg, robust.svg (Monte Carlo, when the plan declares an uncertainty) and a
    /// self-contained animated index.html, with the verifier's rollout
    /// beside the plan.
    Render {
        /// The plan file.
        plan: PathBuf,
        /// Output folder (created if missing).
        #[arg(long, short = 'o', default_value = "render")]
        out: PathBuf,
    },
    /// Export a plan: `--mjcf DIR` writes a MuJoCo model of the scenario
    /// (`scene.xml`, with the initial state as keyframe `initial`) and the
    /// plan's torques (`controls.csv`); `--csv DIR` writes the verifier's
    /// rollout as a time series (`rollout.csv`: time, object pose, joint
    /// angles, torques, per contact its mode and forces, the realised mode,
    /// friction margin and smallest principal minor of A; units in the
    /// column names). Give one or both.
    Export {
        /// The plan file.
        plan: PathBuf,
        /// Output folder for the MuJoCo model (created if missing).
        #[arg(long, value_name = "DIR")]
        mjcf: Option<PathBuf>,
        /// Output folder for the rollout's time series (created if missing).
        #[arg(long, value_name = "DIR")]
        csv: Option<PathBuf>,
    },
    /// Print speed figures: with no argument those of the paper workload;
    /// `bench lemke FILE...` solves LCP sets (first line `n count`, then per
    /// problem a line with M row by row and a line with q) and prints the
    /// median, 10th and 90th percentile µs per solve and the worst residual.
    Bench {
        /// `lemke` followed by LCP set files, or nothing.
        args: Vec<String>,
    },
    /// Plan and verify every point of a sweep over scenario fields (a grid
    /// or seeded random samples) and write the table (results.csv,
    /// results.parquet) and the feasibility/cost map (map.html, SVGs).
    ///
    /// Each point runs in its own child process with the sweep's time limit;
    /// finished points are journaled in DIR/points.jsonl, so a rerun with the
    /// same DIR skips them. Exit 0 when every point ran (whatever its
    /// outcome), 2 on a bad sweep file.
    Sweep {
        /// The sweep file (JSON, see README "Sweeps").
        sweep: PathBuf,
        /// Results folder (created; reused to resume the same sweep).
        #[arg(long, short = 'o', default_value = "sweep")]
        out: PathBuf,
        /// Points run at once [the number of cores].
        #[arg(long, short = 'j')]
        jobs: Option<usize>,
    },
    /// Run one sweep point read from stdin (used by `sweep` for isolation).
    #[command(hide = true)]
    SweepPoint,
}

#[derive(Args)]
struct PlanArgs {
    /// Scenario JSON file; the built-in paper scenario when omitted.
    scenario: Option<PathBuf>,
    /// Where to write the plan; `-` writes it on stdout (and everything
    /// else on stderr).
    #[arg(long, short = 'o', default_value = "plan.json")]
    out: PathBuf,
    /// Seed of the planner's random choices (overrides planner.seed).
    #[arg(long, short = 's')]
    seed: Option<u64>,
    /// Run this segment sequence instead of searching: `T0:T1:MODE,...`,
    /// e.g. `0:0.6:R1R2,0.6:1.1:S1R2,1.1:2:R1R2`. Modes: one token per
    /// contact, `R`/`S` + 1-based finger (+ `.link` when not the last link).
    #[arg(long)]
    sequence: Option<String>,
    /// Start a `--sequence` from initial grasp N of the family ranked by
    /// friction margin (0-based, as everywhere: 0 is the largest margin);
    /// ignored when the scenario fixes the joint angles.
    #[arg(long, short = 'g', default_value_t = 0)]
    grasp: usize,
    /// Place that grasp's contacts at these object-boundary parameters ψ
    /// (deg, one per contact, comma-separated; `PSI/EARLIER...` for a contact
    /// on a third link or later), as refinement's continuous grasp move
    /// does: `plan` prints the values that reproduce its plan. Needs
    /// `--sequence`.
    #[arg(long, value_name = "PSI,PSI")]
    grasp_psi: Option<String>,
    /// Also verify the plan, print the verdict and write the verifier's
    /// JSON report to FILE (`-`: stdout), as `wholearm verify --report` does.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Also render the plan (snapshots, graph, plots, animated viewer) into
    /// this folder, as `wholearm render` does.
    #[arg(long, value_name = "DIR")]
    render: Option<PathBuf>,
    /// Stop the search after this many seconds of wall time and keep the
    /// best plan found by then. The result then depends on the machine's
    /// speed and load; without it the same scenario and seed give the same
    /// plan (the budgets in `planner` are counts, not times).
    #[arg(long, value_name = "SECONDS")]
    time_limit: Option<f64>,
}

#[derive(Args)]
struct VerifyArgs {
    /// The plan file written by `wholearm plan`.
    plan: PathBuf,
    /// Print the JSON report on stdout instead of the verdict (as
    /// `--report -`).
    #[arg(long)]
    json: bool,
    /// Also write the JSON report to FILE (`-`: stdout, the verdict then
    /// goes to stderr).
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Include the rollout's time series in the JSON report (key `series`:
    /// per plan step the time, object pose, joint angles, torques, contact
    /// modes and forces, friction margin, smallest principal minor of A).
    #[arg(long)]
    series: bool,
    /// Goal position tolerance, m.
    #[arg(long, default_value_t = 0.002)]
    position_tolerance_m: f64,
    /// Goal angle tolerance, degrees.
    #[arg(long, default_value_t = 0.5)]
    angle_tolerance_deg: f64,
    /// Integration substeps per plan step [default: 32 for the verdict, 1
    /// for the worlds of --monte-carlo and --world].
    #[arg(long)]
    substeps: Option<usize>,
    /// Also replay the torques in a second, independent simulator and
    /// compare (open loop and with joint PD tracking). Only `rapier`.
    #[arg(long, value_name = "SIMULATOR")]
    reference: Option<String>,
    /// Sample N true worlds from the plan's declared uncertainty and
    /// execute the plan in each, open loop and with the planner's
    /// closed-loop controller; exit 1 when the closed-loop success rate
    /// is below --min-success.
    #[arg(long, value_name = "N")]
    monte_carlo: Option<usize>,
    /// Seed of the Monte Carlo sampler.
    #[arg(long, short = 's', default_value_t = 1)]
    seed: u64,
    /// Smallest closed-loop success rate that passes.
    #[arg(long, default_value_t = 0.95)]
    min_success: f64,
    /// Execute the plan, open and closed loop, in the world this scenario
    /// describes (the plan's hand and object with other masses, friction,
    /// gravity or start pose).
    #[arg(long, value_name = "SCENARIO")]
    world: Option<PathBuf>,
}

/// Print a line of human-readable output: on stdout, or on stderr when
/// stdout carries a file (`--out -`), nothing with `--quiet`. A closed stdout
/// (e.g. piped into `head`) is not an error worth a panic.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write;
        use std::sync::atomic::Ordering::Relaxed;
        if !$crate::QUIET.load(Relaxed) {
            if $crate::TEXT_TO_STDERR.load(Relaxed) {
                let _ = writeln!(std::io::stderr(), $($t)*);
            } else {
                let _ = writeln!(std::io::stdout(), $($t)*);
            }
        }
    }};
}

/// `--quiet`: human-readable output is suppressed.
static QUIET: AtomicBool = AtomicBool::new(false);
/// Stdout carries a file (`--out -`, `--report -`): human-readable output
/// goes to stderr.
static TEXT_TO_STDERR: AtomicBool = AtomicBool::new(false);

/// Whether `path` is `-` (stdout).
fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// Route human-readable text to stderr when any of `paths` is `-`.
fn claim_stdout<'a>(paths: impl IntoIterator<Item = Option<&'a Path>>) {
    if paths.into_iter().flatten().any(is_stdout) {
        TEXT_TO_STDERR.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Write a file's text to `path`, or to stdout when `path` is `-`.
fn write_output(path: &Path, text: &str) -> Result<(), BadInput> {
    if is_stdout(path) {
        use std::io::Write;
        let _ = std::io::stdout().write_all(text.as_bytes());
        Ok(())
    } else {
        write_atomic(path, text)
    }
}

mod robust_cli;
mod sweep_cli;
mod verify_report;

/// Bad input: exit code 2.
struct BadInput(String);

/// Exit code 1: the plan or its verification failed.
fn failed() -> ExitCode {
    ExitCode::from(1)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    QUIET.store(cli.quiet, std::sync::atomic::Ordering::Relaxed);
    let result = match cli.command {
        Command::Plan(args) => cmd_plan(&args),
        Command::Verify(args) => cmd_verify(&args),
        Command::Render { plan, out } => cmd_render(&plan, &out),
        Command::Export { plan, mjcf, csv } => cmd_export(&plan, mjcf.as_deref(), csv.as_deref()),
        Command::Bench { args } => cmd_bench(&args),
        Command::Sweep { sweep, out, jobs } => sweep_cli::cmd_sweep(&sweep, &out, jobs, cli.quiet),
        Command::SweepPoint => sweep_cli::cmd_sweep_point(),
    };
    result.unwrap_or_else(|BadInput(msg)| {
        eprintln!("error: {msg}");
        ExitCode::from(2)
    })
}

// ---------------------------------------------------------------- files

fn load_scenario(path: Option<&Path>) -> Result<Scenario, BadInput> {
    let (text, name) = match path {
        Some(p) => (read_text(p)?, p.display().to_string()),
        None => (PAPER_SCENARIO_JSON.to_string(), "built-in paper scenario".to_string()),
    };
    Scenario::from_json(&text).map_err(|e| match kind_of(&text) {
        FileKind::Plan => BadInput(format!(
            "{name}: this is a plan, not a scenario (its scenario is under the key `scenario`; verify it with \
             `wholearm verify {name}`)"
        )),
        _ => BadInput(format!("{name}: {e}")),
    })
}

fn read_plan(path: &Path) -> Result<Plan, BadInput> {
    let text = read_text(path)?;
    Plan::from_json(&text).map_err(|e| match kind_of(&text) {
        FileKind::Scenario => BadInput(format!(
            "{}: this is a scenario, not a plan: plan it first with `wholearm plan {} --out plan.json`",
            path.display(),
            path.display()
        )),
        _ => BadInput(format!("{}: {e}", path.display())),
    })
}

/// What a JSON file looks like, from its top-level keys.
enum FileKind {
    Plan,
    Scenario,
    Other,
}

/// A plan has `tau` and `scenario`; a scenario has `fingers` and `task`.
fn kind_of(text: &str) -> FileKind {
    match serde_json::from_str::<serde_json::Value>(text) {
        Ok(serde_json::Value::Object(m)) if m.contains_key("tau") && m.contains_key("scenario") => FileKind::Plan,
        Ok(serde_json::Value::Object(m)) if m.contains_key("fingers") && m.contains_key("task") => FileKind::Scenario,
        _ => FileKind::Other,
    }
}

fn read_text(path: &Path) -> Result<String, BadInput> {
    std::fs::read_to_string(path).map_err(|e| BadInput(format!("{}: cannot read: {e}", path.display())))
}

/// Write `text` to `path` atomically: a temporary file beside it, then rename.
fn write_atomic(path: &Path, text: impl AsRef<[u8]>) -> Result<(), BadInput> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| BadInput(format!("{}: not a file path", path.display())))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    std::fs::write(&tmp, text).map_err(|e| BadInput(format!("{}: cannot write: {e}", tmp.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        BadInput(format!("{}: cannot write: {e}", path.display()))
    })
}

/// Pretty JSON with a final newline, as every file the CLI writes.
fn json_text<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_string_pretty(value).expect("plans and reports serialise") + "\n"
}

// ---------------------------------------------------------------- plan

fn cmd_plan(args: &PlanArgs) -> Result<ExitCode, BadInput> {
    let started = Instant::now();
    claim_stdout([Some(args.out.as_path()), args.report.as_deref()]);
    if let Some(r) = &args.report
        && r.is_dir()
    {
        return Err(BadInput(format!(
            "--report {}: is a folder; --report now names the verifier's JSON report file (as in `verify --report`); \
             use --render DIR for the pictures",
            r.display()
        )));
    }
    if is_stdout(&args.out) && args.report.as_deref().is_some_and(is_stdout) {
        return Err(BadInput(
            "--out - and --report -: only one of them can use stdout".into(),
        ));
    }
    let mut scenario = load_scenario(args.scenario.as_deref())?;
    if let Some(seed) = args.seed {
        scenario.planner.seed = seed;
    }
    out!("{}", wholearm::robust::uncertainty_line(&scenario));
    let request = match &args.sequence {
        Some(spec) => PlanRequest::Sequence {
            spec,
            grasp: args.grasp,
            grasp_psi: args.grasp_psi.as_deref(),
        },
        None if args.grasp_psi.is_some() => {
            return Err(BadInput(
                "--grasp-psi: places the grasp a --sequence starts from; give --sequence too".into(),
            ));
        }
        None => PlanRequest::Search,
    };
    let deadline = match args.time_limit {
        Some(t) if t.is_finite() && t > 0.0 => Some(started + std::time::Duration::from_secs_f64(t)),
        Some(t) => {
            return Err(BadInput(format!(
                "--time-limit: must be a finite number of seconds > 0, got {t}"
            )));
        }
        None => None,
    };
    let spinner = Spinner::new(QUIET.load(std::sync::atomic::Ordering::Relaxed));
    let planned = plan_scenario_within(&scenario, request, deadline, |r| spinner.show(r));
    spinner.finish();
    let planned = match planned {
        Ok(planned) => planned,
        Err(failure) => return plan_failed(&failure, &scenario, args.time_limit),
    };
    write_output(&args.out, &json_text(&planned.plan))?;
    print_planned(&planned);
    out!(
        "wrote {} in {:.2} s",
        if is_stdout(&args.out) {
            "the plan on stdout".to_string()
        } else {
            args.out.display().to_string()
        },
        started.elapsed().as_secs_f64()
    );
    let mut code = ExitCode::SUCCESS;
    if let Some(report_path) = &args.report {
        let settings = VerifySettings::default();
        let verify_started = Instant::now();
        let report = verify_plan(&planned.plan, &settings);
        let elapsed_ms = verify_started.elapsed().as_secs_f64() * 1e3;
        write_output(report_path, &json_text(&report))?;
        let name = if is_stdout(&args.out) {
            Path::new("the plan")
        } else {
            args.out.as_path()
        };
        print_verdict(name, &report, elapsed_ms);
        if !report.passed {
            code = failed();
        }
    }
    if let Some(dir) = &args.render {
        render_into(&planned.plan, &args.out, dir)?;
    }
    Ok(code)
}

/// A progress line on stderr while the search runs (the best cost so far),
/// shown once the search has taken [`PROGRESS_AFTER`], only when stderr is
/// a terminal and not `--quiet` (a log or a pipe gets no progress lines).
struct Spinner(Option<indicatif::ProgressBar>, Instant);

/// A search shorter than this shows no progress line.
const PROGRESS_AFTER: std::time::Duration = std::time::Duration::from_secs(1);

impl Spinner {
    fn new(quiet: bool) -> Spinner {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = indicatif::ProgressBar::hidden();
            bar.set_style(
                indicatif::ProgressStyle::with_template("{spinner} {elapsed} {msg}")
                    .expect("a valid progress template"),
            );
            bar
        });
        Spinner(bar, Instant::now())
    }

    fn show(&self, r: &SearchReport) {
        let Some(bar) = &self.0 else { return };
        if self.1.elapsed() < PROGRESS_AFTER {
            return;
        }
        if bar.is_hidden() {
            bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
        let best = r.sequences.iter().map(|s| s.cost).min_by(f64::total_cmp);
        let best = best.map_or("none yet".to_string(), |c| format!("{c:.2}"));
        let path = r
            .path
            .as_ref()
            .map_or(String::new(), |p| format!("path {}, ", p.attempt));
        bar.set_message(format!(
            "{path}grasp {}, {} expansions, {} sequences, best cost {best}, furthest t = {:.3} s",
            r.grasps_tried,
            r.expansions,
            r.sequences.len(),
            r.furthest_time_s
        ));
        bar.tick();
    }

    fn finish(self) {
        if let Some(bar) = self.0 {
            bar.finish_and_clear();
        }
    }
}

/// Report why no plan was made: bad input (exit 2) or infeasible (exit 1),
/// with a diagnosis of what to change.
fn plan_failed(failure: &PlanFailure, scenario: &Scenario, time_limit: Option<f64>) -> Result<ExitCode, BadInput> {
    match failure {
        PlanFailure::BadSequence(e) => Err(BadInput(format!("--sequence: {e}"))),
        PlanFailure::BadGraspPsi(e) => Err(BadInput(format!("--grasp-psi: {e}"))),
        PlanFailure::NoSuchGrasp { rank, found } => Err(BadInput(format!(
            "--grasp {rank}: only {found} initial grasps were found (numbered 0 to {})",
            found.saturating_sub(1)
        ))),
        f if f.is_bad_input() => Err(BadInput(f.to_string())),
        PlanFailure::NoGrasp(e) => {
            if let GraspError::NoEquilibrium { placements, .. } = e {
                out!("failure table (initial grasp search):");
                out!("  {placements:>6}  initial grasp: no static equilibrium inside the friction cones");
            }
            eprintln!("infeasible: {e}; the furthest time reached is 0.000 s");
            diagnosis(&[
                "stuck: at t = 0 s, before any segment: no placement of the contacts holds the object at rest".into(),
                "what to change: a larger friction coefficient, a lighter object, another object size, or other initial \
                 contacts (task.initial_contacts)"
                    .into(),
            ]);
            Ok(failed())
        }
        PlanFailure::NoSequence(report) => {
            print_failures(report);
            if let Some(p) = &report.path {
                out!(
                    "{} paths searched (the scenario's own and generated ones), none complete; the table is the scenario's own path's",
                    p.paths_tried
                );
            }
            if let Some(n) = report.widened_family {
                out!(
                    "a family of {n} initial grasps (planner.grasp_candidates × {}) was searched too, along the scenario's own path: none complete",
                    wholearm_planner::pipeline::WIDEN_FAMILY
                );
            }
            let limit = time_limit.map_or(String::new(), |t| format!(" (--time-limit {t} s)"));
            eprintln!(
                "infeasible: {failure} of {} s{}{limit}",
                scenario.task.duration_s,
                torque_limit_note(report)
            );
            diagnosis(&wholearm::explain::diagnose_no_sequence(report, scenario));
            Ok(failed())
        }
        f => {
            eprintln!("infeasible: {f}");
            Ok(failed())
        }
    }
}

/// The diagnosis of an infeasible plan, on stderr beside the `infeasible:`
/// line (not with `--quiet`).
fn diagnosis(lines: &[String]) {
    if !QUIET.load(std::sync::atomic::Ordering::Relaxed) {
        for l in lines {
            eprintln!("  {l}");
        }
    }
}

/// Which nominal path the search's plan runs along.
fn path_line(p: &wholearm_formats::search::PathReport) -> String {
    let via: Vec<String> = p
        .via_poses
        .iter()
        .map(|v| {
            format!(
                "({:.3} s: {:.4} m, {:.4} m, {:.2} deg)",
                v.t_s, v.x_m, v.z_m, v.angle_deg
            )
        })
        .collect();
    let which = if p.attempt == 0 {
        "the scenario's own path".to_string()
    } else {
        format!("generated path {} (of {} paths searched)", p.attempt, p.paths_tried)
    };
    format!(
        "nominal path: {which} through {}",
        if via.is_empty() {
            "no via-poses".into()
        } else {
            via.join(", ")
        }
    )
}

/// What the planner did, on stdout: the search's sequences (numbered from
/// 0, as `search.sequences` in the file), the refinement, the plan written,
/// then its initial grasp and why it was chosen, then the failure table.
fn print_planned(planned: &Planned) {
    let plan = &planned.plan;
    let kind = plan.cost.kind;
    let cost = |v: f64| wholearm::explain::cost_text(v, kind);
    if let Some(report) = &plan.search {
        out!(
            "search: {} complete sequences from {} initial grasps ({} expansions, {} segment tries)",
            report.sequences.len(),
            report.grasps_tried,
            report.expansions,
            report.segment_tries
        );
        for (i, s) in report.sequences.iter().enumerate() {
            out!(
                "sequence {i} (grasp {}{}): {} ({}), cost {}",
                s.grasp,
                if report.chosen == Some(i) {
                    ", chosen by the search"
                } else {
                    ""
                },
                join(&s.modes, " -> "),
                wholearm::explain::switching_text(&s.switching_times_s),
                cost(s.cost)
            );
        }
        if let Some(r) = &report.refinement {
            out!(
                "refined: {} ({}) from grasp {}, cost {} -> {} in {} evaluations",
                join(&r.modes, " -> "),
                wholearm::explain::switching_text(&r.switching_times_s),
                r.grasp,
                cost(r.cost_before),
                cost(r.cost_after),
                r.evaluations
            );
        }
        if let Some(p) = &report.path {
            out!("{}", path_line(p));
        }
    }
    let stats = &planned.run.stats;
    let switches: Vec<f64> = plan.segments[1..].iter().map(|s| s.t0_s).collect();
    out!(
        "plan: {} ({}) from initial grasp {}, cost {}",
        join(plan.segments.iter().map(|s| &s.mode), " -> "),
        wholearm::explain::switching_text(&switches),
        planned.grasp_rank,
        cost(plan.cost.value)
    );
    out!(
        "plan extremes: min friction margin {:.3}; min principal minor of A {:.3e}; max |gap| {:.2e} m",
        stats.min_friction_margin,
        stats.min_principal_minor,
        stats.max_gap
    );
    print_grasp(planned);
    if plan.search.is_some() {
        print_reproduction(planned);
    }
    if let Some(report) = &plan.search {
        print_failures(report);
    }
}

/// The `plan` options that run the searched plan's sequence again from its
/// grasp (moved grasps included), for the plan's scenario (which carries a
/// generated path, if any, as `task.via_poses`).
fn print_reproduction(planned: &Planned) {
    let psi = wholearm_planner::pipeline::grasp_psi_arg(&planned.grasp)
        .filter(|_| planned.moved)
        .map_or(String::new(), |p| format!(" --grasp-psi {p}"));
    out!(
        "reproduce: --sequence {} --grasp {}{psi}",
        wholearm_planner::pipeline::sequence_arg(&planned.plan),
        planned.grasp_rank
    );
}

/// The plan's initial grasp and the true reason it was chosen.
fn print_grasp(planned: &Planned) {
    let grasp = &planned.grasp;
    let degrees: Vec<String> = grasp.theta.iter().map(|t| format!("{:.2}", t.to_degrees())).collect();
    let positions: Vec<String> = grasp.contact_s.iter().map(|s| format!("{s:.4}")).collect();
    out!(
        "initial grasp {}: joint angles [{}] deg, contacts at [{}] m along their links, friction margin {:.3}",
        planned.grasp_rank,
        degrees.join(", "),
        positions.join(", "),
        grasp.friction_margin
    );
    if let Some(g) = &planned.plan.initial_grasp {
        out!("  why this grasp: {}", g.criterion);
    }
}

/// The joints whose torque limits the search met (issue 14), most often
/// first, as `"; torque limits bind: torque limit of joint 1 (1918 segment
/// tries), …"`; empty when none did.
fn torque_limit_note(report: &SearchReport) -> String {
    let mut rows: Vec<(&String, &usize)> = report
        .failures
        .iter()
        .filter(|(cause, _)| cause.starts_with("torque limit of joint"))
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    rows.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    let parts: Vec<String> = rows.iter().map(|(c, n)| format!("{c} ({n} segment tries)")).collect();
    format!("; torque limits bind: {}", parts.join(", "))
}

fn print_failures(report: &SearchReport) {
    let mut rows: Vec<(&String, &usize)> = report.failures.iter().collect();
    rows.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    out!(
        "failure table (failed runs by cause, bisection runs included; {} segment tries, {} expansions, {} initial grasps):",
        report.segment_tries,
        report.expansions,
        report.grasps_tried
    );
    for (cause, n) in rows {
        out!("  {n:>6}  {cause}");
    }
}

/// Items joined by `sep`.
fn join<T: std::fmt::Display>(items: impl IntoIterator<Item = T>, sep: &str) -> String {
    items.into_iter().map(|x| x.to_string()).collect::<Vec<_>>().join(sep)
}

// ---------------------------------------------------------------- verify

fn cmd_verify(args: &VerifyArgs) -> Result<ExitCode, BadInput> {
    let settings = verify_settings(args)?;
    claim_stdout([args.report.as_deref()]);
    if args.json && args.report.as_deref().is_some_and(is_stdout) {
        return Err(BadInput(
            "--json and --report -: both print the report on stdout; give one".into(),
        ));
    }
    if args.monte_carlo.is_some() || args.world.is_some() {
        let robust = robust_cli::RobustArgs {
            monte_carlo: args.monte_carlo,
            seed: args.seed,
            min_success: args.min_success,
            world: args.world.as_deref(),
            reference: args.reference.as_deref(),
            substeps: args.substeps,
        };
        return robust_cli::cmd_verify_robust(&args.plan, args.json, args.report.as_deref(), &settings, &robust);
    }
    let plan = read_plan(&args.plan)?;
    let started = Instant::now();
    let report = verify_plan(&plan, &settings);
    let elapsed_ms = started.elapsed().as_secs_f64() * 1e3;
    let rapier = args
        .reference
        .as_ref()
        .map(|_| wholearm::pipeline::rapier_reference(&plan, &settings));
    let mut value = wholearm::pipeline::report_value(&report, rapier.as_ref());
    if args.series {
        let series = wholearm::series::rollout_series(&plan, &settings);
        value["series"] = serde_json::to_value(&series).expect("series serialise");
    }
    let text = serde_json::to_string_pretty(&value).expect("reports serialise");
    if let Some(p) = &args.report {
        write_output(p, &(text.clone() + "\n"))?;
    }
    if args.json {
        write_output(Path::new("-"), &(text + "\n"))?;
    } else {
        print_verdict(&args.plan, &report, elapsed_ms);
        if let Some(r) = &rapier {
            out!("reference simulator (rapier2d):\n{}", r.comparison);
            let name = "rapier closed loop (the planner's controller, the plan's own world; reported, not judged)";
            match &r.closed_loop {
                Ok(l) => {
                    out!("{}", robust_cli::world_line(name, &l.report, l.dropped));
                    if let Some(m) = verify_report::modes_line("rapier closed loop", &l.report) {
                        out!("{m}");
                    }
                }
                Err(reason) => out!("{name}: not run: {reason}"),
            }
        }
    }
    let rapier_agrees = rapier.as_ref().is_none_or(|r| r.comparison.verdict.passed);
    Ok(if report.passed && rapier_agrees {
        ExitCode::SUCCESS
    } else {
        failed()
    })
}

/// The verifier's settings from the flags, each checked.
fn verify_settings(args: &VerifyArgs) -> Result<VerifySettings, BadInput> {
    if let Some(r) = &args.reference
        && r != "rapier"
    {
        return Err(BadInput(format!("--reference {r}: unknown simulator (only `rapier`)")));
    }
    if !(args.position_tolerance_m > 0.0 && args.position_tolerance_m.is_finite()) {
        return Err(BadInput("--position-tolerance-m: must be a finite number > 0".into()));
    }
    if !(args.angle_tolerance_deg > 0.0 && args.angle_tolerance_deg.is_finite()) {
        return Err(BadInput("--angle-tolerance-deg: must be a finite number > 0".into()));
    }
    if args.substeps == Some(0) {
        return Err(BadInput("--substeps: must be at least 1".into()));
    }
    Ok(VerifySettings {
        position_tolerance_m: args.position_tolerance_m,
        angle_tolerance_deg: args.angle_tolerance_deg,
        substeps: args.substeps.unwrap_or(wholearm_verify::verifier::DEFAULT_SUBSTEPS),
        ..VerifySettings::default()
    })
}

fn print_verdict(path: &Path, report: &VerifyReport, elapsed_ms: f64) {
    let modes = |spans: &[ModeSpan]| {
        join(
            spans
                .iter()
                .map(|s| format!("{} [{:.3}, {:.3}]", s.mode, s.t0_s, s.t1_s)),
            " -> ",
        )
    };
    out!(
        "{}: {}",
        path.display(),
        if report.passed { "PASSED" } else { "FAILED" }
    );
    out!(
        "reached: {} (final error {:.3e} m, {:.3e} deg); pmatrix_held: {} (min principal minor {:.3e}); lcp_failures: {}; max penetration {:.2e} m",
        report.reached,
        report.final_position_error_m,
        report.final_angle_error_deg,
        report.pmatrix_held,
        report.min_principal_minor,
        report.lcp_failures,
        report.max_penetration_m
    );
    out!("planned modes:  {}", modes(&report.planned_modes));
    out!("realised modes: {}", modes(&report.realised_modes));
    verify_report::print_extras(report);
    out!(
        "largest deviation from the plan: object {:.3e} m, {:.3e} deg; joints {:.3e} rad",
        report.max_object_deviation_m,
        report.max_object_angle_deviation_deg,
        report.max_joint_deviation_rad
    );
    for f in &report.failures {
        out!("failure: {f}");
    }
    out!(
        "verified {} steps ({} substeps each) in {:.2} ms",
        report.steps,
        report.substeps,
        elapsed_ms
    );
}

// ---------------------------------------------------------------- render

/// `wholearm render PLAN --out DIR`.
fn cmd_render(plan_path: &Path, dir: &Path) -> Result<ExitCode, BadInput> {
    if is_stdout(dir) {
        return Err(BadInput("--out -: render writes several files; give a folder".into()));
    }
    let plan = read_plan(plan_path)?;
    render_into(&plan, plan_path, dir)?;
    Ok(ExitCode::SUCCESS)
}

/// Verify, roll out and render `plan` (read from or written to `plan_path`)
/// into `dir`.
fn render_into(plan: &Plan, plan_path: &Path, dir: &Path) -> Result<(), BadInput> {
    let files = wholearm::render::render_verified(plan, &Default::default())
        .map_err(|e| BadInput(format!("{}: cannot render: {e}", plan_path.display())))?;
    write_files(dir, files.iter().map(|f| (f.name.as_str(), f.contents.as_str())))?;
    out!(
        "rendered {} into {}: {}",
        plan_path.display(),
        dir.display(),
        join(files.iter().map(|f| &f.name), ", ")
    );
    Ok(())
}

/// Create `dir` and write each `(name, contents)` into it.
fn write_files<'a>(dir: &Path, files: impl IntoIterator<Item = (&'a str, &'a str)>) -> Result<(), BadInput> {
    std::fs::create_dir_all(dir).map_err(|e| BadInput(format!("{}: cannot create: {e}", dir.display())))?;
    for (name, contents) in files {
        write_atomic(&dir.join(name), contents)?;
    }
    Ok(())
}

// ---------------------------------------------------------------- export

/// Write the MuJoCo model (`--mjcf DIR`) and/or the rollout's time series
/// (`--csv DIR`) of `plan_path`.
fn cmd_export(plan_path: &Path, mjcf: Option<&Path>, csv: Option<&Path>) -> Result<ExitCode, BadInput> {
    if mjcf.is_none() && csv.is_none() {
        return Err(BadInput("export: give --mjcf DIR, --csv DIR or both".into()));
    }
    for dir in [mjcf, csv].into_iter().flatten() {
        if is_stdout(dir) {
            return Err(BadInput("export writes files into a folder; `-` is not one".into()));
        }
    }
    let plan = read_plan(plan_path)?;
    if let Some(dir) = mjcf {
        let files = wholearm::mjcf::mjcf_files(&plan, &Default::default()).map_err(|e| BadInput(e.to_string()))?;
        write_files(dir, files.iter().map(|f| (f.name.as_str(), f.contents.as_str())))?;
        out!(
            "exported {} into {}: scene.xml, controls.csv",
            plan_path.display(),
            dir.display()
        );
    }
    if let Some(dir) = csv {
        let series = wholearm::series::rollout_series(&plan, &VerifySettings::default());
        let links: Vec<usize> = plan.scenario.fingers.iter().map(|f| f.links.len()).collect();
        let text = series.csv(&links);
        write_files(dir, [("rollout.csv", text.as_str())])?;
        out!(
            "exported the verifier's rollout of {} ({} steps) into {}: rollout.csv",
            plan_path.display(),
            series.samples.len(),
            dir.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------- bench

fn cmd_bench(args: &[String]) -> Result<ExitCode, BadInput> {
    match args.split_first() {
        None => {
            out!("{}", wholearm::bench::bench_paper());
            Ok(ExitCode::SUCCESS)
        }
        Some((what, files)) if what == "lemke" => {
            if files.is_empty() {
                return Err(BadInput("bench lemke: give one or more LCP set files".into()));
            }
            let mut all_ok = true;
            for f in files {
                let text = read_text(Path::new(f))?;
                let figures = wholearm::bench::bench_lemke_text(&text).map_err(|e| BadInput(format!("{f}: {e}")))?;
                all_ok &= figures.unsolved == 0;
                out!("{f}: {figures}");
            }
            Ok(if all_ok { ExitCode::SUCCESS } else { failed() })
        }
        Some((what, _)) => Err(BadInput(format!(
            "bench {what}: unknown benchmark (use `bench` or `bench lemke FILE...`)"
        ))),
    }
}
