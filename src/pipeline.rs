//! The command line's stages as library calls, for front ends other than
//! `src/main.rs` (the Python package `wholearm`): plan a scenario, verify a
//! plan into the `verify --json` report, render a plan. Each returns values
//! (no I/O); the byte-identity test (`src/python/tests/test_identity.py`)
//! checks that they give exactly what the CLI writes.

use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{FieldError, Scenario};
use wholearm_planner::controller::ControllerGains;
use wholearm_planner::pipeline::{self as planner_pipeline, PlanFailure, plan_scenario};
use wholearm_reference::closed_loop::rapier_closed_loop_in;
use wholearm_reference::{ComparisonReport, ReferenceSettings, compare};
use wholearm_verify::monte_carlo::WorldOutcome;
use wholearm_verify::world_sampling::nominal_world;
use wholearm_verify::{VerifyReport, VerifySettings, verify_plan};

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
    /// That grasp's contacts placed at these boundary parameters, deg
    /// (`wholearm plan --grasp-psi`) [None].
    pub grasp_psi: Option<String>,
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

/// Plan `scenario` as `wholearm plan` does (through
/// [`wholearm_planner::pipeline::plan_scenario`]): the randomized search, or
/// the given `sequence` from the `grasp`-th initial grasp. Same scenario and
/// request ⇒ the same plan as the CLI, bit for bit. Precondition: `scenario`
/// validated ([`Scenario::from_json`]).
pub fn plan(scenario: &Scenario, request: &PlanRequest) -> Result<Plan, PlanError> {
    let mut scenario = scenario.clone();
    if let Some(seed) = request.seed {
        scenario.planner.seed = seed;
    }
    let planner_request = match &request.sequence {
        Some(spec) => planner_pipeline::PlanRequest::Sequence {
            spec,
            grasp: request.grasp,
            grasp_psi: request.grasp_psi.as_deref(),
        },
        None if request.grasp_psi.is_some() => {
            return Err(FieldError::new(
                "grasp_psi",
                "places the grasp a sequence starts from; give sequence too",
            )
            .into());
        }
        None => planner_pipeline::PlanRequest::Search,
    };
    match plan_scenario(&scenario, planner_request, |_| {}) {
        Ok(planned) => Ok(planned.plan),
        Err(PlanFailure::Input(e)) => Err(e.into()),
        Err(PlanFailure::BadSequence(e)) => Err(FieldError::new("sequence", e).into()),
        Err(PlanFailure::BadGraspPsi(e)) => Err(FieldError::new("grasp_psi", e).into()),
        Err(PlanFailure::NoSuchGrasp { rank, found }) => {
            Err(FieldError::new("grasp", format!("{rank}: only {found} initial grasps were found")).into())
        }
        Err(e @ PlanFailure::NoGrasp(_)) => Err(PlanError::Infeasible(format!(
            "{e}; the furthest time reached is 0.000 s"
        ))),
        Err(e @ PlanFailure::NoSequence(_)) => {
            Err(PlanError::Infeasible(format!("{e} of {} s", scenario.task.duration_s)))
        }
        Err(e) => Err(PlanError::Infeasible(e.to_string())),
    }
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

/// What `verify --reference rapier` adds: the replay of the plan's torques
/// in rapier beside the verifier's rollout (open loop and tracked; its
/// verdict decides, [`compare`]), and the planner's closed loop executed in
/// rapier in the plan's own world (no noise, no delay), judged as the Monte
/// Carlo judges its worlds and reported, not judged (the closed loop
/// corrects the object's drift that joint PD tracking cannot).
#[derive(Debug, Clone)]
pub struct RapierReference {
    /// The replay's comparison and verdict.
    pub comparison: ComparisonReport,
    /// The closed loop in rapier, or why it did not run (the planner's
    /// controller takes no plan with a mode it does not plan, e.g. a palm
    /// contact inside a segment; the replay's verdict stands alone then).
    pub closed_loop: Result<WorldOutcome, String>,
}

/// [`RapierReference`] of `plan`. Preconditions: `plan` validated,
/// `settings` checked ([`check_verify_settings`]).
pub fn rapier_reference(plan: &Plan, settings: &VerifySettings) -> RapierReference {
    let rapier = ReferenceSettings::default();
    let comparison = compare(plan, settings, &rapier);
    let closed_loop = crate::robust::planner_controller(plan, ControllerGains::default()).map(|factory| {
        let mut controller = factory();
        rapier_closed_loop_in(plan, &nominal_world(plan), controller.as_mut(), settings, &rapier)
    });
    RapierReference {
        comparison,
        closed_loop,
    }
}

/// The report of `wholearm verify --json`: the verifier's `report`, plus,
/// with `--reference rapier`, the rapier comparison under `reference` and
/// the closed loop in rapier under `reference.closed_loop` (`{"not_run":
/// reason}` when it did not run).
pub fn report_value(report: &VerifyReport, reference: Option<&RapierReference>) -> serde_json::Value {
    let mut value = serde_json::to_value(report).expect("reports serialise");
    if let Some(r) = reference {
        value["reference"] = serde_json::to_value(&r.comparison).expect("comparisons serialise");
        value["reference"]["closed_loop"] = match &r.closed_loop {
            Ok(outcome) => serde_json::to_value(outcome).expect("reports serialise"),
            Err(reason) => serde_json::json!({ "not_run": reason }),
        };
    }
    value
}

/// The report of `wholearm verify --json` (with `--reference rapier` when
/// `reference` is set, [`report_value`]). Preconditions: `plan` validated,
/// `settings` checked ([`check_verify_settings`]).
pub fn verify_report_value(plan: &Plan, settings: &VerifySettings, reference: bool) -> serde_json::Value {
    let report = verify_plan(plan, settings);
    let rapier = reference.then(|| rapier_reference(plan, settings));
    report_value(&report, rapier.as_ref())
}

/// The files of `wholearm render`: the plan verified with default settings,
/// drawn with the verifier's rollout beside it. Precondition: `plan` validated.
pub fn render_files(plan: &Plan) -> Result<Vec<RenderedFile>, RenderError> {
    crate::render::render_verified(plan, &Default::default())
}
