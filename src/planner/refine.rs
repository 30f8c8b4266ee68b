//! Refinement after the search (issue 15): a local, deterministic optimiser
//! over the continuous choices of the complete sequences the search found.
//!
//! The search of section 4.2 draws switching times at random and takes the
//! first initial grasp whose graph reaches the goal; the selection (31)
//! picks the cheapest of what it happened to find. Refinement improves on
//! that choice with these moves, each candidate judged by the same code as
//! the search ([`run_sequence`]: conditions (22)–(28), friction, geometry
//! and joint limits stay hard constraints) plus the whole-arm touch rule:
//!
//! 1. **Merge**: consecutive segments of the same mode collapse into one
//!    (e.g. R1R2 → R1R2 → R1R2 becomes one R1R2), for every found sequence.
//! 2. **Grasp**: the incumbent's segments are run from every other member of
//!    the ranked initial-grasp family.
//! 3. **Structure** (with as many evaluations again as it has moves): the
//!    incumbent merged and collapsed to one mode per contact set again (the
//!    grasp move may have made that feasible), and, for each whole-arm
//!    touch, the touching segment left before the touch (at the fractions
//!    [`LEAVE_BEFORE_TOUCH`] of the way) in each other mode of its contact
//!    set, kept to the goal: a slide of the contacts already made may avoid
//!    a touch that the search's random switching times made.
//! 4. **Switching times**: a pattern search moves each interior switching
//!    time by ±h steps (h halving from [`PATTERN_START_STEPS`] to 1); every
//!    segment keeps at least `segment_min_s`.
//! 5. **Via-poses** (only on a path through via-poses, with as many
//!    evaluations again): a pattern search moves each via-pose's `x`, `z`
//!    by ±h ([`VIA_START_M`], halving [`VIA_HALVINGS`] times) and its angle
//!    by ±h·[`VIA_DEG_PER_M`]; a moved pose must keep the object clear of
//!    the palm (the scenario validates).
//!
//! 6. **Time laws** ([`refine_timing`], after the continuous grasp move,
//!    with a budget of its own): each segment's time law ([`TimingLaw`],
//!    minimum jerk as searched) moved by fitted quadratics, the geometry,
//!    switching times and grasp kept.
//!
//! A candidate is *admissible* when it runs to the goal and every link a
//! mode adds to the contact set (a whole-arm contact) is within
//! `touch_tolerance_m` of the object at the switching time that adds it: a
//! new contact coincides with a switching time, as in the search. Each
//! move batch is evaluated in parallel and reduced in index order (lowest
//! cost, then lowest index), so the result does not depend on the thread
//! count. The merge, grasp and switching-time moves run at most
//! `refine_evaluations` candidates (the structure and via-pose moves add
//! their own budgets, the continuous grasp move after them its own); 0
//! turns refinement off. The refined cost is never above the search's.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use wholearm_formats::scenario::{LinkRef, Scenario, ViaPose};

use crate::contact_mode::{Mode, allowed_modes};
use crate::geometry::link_object_distance;
use crate::initial_grasp::{GraspCandidate, Placement, placed_grasp};
use crate::inverse::{Failure, HandObjectState, KinematicRun, TimedFailure};
use crate::model::Model;
use crate::path::with_via_poses;
use crate::planner::{Chosen, min_segment_steps, segment_ends_ok};
use crate::sequence::{
    SegmentSpec, close_touch, finish_one, inverse_interpolation, kinematics_of, run_one, run_sequence,
};
use crate::trajectory::{NominalTrajectory, TimingLaw};

/// First step of the switching-time pattern search, in time steps (0.128 s
/// at the default 1 ms).
pub const PATTERN_START_STEPS: usize = 128;

/// First step of the via-pose pattern search, m.
pub const VIA_START_M: f64 = 0.016;

/// Halvings of the via-pose step after the first.
pub const VIA_HALVINGS: usize = 3;

/// Angle step of the via-pose pattern search per metre of position step,
/// deg/m (4° at the first step).
pub const VIA_DEG_PER_M: f64 = 250.0;

/// First step of the initial-grasp pattern search, rad (2°: the ranked
/// family samples `ψ` every 1.5°).
pub const GRASP_START_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// Halvings of the initial-grasp step after the first (the last step is
/// 0.125°, about 0.2 mm along the boundary of the paper's object).
pub const GRASP_HALVINGS: usize = 4;

/// The continuous move of the initial grasp runs up to
/// `refine_evaluations / GRASP_BUDGET_DIVISOR` candidates after the other
/// moves (12 by default, a quarter more than the other moves' budget; on
/// the exact paper task they take the cost from 80.24 to 79.68, and at
/// friction margin 1.0 from 75.55 to 75.48).
pub const GRASP_BUDGET_DIVISOR: usize = 4;

/// First step of the time-law move ([`refine_timing`]), in units of the
/// law's coefficients `a`, `b` (admissible laws reach about ±80 along `a = −b`;
/// round one reaches ±16, round two ±24; from a first step of 16 the paper
/// plan was cheaper still, but exact `spin_disk`'s slide, moved to
/// (−32, −16), failed the mode verdict: 98.95 %).
pub const TIMING_START: f64 = 8.0;

/// The time-law move's lattice: fitted laws are rounded to multiples of
/// this (a plan's `reproduce:` line prints them exactly).
pub const TIMING_LATTICE: f64 = 0.125;

/// The time-law move runs up to `refine_evaluations / TIMING_BUDGET_DIVISOR`
/// candidates after the continuous grasp move (16 by default: the
/// incumbent, then two rounds of five probes and a fitted candidate).
pub const TIMING_BUDGET_DIVISOR: usize = 3;

/// The probes of a time-law round, applied to every segment's law at once:
/// with the centre they fix a quadratic in `(a, b)` per segment.
const TIMING_PROBES: [[f64; 2]; 5] = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0]];

/// Where the structure moves leave a segment that ends at a whole-arm
/// touch for another mode of its contact set, as fractions of the way from
/// its start to the touch ([`structure_moves`]).
pub const LEAVE_BEFORE_TOUCH: [f64; 2] = [0.5, 0.75];

/// What refinement did.
#[derive(Debug, Clone, PartialEq)]
pub struct Refinement {
    /// The refined sequence (the search's choice when nothing better was found).
    pub chosen: Chosen,
    /// Cost (31) of the search's choice.
    pub cost_before: f64,
    /// Cost (31) of the refined sequence (≤ `cost_before`).
    pub cost_after: f64,
    /// Candidates run.
    pub evaluations: usize,
}

/// Why a candidate is not admissible.
#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    /// The sequence does not run to the goal (its failing segment, 0-based).
    Infeasible {
        /// Failing segment.
        segment: usize,
    },
    /// A whole-arm contact is added at a switching time while its link is
    /// still off the object.
    TouchGap {
        /// Segment whose mode adds the link.
        segment: usize,
        /// The link.
        link: LinkRef,
        /// Its distance to the object at the switching time, m.
        gap_m: f64,
    },
    /// The candidate's cost (31) over its first segments, up to `segment`
    /// (0-based), already keeps it from beating the incumbent or the
    /// cheapest candidate of its batch: it is not run further.
    Costlier {
        /// The last segment run.
        segment: usize,
    },
    /// A segment (as run, touch switching times re-found) is shorter than
    /// `segment_min_s` or ends less than that before the goal.
    ShortSegment {
        /// The segment, 0-based.
        segment: usize,
    },
}

/// An admissible candidate: its segments as run (touch switching times
/// re-found) and its cost (31).
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    /// The segments as run.
    pub segments: Vec<SegmentSpec>,
    /// Cost (31).
    pub cost: f64,
    /// Each segment's part of `cost`.
    pub segment_costs: Vec<f64>,
}

/// Run `segments` from `grasp`, segment by segment with the search's own
/// segment runner, and check the touch rule. A segment followed by a mode
/// that adds a link (a whole-arm contact) ends where that link touches:
/// its end is re-found as in the search (shortened by bisection from the
/// proposed end when the link touches earlier, or searched up to one step
/// before the next segment's end when it has not touched yet), so moving
/// an earlier switching time or the grasp keeps the touch on a switching
/// time. A candidate with a segment shorter than `segment_min_s` (or one
/// ending less than `segment_min_s` before the goal, [`segment_ends_ok`]) is
/// rejected, as in the search.
pub fn evaluate(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    grasp: &GraspCandidate,
    segments: &[SegmentSpec],
) -> Result<Evaluated, Rejection> {
    evaluate_with(model, scenario, nominal, grasp, segments, Bracket::Bisect)
}

/// How [`TouchEnd::end`] brackets a touch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Bracket {
    /// The bracket between the segment's start and the proposed end (or
    /// one step before the next segment's end), narrowed by interpolation
    /// of the end gap, safeguarded by bisection ([`narrow_to_touch`]): at
    /// most about 5·log₂ of the segment's steps runs wherever the touch is,
    /// a few where the gap falls smoothly to it.
    Bisect,
    /// Galloping from the proposed end (steps 1, 2, 4, … down while
    /// touched, up while not), then narrowed the same way: a few runs when
    /// the touch moved little, as after a small move of the grasp.
    Gallop,
}

/// [`evaluate`] with the touches bracketed as `bracket` says (the same
/// touch step whenever "touched by this end" is monotone in the end).
pub fn evaluate_with(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    grasp: &GraspCandidate,
    segments: &[SegmentSpec],
    bracket: Bracket,
) -> Result<Evaluated, Rejection> {
    evaluate_memo(model, scenario, nominal, grasp, segments, bracket, None, None)
}

/// One segment of a candidate as [`evaluate_with`] ran it: the segment (its
/// end re-found at a touch), its cost (31) and its end state.
#[derive(Debug, Clone)]
struct SegmentRun {
    spec: SegmentSpec,
    cost: f64,
    end: HandObjectState,
}

/// What every run of a segment from one start shares within one refinement
/// (the model and scenario fixed): the path (its via-poses), the start
/// state, the first step, the mode, the start pose's shift and the time
/// law; floats by their bits.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct RunBase {
    path: Vec<u64>,
    start: Vec<u64>,
    k0: usize,
    mode: Mode,
    shift0: u64,
    law: [u64; 2],
}

impl RunBase {
    fn new(path: &[ViaPose], start: &HandObjectState, seg: &SegmentSpec) -> Self {
        let bits = |v: &mut dyn Iterator<Item = f64>| v.map(f64::to_bits).collect::<Vec<u64>>();
        RunBase {
            path: bits(&mut path.iter().flat_map(|v| [v.t_s, v.x_m, v.z_m, v.angle_deg])),
            start: bits(
                &mut start
                    .q
                    .iter()
                    .chain(&start.q_dot)
                    .chain(&start.theta)
                    .chain(&start.theta_dot)
                    .copied(),
            ),
            k0: seg.k0,
            mode: seg.mode.clone(),
            shift0: seg.pose_shift_s[0].to_bits(),
            law: seg.law.pair().map(f64::to_bits),
        }
    }
}

/// Everything a segment's run in [`evaluate_with`] depends on within one
/// refinement: its [`RunBase`], the segment's proposed end and end pose
/// shift, the link it ends touching with the next segment's end, and the
/// bracket.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct MemoKey {
    base: RunBase,
    k1: usize,
    shift1: u64,
    next: Option<(LinkRef, usize)>,
    bracket: Bracket,
}

/// Whether a segment from a [`RunBase`] to an end step has touched its
/// link by then ([`TouchEnd::end`]'s test, without the kinematic pass).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Probe {
    /// Not touched, and the segment to that end is feasible; the end gap, m.
    Free(f64),
    /// Touched, but not admissible there; the end gap (m) when the
    /// kinematic pass reached the end.
    Fail(Option<f64>),
    /// Touched within `touch_tolerance_m`, its kinematic pass feasible; the
    /// end gap, m.
    Touch(f64),
    /// Not touched by the kinematic pass, which is all that was run; the end
    /// gap, m.
    KinematicsFree(f64),
    /// Touched: the kinematic pass met the link before the end; the end
    /// step at which a segment would arrive at rest at the pose of that
    /// touch ([`touch_end_estimate`]).
    TouchedBefore(f64),
}

/// Runs of one refinement by their inputs: candidates that share a start
/// (the same grasp and earlier segments, as the merges of one grasp's
/// sequences or a switching time moved late in the sequence) run each
/// segment once ([`MemoKey`]), and candidates whose touch brackets of one
/// segment meet at the same end step (a segment proposed to end at
/// different times from one start) test that end ([`Probe`]) and close the
/// touch there once. Each entry is a function of its key, so what the memo
/// holds never changes a result, whichever thread ran it first.
#[derive(Default)]
struct SegmentMemo {
    runs: Mutex<HashMap<MemoKey, Option<SegmentRun>>>,
    probes: Mutex<HashMap<(RunBase, usize, LinkRef), Probe>>,
    closed: Mutex<HashMap<(RunBase, usize, LinkRef), Option<SegmentRun>>>,
}

/// The entry of `key` in `map`, run (without holding the lock) and kept
/// when absent.
fn memo_get_or_run<K: Eq + std::hash::Hash, V: Clone>(
    map: &Mutex<HashMap<K, V>>,
    key: K,
    run: impl FnOnce() -> V,
) -> V {
    if let Some(hit) = map.lock().expect("memo lock").get(&key) {
        return hit.clone();
    }
    let done = run();
    map.lock().expect("memo lock").insert(key, done.clone());
    done
}

/// A segment's entries in the memo: its [`RunBase`] with the memo.
struct SegmentEntries<'a> {
    memo: &'a SegmentMemo,
    base: RunBase,
}

/// The costs a candidate of a batch must stay under to matter: the
/// incumbent's (a candidate wins only when strictly cheaper) and the
/// cheapest admissible candidate of the batch completed so far (ties go to
/// the lower index, so only a dearer one is out). Costs (31) are sums of
/// nonnegative segment costs, so a candidate whose cost over its first
/// segments is already out stops there, and the batch's winner is never
/// stopped: its result does not depend on which thread ran what first.
struct CostBound {
    incumbent: f64,
    batch: AtomicU64,
}

impl CostBound {
    fn new(incumbent: f64) -> Self {
        CostBound {
            incumbent,
            batch: AtomicU64::new(f64::INFINITY.to_bits()),
        }
    }

    /// Whether a candidate that has cost `partial` so far cannot win.
    fn out(&self, partial: f64) -> bool {
        partial >= self.incumbent || partial > f64::from_bits(self.batch.load(Ordering::Relaxed))
    }

    /// An admissible candidate of the batch cost `cost`.
    fn offer(&self, cost: f64) {
        let _ = self.batch.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |b| {
            (cost < f64::from_bits(b)).then_some(cost.to_bits())
        });
    }
}

/// [`evaluate_with`] along the path through `path` (the via-poses of
/// `nominal`), with the runs kept in `memo`, if any; with a `bound`, a
/// candidate out of it ([`CostBound::out`]) stops as
/// [`Rejection::Costlier`].
#[allow(clippy::too_many_arguments)]
fn evaluate_memo(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    grasp: &GraspCandidate,
    segments: &[SegmentSpec],
    bracket: Bracket,
    memo: Option<(&SegmentMemo, &[ViaPose])>,
    bound: Option<&CostBound>,
) -> Result<Evaluated, Rejection> {
    let tol = scenario.planner.touch_tolerance_m;
    let mut segs = segments.to_vec();
    let mut state = grasp.state(scenario.task.start.to_q());
    let mut contacts: Vec<LinkRef> = grasp.links.clone();
    let mut cost = 0.0;
    let mut segment_costs = Vec::with_capacity(segs.len());
    // The path time by which the current subgoal's pose is off the grid.
    let mut shift = 0.0;
    for j in 0..segs.len() {
        segs[j].pose_shift_s = [shift, 0.0];
        let links = segs[j].mode.links();
        touch_rule(model, tol, &contacts, &links, &state, j)?;
        contacts = links;
        let added: Vec<LinkRef> = segs
            .get(j + 1)
            .map(|n| n.mode.links().into_iter().filter(|l| !contacts.contains(l)).collect())
            .unwrap_or_default();
        let next = match added.as_slice() {
            [link] => Some((*link, segs[j + 1].k1)),
            _ => None,
        };
        let entries = memo.map(|(memo, path)| SegmentEntries {
            memo,
            base: RunBase::new(path, &state, &segs[j]),
        });
        let run = || -> Option<SegmentRun> {
            match next {
                Some((link, _)) => TouchEnd {
                    model,
                    scenario,
                    nominal,
                    segs: &segs,
                    j,
                    state: &state,
                    link,
                    bracket,
                    entries: entries.as_ref(),
                }
                .run(),
                None => {
                    let out = run_one(model, scenario, nominal, &segs[j], &state).ok()?;
                    Some(SegmentRun {
                        spec: segs[j].clone(),
                        cost: out.cost(scenario.planner.cost),
                        end: out.end,
                    })
                }
            }
        };
        let done = match &entries {
            Some(e) => {
                let key = MemoKey {
                    base: e.base.clone(),
                    k1: segs[j].k1,
                    shift1: segs[j].pose_shift_s[1].to_bits(),
                    next,
                    bracket,
                };
                memo_get_or_run(&e.memo.runs, key, run)
            }
            None => run(),
        }
        .ok_or(Rejection::Infeasible { segment: j })?;
        if let Some(n) = segs.get_mut(j + 1) {
            n.k0 = done.spec.k1;
        }
        segs[j] = done.spec;
        cost += done.cost;
        segment_costs.push(done.cost);
        if bound.is_some_and(|b| b.out(cost)) {
            return Err(Rejection::Costlier { segment: j });
        }
        shift = segs[j].pose_shift_s[1];
        state = done.end;
    }
    let (k_goal, min_steps) = (scenario.n_steps(), min_segment_steps(&scenario.planner));
    if let Some(segment) = segs
        .iter()
        .position(|s| !segment_ends_ok(s.k0, s.k1, k_goal, min_steps))
    {
        return Err(Rejection::ShortSegment { segment });
    }
    if let Some(b) = bound {
        b.offer(cost);
    }
    Ok(Evaluated {
        segments: segs,
        cost,
        segment_costs,
    })
}

/// The touch rule at the start of segment `j` (contact set `links`, from
/// `state`, after the contact set `contacts`): no contact is let go, and
/// every link the segment adds is within `tol` of the object.
fn touch_rule(
    model: &Model,
    tol: f64,
    contacts: &[LinkRef],
    links: &[LinkRef],
    state: &HandObjectState,
    j: usize,
) -> Result<(), Rejection> {
    if contacts.iter().any(|l| !links.contains(l)) {
        return Err(Rejection::Infeasible { segment: j });
    }
    for &link in links.iter().filter(|l| !contacts.contains(l)) {
        let gap_m = link_object_distance(model, link, state.q, &state.theta);
        if gap_m > tol {
            return Err(Rejection::TouchGap {
                segment: j,
                link,
                gap_m,
            });
        }
    }
    Ok(())
}

/// `segments` run from `grasp` with their ends as they are, as a plan is
/// run ([`run_sequence`]: a touch the next segment makes a contact closed
/// exactly), and the touch rule checked at each segment's start
/// ([`touch_rule`]): for moves that leave every segment's geometry, hence
/// its touch step, as it is ([`refine_timing`]).
fn evaluate_fixed_ends(
    model: &Model,
    scenario: &Scenario,
    grasp: &GraspCandidate,
    segments: &[SegmentSpec],
) -> Result<Evaluated, Rejection> {
    let run =
        run_sequence(model, scenario, grasp, segments).map_err(|f| Rejection::Infeasible { segment: f.segment })?;
    let tol = scenario.planner.touch_tolerance_m;
    let mut contacts: Vec<LinkRef> = grasp.links.clone();
    for (j, seg) in run.segments.iter().enumerate() {
        let links = seg.mode.links();
        touch_rule(model, tol, &contacts, &links, &run.steps[seg.k0].state, j)?;
        contacts = links;
    }
    Ok(Evaluated {
        cost: run.segment_costs.iter().sum(),
        segments: run.segments,
        segment_costs: run.segment_costs,
    })
}

/// Segment `j` of `segs` from `state`, to be ended where `link` touches
/// the object, with what its touch bracket needs.
struct TouchEnd<'a> {
    model: &'a Model,
    scenario: &'a Scenario,
    nominal: &'a NominalTrajectory,
    segs: &'a [SegmentSpec],
    j: usize,
    state: &'a HandObjectState,
    link: LinkRef,
    bracket: Bracket,
    /// The memo's entries of the segment, if any.
    entries: Option<&'a SegmentEntries<'a>>,
}

impl TouchEnd<'_> {
    /// The segment ended at step `k1`, its start pose as proposed and its
    /// end pose on the step grid.
    fn spec(&self, k1: usize) -> SegmentSpec {
        let s = &self.segs[self.j];
        SegmentSpec {
            k1,
            pose_shift_s: [s.pose_shift_s[0], 0.0],
            ..s.clone()
        }
    }

    /// The segment ended where the link touches ([`TouchEnd::end`]) and the
    /// touch closed there ([`close_touch`]); the tests of its ends and its
    /// closed run kept in the memo, if any.
    fn run(&self) -> Option<SegmentRun> {
        let Self {
            model,
            scenario,
            nominal,
            state,
            link,
            ..
        } = *self;
        let (k1, at) = self.end()?;
        let spec = self.spec(k1);
        let close = || -> Option<SegmentRun> {
            // The kinematic pass at the end taken, run again when the test
            // of that end came from the memo.
            let run = match at {
                Some(run) => run,
                None => kinematics_of(model, scenario, nominal, &spec, state).ok()?,
            };
            let out = finish_one(model, scenario, nominal, &spec, state, run).ok()?;
            let (spec, out) = close_touch(model, scenario, nominal, spec.clone(), out, state, link);
            Some(SegmentRun {
                spec,
                cost: out.cost(scenario.planner.cost),
                end: out.end,
            })
        };
        match self.entries {
            Some(e) => memo_get_or_run(&e.memo.closed, (e.base.clone(), k1, link), close),
            None => close(),
        }
    }

    /// The end step where the link touches the object: the first end step
    /// by which the link has touched (the segment to that end fails with a
    /// new contact of the link, or ends with it within `touch_tolerance_m`),
    /// between the segment's first step and its proposed end (or, when the
    /// link has not touched by the proposed end, one step before the next
    /// segment's end). The kinematic passes alone bracket it and narrow the
    /// bracket to adjacent steps (interpolating the end gap,
    /// [`narrow_to_touch`]); the end before is then run in full, as a
    /// failure there counts as touched ([`first_touch`]: the same end as
    /// bisection with full runs whenever "touched by this end" changes once
    /// in the bracket). The end taken must run feasibly with the link
    /// within the tolerance. With [`Bracket::Gallop`] the bracket is first
    /// narrowed around the proposed end. A touched end needs only its
    /// kinematic pass to be told apart (the run is completed at the end
    /// taken). Each end's test is kept in the memo, if any. Returns the
    /// end step and its kinematic pass (`None` when the end's test came
    /// from the memo), or `None` when the end taken is not admissible.
    fn end(&self) -> Option<(usize, Option<KinematicRun>)> {
        let (segs, j) = (self.segs, self.j);
        let s = &segs[j];
        // End gaps seen: the start's (the end of a segment of no length) and
        // each tested end's whose kinematic pass reached it.
        let start_gap = link_object_distance(self.model, self.link, self.state.q, &self.state.theta);
        let seen = RefCell::new(Seen {
            gaps: vec![(s.k0, start_gap)],
            touch_ends: Vec::new(),
        });
        let test = |k1: usize, full: bool| {
            let (r, gap, touch_end) = self.touched(k1, full);
            let mut seen = seen.borrow_mut();
            if let Some(g) = gap {
                seen.gaps.push((k1, g));
            }
            if let Some(e) = touch_end {
                seen.touch_ends.push((k1, e));
            }
            r
        };
        let kinematics = |k1: usize| test(k1, false);
        let bracket = match self.bracket {
            Bracket::Bisect => {
                let (mut hi, limit) = (s.k1, segs[j + 1].k1 - 1);
                let mut at_hi = kinematics(hi);
                if at_hi.is_err() {
                    hi = limit;
                    at_hi = kinematics(hi);
                }
                (s.k0, hi, at_hi.ok()?)
            }
            Bracket::Gallop => gallop_to_touch(&kinematics, s.k0, s.k1, segs[j + 1].k1 - 1)?,
        };
        let tol = self.scenario.planner.touch_tolerance_m;
        let (hi, at_hi) = first_touch(&kinematics, &|k1| test(k1, true), &seen, tol, s.k0, bracket);
        Some((hi, at_hi?))
    }

    /// Whether the link has touched by end step `k1` ([`TouchEnd::end`]):
    /// `Ok(Some(kinematic pass, when at hand))` when touched, `Ok(None)`
    /// when touched but not admissible there, `Err` when not touched (and
    /// feasible); with the end gap when the kinematic pass reached the end,
    /// and the estimated end of a touch it met before the end.
    /// Unless `full`, an end that the kinematic pass leaves untouched counts
    /// as untouched without its full run. The test comes from the memo when
    /// there ([`TouchEnd::test`] otherwise), and goes into the memo.
    #[allow(clippy::type_complexity)]
    fn touched(&self, k1: usize, full: bool) -> (Result<Option<Option<KinematicRun>>, ()>, Option<f64>, Option<f64>) {
        let key = self.entries.map(|e| (e.base.clone(), k1, self.link));
        let hit = match (self.entries, &key) {
            (Some(e), Some(key)) => e.memo.probes.lock().expect("memo lock").get(key).copied(),
            _ => None,
        }
        .filter(|p| !(full && matches!(p, Probe::KinematicsFree(_))));
        let (probe, run) = match hit {
            Some(probe) => (probe, None),
            None => self.test(k1, full),
        };
        if let (Some(e), Some(key), None) = (self.entries, key, hit) {
            e.memo.probes.lock().expect("memo lock").insert(key, probe);
        }
        match probe {
            Probe::Free(g) | Probe::KinematicsFree(g) => (Err(()), Some(g), None),
            Probe::Fail(Some(g)) if !full => (Err(()), Some(g), None),
            Probe::Fail(g) => (Ok(None), g, None),
            Probe::Touch(g) => (Ok(Some(run)), Some(g), None),
            Probe::TouchedBefore(e) => (Ok(None), None, Some(e)),
        }
    }

    /// The test of end step `k1`, with the kinematic pass when touched (the
    /// segment's run to that end, admissible or not, is only needed at the
    /// end taken: it is completed there). Unless `full`, an end that the
    /// kinematic pass leaves untouched is not run in full.
    fn test(&self, k1: usize, full: bool) -> (Probe, Option<KinematicRun>) {
        let (model, scenario, nominal, state, link) = (self.model, self.scenario, self.nominal, self.state, self.link);
        let spec = self.spec(k1);
        match kinematics_of(model, scenario, nominal, &spec, state) {
            Ok(run) => {
                let gap = link_object_distance(model, link, run.end.q, &run.end.theta);
                if gap <= scenario.planner.touch_tolerance_m {
                    (Probe::Touch(gap), Some(run))
                } else if !full {
                    (Probe::KinematicsFree(gap), None)
                } else if finish_one(model, scenario, nominal, &spec, state, run).is_ok() {
                    (Probe::Free(gap), None)
                } else {
                    // Another failure before the end: the touch (if any) is
                    // earlier.
                    (Probe::Fail(Some(gap)), None)
                }
            }
            // A touch of `link` before the end.
            Err(TimedFailure {
                t,
                failure: Failure::NewContact { link: l },
            }) if l == link => (
                Probe::TouchedBefore(touch_end_estimate(nominal, scenario, &spec, t)),
                None,
            ),
            // Another failure before the end.
            Err(_) => (Probe::Fail(None), None),
        }
    }
}

/// What the tests of one touch search saw: end gaps `(end, gap)` where a
/// kinematic pass reached its end, and `(end, estimated touch end)` where
/// it met the link before its end ([`touch_end_estimate`]).
struct Seen {
    gaps: Vec<(usize, f64)>,
    touch_ends: Vec<(usize, f64)>,
}

/// The end step (fractional) at which a segment like `spec` would arrive
/// at rest at the object's pose where `spec`'s kinematic pass met the link
/// at time `t`: the path time of that pose ([`NominalTrajectory::blend_path_time`],
/// the pose the segment's blend reached at `t`) in steps. The hand's
/// configuration differs between arriving at rest and passing, so this is
/// an estimate ([`next_end`] tests it; it decides nothing).
fn touch_end_estimate(nominal: &NominalTrajectory, scenario: &Scenario, spec: &SegmentSpec, t: f64) -> f64 {
    let dt = scenario.planner.dt_s;
    let (t0, t1) = (spec.k0 as f64 * dt, spec.k1 as f64 * dt);
    let s = spec.law.value((t - t0) / (t1 - t0));
    nominal.blend_path_time(spec.pose_times(dt), s) / dt
}

/// The next end step to test in the bracket `(lo, hi)` (`lo` untouched,
/// `hi` touched, `hi > lo + 1`), from the end gaps seen (`(end, gap)`) and
/// the bracket's width four steps before (`wide`): the first end at which
/// the gap, interpolated through the gaps nearest the bracket, falls to
/// `tol` (the latest untouched ends at or before `lo`, and `hi` when its
/// gap is within `tol`: the touch is the gap's doing there). The
/// interpolation is inverse quadratic through three such gaps (the end as a
/// quadratic in the gap, [`inverse_interpolation`]: the gap closes faster
/// as the link nears the object), else linear through two. With fewer, the
/// end estimated from where `hi`'s kinematic pass met the link, if that
/// lies in the bracket ([`touch_end_estimate`]). The middle otherwise, when
/// the interpolation does not place the end in the bracket (`hi` touched
/// for another reason than its gap), or when the bracket is still wider
/// than half of `wide` (so the bracket at least halves every four steps,
/// whatever the gaps do).
fn next_end(seen: &Seen, tol: f64, lo: usize, hi: usize, wide: usize) -> usize {
    let mid = (lo + hi) / 2;
    if 2 * (hi - lo) > wide {
        return mid;
    }
    let gaps = &seen.gaps;
    // Where the touch that `hi`'s kinematic pass met would be reached at
    // rest (rounded down: the first touched end is at or before it).
    let estimated = || {
        seen.touch_ends
            .iter()
            .rev()
            .find(|p| p.0 == hi)
            .map(|p| p.1.floor())
            .filter(|&e| e > lo as f64 && e < hi as f64)
            .map_or(mid, |e| e as usize)
    };
    let mut near: Vec<(f64, f64)> = Vec::with_capacity(3);
    if let Some(&(_, g)) = gaps.iter().rev().find(|p| p.0 == hi && p.1 <= tol) {
        near.push((hi as f64, g));
    }
    let mut below: Vec<(usize, f64)> = gaps.iter().copied().filter(|p| p.0 <= lo).collect();
    below.sort_by_key(|p| std::cmp::Reverse(p.0));
    below.dedup_by_key(|p| p.0);
    near.extend(below.iter().take(3 - near.len()).map(|&(k, g)| (k as f64, g)));
    // Only gaps that fall towards the touch (the link may first move away).
    if let Some(rise) = near.windows(2).position(|w| w[0].1 >= w[1].1) {
        near.truncate(rise + 1);
    }
    let Some(x) = inverse_interpolation(&near, tol) else {
        return estimated();
    };
    let x = x.ceil();
    if !(x > lo as f64 && x <= hi as f64) {
        return mid;
    }
    (x as usize).clamp(lo + 1, hi - 1)
}

/// Narrow the bracket `(lo, hi)` of the first touched end step (`lo`
/// untouched, `hi` touched with outcome `at_hi`) to adjacent steps with
/// `touched` (which records what it sees in `seen`), testing the
/// ends [`next_end`] gives. Returns `hi` and its outcome: the first touched
/// end when "touched by this end" changes once in the bracket, as
/// bisection finds it, in fewer tests where the end gap falls smoothly to
/// the touch.
fn narrow_to_touch<T>(
    touched: &dyn Fn(usize) -> Result<Option<T>, ()>,
    seen: &RefCell<Seen>,
    tol: f64,
    mut lo: usize,
    mut hi: usize,
    mut at_hi: Option<T>,
) -> (usize, Option<T>) {
    // The bracket's widths after the last four steps.
    let mut widths = [usize::MAX, usize::MAX, usize::MAX, hi - lo];
    while hi > lo + 1 {
        let k = next_end(&seen.borrow(), tol, lo, hi, widths[0]);
        match touched(k) {
            Ok(r) => {
                hi = k;
                at_hi = r;
            }
            Err(()) => lo = k,
        }
        widths = [widths[1], widths[2], widths[3], hi - lo];
    }
    (hi, at_hi)
}

/// The first end step by which a link has touched (`full`: the segment to
/// that end fails with a new contact of the link or another failure, or
/// ends with it within `tol`; the outcome there), from a bracket
/// `(lo, hi, outcome at hi)` of `kinematics`, the same test on the
/// kinematic pass alone (an end it calls touched is touched; one it calls
/// untouched may still fail its full run). `kinematics` narrows the
/// bracket ([`narrow_to_touch`]); the end before the touch it finds is then
/// tested in full: when it is untouched, that touch is the first; when not,
/// the touch is earlier, and `full` narrows `(k0, that end)` (`k0`, the
/// segment's start, untouched). Both tests record what they see in
/// `seen`. When "touched by this end" changes once between `k0` and `hi`,
/// for `full` and for `kinematics`, this is the end that bisection with
/// `full` finds, with the full run of one untouched end instead of each.
fn first_touch<T>(
    kinematics: &dyn Fn(usize) -> Result<Option<T>, ()>,
    full: &dyn Fn(usize) -> Result<Option<T>, ()>,
    seen: &RefCell<Seen>,
    tol: f64,
    k0: usize,
    (lo, hi, at_hi): (usize, usize, Option<T>),
) -> (usize, Option<T>) {
    let (t, at_t) = narrow_to_touch(kinematics, seen, tol, lo, hi, at_hi);
    match (t > k0 + 1).then(|| full(t - 1)) {
        None | Some(Err(())) => (t, at_t),
        Some(Ok(at_before)) => narrow_to_touch(full, seen, tol, k0, t - 1, at_before),
    }
}

/// A bracket `(lo, hi, outcome at hi)` of the first touched end step, by
/// galloping from the proposed end `k1` (steps 1, 2, 4, … down to `k0`
/// while touched; up to `limit` while not): `lo` is not touched (or is
/// `k0`), `hi` is touched. `None` when nothing up to `limit` touches.
fn gallop_to_touch<T>(
    touched: &dyn Fn(usize) -> Result<Option<T>, ()>,
    k0: usize,
    k1: usize,
    limit: usize,
) -> Option<(usize, usize, Option<T>)> {
    let mut step = 1;
    match touched(k1) {
        Ok(mut at_hi) => {
            let mut hi = k1;
            while hi > k0 + step {
                let k = hi - step;
                match touched(k) {
                    Ok(r) => (hi, at_hi) = (k, r),
                    Err(()) => return Some((k, hi, at_hi)),
                }
                step *= 2;
            }
            Some((k0, hi, at_hi))
        }
        Err(()) => {
            let mut lo = k1;
            while lo < limit {
                let k = (lo + step).min(limit);
                if let Ok(r) = touched(k) {
                    return Some((lo, k, r));
                }
                lo = k;
                step *= 2;
            }
            None
        }
    }
}

/// Whether `next`'s mode adds exactly one link to `seg`'s contact set: the
/// switching time between them is that link's touch, which [`evaluate`]
/// re-finds wherever it is proposed (moving it is no move).
fn ends_at_touch(seg: &SegmentSpec, next: &SegmentSpec) -> bool {
    let links = seg.mode.links();
    next.mode.links().iter().filter(|l| !links.contains(l)).count() == 1
}

/// One segment per contact set: each run of consecutive segments with the
/// same contact set collapsed into one segment of the run's first mode
/// (e.g. R1R2 → S1R2 → R1R2 → S1.1S1R2 becomes R1R2 → S1.1S1R2).
pub fn one_mode_per_contact_set(segments: &[SegmentSpec]) -> Vec<SegmentSpec> {
    let set = |s: &SegmentSpec| {
        let mut l = s.mode.links();
        l.sort();
        l
    };
    let mut out: Vec<SegmentSpec> = Vec::with_capacity(segments.len());
    for s in segments {
        match out.last_mut() {
            Some(last) if set(last) == set(s) => last.k1 = s.k1,
            _ => out.push(s.clone()),
        }
    }
    out
}

/// Consecutive segments of the same mode collapsed into one.
pub fn merge_same_modes(segments: &[SegmentSpec]) -> Vec<SegmentSpec> {
    let mut out: Vec<SegmentSpec> = Vec::with_capacity(segments.len());
    for s in segments {
        match out.last_mut() {
            Some(last) if last.mode == s.mode => last.k1 = s.k1,
            _ => out.push(s.clone()),
        }
    }
    out
}

/// Structure moves on `segments` (run after the grasp move): their merge,
/// their collapse to one mode per contact set, and, for each whole-arm
/// touch, the sequences that leave the touching segment before the touch
/// in each other mode of its contact set and keeps that mode to the
/// goal `k_goal` (merged; left at the fractions [`LEAVE_BEFORE_TOUCH`] of
/// the way): the touch the search's random switching times
/// happened to make is not always worth making, a slide of the contacts
/// already made may avoid it. Every segment keeps `min_steps`; candidates
/// equal to `segments` or to an earlier one are left out.
fn structure_moves(model: &Model, segments: &[SegmentSpec], k_goal: usize, min_steps: usize) -> Vec<Vec<SegmentSpec>> {
    let mut out = vec![merge_same_modes(segments), one_mode_per_contact_set(segments)];
    for i in 0..segments.len().saturating_sub(1) {
        let s = &segments[i];
        if !ends_at_touch(s, &segments[i + 1]) {
            continue;
        }
        let cuts = LEAVE_BEFORE_TOUCH.map(|f| s.k0 + ((s.k1 - s.k0) as f64 * f).round() as usize);
        for cut in cuts
            .into_iter()
            .filter(|&k| segment_ends_ok(s.k0, k, k_goal, min_steps))
        {
            for mode in allowed_modes(model, &s.mode.links())
                .into_iter()
                .filter(|m| *m != s.mode)
            {
                let mut c = segments[..i].to_vec();
                c.push(SegmentSpec {
                    k1: cut,
                    pose_shift_s: [s.pose_shift_s[0], 0.0],
                    ..s.clone()
                });
                c.push(SegmentSpec::new(cut, k_goal, mode));
                out.push(merge_same_modes(&c));
            }
        }
    }
    let mut unique: Vec<Vec<SegmentSpec>> = Vec::with_capacity(out.len());
    for c in out {
        if c != segments && !unique.contains(&c) {
            unique.push(c);
        }
    }
    unique
}

/// The segments with interior switching time `i` (the start of segment
/// `i + 1`) moved by `delta` steps, if every segment keeps `min_steps`.
fn shifted(segments: &[SegmentSpec], i: usize, delta: isize, min_steps: usize) -> Option<Vec<SegmentSpec>> {
    let k = segments[i].k1 as isize + delta;
    if k < (segments[i].k0 + min_steps) as isize || k + min_steps as isize > segments[i + 1].k1 as isize {
        return None;
    }
    let mut out = segments.to_vec();
    out[i].k1 = k as usize;
    out[i + 1].k0 = k as usize;
    Some(out)
}

/// Every via-pose moved by `±h` in `x`, then `z`, then by
/// `±h·VIA_DEG_PER_M` in angle, one coordinate at a time, in that order.
fn via_moves(via: &[ViaPose], h: f64) -> Vec<Vec<ViaPose>> {
    let mut out = Vec::with_capacity(6 * via.len());
    for i in 0..via.len() {
        for coord in 0..3 {
            for sign in [-1.0, 1.0] {
                let mut moved = via.to_vec();
                let v = &mut moved[i];
                match coord {
                    0 => v.x_m += sign * h,
                    1 => v.z_m += sign * h,
                    _ => v.angle_deg += sign * h * VIA_DEG_PER_M,
                }
                out.push(moved);
            }
        }
    }
    out
}

/// The cheapest admissible result of a batch with its index (ties: the
/// lowest index), whatever order the batch ran in; `None` entries were
/// skipped, `Some(None)` rejected.
fn cheapest(results: Vec<Option<Option<Evaluated>>>) -> Option<(usize, Evaluated)> {
    results
        .into_iter()
        .enumerate()
        .filter_map(|(i, r)| r.flatten().map(|r| (i, r)))
        .min_by(|a, b| a.1.cost.total_cmp(&b.1.cost).then(a.0.cmp(&b.0)))
}

/// The refinement's state: the incumbent and the evaluation budget.
struct Search<'a> {
    model: &'a Model,
    scenario: &'a Scenario,
    grasps: &'a [GraspCandidate],
    nominal: NominalTrajectory,
    best: Chosen,
    best_cost: f64,
    evaluations: usize,
    budget: usize,
    deadline: Option<Instant>,
    memo: SegmentMemo,
}

impl Search<'_> {
    /// Evaluate `batch` (in parallel, at most the remaining budget, in
    /// order) and take the cheapest admissible candidate (ties: the first)
    /// when it beats the incumbent. Returns whether it did.
    fn try_batch(&mut self, mut batch: Vec<Chosen>) -> bool {
        batch.truncate(self.budget - self.evaluations);
        let (model, scenario, grasps, nominal, memo) =
            (self.model, self.scenario, self.grasps, &self.nominal, &self.memo);
        let bound = CostBound::new(self.best_cost);
        // Outer `None`: skipped, past the deadline (not counted as run).
        let results: Vec<Option<Option<Evaluated>>> = batch
            .par_iter()
            .map(|c| {
                if self.deadline.is_some_and(|d| Instant::now() >= d) {
                    return None;
                }
                let memo = Some((memo, c.via_poses.as_slice()));
                let (grasp, bisect) = (&grasps[c.grasp], Bracket::Bisect);
                let bound = Some(&bound);
                if c.via_poses == self.best.via_poses {
                    return Some(evaluate_memo(model, scenario, nominal, grasp, &c.segments, bisect, memo, bound).ok());
                }
                let moved = NominalTrajectory::through(&scenario.task, scenario.planner.nominal, &c.via_poses);
                Some(evaluate_memo(model, scenario, &moved, grasp, &c.segments, bisect, memo, bound).ok())
            })
            .collect();
        self.evaluations += results.iter().filter(|r| r.is_some()).count();
        // With the batch cut short the budget is spent.
        if results.iter().any(Option::is_none) {
            self.budget = self.evaluations;
        }
        let winner = cheapest(results);
        match winner {
            Some((i, r)) if r.cost < self.best_cost => {
                if batch[i].via_poses != self.best.via_poses {
                    self.nominal = NominalTrajectory::through(
                        &self.scenario.task,
                        self.scenario.planner.nominal,
                        &batch[i].via_poses,
                    );
                }
                self.best = Chosen {
                    grasp: batch[i].grasp,
                    segments: r.segments,
                    via_poses: batch[i].via_poses.clone(),
                    moved: None,
                };
                self.best_cost = r.cost;
                true
            }
            _ => false,
        }
    }

    /// The incumbent's grasp and path with other segments.
    fn incumbent_with(&self, segments: Vec<SegmentSpec>) -> Chosen {
        Chosen {
            grasp: self.best.grasp,
            segments,
            via_poses: self.best.via_poses.clone(),
            moved: None,
        }
    }

    fn exhausted(&self) -> bool {
        self.evaluations >= self.budget || self.past_deadline()
    }

    fn past_deadline(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

/// Refine the search's choice: merge moves on every found sequence, the
/// grasp move, the structure moves, the pattern search on the switching
/// times, then on the via-poses of a generated path (see the module doc;
/// the continuous grasp move, [`refine_grasp`], runs after it). `found` holds every complete sequence of the search with its
/// grasp rank and cost, `chosen` the selection (31) among them, all along
/// `scenario`'s nominal path. No batch starts after `deadline`.
pub fn refine(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    found: &[(Chosen, f64)],
    chosen: &Chosen,
    cost_before: f64,
    deadline: Option<Instant>,
) -> Refinement {
    let settings = &scenario.planner;
    let mut s = Search {
        model,
        scenario,
        grasps,
        nominal: NominalTrajectory::new(&scenario.task, settings.nominal),
        best: chosen.clone(),
        best_cost: cost_before,
        evaluations: 0,
        budget: settings.refine_evaluations,
        deadline,
        memo: SegmentMemo::default(),
    };
    // 1. Merge same-mode segments of every found sequence, and collapse
    // each to one mode per contact set.
    let merged: Vec<Chosen> = found
        .iter()
        .flat_map(|(c, _)| {
            [merge_same_modes(&c.segments), one_mode_per_contact_set(&c.segments)].map(|segments| Chosen {
                grasp: c.grasp,
                segments,
                via_poses: c.via_poses.clone(),
                moved: None,
            })
        })
        .filter(|c| {
            found
                .iter()
                .all(|(f, _)| f.segments != c.segments || f.grasp != c.grasp)
        })
        .collect();
    let mut unique: Vec<Chosen> = Vec::new();
    for c in merged {
        if !unique.iter().any(|u| u.grasp == c.grasp && u.segments == c.segments) {
            unique.push(c);
        }
    }
    s.try_batch(unique);
    // 2. The incumbent's segments from every other grasp of the family.
    let candidates = grasps.len().min(settings.grasp_candidates);
    if !s.exhausted() {
        let batch: Vec<Chosen> = (0..candidates)
            .filter(|&g| g != s.best.grasp)
            .map(|g| Chosen {
                grasp: g,
                segments: s.best.segments.clone(),
                via_poses: s.best.via_poses.clone(),
                moved: None,
            })
            .collect();
        s.try_batch(batch);
    }
    // 3. Structure moves on the incumbent (merge and collapse again after
    // the grasp move; a touch avoided by a slide), with a budget of their
    // own: as many evaluations as there are moves, so that the moves after
    // them keep theirs.
    let min_steps = min_segment_steps(settings);
    if !s.past_deadline() {
        let batch: Vec<Chosen> = structure_moves(model, &s.best.segments, scenario.n_steps(), min_steps)
            .into_iter()
            .map(|segments| s.incumbent_with(segments))
            .collect();
        s.budget += batch.len();
        s.try_batch(batch);
    }
    // 4. Pattern search on the switching times.
    let mut h = PATTERN_START_STEPS;
    while h >= 1 && !s.exhausted() {
        let n = s.best.segments.len();
        let segs = &s.best.segments;
        let batch: Vec<Chosen> = (0..n.saturating_sub(1))
            .filter(|&i| !ends_at_touch(&segs[i], &segs[i + 1]))
            .flat_map(|i| [-(h as isize), h as isize].map(|d| (i, d)))
            .filter_map(|(i, d)| shifted(&s.best.segments, i, d, min_steps))
            .map(|segments| s.incumbent_with(segments))
            .collect();
        if batch.is_empty() || !s.try_batch(batch) {
            h /= 2;
        }
    }
    // 5. Pattern search on the via-poses, with a budget of its own.
    if !s.best.via_poses.is_empty() {
        s.budget += settings.refine_evaluations;
        let mut h = VIA_START_M;
        let mut halvings = 0;
        while halvings <= VIA_HALVINGS && !s.exhausted() {
            let batch: Vec<Chosen> = via_moves(&s.best.via_poses, h)
                .into_iter()
                .filter(|via| with_via_poses(scenario, via).validate().is_ok())
                .map(|via_poses| Chosen {
                    grasp: s.best.grasp,
                    segments: s.best.segments.clone(),
                    via_poses,
                    moved: None,
                })
                .collect();
            if batch.is_empty() || !s.try_batch(batch) {
                h /= 2.0;
                halvings += 1;
            }
        }
    }
    Refinement {
        chosen: s.best,
        cost_before,
        cost_after: s.best_cost,
        evaluations: s.evaluations,
    }
}

/// What the continuous move of the initial grasp did ([`refine_grasp`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GraspRefinement {
    /// The moved grasp, when one was cheaper (`None`: the incumbent stays).
    pub grasp: Option<GraspCandidate>,
    /// The segments as run from the result's grasp (touch switching times
    /// re-found).
    pub segments: Vec<SegmentSpec>,
    /// Cost (31) from the result's grasp (≤ the incumbent's).
    pub cost: f64,
    /// Candidate sequences run (grasps that fail their own checks are not
    /// run and not counted).
    pub evaluations: usize,
}

/// `placements` with each coordinate moved by `offsets[c] · unit` (rad):
/// coordinates run over the contacts, for each its boundary parameter `ψ`
/// and then its earlier joints.
fn offset_placements(placements: &[Placement], offsets: &[i64], unit: f64) -> Vec<Placement> {
    let mut out = placements.to_vec();
    let mut c = 0;
    for pl in &mut out {
        pl.psi += offsets[c] as f64 * unit;
        c += 1;
        for e in &mut pl.earlier {
            *e += offsets[c] as f64 * unit;
            c += 1;
        }
    }
    out
}

/// Continuous refinement of the initial grasp (issue 15): a pattern search
/// on where each contact finger touches the object — its boundary
/// parameter `ψ` and, for a contact on a third link or later, the earlier
/// joints — with the joint angles following from the finger's own inverse
/// kinematics ([`placed_grasp`]; the direction along the tangent and the
/// elbow branch stay those of `grasp`). Each coordinate is moved by ±h (h
/// from [`GRASP_START_RAD`], halved [`GRASP_HALVINGS`] times when no move
/// is cheaper). A moved grasp must pass every check of the ranked family
/// (contact inside the link, no penetration, static equilibrium with the
/// required friction margin), and the sequence `segments` from it is judged
/// by [`evaluate`] (the search's segment runner, conditions (22)–(28), the
/// touch rule with touch switching times re-found). Batches run in parallel
/// and are reduced in index order, so the result does not depend on the
/// thread count. At most `budget` sequences are run, none started after
/// `deadline`; `cost` is the incumbent's. `scenario` is the one the
/// sequence runs in (its via-poses included).
pub fn refine_grasp(
    model: &Model,
    scenario: &Scenario,
    grasp: &GraspCandidate,
    segments: &[SegmentSpec],
    cost: f64,
    budget: usize,
    deadline: Option<Instant>,
) -> GraspRefinement {
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let mut best = GraspRefinement {
        grasp: None,
        segments: segments.to_vec(),
        cost,
        evaluations: 0,
    };
    // The grasp lives on a lattice of the smallest step around `grasp`;
    // a lattice point is run at most once.
    let unit = GRASP_START_RAD / (1u64 << GRASP_HALVINGS) as f64;
    let coords: usize = grasp.placements.iter().map(|p| 1 + p.earlier.len()).sum();
    let mut at = vec![0i64; coords];
    let mut visited = std::collections::BTreeSet::from([at.clone()]);
    let mut step = 1i64 << GRASP_HALVINGS;
    while coords > 0 && step >= 1 && best.evaluations < budget {
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        let mut lattice = Vec::new();
        let mut moved = Vec::new();
        for c in 0..coords {
            for d in [-step, step] {
                let mut p = at.clone();
                p[c] += d;
                if moved.len() < budget - best.evaluations
                    && visited.insert(p.clone())
                    && let Some(g) =
                        placed_grasp(model, scenario, grasp, &offset_placements(&grasp.placements, &p, unit))
                {
                    lattice.push(p);
                    moved.push(g);
                }
            }
        }
        let bound = CostBound::new(best.cost);
        let results: Vec<Option<Option<Evaluated>>> = moved
            .par_iter()
            .map(|g| {
                if deadline.is_some_and(|d| Instant::now() >= d) {
                    return None;
                }
                let (segs, gallop) = (&best.segments, Bracket::Gallop);
                Some(evaluate_memo(model, scenario, &nominal, g, segs, gallop, None, Some(&bound)).ok())
            })
            .collect();
        best.evaluations += results.iter().filter(|r| r.is_some()).count();
        let winner = cheapest(results);
        match winner {
            Some((i, r)) if r.cost < best.cost => {
                at = lattice[i].clone();
                best = GraspRefinement {
                    grasp: Some(moved[i].clone()),
                    segments: r.segments,
                    cost: r.cost,
                    evaluations: best.evaluations,
                };
            }
            _ => step /= 2,
        }
    }
    best
}

/// What the time-law move did ([`refine_timing`]).
#[derive(Debug, Clone, PartialEq)]
pub struct TimingRefinement {
    /// The segments with their laws, as run (ends kept, touches closed exactly).
    pub segments: Vec<SegmentSpec>,
    /// Cost (31) (≤ the incumbent's).
    pub cost: f64,
    /// Candidate sequences run.
    pub evaluations: usize,
    /// Whether a law moved.
    pub moved: bool,
}

/// The minimiser of the quadratic through the centre `(0, 0)` (cost `j0`)
/// and the probes `h·TIMING_PROBES[k]` (costs `j[k]`), within `±2h` in each
/// coordinate; `None` when the quadratic has no minimum (its Hessian is not
/// positive definite).
fn quadratic_minimiser(j0: f64, j: &[f64; 5], h: f64) -> Option<[f64; 2]> {
    // J(x, y) = j0 + gx x + gy y + ½(hxx x² + 2 hxy x y + hyy y²) in units of h.
    let (gx, hxx) = ((j[0] - j[1]) / 2.0, j[0] + j[1] - 2.0 * j0);
    let (gy, hyy) = ((j[2] - j[3]) / 2.0, j[2] + j[3] - 2.0 * j0);
    // J(1, 1) = j0 + gx + gy + ½hxx + hxy + ½hyy.
    let hxy = j[4] - j0 - gx - gy - 0.5 * hxx - 0.5 * hyy;
    let det = hxx * hyy - hxy * hxy;
    if !(hxx > 0.0 && det > 0.0) {
        return None;
    }
    let x = -(hyy * gx - hxy * gy) / det;
    let y = -(hxx * gy - hxy * gx) / det;
    Some([x.clamp(-2.0, 2.0) * h, y.clamp(-2.0, 2.0) * h])
}

/// `law` moved by `d`, rounded to [`TIMING_LATTICE`]; pulled back towards
/// `law` (halving `d`) until admissible, `None` when nothing moves.
fn moved_law(law: TimingLaw, d: [f64; 2]) -> Option<TimingLaw> {
    // `+ 0.0`: no negative zero.
    let round = |v: f64| (v / TIMING_LATTICE).round() * TIMING_LATTICE + 0.0;
    let mut d = d;
    for _ in 0..8 {
        let m = TimingLaw {
            a: round(law.a + d[0]),
            b: round(law.b + d[1]),
        };
        if m == law {
            return None;
        }
        if m.admissible() {
            return Some(m);
        }
        d = [d[0] / 2.0, d[1] / 2.0];
    }
    None
}

/// The time-law move (issue 15: the timing law of each segment): each
/// segment's law ([`TimingLaw`], minimum jerk as searched) is moved to
/// lower the cost (31), its path, switching times and grasp kept. A
/// segment's geometry does not depend on its law (the object passes the
/// same poses, the hand the same configurations) and each segment starts
/// at rest, so the cost is close to a sum of one function of each
/// segment's `(a, b)`, each close to a quadratic (the torques are nearly
/// linear in the accelerations). A round probes every segment's law at
/// once by `h·`[`TIMING_PROBES`] (one candidate each, its per-segment
/// costs read off), fits per segment the quadratic through its centre and
/// probes, and runs the sequence with each segment's law at its
/// quadratic's minimum (within `±2h`; the best probe where the quadratic
/// has none or a probe failed), rounded to [`TIMING_LATTICE`] and kept
/// admissible. The cheapest of that candidate and the probes replaces the
/// incumbent when cheaper; `h` halves after every round (from
/// [`TIMING_START`]). Every candidate is run as a plan is run, its ends
/// kept ([`evaluate_fixed_ends`]: the search's segment code, conditions
/// (22)–(28), and the touch rule); batches run in parallel and are
/// reduced in index order: the result does not depend on the thread
/// count. At most `budget` sequences run, none after `deadline`; `cost` is
/// the incumbent's. `scenario` is the one the sequence runs in.
pub fn refine_timing(
    model: &Model,
    scenario: &Scenario,
    grasp: &GraspCandidate,
    segments: &[SegmentSpec],
    cost: f64,
    budget: usize,
    deadline: Option<Instant>,
) -> TimingRefinement {
    let mut best = TimingRefinement {
        segments: segments.to_vec(),
        cost,
        evaluations: 0,
        moved: false,
    };
    let past = || deadline.is_some_and(|d| Instant::now() >= d);
    let run = |segs: &[SegmentSpec]| -> Option<Option<Evaluated>> {
        if past() {
            return None;
        }
        Some(evaluate_fixed_ends(model, scenario, grasp, segs).ok())
    };
    // The incumbent's per-segment costs.
    if budget == 0 || past() {
        return best;
    }
    best.evaluations += 1;
    let Some(Some(centre)) = run(segments) else {
        return best;
    };
    let mut centre_costs = centre.segment_costs;
    let mut h = TIMING_START;
    while best.evaluations + TIMING_PROBES.len() < budget && !past() {
        let with_laws = |laws: &[Option<TimingLaw>]| -> Vec<SegmentSpec> {
            best.segments
                .iter()
                .zip(laws)
                .map(|(s, l)| SegmentSpec {
                    law: l.unwrap_or(s.law),
                    ..s.clone()
                })
                .collect()
        };
        let probes: Vec<Vec<Option<TimingLaw>>> = TIMING_PROBES
            .iter()
            .map(|p| {
                let d = [p[0] * h, p[1] * h];
                best.segments
                    .iter()
                    .map(|s| {
                        let m = TimingLaw {
                            a: s.law.a + d[0],
                            b: s.law.b + d[1],
                        };
                        m.admissible().then_some(m)
                    })
                    .collect()
            })
            .collect();
        let results: Vec<Option<Option<Evaluated>>> = probes.par_iter().map(|laws| run(&with_laws(laws))).collect();
        best.evaluations += results.iter().filter(|r| r.is_some()).count();
        if results.iter().any(Option::is_none) {
            break;
        }
        // Per segment: the fitted (or best probed) move.
        let n = best.segments.len();
        let moves: Vec<Option<TimingLaw>> = (0..n)
            .map(|i| {
                let law = best.segments[i].law;
                let sampled: Vec<Option<f64>> = results
                    .iter()
                    .zip(&probes)
                    .map(|(r, laws)| match (r, laws[i]) {
                        (Some(Some(e)), Some(_)) => e.segment_costs.get(i).copied(),
                        _ => None,
                    })
                    .collect();
                let full: Option<[f64; 5]> = sampled
                    .iter()
                    .copied()
                    .collect::<Option<Vec<f64>>>()
                    .and_then(|v| v.try_into().ok());
                let d = full
                    .and_then(|j| quadratic_minimiser(centre_costs[i], &j, h))
                    .or_else(|| {
                        sampled
                            .iter()
                            .enumerate()
                            .filter_map(|(k, c)| c.map(|c| (k, c)))
                            .filter(|&(_, c)| c < centre_costs[i])
                            .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
                            .map(|(k, _)| [TIMING_PROBES[k][0] * h, TIMING_PROBES[k][1] * h])
                    });
                d.and_then(|d| moved_law(law, d))
            })
            .collect();
        // The loop's condition left room for the fitted candidate.
        let fitted = if moves.iter().any(Option::is_some) {
            best.evaluations += 1;
            match run(&with_laws(&moves)) {
                Some(r) => r,
                None => break,
            }
        } else {
            None
        };
        let mut pool: Vec<Option<Option<Evaluated>>> = results;
        pool.push(Some(fitted));
        if let Some((_, r)) = cheapest(pool).filter(|(_, r)| r.cost < best.cost) {
            centre_costs = r.segment_costs.clone();
            best.segments = r.segments;
            best.cost = r.cost;
            best.moved = true;
        }
        h /= 2.0;
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A synthetic end test over `(0, width]`: touched from end `t` on; the
    /// end gap `gap(k)` seen at every untouched end, and at a touched one
    /// when `gap_when_touched` (else the touch end estimated as
    /// `t + estimate_off`, right or wrong). Counts its tests.
    struct Oracle<G: Fn(usize) -> f64> {
        t: usize,
        gap: G,
        gap_when_touched: bool,
        estimate_off: f64,
        tests: std::cell::Cell<usize>,
    }

    impl<G: Fn(usize) -> f64> Oracle<G> {
        fn new(t: usize, gap: G, gap_when_touched: bool) -> Self {
            Oracle {
                t,
                gap,
                gap_when_touched,
                estimate_off: 0.0,
                tests: std::cell::Cell::new(0),
            }
        }

        fn test(&self, seen: &RefCell<Seen>, k: usize) -> Result<Option<usize>, ()> {
            self.tests.set(self.tests.get() + 1);
            let touched = k >= self.t;
            let mut seen = seen.borrow_mut();
            if !touched || self.gap_when_touched {
                seen.gaps.push((k, (self.gap)(k)));
            } else {
                seen.touch_ends.push((k, self.t as f64 + self.estimate_off));
            }
            if touched { Ok(Some(k)) } else { Err(()) }
        }
    }

    fn seen_from(gap0: f64) -> RefCell<Seen> {
        RefCell::new(Seen {
            gaps: vec![(0, gap0)],
            touch_ends: Vec::new(),
        })
    }

    const TOL: f64 = 1e-4;

    /// The most tests [`narrow_to_touch`] may take for a bracket of `width`.
    fn test_bound(width: usize) -> usize {
        5 * (usize::BITS - width.leading_zeros()) as usize + 2
    }

    proptest! {
        /// Whatever the end gaps do (smooth, noisy, or unseen at touched
        /// ends), narrowing finds the one change of "touched", as bisection
        /// does, within the bisection-safeguard's bound of tests.
        #[test]
        fn narrowing_finds_the_change_bisection_finds(
            width in 2usize..3000,
            t_frac in 0.0f64..1.0,
            shape in 0usize..4,
            rate in 1e-6f64..1e-3,
            seed in 0u64..1000,
            gap_when_touched: bool,
            estimate_off in -200.0f64..200.0,
        ) {
            let t = 1 + ((width - 1) as f64 * t_frac) as usize;
            let x = t as f64 - 0.5;
            let noise = |k: usize| ((k as u64 ^ seed).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
            let gap = |k: usize| -> f64 {
                let d = x - k as f64;
                match shape {
                    // Linear, and convex (closing faster near the touch).
                    0 => TOL + rate * d,
                    1 => TOL + rate * d * (1.0 + d / width as f64).max(0.0),
                    // First rising (the link moves away), then falling.
                    2 => TOL + rate * d - 50.0 * rate * (d / width as f64) * (1.0 - d / width as f64) * width as f64,
                    // Noise: no relation to the touch at all.
                    _ => noise(k),
                }
            };
            let oracle = Oracle { estimate_off, ..Oracle::new(t, gap, gap_when_touched) };
            let seen = seen_from(gap(0));
            let at_hi = oracle.test(&seen, width).expect("the bracket's end is touched");
            let (hi, at) = narrow_to_touch(&|k| oracle.test(&seen, k), &seen, TOL, 0, width, at_hi);
            prop_assert_eq!((hi, at), (t, Some(t)));
            prop_assert!(oracle.tests.get() <= test_bound(width) + 1, "{} tests for width {width}", oracle.tests.get());
        }

        /// With the kinematic test touched from `t_kinematics` on and the
        /// full one from `t_full ≤ t_kinematics` (a failure of the full run
        /// counts as touched), [`first_touch`] finds `t_full`, as bisection
        /// with the full test does; where the two agree, with one full test.
        #[test]
        fn the_first_touch_is_the_full_tests_change(
            width in 2usize..3000,
            full_frac in 0.0f64..1.0,
            kin_frac in 0.0f64..1.0,
            rate in 1e-6f64..1e-3,
        ) {
            let t_full = 1 + ((width - 1) as f64 * full_frac) as usize;
            let t_kin = t_full + ((width - t_full) as f64 * kin_frac) as usize;
            let gap = move |k: usize| TOL + rate * (t_kin as f64 - 0.5 - k as f64);
            let kin = Oracle::new(t_kin, gap, true);
            let full = Oracle::new(t_full, gap, true);
            let seen = seen_from(gap(0));
            let at_hi = kin.test(&seen, width).expect("the bracket's end is touched");
            let (hi, at) = first_touch(
                &|k| kin.test(&seen, k),
                &|k| full.test(&seen, k),
                &seen,
                TOL,
                0,
                (0, width, at_hi),
            );
            prop_assert_eq!((hi, at), (t_full, Some(t_full)));
            if t_kin == t_full {
                prop_assert!(full.tests.get() <= 1);
            }
        }
    }

    #[test]
    fn a_gap_that_falls_linearly_takes_two_tests_after_the_bracket() {
        for (width, t) in [(1664, 917), (1664, 2), (1664, 1664), (300, 150)] {
            let gap = |k: usize| TOL + 3e-5 * (t as f64 - 0.5 - k as f64);
            let oracle = Oracle::new(t, gap, true);
            let seen = seen_from(gap(0));
            let at_hi = oracle.test(&seen, width).expect("touched");
            let (hi, _) = narrow_to_touch(&|k| oracle.test(&seen, k), &seen, TOL, 0, width, at_hi);
            assert_eq!(hi, t);
            assert!(
                oracle.tests.get() <= 3,
                "width {width}, touch {t}: {} tests",
                oracle.tests.get()
            );
        }
    }

    /// The time-law move's fit is exact for a quadratic with a minimum
    /// inside the trust region, clamps one outside it to `±2h`, and finds
    /// none for an indefinite or concave one.
    #[test]
    fn the_time_law_fit_finds_the_minimum_of_a_quadratic() {
        let h = 0.5;
        let fit = |f: &dyn Fn(f64, f64) -> f64| {
            let j = TIMING_PROBES.map(|p| f(p[0] * h, p[1] * h));
            quadratic_minimiser(f(0.0, 0.0), &j, h)
        };
        let bowl = |x: f64, y: f64| 3.0 + 2.0 * (x - 0.3).powi(2) + 0.8 * (x - 0.3) * (y + 0.6) + (y + 0.6).powi(2);
        let [x, y] = fit(&bowl).expect("a minimum");
        assert!((x - 0.3).abs() < 1e-12 && (y + 0.6).abs() < 1e-12, "{x} {y}");
        let far = |x: f64, y: f64| (x - 5.0).powi(2) + (y - 0.2).powi(2);
        assert_eq!(fit(&far).map(|[x, _]| x), Some(2.0 * h));
        assert_eq!(fit(&|x, y| x * x - y * y), None);
        assert_eq!(fit(&|x, y| -(x * x) - y * y), None);
    }

    /// A moved law is rounded to the lattice (without a negative zero) and
    /// pulled back until admissible.
    #[test]
    fn a_moved_time_law_is_on_the_lattice_and_admissible() {
        let law = TimingLaw { a: 0.0, b: 0.0 };
        let moved = moved_law(law, [1.3, -0.06]);
        assert_eq!(moved, Some(TimingLaw { a: 1.25, b: 0.0 }));
        assert!(moved.unwrap().b.is_sign_positive());
        assert_eq!(moved_law(law, [0.01, 0.01]), None);
        assert!(!TimingLaw { a: 400.0, b: 0.0 }.admissible());
        let far = moved_law(law, [400.0, 0.0]).expect("pulled back");
        assert!(far.admissible() && far.a > 0.0 && far.a < 400.0, "{far:?}");
    }

    fn seg(k0: usize, k1: usize, mode: &Mode) -> SegmentSpec {
        SegmentSpec::new(k0, k1, mode.clone())
    }

    #[test]
    fn merging_collapses_only_equal_neighbours() {
        let scenario = Scenario::paper();
        let model = Model::new(&scenario);
        let a = Mode::parse("R1R2", &model).expect("mode");
        let b = Mode::parse("S1.1S1R2", &model).expect("mode");
        let segs = vec![
            seg(0, 200, &a),
            seg(200, 500, &a),
            seg(500, 1500, &b),
            seg(1500, 2000, &a),
        ];
        assert_eq!(
            merge_same_modes(&segs),
            vec![seg(0, 500, &a), seg(500, 1500, &b), seg(1500, 2000, &a)]
        );
    }

    #[test]
    fn shifts_keep_the_shortest_segment() {
        let scenario = Scenario::paper();
        let model = Model::new(&scenario);
        let a = Mode::parse("R1R2", &model).expect("mode");
        let segs = vec![seg(0, 300, &a), seg(300, 2000, &a)];
        assert_eq!(shifted(&segs, 0, -101, 200), None);
        assert_eq!(
            shifted(&segs, 0, -100, 200),
            Some(vec![seg(0, 200, &a), seg(200, 2000, &a)])
        );
        assert_eq!(shifted(&segs, 0, 1501, 200), None);
        assert_eq!(
            shifted(&segs, 0, 1500, 200),
            Some(vec![seg(0, 1800, &a), seg(1800, 2000, &a)])
        );
    }

    #[test]
    fn structure_moves_leave_a_touching_segment_in_each_other_mode() {
        let scenario = Scenario::paper();
        let model = Model::new(&scenario);
        let m = |l: &str| Mode::parse(l, &model).expect("mode");
        let mut touched = seg(700, 2000, &m("S1.1S1R2"));
        touched.pose_shift_s = [3e-4, 0.0];
        let mut touching = seg(300, 700, &m("R1R2"));
        touching.pose_shift_s = [0.0, 3e-4];
        let segs = vec![seg(0, 300, &m("R1R2")), touching, touched];
        let moves = structure_moves(&model, &segs, 2000, 50);
        // The merge and the collapse (equal here), then for each cut (at 1/2
        // and 3/4 of [300, 700]) the two other modes of {1.2, 2.2} to the
        // goal, the leading R1R2 merged, the cut off the touch's pose shift.
        let mut expected = vec![vec![seg(0, 700, &m("R1R2")), segs[2].clone()]];
        for cut in [500, 600] {
            for mode in ["R1S2", "S1R2"] {
                expected.push(vec![seg(0, cut, &m("R1R2")), seg(cut, 2000, &m(mode))]);
            }
        }
        assert_eq!(moves, expected);
        // A cut that would leave a segment shorter than `min_steps` is left
        // out, and so is a sequence without a touch (its merge is itself).
        let short = structure_moves(&model, &segs, 2000, 250);
        assert_eq!(short.len(), 1 + 2, "{short:?}");
        assert!(short[1..].iter().all(|c| c[0].k1 == 600));
        assert!(structure_moves(&model, &[seg(0, 2000, &m("R1R2"))], 2000, 50).is_empty());
        // A touching segment that starts at a touch itself keeps its start's
        // pose shift when cut and drops its end's (the cut is off the touch).
        let mut first = seg(300, 700, &m("S1.1S1R2"));
        first.pose_shift_s = [2e-4, 3e-4];
        let mut second = seg(700, 2000, &m("S1.1S1S2.1S2"));
        second.pose_shift_s = [3e-4, 0.0];
        let mut lead = seg(0, 300, &m("R1R2"));
        lead.pose_shift_s = [0.0, 2e-4];
        let two_touches = vec![lead.clone(), first, second];
        let moves = structure_moves(&model, &two_touches, 2000, 50);
        let after_second: Vec<&Vec<SegmentSpec>> = moves.iter().filter(|c| c.len() == 3 && c[0] == lead).collect();
        assert_eq!(
            after_second.len(),
            2 * (allowed_modes(&model, &m("S1.1S1R2").links()).len() - 1)
        );
        for c in after_second {
            assert_eq!(
                (c[1].k0, c[1].mode.clone(), c[1].pose_shift_s),
                (300, m("S1.1S1R2"), [2e-4, 0.0])
            );
            assert!([500, 600].contains(&c[1].k1), "{c:?}");
            assert_eq!((c[2].k0, c[2].k1, c[2].pose_shift_s), (c[1].k1, 2000, [0.0; 2]));
            assert_ne!(c[2].mode, m("S1.1S1R2"));
        }
    }

    #[test]
    fn one_mode_per_contact_set_keeps_each_sets_first_mode() {
        let scenario = Scenario::paper();
        let model = Model::new(&scenario);
        let m = |l: &str| Mode::parse(l, &model).expect("mode");
        let segs = vec![
            seg(0, 200, &m("R1R2")),
            seg(200, 500, &m("S1R2")),
            seg(500, 1300, &m("R1R2")),
            seg(1300, 1600, &m("S1.1S1R2")),
            seg(1600, 2000, &m("S1.1S1S2")),
        ];
        assert_eq!(
            one_mode_per_contact_set(&segs),
            vec![seg(0, 1300, &m("R1R2")), seg(1300, 2000, &m("S1.1S1R2"))]
        );
        assert!(ends_at_touch(&segs[2], &segs[3]));
        assert!(!ends_at_touch(&segs[0], &segs[1]));
    }

    #[test]
    fn the_cost_bound_never_stops_the_winner() {
        // A winner is strictly cheaper than the incumbent and, of the
        // batch, the cheapest (ties: the lowest index): equal to the batch's
        // best so far is still in, equal to the incumbent is out.
        let b = CostBound::new(90.0);
        assert!(!b.out(89.9) && b.out(90.0));
        b.offer(80.0);
        b.offer(85.0);
        assert!(!b.out(80.0) && b.out(80.5));
        b.offer(f64::NAN);
        assert!(!b.out(80.0) && b.out(80.5));
    }

    #[test]
    fn galloping_brackets_the_first_touched_end() {
        // "Touched by end k" is k ≥ t; from any proposed end the bracket has
        // lo untouched (or the segment's start) and hi touched.
        for t in [101, 102, 150, 990, 1000, 1001, 1500, 1998] {
            for k1 in [101, 150, 999, 1000, 1001, 1003, 1200, 1998] {
                let touched = |k: usize| if k >= t { Ok(None::<()>) } else { Err(()) };
                let (lo, hi, _) = gallop_to_touch(&touched, 100, k1, 1998).expect("a touch before the limit");
                assert!(lo < hi && hi >= t && (lo < t || lo == 100), "t {t} k1 {k1}: {lo}..{hi}");
            }
        }
        let never = |_: usize| Err::<Option<()>, ()>(());
        assert!(gallop_to_touch(&never, 100, 500, 1998).is_none());
    }

    #[test]
    fn placements_move_on_the_lattice_one_coordinate_each() {
        let p = vec![
            Placement {
                psi: 1.0,
                dir: 1.0,
                branch: 0,
                earlier: vec![0.5],
            },
            Placement {
                psi: 2.0,
                dir: -1.0,
                branch: 1,
                earlier: Vec::new(),
            },
        ];
        let moved = offset_placements(&p, &[1, -2, 3], 0.25);
        assert_eq!((moved[0].psi, moved[0].earlier[0], moved[1].psi), (1.25, 0.0, 2.75));
        assert_eq!((moved[1].dir, moved[1].branch), (-1.0, 1));
    }
}
