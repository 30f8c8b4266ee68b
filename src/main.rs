//! The `wholearm` command line. Only this file reads and writes files, prints,
//! and chooses exit codes: 0 success, 1 the plan or verification failed,
//! 2 bad input.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{PAPER_SCENARIO_JSON, Scenario};
use wholearm_planner::initial_grasp::{GraspCandidate, GraspError, initial_grasps};
use wholearm_planner::model::Model;
use wholearm_planner::planner::{self, SearchReport};
use wholearm_planner::sequence::{build_plan, parse_sequence, run_sequence};
use wholearm_reference::{ReferenceSettings, compare};
use wholearm_verify::{VerifySettings, rollout, verify_plan};

mod sweep_cli;

/// Plan and verify whole-arm manipulation with switching contact modes.
#[derive(Parser)]
#[command(name = "wholearm", version, about, long_about = None)]
struct Cli {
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
    Plan {
        /// Scenario JSON file; the built-in paper scenario when omitted.
        scenario: Option<PathBuf>,
        /// Where to write the plan.
        #[arg(long, default_value = "plan.json")]
        out: PathBuf,
        /// Seed of the planner's random choices (overrides planner.seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Run this segment sequence instead of searching: `T0:T1:MODE,...`,
        /// e.g. `0:0.6:R1R2,0.6:1.1:S1R2,1.1:2:R1R2`. Modes: one token per
        /// contact, `R`/`S` + 1-based finger (+ `.link` when not the last link).
        #[arg(long)]
        sequence: Option<String>,
        /// Use the N-th initial grasp of the ranked family (0: the best by
        /// friction margin); ignored when the scenario fixes the joint angles.
        #[arg(long, default_value_t = 0)]
        grasp: usize,
        /// Also verify the plan and render it (snapshots, graph, plots,
        /// animated viewer) into this folder, as `wholearm render` does.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Print nothing but errors.
        #[arg(long)]
        quiet: bool,
    },
    /// Verify a plan with the independent forward simulation (Lemke's method
    /// on the contact LCP every step, P-matrix test of A along the way).
    ///
    /// Exit 0 when the object reaches the goal within tolerance with A a
    /// P-matrix throughout and no LCP failure, 1 when verification fails,
    /// 2 on bad input.
    Verify {
        /// The plan file written by `wholearm plan`.
        plan: PathBuf,
        /// Print the JSON report on stdout instead of the verdict.
        #[arg(long)]
        json: bool,
        /// Also write the JSON report to this file.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Goal position tolerance, m.
        #[arg(long, default_value_t = 0.002)]
        position_tolerance_m: f64,
        /// Goal angle tolerance, degrees.
        #[arg(long, default_value_t = 0.5)]
        angle_tolerance_deg: f64,
        /// Integration substeps per plan step.
        #[arg(long, default_value_t = 1)]
        substeps: usize,
        /// Also replay the torques in a second, independent simulator and
        /// compare (open loop and with joint PD tracking). Only `rapier`.
        #[arg(long, value_name = "SIMULATOR")]
        reference: Option<String>,
    },
    /// Render a plan: snapshots.svg, graph.svg/.dot, plots.svg and a
    /// self-contained animated index.html, with the verifier's rollout
    /// beside the plan.
    Render {
        /// The plan file.
        plan: PathBuf,
        /// Output folder (created if missing).
        #[arg(long, default_value = "render")]
        out: PathBuf,
    },
    /// Export a plan for another simulator: `--mjcf DIR` writes a MuJoCo
    /// model of the scenario (`scene.xml`, with the initial state as keyframe
    /// `initial`) and the plan's torques (`controls.csv`) into DIR.
    Export {
        /// The plan file.
        plan: PathBuf,
        /// Output folder for the MuJoCo model (created if missing).
        #[arg(long, value_name = "DIR")]
        mjcf: PathBuf,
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
        /// Print nothing but errors.
        #[arg(long, short = 'q')]
        quiet: bool,
    },
    /// Run one sweep point read from stdin (used by `sweep` for isolation).
    #[command(hide = true)]
    SweepPoint,
}

/// Print a line on stdout; a closed stdout (e.g. piped into `head`) is not
/// an error worth a panic.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// Bad input: exit code 2.
struct BadInput(String);

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Plan {
            scenario,
            out,
            seed,
            sequence,
            grasp,
            report,
            quiet,
        } => {
            let planned = cmd_plan(scenario.as_deref(), &out, seed, sequence.as_deref(), grasp, quiet);
            let result = match (planned, &report) {
                (Ok(code), Some(dir)) if code == ExitCode::SUCCESS => cmd_render(&out, dir, quiet),
                (other, _) => other,
            };
            result.unwrap_or_else(|BadInput(msg)| bad_input(&msg))
        }
        Command::Verify {
            plan,
            json,
            report,
            position_tolerance_m,
            angle_tolerance_deg,
            substeps,
            reference,
        } => {
            let settings = VerifySettings {
                position_tolerance_m,
                angle_tolerance_deg,
                substeps,
                ..VerifySettings::default()
            };
            cmd_verify(&plan, json, report.as_deref(), settings, reference.as_deref())
                .unwrap_or_else(|BadInput(msg)| bad_input(&msg))
        }
        Command::Render { plan, out } => cmd_render(&plan, &out, false).unwrap_or_else(|BadInput(msg)| bad_input(&msg)),
        Command::Export { plan, mjcf } => cmd_export(&plan, &mjcf).unwrap_or_else(|BadInput(msg)| bad_input(&msg)),
        Command::Bench { args } => cmd_bench(&args).unwrap_or_else(|BadInput(msg)| bad_input(&msg)),
        Command::Sweep {
            sweep,
            out,
            jobs,
            quiet,
        } => sweep_cli::cmd_sweep(&sweep, &out, jobs, quiet).unwrap_or_else(|BadInput(msg)| bad_input(&msg)),
        Command::SweepPoint => sweep_cli::cmd_sweep_point().unwrap_or_else(|BadInput(msg)| bad_input(&msg)),
    }
}

fn bad_input(msg: &str) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(2)
}

fn cmd_verify(
    path: &Path,
    json: bool,
    report_path: Option<&Path>,
    settings: VerifySettings,
    reference: Option<&str>,
) -> Result<ExitCode, BadInput> {
    if let Some(r) = reference
        && r != "rapier"
    {
        return Err(BadInput(format!("--reference {r}: unknown simulator (only `rapier`)")));
    }
    if !(settings.position_tolerance_m > 0.0 && settings.position_tolerance_m.is_finite()) {
        return Err(BadInput("--position-tolerance-m: must be a finite number > 0".into()));
    }
    if !(settings.angle_tolerance_deg > 0.0 && settings.angle_tolerance_deg.is_finite()) {
        return Err(BadInput("--angle-tolerance-deg: must be a finite number > 0".into()));
    }
    if settings.substeps == 0 {
        return Err(BadInput("--substeps: must be at least 1".into()));
    }
    let plan = read_plan(path)?;
    let started = Instant::now();
    let report = verify_plan(&plan, &settings);
    let elapsed = started.elapsed();
    let comparison = reference.map(|_| compare(&plan, &settings, &ReferenceSettings::default()));
    let mut value = serde_json::to_value(&report).expect("reports serialise");
    if let Some(c) = &comparison {
        value["reference"] = serde_json::to_value(c).expect("comparisons serialise");
    }
    let text = serde_json::to_string_pretty(&value).expect("reports serialise");
    if let Some(p) = report_path {
        write_atomic(p, &(text.clone() + "\n"))?;
    }
    if json {
        out!("{text}");
    } else {
        let modes = |spans: &[wholearm_verify::ModeSpan]| {
            spans
                .iter()
                .map(|s| format!("{} [{:.3}, {:.3}]", s.mode, s.t0_s, s.t1_s))
                .collect::<Vec<_>>()
                .join(" -> ")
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
            elapsed.as_secs_f64() * 1e3
        );
        if let Some(c) = &comparison {
            out!("reference simulator (rapier2d):\n{c}");
        }
    }
    Ok(if report.passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn load_scenario(path: Option<&Path>) -> Result<Scenario, BadInput> {
    let (text, name) = match path {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|e| BadInput(format!("{}: cannot read: {e}", p.display())))?,
            p.display().to_string(),
        ),
        None => (PAPER_SCENARIO_JSON.to_string(), "built-in paper scenario".to_string()),
    };
    Scenario::from_json(&text).map_err(|e| BadInput(format!("{name}: {e}")))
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

fn read_plan(path: &Path) -> Result<Plan, BadInput> {
    let text = std::fs::read_to_string(path).map_err(|e| BadInput(format!("{}: cannot read: {e}", path.display())))?;
    Plan::from_json(&text).map_err(|e| BadInput(format!("{}: {e}", path.display())))
}

/// Verify, roll out and render `plan_path` into `dir`.
fn cmd_render(plan_path: &Path, dir: &Path, quiet: bool) -> Result<ExitCode, BadInput> {
    let plan = read_plan(plan_path)?;
    let settings = VerifySettings::default();
    let report = verify_plan(&plan, &settings);
    let traj = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, &settings);
    let files = wholearm::render::render(&plan, Some(&report), &[("lemke", &traj)], &Default::default())
        .map_err(|e| BadInput(format!("{}: cannot render: {e}", plan_path.display())))?;
    std::fs::create_dir_all(dir).map_err(|e| BadInput(format!("{}: cannot create: {e}", dir.display())))?;
    for f in &files {
        write_atomic(&dir.join(&f.name), &f.contents)?;
    }
    if !quiet {
        out!(
            "rendered {} into {}: {}",
            plan_path.display(),
            dir.display(),
            files.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Write the MuJoCo model of `plan_path` into `dir`.
fn cmd_export(plan_path: &Path, dir: &Path) -> Result<ExitCode, BadInput> {
    let plan = read_plan(plan_path)?;
    let files = wholearm::mjcf::mjcf_files(&plan, &Default::default()).map_err(|e| BadInput(e.to_string()))?;
    std::fs::create_dir_all(dir).map_err(|e| BadInput(format!("{}: cannot create: {e}", dir.display())))?;
    for f in &files {
        write_atomic(&dir.join(&f.name), &f.contents)?;
    }
    out!(
        "exported {} into {}: scene.xml, controls.csv",
        plan_path.display(),
        dir.display()
    );
    Ok(ExitCode::SUCCESS)
}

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
                let text = std::fs::read_to_string(f).map_err(|e| BadInput(format!("{f}: cannot read: {e}")))?;
                let figures = wholearm::bench::bench_lemke_text(&text).map_err(|e| BadInput(format!("{f}: {e}")))?;
                all_ok &= figures.unsolved == 0;
                out!("{f}: {figures}");
            }
            Ok(if all_ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Some((what, _)) => Err(BadInput(format!(
            "bench {what}: unknown benchmark (use `bench` or `bench lemke FILE...`)"
        ))),
    }
}

fn print_grasp(grasp: &GraspCandidate, candidates: usize) {
    out!(
        "initial grasp: {} candidates; chosen joint angles [{}] deg, contacts at [{}] m along their links, friction margin {:.3}",
        candidates,
        grasp
            .theta
            .iter()
            .map(|t| format!("{:.2}", t.to_degrees()))
            .collect::<Vec<_>>()
            .join(", "),
        grasp
            .contact_s
            .iter()
            .map(|s| format!("{s:.4}"))
            .collect::<Vec<_>>()
            .join(", "),
        grasp.friction_margin
    );
}

fn print_failures(report: &SearchReport) {
    let mut rows: Vec<(&String, &usize)> = report.failures.iter().collect();
    rows.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    out!(
        "failure table ({} segment tries, {} expansions, {} initial grasps):",
        report.segment_tries,
        report.expansions,
        report.grasps_tried
    );
    for (cause, n) in rows {
        out!("  {n:>6}  {cause}");
    }
}

fn run_planner(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    out: &Path,
    quiet: bool,
    started: Instant,
) -> Result<ExitCode, BadInput> {
    // A spinner on stderr when it is a terminal (and not --quiet).
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new_spinner();
        bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {elapsed} {msg}").expect("a valid progress template"),
        );
        bar
    });
    let (report, chosen) = planner::plan(model, scenario, grasps, |r| {
        if let Some(bar) = &bar {
            bar.set_message(format!(
                "grasp {}, {} expansions, {} segment tries, {} sequences, furthest t = {:.3} s",
                r.grasps_tried,
                r.expansions,
                r.segment_tries,
                r.sequences.len(),
                r.furthest_time_s
            ));
            bar.tick();
        }
    });
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let Some(chosen) = chosen else {
        if !quiet {
            print_failures(&report);
        }
        eprintln!(
            "infeasible: no complete sequence within the budget; the furthest time reached is {:.3} s of {} s",
            report.furthest_time_s, scenario.task.duration_s
        );
        return Ok(ExitCode::from(1));
    };
    let grasp = &grasps[chosen.grasp];
    let plan = planner::chosen_plan(model, scenario, grasps, &report, &chosen).map_err(|f| {
        BadInput(format!(
            "internal error: the chosen sequence does not rerun: segment {} fails: {}",
            f.segment + 1,
            f.failure
        ))
    })?;
    let text = serde_json::to_string_pretty(&plan).expect("plans serialise");
    write_atomic(out, &(text + "\n"))?;
    if !quiet {
        print_grasp(grasp, grasps.len());
        for (i, s) in report.sequences.iter().enumerate() {
            out!(
                "sequence {}{}: {} (switching at [{}] s), cost {:.4}",
                i + 1,
                if report.chosen == Some(i) { " (chosen)" } else { "" },
                s.modes.join(" -> "),
                s.switching_times_s
                    .iter()
                    .map(|t| format!("{t:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                s.cost
            );
        }
        if let Some(r) = &report.refinement {
            out!(
                "refined: {} (switching at [{}] s) from grasp {}, cost {:.4} -> {:.4} in {} evaluations",
                r.modes.join(" -> "),
                r.switching_times_s
                    .iter()
                    .map(|t| format!("{t:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                r.grasp,
                r.cost_before,
                r.cost_after,
                r.evaluations
            );
        }
        print_failures(&report);
        out!("wrote {} in {:.2} s", out.display(), started.elapsed().as_secs_f64());
    }
    Ok(ExitCode::SUCCESS)
}

fn cmd_plan(
    scenario_path: Option<&Path>,
    out: &Path,
    seed: Option<u64>,
    sequence: Option<&str>,
    grasp_rank: usize,
    quiet: bool,
) -> Result<ExitCode, BadInput> {
    let started = Instant::now();
    let mut scenario = load_scenario(scenario_path)?;
    if let Some(seed) = seed {
        scenario.planner.seed = seed;
    }
    let model = Model::new(&scenario);
    let segments = match sequence {
        Some(spec) => Some(parse_sequence(spec, &scenario, &model).map_err(|e| BadInput(format!("--sequence: {e}")))?),
        None => None,
    };
    let grasps = match initial_grasps(&model, &scenario, scenario.planner.grasp_candidates) {
        Ok(g) => g,
        Err(GraspError::Input(e)) => return Err(BadInput(e.to_string())),
        Err(e @ GraspError::NoEquilibrium { placements, .. }) => {
            if !quiet {
                out!("failure table (initial grasp search):");
                out!("  {placements:>6}  initial grasp: no static equilibrium inside the friction cones");
            }
            eprintln!("infeasible: {e}; the furthest time reached is 0.000 s");
            return Ok(ExitCode::from(1));
        }
    };
    let Some(segments) = segments else {
        return run_planner(&model, &scenario, &grasps, out, quiet, started);
    };
    let spec = sequence.unwrap_or_default();
    let grasp = grasps.get(grasp_rank).ok_or_else(|| {
        BadInput(format!(
            "--grasp {grasp_rank}: only {} initial grasps were found",
            grasps.len()
        ))
    })?;
    if !quiet {
        print_grasp(grasp, grasps.len());
    }
    match run_sequence(&model, &scenario, grasp, &segments) {
        Ok(run) => {
            let generator = format!("wholearm {} plan --sequence {spec}", env!("CARGO_PKG_VERSION"));
            let plan = build_plan(
                &model,
                &scenario,
                grasp,
                grasps.len(),
                &run,
                generator,
                serde_json::Value::Null,
            );
            let text = serde_json::to_string_pretty(&plan).expect("plans serialise");
            write_atomic(out, &(text + "\n"))?;
            if !quiet {
                let labels: Vec<String> = plan.segments.iter().map(|s| s.mode.clone()).collect();
                out!("sequence: {}", labels.join(" -> "));
                out!(
                    "switching times: [{}] s",
                    plan.segments[1..]
                        .iter()
                        .map(|s| format!("{:.3}", s.t0_s))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
                out!(
                    "cost (tau^2): {:.4} N^2 m^2 s; min friction margin {:.3}; min principal minor of A {:.3e}; max |gap| {:.2e} m",
                    run.cost_tau_squared,
                    run.stats.min_friction_margin,
                    run.stats.min_principal_minor,
                    run.stats.max_gap
                );
                out!("wrote {} in {:.2} s", out.display(), started.elapsed().as_secs_f64());
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(f) => {
            eprintln!(
                "infeasible: segment {} ({}) fails: {}",
                f.segment + 1,
                f.mode,
                f.failure
            );
            Ok(ExitCode::from(1))
        }
    }
}
