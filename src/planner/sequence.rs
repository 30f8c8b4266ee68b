//! Running a given sequence of contact-mode segments (`plan --sequence`) and
//! writing the result as a [`Plan`].
//!
//! Sequence syntax: comma-separated segments `T0:T1:MODE`, times in seconds,
//! contiguous, from 0 to the task's duration, e.g.
//! `0:0.6:R1R2,0.6:1.1:S1R2,1.1:2:R1R2`. Each segment moves the object
//! rest-to-rest between the nominal trajectory's poses at `T0` and `T1`.

use wholearm_formats::mode::ModeLabel;
use wholearm_formats::plan::{
    Cost, InitialGraspReport, PLAN_FORMAT, Plan, PlannedBody, PlannedContact, PlannedSample, Segment, State,
    scenario_digest,
};
use wholearm_formats::scenario::{CostKind, LinkRef, Scenario};
use wholearm_formats::search::SearchReport;

use crate::contact_mode::{ContactKind, Mode};
use crate::geometry::{contact_kinematics, contact_side};
use crate::initial_grasp::GraspCandidate;
use crate::inverse::{
    Body, Failure, HandObjectState, SegmentOutcome, SegmentProblem, SegmentStats, StepRecord, TimedFailure, run_segment,
};
use crate::model::Model;
use crate::palm::{StaticContact, palm_contact, static_forces, touches_palm};
use crate::trajectory::{NominalTrajectory, RestToRest};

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
}

/// Parse `T0:T1:MODE,…` for `scenario`; times must fall on whole steps,
/// start at 0, be contiguous and end at the task's duration.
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
        if fields.len() != 3 {
            return Err(format!("segment {}: '{part}' is not T0:T1:MODE", i + 1));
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
        out.push(SegmentSpec { k0, k1, mode });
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
    let dt = scenario.planner.dt_s;
    let traj = RestToRest::new(nominal, spec.k0 as f64 * dt, spec.k1 as f64 * dt);
    let sides: Vec<f64> = spec
        .mode
        .links()
        .iter()
        .map(|&l| contact_side(model, l, start.q, &start.theta))
        .collect();
    let settings = crate::robust::segment_settings(scenario);
    let problem = SegmentProblem {
        model,
        settings: &settings,
        mode: &spec.mode,
        sides: &sides,
        traj: &traj,
        k0: spec.k0,
        k1: spec.k1,
    };
    run_segment(&problem, start)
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
        stats: SegmentStats::EMPTY,
    };
    let mut contacts: Vec<LinkRef> = grasp.links.clone();
    for (i, spec) in segments.iter().enumerate() {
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
        contacts = links;
        let out = run_one(model, scenario, &nominal, spec, &state).map_err(fail)?;
        state = out.end.clone();
        run.cost_tau_squared += out.cost_tau_squared;
        run.cost_abs_power += out.cost_abs_power;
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
/// static forces that hold the object there ([`static_forces`]; a sliding
/// contact keeps the direction of its last slip). Empty when the goal is off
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
