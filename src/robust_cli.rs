//! `wholearm verify PLAN --monte-carlo N` and `wholearm verify PLAN --world
//! SCENARIO.json`: the plan executed, open loop and with the planner's
//! closed-loop controller, in sampled worlds or in a given one (issue 13).

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use wholearm_formats::scenario::Uncertainty;
use wholearm_planner::controller::ControllerGains;
use wholearm_reference::ReferenceSettings;
use wholearm_reference::closed_loop::{rapier_closed_loop, rapier_closed_loop_in};
use wholearm_verify::monte_carlo::{
    ExecutionSummary, MONTE_CARLO_SUBSTEPS, MonteCarloReport, execute, judge_world, monte_carlo,
};
use wholearm_verify::world_sampling::given_world;
use wholearm_verify::{VerifyReport, VerifySettings, verify_plan};

use super::{BadInput, load_scenario, read_plan, write_output};

/// What `verify` was asked beyond the plain verdict.
pub struct RobustArgs<'a> {
    /// `--monte-carlo N`.
    pub monte_carlo: Option<usize>,
    /// `--seed S`.
    pub seed: u64,
    /// `--min-success`.
    pub min_success: f64,
    /// `--world SCENARIO.json`.
    pub world: Option<&'a Path>,
    /// `--reference rapier`: also the closed loop in rapier.
    pub reference: Option<&'a str>,
    /// `--substeps`, if given: the worlds' substeps (default
    /// [`MONTE_CARLO_SUBSTEPS`]; the nominal verdict has its own).
    pub substeps: Option<usize>,
}

/// Check the flags before any work.
fn check_args(args: &RobustArgs<'_>) -> Result<(), BadInput> {
    if args.monte_carlo == Some(0) {
        return Err(BadInput("--monte-carlo: must be at least 1 sample".into()));
    }
    if !(0.0..=1.0).contains(&args.min_success) {
        return Err(BadInput(format!(
            "--min-success: must lie in [0, 1], got {}",
            args.min_success
        )));
    }
    if let Some(r) = args.reference
        && r != "rapier"
    {
        return Err(BadInput(format!("--reference {r}: unknown simulator (only `rapier`)")));
    }
    if args.monte_carlo.is_some() && args.world.is_some() {
        return Err(BadInput("--world and --monte-carlo: give one of them".into()));
    }
    Ok(())
}

/// `verify` with `--monte-carlo` or `--world`.
pub fn cmd_verify_robust(
    path: &Path,
    json: bool,
    report_path: Option<&Path>,
    settings: &VerifySettings,
    args: &RobustArgs<'_>,
) -> Result<ExitCode, BadInput> {
    check_args(args)?;
    let plan = read_plan(path)?;
    let factory = wholearm::robust::planner_controller(&plan, ControllerGains::default())
        .map_err(|e| BadInput(format!("{}: {e}", path.display())))?;
    let nominal = verify_plan(&plan, settings);
    let settings = &VerifySettings {
        substeps: args.substeps.unwrap_or(MONTE_CARLO_SUBSTEPS),
        ..settings.clone()
    };
    let mut value = serde_json::to_value(&nominal).expect("reports serialise");
    let started = Instant::now();
    let (passed, lines) = if let Some(world_path) = args.world {
        let world_scenario = load_scenario(Some(world_path))?;
        let world =
            given_world(&plan, &world_scenario).map_err(|e| BadInput(format!("{}: {e}", world_path.display())))?;
        let open_traj = execute(&plan, &world, None, settings);
        let open = judge_world(&plan, &world, &open_traj, settings);
        let mut controller = factory();
        let closed_traj = execute(&plan, &world, Some(controller.as_mut()), settings);
        let closed = judge_world(&plan, &world, &closed_traj, settings);
        value["world"] = serde_json::json!({
            "scenario": world_path.display().to_string(),
            "parameters": world.parameters,
            "open_loop": open,
            "closed_loop": closed,
        });
        let mut lines = vec![
            format!("{}: in the world of {}", path.display(), world_path.display()),
            world_line("open loop", &open.report, open.dropped),
            world_line("closed loop", &closed.report, closed.dropped),
        ];
        if args.reference.is_some() {
            let mut controller = factory();
            let rapier = rapier_closed_loop_in(
                &plan,
                &world,
                controller.as_mut(),
                settings,
                &ReferenceSettings::default(),
            );
            lines.push(world_line("rapier closed loop", &rapier.report, rapier.dropped));
            lines.extend(crate::verify_report::modes_line("rapier closed loop", &rapier.report));
            value["world"]["rapier_closed_loop"] = serde_json::to_value(&rapier).expect("reports serialise");
        }
        lines.extend([format!(
            "verdict: closed loop {}",
            if closed.success { "PASSED" } else { "FAILED" }
        )]);
        (closed.success, lines)
    } else {
        let samples = args.monte_carlo.unwrap_or(1);
        let (uncertainty, note) = match &plan.scenario.uncertainty {
            Some(u) => (u.clone(), String::new()),
            None => (
                Uncertainty::zero(),
                " (the plan's scenario declares no uncertainty: every world is the exact model)".to_string(),
            ),
        };
        let (mut report, worlds) = monte_carlo(&plan, &uncertainty, samples, args.seed, Some(&factory), settings);
        if args.reference.is_some() {
            let rapier = ReferenceSettings::default();
            report.rapier_closed_loop = Some(rapier_closed_loop(&plan, &worlds, &factory, settings, &rapier));
        }
        value["monte_carlo"] = serde_json::to_value(&report).expect("reports serialise");
        let closed_rate = report.closed_loop.as_ref().map_or(0.0, |c| c.success_rate);
        let ok = closed_rate >= args.min_success;
        let mut lines = vec![format!(
            "{}: Monte Carlo over {samples} worlds (seed {}){note}",
            path.display(),
            args.seed
        )];
        lines.extend(summary_lines(&report));
        lines.push(format!(
            "verdict: closed-loop success {closed_rate:.3} {} --min-success {}: {}",
            if ok { ">=" } else { "<" },
            args.min_success,
            if ok { "PASSED" } else { "FAILED" }
        ));
        (ok, lines)
    };
    let elapsed = started.elapsed();
    let text = serde_json::to_string_pretty(&value).expect("reports serialise");
    if let Some(p) = report_path {
        write_output(p, &(text.clone() + "\n"))?;
    }
    if json {
        write_output(Path::new("-"), &(text + "\n"))?;
    } else {
        out!("nominal model: {}", if nominal.passed { "PASSED" } else { "FAILED" });
        for l in lines {
            out!("{l}");
        }
        out!("ran in {:.2} s", elapsed.as_secs_f64());
    }
    Ok(if passed && nominal.passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// One execution's line: PASSED when every check but the mode verdict
/// passed and nothing was dropped (the success of `judge_world`), the first
/// such failure.
pub fn world_line(name: &str, r: &VerifyReport, dropped: bool) -> String {
    let first = r.failures.iter().find(|f| !f.is_mode());
    format!(
        "{name}: {}{}; final error {:.3e} m, {:.3} deg; largest deviation from the plan {:.3e} m, {:.3} deg{}",
        if first.is_none() && !dropped {
            "PASSED"
        } else {
            "FAILED"
        },
        if dropped { " (dropped)" } else { "" },
        r.final_position_error_m,
        r.final_angle_error_deg,
        r.max_object_deviation_m,
        r.max_object_angle_deviation_deg,
        first.map(|f| format!("; {f}")).unwrap_or_default()
    )
}

fn summary_line(name: &str, s: &ExecutionSummary) -> String {
    let top = s
        .failure_correlation
        .first()
        .filter(|c| c.correlation != 0.0)
        .map(|c| {
            format!(
                "; failures correlate most with {} (r = {:+.2})",
                c.parameter, c.correlation
            )
        })
        .unwrap_or_default();
    let modes = s
        .modes
        .as_ref()
        .map(|m| {
            format!(
                "; modes (reported, not judged): agreement median {:.2} %, worst {:.2} %, {} of {} with a contact beyond the window",
                100.0 * m.median_mode_agreement,
                100.0 * m.worst_mode_agreement,
                m.beyond_window,
                m.judged
            )
        })
        .unwrap_or_default();
    format!(
        "{name}: success {:.3} (95 % interval [{:.3}, {:.3}]), {} drops; final error worst {:.3e} m / {:.3} deg, median {:.3e} m / {:.3} deg{top}{modes}",
        s.success_rate,
        s.success_interval_95[0],
        s.success_interval_95[1],
        s.drops,
        s.worst_final_position_error_m,
        s.worst_final_angle_error_deg,
        s.median_final_position_error_m,
        s.median_final_angle_error_deg
    )
}

fn summary_lines(report: &MonteCarloReport) -> Vec<String> {
    let mut lines = vec![summary_line("open loop", &report.open_loop)];
    if let Some(c) = &report.closed_loop {
        lines.push(summary_line("closed loop", c));
    }
    if let Some(c) = &report.rapier_closed_loop {
        lines.push(summary_line("rapier closed loop", c));
    }
    lines
}
