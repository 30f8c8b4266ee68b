//! The `wholearm` command line. Only this file reads and writes files, prints,
//! and chooses exit codes: 0 success, 1 the plan or verification failed,
//! 2 bad input.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};
use wholearm::initial_grasp::initial_grasps;
use wholearm::model::Model;
use wholearm::sequence::{build_plan, parse_sequence, run_sequence};
use wholearm_verify::scenario::{PAPER_SCENARIO_JSON, Scenario};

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
        /// Print nothing but errors.
        #[arg(long)]
        quiet: bool,
    },
}

/// Bad input: exit code 2.
struct BadInput(String);

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Plan { scenario, out, seed, sequence, grasp, quiet } => {
            match cmd_plan(scenario.as_deref(), &out, seed, sequence.as_deref(), grasp, quiet) {
                Ok(code) => code,
                Err(BadInput(msg)) => {
                    eprintln!("error: {msg}");
                    ExitCode::from(2)
                }
            }
        }
    }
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
fn write_atomic(path: &Path, text: &str) -> Result<(), BadInput> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| BadInput(format!("{}: not a file path", path.display())))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    std::fs::write(&tmp, text).map_err(|e| BadInput(format!("{}: cannot write: {e}", tmp.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        BadInput(format!("{}: cannot write: {e}", path.display()))
    })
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
    let Some(spec) = sequence else {
        return Err(BadInput(
            "the randomized planner is not built yet: give --sequence T0:T1:MODE,... (see --help)".into(),
        ));
    };
    let segments = parse_sequence(spec, &scenario, &model).map_err(|e| BadInput(format!("--sequence: {e}")))?;
    let grasps = initial_grasps(&model, &scenario, 64).map_err(|e| BadInput(e.to_string()))?;
    let grasp = grasps.get(grasp_rank).ok_or_else(|| {
        BadInput(format!("--grasp {grasp_rank}: only {} initial grasps were found", grasps.len()))
    })?;
    if !quiet {
        println!(
            "initial grasp: {} candidates; chosen joint angles [{}] deg, contacts at [{}] m along their links, friction margin {:.3}",
            grasps.len(),
            grasp.theta.iter().map(|t| format!("{:.2}", t.to_degrees())).collect::<Vec<_>>().join(", "),
            grasp.contact_s.iter().map(|s| format!("{s:.4}")).collect::<Vec<_>>().join(", "),
            grasp.friction_margin
        );
    }
    match run_sequence(&model, &scenario, grasp, &segments) {
        Ok(run) => {
            let generator = format!("wholearm {} plan --sequence {spec}", env!("CARGO_PKG_VERSION"));
            let plan = build_plan(&model, &scenario, grasp, grasps.len(), &run, generator, serde_json::Value::Null);
            let text = serde_json::to_string_pretty(&plan).expect("plans serialise");
            write_atomic(out, &text)?;
            if !quiet {
                let labels: Vec<String> = plan.segments.iter().map(|s| s.mode.clone()).collect();
                println!("sequence: {}", labels.join(" -> "));
                println!(
                    "switching times: [{}] s",
                    plan.segments[1..].iter().map(|s| format!("{:.3}", s.t0_s)).collect::<Vec<_>>().join(", ")
                );
                println!(
                    "cost (tau^2): {:.4} N^2 m^2 s; min friction margin {:.3}; min principal minor of A {:.3e}; max |gap| {:.2e} m",
                    run.cost_tau_squared, run.stats.min_friction_margin, run.stats.min_principal_minor, run.stats.max_gap
                );
                println!("wrote {} in {:.2} s", out.display(), started.elapsed().as_secs_f64());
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
