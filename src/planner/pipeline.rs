//! From a scenario to a plan file, the one pipeline behind `wholearm plan`,
//! `wholearm bench` and the tests: build the model, search the initial
//! grasps, then either search the contact-mode sequences (section 4.2,
//! [`crate::planner::plan`]) or take a given sequence
//! ([`crate::sequence::parse_sequence`]), run the sequence into its plan
//! ([`run_into_plan`]). No I/O; each stage's wall time is returned for the
//! speed figures.

use std::time::Instant;

use thiserror::Error;
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{FieldError, Scenario};
use wholearm_formats::search::SearchReport;

use crate::initial_grasp::{GraspCandidate, GraspError, initial_grasps};
use crate::model::Model;
use crate::planner;
use crate::refine::{GRASP_BUDGET_DIVISOR, refine_grasp};
use crate::sequence::{SegmentSpec, SequenceFailure, SequenceRun, build_plan, parse_sequence, run_sequence};

/// What to plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlanRequest<'a> {
    /// Search the contact-mode sequences and keep the cheapest (31).
    #[default]
    Search,
    /// Run this sequence `T0:T1:MODE,…` (syntax: [`crate::sequence`]).
    Sequence {
        /// The sequence as the user wrote it.
        spec: &'a str,
        /// Rank of the initial grasp to start from (0: the best).
        grasp: usize,
    },
}

/// Wall time of each stage, s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimes {
    /// The initial-grasp search.
    pub grasps_s: f64,
    /// The contact-mode search (0 for a given sequence).
    pub search_s: f64,
    /// Running the chosen (or given) sequence and writing its plan.
    pub run_s: f64,
}

/// A plan and what made it.
#[derive(Debug, Clone)]
pub struct Planned {
    /// The plan file (the search report, when searched, in `plan.search`).
    pub plan: Plan,
    /// The initial grasp the plan starts from.
    pub grasp: GraspCandidate,
    /// Rank of that grasp in the family (0-based).
    pub grasp_rank: usize,
    /// Candidate initial grasps found.
    pub candidates: usize,
    /// The run of the plan's sequence (steps, costs, extremes).
    pub run: SequenceRun,
    /// Wall time of each stage.
    pub times: StageTimes,
}

/// Why no plan was made.
#[derive(Debug, Clone, Error)]
pub enum PlanFailure {
    /// The scenario admits no grasp geometry: bad input.
    #[error(transparent)]
    Input(#[from] FieldError),
    /// The given sequence does not parse for this scenario: bad input.
    #[error("{0}")]
    BadSequence(String),
    /// The requested grasp rank is beyond the family found: bad input.
    #[error("only {found} initial grasps were found, rank {rank} was asked for")]
    NoSuchGrasp {
        /// The requested rank.
        rank: usize,
        /// Grasps found.
        found: usize,
    },
    /// No initial grasp holds the object at rest: infeasible.
    #[error("{0}")]
    NoGrasp(GraspError),
    /// The search found no complete sequence within its budget: infeasible.
    #[error(
        "no complete sequence within the budget; the furthest time reached is {:.3} s",
        .0.furthest_time_s
    )]
    NoSequence(Box<SearchReport>),
    /// The given sequence fails at some instant: infeasible.
    #[error("segment {} ({}) fails: {}", .0.segment + 1, .0.mode, .0.failure)]
    SequenceFails(SequenceFailure),
    /// The chosen sequence failed when run again (the search is
    /// deterministic, so this is a bug).
    #[error(
        "internal error: the chosen sequence does not rerun: segment {} fails: {}",
        .0.segment + 1,
        .0.failure
    )]
    Rerun(SequenceFailure),
}

impl PlanFailure {
    /// Whether the failure is the input's (exit 2) rather than the task's (exit 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            PlanFailure::Input(_)
                | PlanFailure::BadSequence(_)
                | PlanFailure::NoSuchGrasp { .. }
                | PlanFailure::Rerun(_)
        )
    }
}

/// The `generator` of a searched plan.
pub(crate) fn search_generator(scenario: &Scenario) -> String {
    format!(
        "wholearm {} plan (seed {})",
        env!("CARGO_PKG_VERSION"),
        scenario.planner.seed
    )
}

/// The `generator` of a plan of a given sequence.
fn sequence_generator(spec: &str) -> String {
    format!("wholearm {} plan --sequence {spec}", env!("CARGO_PKG_VERSION"))
}

/// Plan `scenario` as `request` says; `progress` sees the search report
/// after each batch of transition graphs. Same scenario and seed ⇒ the same
/// plan, whatever the thread count.
pub fn plan_scenario(
    scenario: &Scenario,
    request: PlanRequest<'_>,
    progress: impl FnMut(&SearchReport),
) -> Result<Planned, PlanFailure> {
    plan_scenario_within(scenario, request, None, progress)
}

/// [`plan_scenario`] with a wall-clock `deadline` for the search
/// ([`planner::plan_within`]): the best plan found by then. The result then
/// depends on the machine's speed and load; only without a deadline is it
/// determined by the scenario and seed.
pub fn plan_scenario_within(
    scenario: &Scenario,
    request: PlanRequest<'_>,
    deadline: Option<Instant>,
    progress: impl FnMut(&SearchReport),
) -> Result<Planned, PlanFailure> {
    let model = Model::new(scenario);
    let given = match request {
        PlanRequest::Search => None,
        PlanRequest::Sequence { spec, grasp } => Some((
            parse_sequence(spec, scenario, &model).map_err(PlanFailure::BadSequence)?,
            spec,
            grasp,
        )),
    };
    let started = Instant::now();
    let grasps = initial_grasps(&model, scenario, scenario.planner.grasp_candidates).map_err(|e| match e {
        GraspError::Input(f) => PlanFailure::Input(f),
        e => PlanFailure::NoGrasp(e),
    })?;
    let grasps_s = started.elapsed().as_secs_f64();
    let mut moved: Option<GraspCandidate> = None;
    let (rank, segments, generator, search, search_s, along) = match given {
        Some((segments, spec, rank)) => (rank, segments, sequence_generator(spec), None, 0.0, None),
        None => {
            let started = Instant::now();
            let (mut report, chosen) = planner::plan_within(&model, scenario, &grasps, deadline, progress);
            let Some(mut chosen) = chosen else {
                return Err(PlanFailure::NoSequence(Box::new(report)));
            };
            let along = (chosen.via_poses != scenario.task.via_poses).then(|| chosen.scenario(scenario));
            moved = move_grasp(
                &model,
                along.as_ref().unwrap_or(scenario),
                &grasps,
                &mut report,
                &mut chosen,
                deadline,
            );
            let search_s = started.elapsed().as_secs_f64();
            (
                chosen.grasp,
                chosen.segments,
                search_generator(scenario),
                Some(report),
                search_s,
                along,
            )
        }
    };
    // A plan made along a generated path carries it in its scenario.
    let scenario = along.as_ref().unwrap_or(scenario);
    let grasp = match &moved {
        Some(g) => g,
        None => grasps.get(rank).ok_or(PlanFailure::NoSuchGrasp {
            rank,
            found: grasps.len(),
        })?,
    };
    let searched = search.is_some();
    let started = Instant::now();
    let (mut plan, run) =
        run_into_plan(&model, scenario, grasp, grasps.len(), &segments, generator, search).map_err(|f| {
            if searched {
                PlanFailure::Rerun(f)
            } else {
                PlanFailure::SequenceFails(f)
            }
        })?;
    state_grasp_criterion(&mut plan, rank);
    if let (Some(g), Some(c)) = (&moved, plan.initial_grasp.as_mut()) {
        c.criterion = format!("{}; {}", c.criterion, moved_note(&grasps[rank], g));
    }
    Ok(Planned {
        plan,
        grasp: grasp.clone(),
        grasp_rank: rank,
        candidates: grasps.len(),
        run,
        times: StageTimes {
            grasps_s,
            search_s,
            run_s: started.elapsed().as_secs_f64(),
        },
    })
}

/// The continuous move of the chosen initial grasp after the refinement
/// ([`refine_grasp`], with `refine_evaluations / GRASP_BUDGET_DIVISOR`
/// evaluations more): when it finds a cheaper start, `chosen` takes the
/// segments as run from it, `report.refinement` its cost, evaluations and
/// switching times, and the moved grasp is returned. `scenario` is the one
/// the sequence runs in. Nothing when refinement is off.
fn move_grasp(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    report: &mut SearchReport,
    chosen: &mut planner::Chosen,
    deadline: Option<Instant>,
) -> Option<GraspCandidate> {
    let budget = scenario.planner.refine_evaluations / GRASP_BUDGET_DIVISOR;
    let refinement = report.refinement.as_mut()?;
    if budget == 0 || deadline.is_some_and(|d| Instant::now() >= d) {
        return None;
    }
    let r = refine_grasp(
        model,
        scenario,
        &grasps[chosen.grasp],
        &chosen.segments,
        refinement.cost_after,
        budget,
        deadline,
    );
    refinement.evaluations += r.evaluations;
    let grasp = r.grasp?;
    refinement.cost_after = r.cost;
    refinement.switching_times_s = r
        .segments
        .iter()
        .skip(1)
        .map(|s| s.k0 as f64 * scenario.planner.dt_s)
        .collect();
    chosen.segments = r.segments;
    Some(grasp)
}

/// How the grasp `moved` lies from the ranked grasp `from` it was moved
/// from: each contact's boundary parameter `ψ` (and earlier joints), deg.
fn moved_note(from: &GraspCandidate, moved: &GraspCandidate) -> String {
    let deg = |g: &GraspCandidate| -> Vec<String> {
        g.placements
            .iter()
            .map(|p| {
                let mut v = vec![format!("{:.2}", p.psi.to_degrees())];
                v.extend(p.earlier.iter().map(|e| format!("{:.2}", e.to_degrees())));
                v.join("/")
            })
            .collect()
    };
    format!(
        "then moved continuously by refinement: contact boundary parameters ψ [{}] deg (from [{}] deg)",
        deg(moved).join(", "),
        deg(from).join(", ")
    )
}

/// Run `segments` from `grasp` (one of `candidates`) and write the plan
/// file, with `generator` and the `search` report, if any; returns the plan
/// and the run.
pub fn run_into_plan(
    model: &Model,
    scenario: &Scenario,
    grasp: &GraspCandidate,
    candidates: usize,
    segments: &[SegmentSpec],
    generator: String,
    search: Option<SearchReport>,
) -> Result<(Plan, SequenceRun), SequenceFailure> {
    let run = run_sequence(model, scenario, grasp, segments)?;
    let plan = build_plan(model, scenario, grasp, candidates, &run, generator, search);
    Ok((plan, run))
}

/// The true criterion by which `plan`'s initial grasp, rank `rank` (0-based)
/// of the family, was chosen: the family is ranked by the static grasp's
/// friction margin, but a search keeps the grasp of the cheapest sequence
/// (31), which refinement may move to another rank.
pub fn grasp_criterion(rank: usize, candidates: usize, search: Option<&SearchReport>) -> String {
    let family = format!(
        "rank {rank} (0-based) of {candidates} candidates ranked by the friction margin of the static grasp (rank 0: largest)"
    );
    match search {
        None => format!("{family}, given by --grasp"),
        Some(r) => {
            let picked = r.chosen.and_then(|i| r.sequences.get(i)).map(|s| s.grasp);
            let how = match (&r.refinement, picked) {
                (Some(f), Some(g)) if f.grasp != g => format!(
                    "the search's cheapest complete sequence (cost (31)) over the {} best-ranked grasps started from grasp {g}; \
                     refinement found it cheaper from grasp {}",
                    r.grasps_tried, f.grasp
                ),
                _ => format!(
                    "the start of the cheapest complete sequence (cost (31)) over the {} best-ranked grasps",
                    r.grasps_tried
                ),
            };
            format!("{family}: {how}")
        }
    }
}

/// Set `plan.initial_grasp.criterion` to [`grasp_criterion`] for the plan's
/// grasp of rank `rank` (the plan file otherwise says only how the family
/// is ranked, which is not why a searched plan starts where it does).
pub fn state_grasp_criterion(plan: &mut Plan, rank: usize) {
    let search = plan.search.clone();
    if let Some(g) = plan.initial_grasp.as_mut() {
        g.criterion = grasp_criterion(rank, g.candidates, search.as_ref());
    }
}
