//! Running a given sequence of contact-mode segments (`plan --sequence`) and
//! writing the result as a [`Plan`].
//!
//! Sequence syntax: comma-separated segments `T0:T1:MODE`, times in seconds,
//! contiguous, from 0 to the task's duration, e.g.
//! `0:0.6:R1R2,0.6:1.1:S1R2,1.1:2:R1R2`. Each segment moves the object
//! rest-to-rest between the nominal trajectory's poses at `T0` and `T1`.

use std::sync::atomic::{AtomicBool, Ordering};

use wholearm_formats::mode::ModeLabel;
use wholearm_formats::plan::{
    Cost, InitialGraspReport, PLAN_FORMAT, Plan, PlannedBody, PlannedContact, PlannedSample, Segment, State,
    scenario_digest,
};
use wholearm_formats::scenario::{CostKind, LinkRef, Scenario};
use wholearm_formats::search::SearchReport;

use crate::contact_mode::{ContactKind, Mode};
use crate::geometry::link_object_distance;
use crate::geometry::{contact_kinematics, contact_side};
use crate::initial_grasp::GraspCandidate;
use crate::inverse::{
    Body, Failure, HandObjectState, KinematicRun, OPEN_GAP, SegmentOutcome, SegmentProblem, SegmentStats, StepRecord,
    TimedFailure, finish_segment, run_segment, segment_kinematics,
};
use crate::model::Model;
use crate::palm::{StaticContact, palm_contact, static_forces, touches_palm};
use crate::trajectory::{NominalTrajectory, RestToRest, TimingLaw};

/// A sequence time counts as a whole number of steps when within this many
/// steps of one.
const WHOLE_STEP_TOL: f64 = 1e-6;

/// One segment of a sequence, in whole steps.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentSpec {
    /// First step index.
    pub k0: usize,
    /// One past the last step index.
    pub k1: usize,
    /// The mode.
    pub mode: Mode,
    /// How far along the nominal path, in s of path time, the segment's
    /// start and end poses lie past `k0·dt` and `k1·dt`: zero, except at a
    /// whole-arm touch, whose subgoal pose is moved by a fraction of a step
    /// so that the link meets the object exactly ([`close_touch`]).
    pub pose_shift_s: [f64; 2],
    /// The object's time law over the segment (minimum jerk unless
    /// refinement moved it, [`crate::refine::refine_timing`]).
    pub law: TimingLaw,
}

impl SegmentSpec {
    /// Steps `k0..k1` in `mode`, with its poses on the step grid and the
    /// minimum-jerk time law.
    pub fn new(k0: usize, k1: usize, mode: Mode) -> Self {
        Self {
            k0,
            k1,
            mode,
            pose_shift_s: [0.0; 2],
            law: TimingLaw::MIN_JERK,
        }
    }

    /// The path times of its start and end poses, s.
    pub fn pose_times(&self, dt: f64) -> [f64; 2] {
        [
            self.k0 as f64 * dt + self.pose_shift_s[0],
            self.k1 as f64 * dt + self.pose_shift_s[1],
        ]
    }
}

/// Parse `T0:T1:MODE[:A:B],…` for `scenario`; times must fall on whole
/// steps, start at 0, be contiguous and end at the task's duration. `A:B`
/// is the segment's time law ([`TimingLaw`], admissible; absent: minimum
/// jerk).
pub fn parse_sequence(spec: &str, scenario: &Scenario, model: &Model) -> Result<Vec<SegmentSpec>, String> {
    let dt = scenario.planner.dt_s;
    let n = scenario.n_steps();
    let to_step = |s: &str, what: &str, i: usize| -> Result<usize, String> {
        let t: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("segment {}: {what} '{s}' is not a number", i + 1))?;
        if !t.is_finite() || t < 0.0 {
            return Err(format!("segment {}: {what} {t} must be a finite time >= 0", i + 1));
        }
        let k = t / dt;
        if (k - k.round()).abs() > WHOLE_STEP_TOL {
            return Err(format!(
                "segment {}: {what} {t} s is not a whole number of steps of {dt} s",
                i + 1
            ));
        }
        Ok(k.round() as usize)
    };
    let mut out: Vec<SegmentSpec> = Vec::new();
    for (i, part) in spec.split(',').enumerate() {
        let fields: Vec<&str> = part.split(':').collect();
        if fields.len() != 3 && fields.len() != 5 {
            return Err(format!(
                "segment {}: '{part}' is not T0:T1:MODE or T0:T1:MODE:A:B",
                i + 1
            ));
        }
        let k0 = to_step(fields[0], "start", i)?;
        let k1 = to_step(fields[1], "end", i)?;
        if k1 <= k0 {
            return Err(format!("segment {}: end must be after start", i + 1));
        }
        let expected = out.last().map_or(0, |s| s.k1);
        if k0 != expected {
            return Err(format!(
                "segment {}: starts at {} s, expected {} s (segments must be contiguous from 0)",
                i + 1,
                k0 as f64 * dt,
                expected as f64 * dt
            ));
        }
        let mode =
            Mode::parse(fields[2], model).map_err(|e| format!("segment {}: mode '{}': {e}", i + 1, fields[2]))?;
        let mut seg = SegmentSpec::new(k0, k1, mode);
        if let [_, _, _, a, b] = fields[..] {
            let coefficient = |v: &str, name: &str| -> Result<f64, String> {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("segment {}: time law {name} '{v}' is not a finite number", i + 1))
            };
            seg.law = TimingLaw {
                a: coefficient(a, "A")?,
                b: coefficient(b, "B")?,
            };
            if !seg.law.admissible() {
                return Err(format!(
                    "segment {}: time law A:B {a}:{b} stops the object inside the segment (see the README, \"Sequence syntax\")",
                    i + 1
                ));
            }
        }
        out.push(seg);
    }
    match out.last() {
        Some(s) if s.k1 == n => Ok(out),
        Some(s) => Err(format!(
            "the sequence ends at {} s, the task lasts {} s",
            s.k1 as f64 * dt,
            scenario.task.duration_s
        )),
        None => Err("empty sequence".into()),
    }
}

/// A sequence that ran to the end.
#[derive(Debug, Clone)]
pub struct SequenceRun {
    /// The segments as run, with their modes.
    pub segments: Vec<SegmentSpec>,
    /// Every step.
    pub steps: Vec<StepRecord>,
    /// State at the end.
    pub end: HandObjectState,
    /// `Σ τᵀτ dt`.
    pub cost_tau_squared: f64,
    /// `Σ |τᵀθ̇| dt`.
    pub cost_abs_power: f64,
    /// Each segment's cost (31) of the scenario's kind (`planner.cost`).
    pub segment_costs: Vec<f64>,
    /// Extremes over all segments.
    pub stats: SegmentStats,
}

/// A failed sequence: which segment, and why.
#[derive(Debug, Clone)]
pub struct SequenceFailure {
    /// 0-based index of the failing segment.
    pub segment: usize,
    /// Its mode label.
    pub mode: ModeLabel,
    /// What failed, when.
    pub failure: TimedFailure,
}

/// Run one segment from `start`: the contacts' sides are taken from the
/// state, the object follows the nominal trajectory rest-to-rest.
pub fn run_one(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    spec: &SegmentSpec,
    start: &HandObjectState,
) -> Result<SegmentOutcome, TimedFailure> {
    with_problem(model, scenario, nominal, spec, start, |p| run_segment(p, start))
}

/// [`run_one`]'s kinematic pass alone ([`segment_kinematics`]): the end
/// state, and the steps that [`finish_one`] completes into [`run_one`]'s
/// outcome.
pub fn kinematics_of(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    spec: &SegmentSpec,
    start: &HandObjectState,
) -> Result<KinematicRun, TimedFailure> {
    with_problem(model, scenario, nominal, spec, start, |p| segment_kinematics(p, start))
}

/// [`run_one`] of `spec` from `start` completed from its kinematic pass
/// `run` ([`kinematics_of`] of the same `spec` and `start`): the same outcome.
pub fn finish_one(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    spec: &SegmentSpec,
    start: &HandObjectState,
    run: KinematicRun,
) -> Result<SegmentOutcome, TimedFailure> {
    with_problem(model, scenario, nominal, spec, start, |p| finish_segment(p, run))
}

/// The [`SegmentProblem`] of `spec` from `start` (the contacts' sides from
/// the state, the object rest-to-rest along the nominal path), given to `f`.
fn with_problem<T>(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    spec: &SegmentSpec,
    start: &HandObjectState,
    f: impl FnOnce(&SegmentProblem) -> T,
) -> T {
    let dt = scenario.planner.dt_s;
    let traj = RestToRest::between_poses(nominal, spec.k0 as f64 * dt, spec.k1 as f64 * dt, spec.pose_times(dt))
        .with_law(spec.law);
    let sides: Vec<f64> = spec
        .mode
        .links()
        .iter()
        .map(|&l| contact_side(model, l, start.q, &start.theta))
        .collect();
    let problem = SegmentProblem {
        model,
        settings: &scenario.planner,
        mode: &spec.mode,
        sides: &sides,
        traj: &traj,
        k0: spec.k0,
        k1: spec.k1,
    };
    f(&problem)
}

/// `a()`, and `b()` too when another thread is idle while `a` runs: `b` is
/// offered to the thread pool ([`rayon::join`]) and skipped when no thread
/// has taken it up by the time `a` is done. For work that `a`'s result may
/// make useless (a test ahead of a bisection or a secant step): it costs a
/// busy pool nothing, and whether `b` ran never changes a result when
/// what `b` computes is a function of its inputs.
pub(crate) fn join_if_idle<A: Send, B: Send>(
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, Option<B>) {
    let done = AtomicBool::new(false);
    rayon::join(
        || {
            let r = a();
            done.store(true, Ordering::Release);
            r
        },
        || (!done.load(Ordering::Acquire)).then(b),
    )
}

/// The gap a closed whole-arm touch aims at, m: half of [`OPEN_GAP`], so
/// that the contact counts as closed at the next segment's start and the
/// link is still clear of the object (gap > 0) in the segment that ends at
/// the touch.
const TOUCH_TARGET_GAP_M: f64 = 0.5 * OPEN_GAP;

/// Where `y` meets `target` by inverse interpolation through the first
/// points `(x, y)` of `points`: `x` as a quadratic in `y` through three
/// (as in Brent's method), else as a line through two; `None` with fewer.
/// Serves the closing of a touch ([`close_touch`], `y` the end gap over the
/// end pose's shift) and its finding (`crate::refine`, over the end step).
pub(crate) fn inverse_interpolation(points: &[(f64, f64)], target: f64) -> Option<f64> {
    match points {
        [(x0, y0), (x1, y1), (x2, y2), ..] => Some(
            x0 * (target - y1) * (target - y2) / ((y0 - y1) * (y0 - y2))
                + x1 * (target - y0) * (target - y2) / ((y1 - y0) * (y1 - y2))
                + x2 * (target - y0) * (target - y1) / ((y2 - y0) * (y2 - y1)),
        ),
        [(x0, y0), (x1, y1)] => Some(x0 + (target - y0) * (x1 - x0) / (y1 - y0)),
        _ => None,
    }
}

/// Iterations of [`close_touch`] (each one or two kinematic passes).
const TOUCH_ITERATIONS: usize = 6;

/// Close a whole-arm touch exactly (issue 14). Segment `spec` from `start`
/// ended, with outcome `out`, where `link` touches the object at rest
/// within `touch_tolerance_m`, on the step grid; the gap left there (up to
/// 0.1 mm) would make the next segment plan force on `link` across a gap,
/// which no forward simulation reproduces: the link would meet the object
/// only some milliseconds later and the object would drift off the plan.
/// So the segment's end pose is moved along the nominal path by a fraction
/// of a step ([`SegmentSpec::pose_shift_s`]) until the link ends within
/// [`OPEN_GAP`] of the object. The shift is found on the end gap as a
/// function of that pose's path time, aiming at [`TOUCH_TARGET_GAP_M`]:
/// interpolated inverse-quadratically through the three feasible trials of
/// smallest gap (the secant through the first two), so that the error
/// falls by more than the secant's second order where the gap curves (the
/// secant alone overshoots into the touch again and again there, and
/// needed five or six iterations). Each trial is the segment's kinematic
/// pass alone (its geometry checks included, [`kinematics_of`]); a trial
/// that fails (the link touching before the end) is drawn back halfway to
/// the nearest feasible one (that trial run alongside by an idle thread,
/// [`join_if_idle`]), and no later trial goes past it (halfway to it
/// instead). The closed end's run is then completed ([`finish_one`]), with
/// every check of the search. Returns the moved segment and its outcome,
/// or `spec` and `out` unchanged when the gap is already closed or beyond
/// `touch_tolerance_m`, when no closed end is found within
/// [`TOUCH_ITERATIONS`] iterations, or when the full run of the closed end
/// fails.
pub fn close_touch(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    spec: SegmentSpec,
    out: SegmentOutcome,
    start: &HandObjectState,
    link: LinkRef,
) -> (SegmentSpec, SegmentOutcome) {
    let gap = |end: &HandObjectState| link_object_distance(model, link, end.q, &end.theta);
    let g0 = gap(&out.end);
    if g0 <= OPEN_GAP || g0 > scenario.planner.touch_tolerance_m {
        return (spec, out);
    }
    let dt = scenario.planner.dt_s;
    let shifted = |shift: f64| SegmentSpec {
        pose_shift_s: [spec.pose_shift_s[0], shift],
        ..spec.clone()
    };
    // The kinematic pass at an end-pose shift, and its end gap.
    let end_gap = |shift: f64| {
        kinematics_of(model, scenario, nominal, &shifted(shift), start).map(|run| {
            let g = gap(&run.end);
            (run, g)
        })
    };
    // Two feasible points: the grid end and half a step back along the path.
    let s_a0 = spec.pose_shift_s[1];
    let mut a = (s_a0, g0);
    let Ok((_, g_b)) = end_gap(s_a0 - 0.5 * dt) else {
        return (spec, out);
    };
    // Feasible trials (shift, end gap), and the failed shift nearest the
    // feasible ones (the link touched before the end there).
    let mut feasible = vec![(s_a0 - 0.5 * dt, g_b), a];
    let mut failed: Option<f64> = None;
    for _ in 0..TOUCH_ITERATIONS {
        // The shift where the end gap meets the target, interpolated through
        // the feasible trials nearest it: inverse quadratic through three,
        // else the secant through two.
        feasible.sort_by(|p, q| p.1.total_cmp(&q.1));
        a = feasible[0];
        let Some(predicted) = inverse_interpolation(&feasible, TOUCH_TARGET_GAP_M) else {
            break;
        };
        if !predicted.is_finite() {
            break;
        }
        let mut next = predicted.clamp(s_a0 - 10.0 * dt, s_a0 + 10.0 * dt);
        // Not past a shift already seen to fail: halfway to it instead.
        if let Some(f) = failed
            && (next - a.0) * (next - f) >= 0.0
        {
            next = 0.5 * (a.0 + f);
        }
        // The trial halfway back, run ahead by an idle thread.
        let back = 0.5 * (next + a.0);
        let (trial, early) = join_if_idle(|| end_gap(next), || end_gap(back));
        let (run, g) = match trial {
            Ok(r) => r,
            // Past the touch: back halfway toward the last feasible end.
            Err(_) => {
                failed = Some(next);
                next = back;
                match early.unwrap_or_else(|| end_gap(back)) {
                    Ok(r) => r,
                    Err(_) => break,
                }
            }
        };
        if g > 0.0 && g <= OPEN_GAP {
            // Closed: the whole run, with every condition of the search.
            let closed = shifted(next);
            return match finish_one(model, scenario, nominal, &closed, start, run) {
                Ok(o) => (closed, o),
                Err(_) => (spec, out),
            };
        }
        feasible.push((next, g));
    }
    (spec, out)
}

/// Run `segments` in order from the initial grasp.
pub fn run_sequence(
    model: &Model,
    scenario: &Scenario,
    grasp: &GraspCandidate,
    segments: &[SegmentSpec],
) -> Result<SequenceRun, SequenceFailure> {
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let mut state = grasp.state(scenario.task.start.to_q());
    let mut run = SequenceRun {
        segments: segments.to_vec(),
        steps: Vec::new(),
        end: state.clone(),
        cost_tau_squared: 0.0,
        cost_abs_power: 0.0,
        segment_costs: Vec::with_capacity(segments.len()),
        stats: SegmentStats::EMPTY,
    };
    let mut contacts: Vec<LinkRef> = grasp.links.clone();
    for i in 0..segments.len() {
        let spec = run.segments[i].clone();
        let fail = |failure| SequenceFailure {
            segment: i,
            mode: spec.mode.label(model),
            failure,
        };
        let links = spec.mode.links();
        if let Some(missing) = contacts.iter().find(|l| !links.contains(l)) {
            return Err(fail(TimedFailure {
                t: spec.k0 as f64 * scenario.planner.dt_s,
                failure: Failure::NewContact { link: *missing },
            }));
        }
        let mut out = run_one(model, scenario, &nominal, &spec, &state).map_err(fail)?;
        // A touch that the next segment makes a contact is closed exactly
        // (a no-op for the search's own sequences, which come closed).
        let added: Vec<LinkRef> = run.segments.get(i + 1).map_or_else(Vec::new, |next| {
            next.mode.links().into_iter().filter(|l| !links.contains(l)).collect()
        });
        if let [link] = added[..] {
            let (closed, closed_out) = close_touch(model, scenario, &nominal, spec, out, &state, link);
            out = closed_out;
            run.segments[i + 1].pose_shift_s[0] = closed.pose_shift_s[1];
            run.segments[i] = closed;
        }
        contacts = links;
        state = out.end.clone();
        run.cost_tau_squared += out.cost_tau_squared;
        run.cost_abs_power += out.cost_abs_power;
        run.segment_costs.push(out.cost(scenario.planner.cost));
        run.stats.merge(&out.stats);
        run.steps.extend(out.steps);
    }
    run.end = state;
    Ok(run)
}

fn to_state(s: &HandObjectState) -> State {
    State {
        object: s.q,
        object_velocity: s.q_dot,
        joint_angles_rad: s.theta.clone(),
        joint_velocities_rad_s: s.theta_dot.clone(),
    }
}

/// The contacts of the last state (at rest at the goal) when the goal lies
/// on the palm (the object within `touch_tolerance_m` of it, issue 14): the
/// last mode's contacts and the palm (rolling: at rest it sticks), with the
/// static forces that hold the object there ([`static_forces`], without
/// the `planner.min_normal_force_n` floor; a sliding contact keeps the
/// direction of its last slip). Empty when the goal is off
/// the palm, as before, or when no static support exists.
fn goal_support(model: &Model, scenario: &Scenario, run: &SequenceRun) -> Vec<PlannedContact> {
    let end = &run.end;
    let settings = &scenario.planner;
    let (Some(last), Some(spec)) = (run.steps.last(), run.segments.last()) else {
        return Vec::new();
    };
    if !touches_palm(model, end.q, settings.touch_tolerance_m) {
        return Vec::new();
    }
    let mu = model.mu;
    let mut contacts: Vec<StaticContact> = Vec::new();
    let mut points: Vec<[f64; 2]> = Vec::new();
    for (c, planned) in spec.mode.contacts.iter().zip(&last.contacts) {
        let side = contact_side(model, c.link, end.q, &end.theta);
        let kc = contact_kinematics(model, c.link, side, end.q, end.q_dot, &end.theta, &end.theta_dot);
        let sigma = if c.kind == ContactKind::Sliding && planned.f_n > 0.0 {
            -planned.f_t / (mu * planned.f_n)
        } else {
            0.0
        };
        contacts.push(StaticContact {
            body: Body::Link(c.link),
            kind: c.kind,
            g_n: kc.g_n,
            g_t: kc.g_t,
            sigma,
        });
        points.push(kc.point);
    }
    let palm = palm_contact(model, end.q, end.q_dot);
    contacts.push(StaticContact {
        body: Body::Palm,
        kind: ContactKind::Rolling,
        g_n: palm.g_n,
        g_t: palm.g_t,
        sigma: 0.0,
    });
    points.push(palm.point);
    let Ok(forces) = static_forces(model, mu, settings.rolling_friction_margin * mu, &contacts) else {
        return Vec::new();
    };
    contacts
        .iter()
        .zip(forces)
        .zip(points)
        .map(|((c, (f_n, f_t)), point_m)| {
            let (finger, link, body) = match c.body {
                Body::Link(l) => (l.finger, l.link, None),
                _ => (0, 0, Some(PlannedBody::Palm)),
            };
            PlannedContact {
                finger,
                link,
                body,
                mode: c.kind,
                f_n,
                f_t,
                point_m,
            }
        })
        .collect()
}

/// The plan file of a run.
pub fn build_plan(
    model: &Model,
    scenario: &Scenario,
    grasp: &GraspCandidate,
    candidates: usize,
    run: &SequenceRun,
    generator: String,
    search: Option<SearchReport>,
) -> Plan {
    let every = scenario.planner.sample_every;
    let dt = scenario.planner.dt_s;
    let mut states: Vec<PlannedSample> = run
        .steps
        .iter()
        .enumerate()
        .filter(|(k, _)| k % every == 0)
        .map(|(_, s)| PlannedSample {
            t_s: s.t,
            state: to_state(&s.state),
            object_acceleration: s.q_ddot,
            joint_accelerations_rad_s2: s.theta_ddot.clone(),
            contacts: s
                .contacts
                .iter()
                .map(|c| PlannedContact {
                    finger: c.link.finger,
                    link: c.link.link,
                    body: None,
                    mode: c.kind,
                    f_n: c.f_n,
                    f_t: c.f_t,
                    point_m: c.point,
                })
                .collect(),
        })
        .collect();
    states.push(PlannedSample {
        t_s: run.steps.len() as f64 * dt,
        state: to_state(&run.end),
        object_acceleration: [0.0; 3],
        joint_accelerations_rad_s2: vec![0.0; model.n_joints],
        contacts: goal_support(model, scenario, run),
    });
    Plan {
        format: PLAN_FORMAT,
        scenario: scenario.clone(),
        scenario_digest: scenario_digest(scenario),
        dt_s: dt,
        initial_state: to_state(&grasp.state(scenario.task.start.to_q())),
        tau: run.steps.iter().map(|s| s.tau.clone()).collect(),
        segments: run
            .segments
            .iter()
            .map(|s| Segment {
                t0_s: s.k0 as f64 * dt,
                t1_s: s.k1 as f64 * dt,
                mode: s.mode.label(model),
                pose_shift_s: s.pose_shift_s,
                timing_law: s.law.pair(),
            })
            .collect(),
        states,
        cost: Cost {
            kind: scenario.planner.cost,
            value: match scenario.planner.cost {
                CostKind::TauSquared => run.cost_tau_squared,
                CostKind::AbsPower => run.cost_abs_power,
            },
        },
        seed: scenario.planner.seed,
        generator,
        initial_grasp: Some(InitialGraspReport {
            criterion: "largest friction margin of the static grasp".into(),
            candidates,
            joint_angles_deg: grasp.theta.iter().map(|t| t.to_degrees()).collect(),
            contact_positions_m: grasp.contact_s.clone(),
            friction_margin: grasp.friction_margin,
        }),
        search,
    }
}

#[cfg(test)]
mod tests {
    use super::inverse_interpolation;

    #[test]
    fn inverse_interpolation_is_exact_for_a_quadratic_or_a_line_in_y() {
        let quadratic = |y: f64| 1.0 + 2.0 * y - 3.0 * y * y;
        let points: Vec<(f64, f64)> = [0.1, 0.4, 0.7, 5.0].iter().map(|&y| (quadratic(y), y)).collect();
        // The first three points only (the fourth would change nothing for
        // a quadratic, but a line through any two would miss it).
        let x = inverse_interpolation(&points, 0.25).expect("three points");
        assert!((x - quadratic(0.25)).abs() < 1e-12, "{x}");
        let line = |y: f64| 0.5 - 4.0 * y;
        let two = [(line(0.2), 0.2), (line(0.9), 0.9)];
        let x = inverse_interpolation(&two, -0.3).expect("two points");
        assert!((x - line(-0.3)).abs() < 1e-12, "{x}");
        assert_eq!(inverse_interpolation(&two[..1], 0.0), None);
    }
}
