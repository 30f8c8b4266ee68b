//! The command line's stages as library calls, for front ends other than
//! `src/main.rs` (the Python package `wholearm`): plan a scenario, verify a
//! plan into the `verify --json` report, render a plan. Each returns values
//! (no I/O); the byte-identity test (`src/python/tests/test_identity.py`)
//! checks that they give exactly what the CLI writes.

use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{FieldError, Scenario};
use wholearm_planner::initial_grasp::{GraspError, initial_grasps};
use wholearm_planner::model::Model;
use wholearm_planner::planner;
use wholearm_planner::sequence::{build_plan, parse_sequence, run_sequence};
use wholearm_reference::{ReferenceSettings, compare};
use wholearm_verify::{VerifySettings, rollout, verify_plan};

use crate::render::{RenderError, RenderedFile};

/// What to plan, beyond the scenario: the options of `wholearm plan`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PlanRequest {
    /// Seed of the planner's random choices; overrides `planner.seed` [None].
    pub seed: Option<u64>,
    /// Run this segment sequence (`T0:T1:MODE,...`) instead of searching [None].
    pub sequence: Option<String>,
    /// Rank of the initial grasp a `sequence` starts from (0: the best) [0].
    pub grasp: usize,
}

/// Why [`plan`] returned no plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// Bad input (exit code 2 on the CLI): the field and why.
    #[error(transparent)]
    Input(#[from] FieldError),
    /// The planner ran and found no plan (exit code 1 on the CLI); the message
    /// is the CLI's `infeasible: …` line without the prefix.
    #[error("infeasible: {0}")]
    Infeasible(String),
}

/// Plan `scenario` as `wholearm plan` does: the randomized search, or the
/// given `sequence` from the `grasp`-th initial grasp. Same scenario and
/// request ⇒ the same plan as the CLI, bit for bit. Precondition: `scenario`
/// validated ([`Scenario::from_json`]).
pub fn plan(scenario: &Scenario, request: &PlanRequest) -> Result<Plan, PlanError> {
    let mut scenario = scenario.clone();
    if let Some(seed) = request.seed {
        scenario.planner.seed = seed;
    }
    let model = Model::new(&scenario);
    let segments = match &request.sequence {
        Some(spec) => Some(parse_sequence(spec, &scenario, &model).map_err(|e| FieldError::new("sequence", e))?),
        None => None,
    };
    let grasps = match initial_grasps(&model, &scenario, scenario.planner.grasp_candidates) {
        Ok(g) => g,
        Err(GraspError::Input(e)) => return Err(e.into()),
        Err(e @ GraspError::NoEquilibrium { .. }) => {
            return Err(PlanError::Infeasible(format!(
                "{e}; the furthest time reached is 0.000 s"
            )));
        }
    };
    let Some(segments) = segments else {
        let (report, chosen) = planner::plan(&model, &scenario, &grasps, |_| {});
        let Some(chosen) = chosen else {
            return Err(PlanError::Infeasible(format!(
                "no complete sequence within the budget; the furthest time reached is {:.3} s of {} s",
                report.furthest_time_s, scenario.task.duration_s
            )));
        };
        return planner::chosen_plan(&model, &scenario, &grasps, &report, &chosen).map_err(|f| {
            PlanError::Infeasible(format!(
                "internal error: the chosen sequence does not rerun: segment {} fails: {}",
                f.segment + 1,
                f.failure
            ))
        });
    };
    let spec = request.sequence.as_deref().unwrap_or_default();
    let grasp = grasps.get(request.grasp).ok_or_else(|| {
        FieldError::new(
            "grasp",
            format!("{}: only {} initial grasps were found", request.grasp, grasps.len()),
        )
    })?;
    let run = run_sequence(&model, &scenario, grasp, &segments)
        .map_err(|f| PlanError::Infeasible(format!("segment {} ({}) fails: {}", f.segment + 1, f.mode, f.failure)))?;
    let generator = format!("wholearm {} plan --sequence {spec}", env!("CARGO_PKG_VERSION"));
    Ok(build_plan(
        &model,
        &scenario,
        grasp,
        grasps.len(),
        &run,
        generator,
        serde_json::Value::Null,
    ))
}

/// The plan file's text as `wholearm plan` writes it: pretty JSON and a
/// final newline.
pub fn plan_file_text(plan: &Plan) -> String {
    serde_json::to_string_pretty(plan).expect("plans serialise") + "\n"
}

/// Check verifier settings given by a front end: tolerances finite and
/// positive, at least one substep. Errors name the setting.
pub fn check_verify_settings(settings: &VerifySettings) -> Result<(), FieldError> {
    for (field, v) in [
        ("position_tolerance_m", settings.position_tolerance_m),
        ("angle_tolerance_deg", settings.angle_tolerance_deg),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(FieldError::new(field, "must be a finite number > 0"));
        }
    }
    if settings.substeps == 0 {
        return Err(FieldError::new("substeps", "must be at least 1"));
    }
    Ok(())
}

/// The report of `wholearm verify --json` (with `--reference rapier` when
/// `reference` is set): the verifier's report, plus the rapier comparison
/// under `reference`. Preconditions: `plan` validated, `settings` checked
/// ([`check_verify_settings`]).
pub fn verify_report_value(plan: &Plan, settings: &VerifySettings, reference: bool) -> serde_json::Value {
    let report = verify_plan(plan, settings);
    let mut value = serde_json::to_value(&report).expect("reports serialise");
    if reference {
        let c = compare(plan, settings, &ReferenceSettings::default());
        value["reference"] = serde_json::to_value(&c).expect("comparisons serialise");
    }
    value
}

/// The files of `wholearm render`: the plan verified with default settings,
/// drawn with the verifier's rollout beside it. Precondition: `plan` validated.
pub fn render_files(plan: &Plan) -> Result<Vec<RenderedFile>, RenderError> {
    let settings = VerifySettings::default();
    let report = verify_plan(plan, &settings);
    let traj = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, &settings);
    crate::render::render(plan, Some(&report), &[("lemke", &traj)], &Default::default())
}
