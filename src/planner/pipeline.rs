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

use crate::initial_grasp::{GraspCandidate, GraspError, Placement, initial_grasps, placed_grasp};
use crate::model::Model;
use crate::planner;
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
        /// That grasp's contacts moved to these boundary parameters,
        /// `PSI[/EARLIER…],…` in degrees ([`parse_grasp_psi`]), as the
        /// continuous grasp move of refinement places them.
        grasp_psi: Option<&'a str>,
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
    /// Whether `grasp` is that ranked grasp moved (by refinement or
    /// `--grasp-psi`).
    pub moved: bool,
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
    /// The given grasp placement does not parse, or the grasp placed there
    /// fails the family's checks: bad input.
    #[error("{0}")]
    BadGraspPsi(String),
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
                | PlanFailure::BadGraspPsi(_)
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
        PlanRequest::Sequence { spec, grasp, grasp_psi } => Some((
            parse_sequence(spec, scenario, &model).map_err(PlanFailure::BadSequence)?,
            spec,
            grasp,
            grasp_psi,
        )),
    };
    let started = Instant::now();
    // The scenario with a widened initial-grasp family, when the plan was
    // found only there ([`widened_search`]).
    let mut family: Option<Scenario> = None;
    let mut grasps = initial_grasps(&model, scenario, scenario.planner.grasp_candidates).map_err(|e| match e {
        GraspError::Input(f) => PlanFailure::Input(f),
        e => PlanFailure::NoGrasp(e),
    })?;
    let grasps_s = started.elapsed().as_secs_f64();
    let (rank, moved, placed, segments, generator, search, search_s, along) = match given {
        Some((segments, spec, rank, grasp_psi)) => {
            let g = grasps.get(rank).ok_or(PlanFailure::NoSuchGrasp {
                rank,
                found: grasps.len(),
            })?;
            let placed = match grasp_psi {
                Some(text) => Some(place_grasp(&model, scenario, g, text).map_err(PlanFailure::BadGraspPsi)?),
                None => None,
            };
            (rank, None, placed, segments, sequence_generator(spec), None, 0.0, None)
        }
        None => {
            let started = Instant::now();
            let mut progress = progress;
            let (report, chosen) = match planner::plan_within(&model, scenario, &grasps, deadline, &mut progress) {
                (report, Some(chosen)) => (report, chosen),
                (mut report, None) => match widened_search(&model, scenario, grasps.len(), deadline, &mut progress) {
                    Some(Widened {
                        scenario: wide,
                        grasps: wide_grasps,
                        report,
                        chosen: Some(chosen),
                    }) => {
                        family = Some(wide);
                        grasps = wide_grasps;
                        (report, chosen)
                    }
                    failed => {
                        report.widened_family = failed.map(|w| w.grasps.len());
                        return Err(PlanFailure::NoSequence(Box::new(report)));
                    }
                },
            };
            let base = family.as_ref().unwrap_or(scenario);
            let along = (chosen.via_poses != base.task.via_poses).then(|| chosen.scenario(base));
            (
                chosen.grasp,
                chosen.moved,
                None,
                chosen.segments,
                search_generator(scenario),
                Some(report),
                started.elapsed().as_secs_f64(),
                along,
            )
        }
    };
    // A plan made along a generated path carries it in its scenario, one
    // found in a widened family that family's size.
    let scenario = along.as_ref().or(family.as_ref()).unwrap_or(scenario);
    let start = match (&moved, &placed) {
        (Some(g), _) => GraspStart::Moved(g),
        (_, Some(g)) => GraspStart::Placed(g),
        _ => GraspStart::Ranked,
    };
    let searched = search.is_some();
    let started = Instant::now();
    let (plan, run) = plan_file(&model, scenario, &grasps, rank, start, &segments, generator, search).map_err(|f| {
        if searched {
            PlanFailure::Rerun(f)
        } else {
            PlanFailure::SequenceFails(f)
        }
    })?;
    let is_moved = moved.is_some() || placed.is_some();
    let grasp = moved.or(placed).unwrap_or_else(|| grasps[rank].clone());
    Ok(Planned {
        plan,
        moved: is_moved,
        grasp,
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

/// How much wider than `planner.grasp_candidates` the family searched
/// after the first search found nothing is ([`widened_search`]).
pub const WIDEN_FAMILY: usize = 2;

/// A search over a widened initial-grasp family ([`widened_search`]).
struct Widened {
    /// The scenario with `planner.grasp_candidates` widened.
    scenario: Scenario,
    /// Its family.
    grasps: Vec<GraspCandidate>,
    report: SearchReport,
    chosen: Option<planner::Chosen>,
}

/// When the search over the scenario's initial-grasp family found no
/// complete sequence on any path: the search again along the scenario's
/// own path over a family [`WIDEN_FAMILY`] times wider (evenly spaced over
/// the same ranking, so it holds members the first did not). The members
/// the search tries are those best ranked by static friction margin, and
/// a grasp that holds the object well at rest may still fail on the way
/// (measured: the paper task at μ = 0.6 fails from every member of its
/// 24, and plans from the 48). `None` when the family has no more members
/// than `found` (the size of the first) or the deadline has passed.
fn widened_search(
    model: &Model,
    scenario: &Scenario,
    found: usize,
    deadline: Option<Instant>,
    progress: impl FnMut(&SearchReport),
) -> Option<Widened> {
    if deadline.is_some_and(|d| Instant::now() >= d) {
        return None;
    }
    let mut wide = scenario.clone();
    wide.planner.grasp_candidates = scenario.planner.grasp_candidates.saturating_mul(WIDEN_FAMILY);
    let grasps = initial_grasps(model, &wide, wide.planner.grasp_candidates).ok()?;
    if grasps.len() <= found {
        return None;
    }
    // Along the scenario's own path only: generated paths were searched
    // with the first family already.
    let mut own = wide.clone();
    own.planner.generated_paths = 0;
    let (mut report, chosen) = planner::plan_within(model, &own, &grasps, deadline, progress);
    report.widened_family = Some(grasps.len());
    Some(Widened {
        scenario: wide,
        grasps,
        report,
        chosen,
    })
}

/// Where a plan's initial grasp comes from, beside its rank in the family.
#[derive(Debug, Clone, Copy)]
pub enum GraspStart<'a> {
    /// The ranked grasp itself.
    Ranked,
    /// The ranked grasp moved continuously by refinement.
    Moved(&'a GraspCandidate),
    /// The ranked grasp placed by the user (`--grasp-psi`).
    Placed(&'a GraspCandidate),
}

/// The plan file of `segments` run from grasp `rank` of `grasps` (or from
/// it as `start` moved it) along `scenario`'s path, with `generator` and
/// the `search` report, if any; the grasp criterion says why it starts
/// there ([`state_grasp_criterion`], and how the grasp was moved). The one
/// writer of searched plans, for `wholearm plan` ([`plan_scenario`]) and
/// library callers ([`planner::chosen_plan`]). Returns the plan and the run.
#[allow(clippy::too_many_arguments)]
pub fn plan_file(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    rank: usize,
    start: GraspStart<'_>,
    segments: &[SegmentSpec],
    generator: String,
    search: Option<SearchReport>,
) -> Result<(Plan, SequenceRun), SequenceFailure> {
    let grasp = match start {
        GraspStart::Ranked => &grasps[rank],
        GraspStart::Moved(g) | GraspStart::Placed(g) => g,
    };
    let (mut plan, run) = run_into_plan(model, scenario, grasp, grasps.len(), segments, generator, search)?;
    state_grasp_criterion(&mut plan, rank);
    let note = match start {
        GraspStart::Ranked => None,
        GraspStart::Moved(g) => Some(moved_note(&grasps[rank], g)),
        GraspStart::Placed(g) => Some(format!("placed by --grasp-psi at ψ [{}] deg", psi_note(g))),
    };
    if let (Some(note), Some(c)) = (note, plan.initial_grasp.as_mut()) {
        c.criterion = format!("{}; {note}", c.criterion);
    }
    Ok((plan, run))
}

/// How the grasp `moved` lies from the ranked grasp `from` it was moved
/// from: each contact's boundary parameter `ψ` (and earlier joints), deg.
fn moved_note(from: &GraspCandidate, moved: &GraspCandidate) -> String {
    format!(
        "then moved continuously by refinement: contact boundary parameters ψ [{}] deg (from [{}] deg)",
        psi_note(moved),
        psi_note(from)
    )
}

/// Each contact's boundary parameter `ψ` of `g` and its earlier joints, in
/// degrees as `deg` writes them: `PSI[/EARLIER…]` per contact, joined by
/// `sep` (with `","`, the form [`parse_grasp_psi`] reads).
fn psi_text(g: &GraspCandidate, deg: impl Fn(f64) -> String, sep: &str) -> String {
    g.placements
        .iter()
        .map(|p| {
            let mut v = vec![deg(p.psi.to_degrees())];
            v.extend(p.earlier.iter().map(|&e| deg(e.to_degrees())));
            v.join("/")
        })
        .collect::<Vec<_>>()
        .join(sep)
}

/// `g`'s placement for a grasp criterion: two decimals, `", "`-separated.
fn psi_note(g: &GraspCandidate) -> String {
    psi_text(g, |x| format!("{x:.2}"), ", ")
}

/// `x` with `decimals` decimals, trailing zeros and a bare point dropped:
/// `1.088`, `2` (the form of `--sequence` times and `--grasp-psi` values
/// that `plan` prints to reproduce a plan).
pub fn trimmed_decimal(x: f64, decimals: usize) -> String {
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The `--grasp-psi` value that places `g`'s contacts where they are (up to
/// 10⁻⁶°; trailing zeros dropped), e.g. `134,11`; `None` for a grasp given
/// by joint angles (no placements).
pub fn grasp_psi_arg(g: &GraspCandidate) -> Option<String> {
    (!g.placements.is_empty()).then(|| psi_text(g, |x| trimmed_decimal(x, 6), ","))
}

/// `plan`'s segments as the `--sequence` argument that runs them again
/// (`t0:t1:MODE,…`, times as [`trimmed_decimal`] writes them, `t0:t1:MODE:A:B`
/// where the time law is not minimum jerk, exactly): what `plan`
/// prints to reproduce a plan, with [`grasp_psi_arg`].
pub fn sequence_arg(plan: &Plan) -> String {
    let decimal = |t: f64| trimmed_decimal(t, 6);
    plan.segments
        .iter()
        .map(|s| {
            let segment = format!("{}:{}:{}", decimal(s.t0_s), decimal(s.t1_s), s.mode);
            match s.timing_law {
                [a, b] if a != 0.0 || b != 0.0 => format!("{segment}:{a}:{b}"),
                _ => segment,
            }
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// Parse `--grasp-psi` for the ranked grasp `g`: per contact (in `g`'s
/// order, comma-separated) its boundary parameter `ψ` in degrees, then, for
/// a contact on a third link or later, the angles of the finger's earlier
/// joints, `/`-separated (the form the plan's grasp criterion prints):
/// `134,11` or `115.5/133,12`. The direction along the tangent and the
/// elbow branch stay `g`'s.
pub fn parse_grasp_psi(text: &str, g: &GraspCandidate) -> Result<Vec<Placement>, String> {
    if g.placements.is_empty() {
        return Err(
            "the scenario fixes the initial joint angles (task.initial_joint_angles_deg): no contact to place".into(),
        );
    }
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() != g.placements.len() {
        return Err(format!(
            "'{text}' gives {} contacts, the grasp has {} (one PSI[/EARLIER...] per contact, comma-separated)",
            parts.len(),
            g.placements.len()
        ));
    }
    parts
        .iter()
        .zip(&g.placements)
        .enumerate()
        .map(|(c, (part, pl))| {
            let values = part
                .split('/')
                .map(|v| match v.trim().parse::<f64>() {
                    Ok(x) if x.is_finite() => Ok(x.to_radians()),
                    _ => Err(format!(
                        "contact {}: '{}' is not a finite angle in degrees",
                        c + 1,
                        v.trim()
                    )),
                })
                .collect::<Result<Vec<f64>, String>>()?;
            if values.len() != 1 + pl.earlier.len() {
                return Err(format!(
                    "contact {}: '{part}' gives {} angles, its placement has {} (ψ and {} earlier joints)",
                    c + 1,
                    values.len(),
                    1 + pl.earlier.len(),
                    pl.earlier.len()
                ));
            }
            Ok(Placement {
                psi: values[0],
                earlier: values[1..].to_vec(),
                ..pl.clone()
            })
        })
        .collect()
}

/// The ranked grasp `g` with its contacts placed as `text` says
/// ([`parse_grasp_psi`], [`placed_grasp`]: every check of the family).
fn place_grasp(model: &Model, scenario: &Scenario, g: &GraspCandidate, text: &str) -> Result<GraspCandidate, String> {
    let placements = parse_grasp_psi(text, g)?;
    placed_grasp(model, scenario, g, &placements).ok_or_else(|| {
        format!(
            "'{text}': the grasp placed there fails the initial grasp's checks (contact inside the link, \
             the other links clear of the object, static equilibrium with the friction margin)"
        )
    })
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
