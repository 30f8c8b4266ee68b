//! The rapier rollout beside the Lemke rollout and the plan: deviations
//! against time, final errors, contacts lost or gained, slip where the plan
//! rolls, agreement on which contacts stay closed, the rapier verdict
//! ([`ReferenceVerdict`]); and the sensitivity sweep.
//!
//! Contact states per plan step `k` (the step `[k·dt, (k+1)·dt)`): the plan's
//! from its segment labels, the Lemke rollout's from its realised mode spans
//! (the verifier's merged labels), rapier's from the bodies that carried a
//! normal impulse during the step.

use std::fmt;

use serde::Serialize;

use wholearm_formats::mode::{ContactKind, ModeBody, ModeLabel, ModeToken};
use wholearm_formats::plan::{Plan, State};
use wholearm_formats::scenario::LinkRef;
use wholearm_verify::mode_verdict::{ModeVerdict, mode_failures, mode_verdict};
use wholearm_verify::verifier::{ModeSpan, Trajectory, VerifyFailure, VerifySettings, rollout};

use super::lemke::lemke_rollout;
use super::{ReferenceContact, ReferenceSettings, ReferenceTrajectory, Tracking, rapier_rollout};

/// A body the object can touch: `Some((finger, link))` or `None` for the palm.
type BodyId = Option<(usize, usize)>;

/// The closed contacts of a mode label (`R1R2`, `S1.1S1R2`, `RP`): body and
/// letter (`'R'`/`'S'`), resolved on a hand with `links_per_finger` links.
fn closed_bodies(label: &ModeLabel, links_per_finger: &[usize]) -> Vec<(BodyId, char)> {
    label
        .contacts(links_per_finger)
        .map(|(kind, link)| (link.map(|l| (l.finger, l.link)), kind.letter()))
        .collect()
}

fn body_name(b: BodyId) -> String {
    match b {
        Some((f, l)) => format!("finger {} link {}", f + 1, l + 1),
        None => "palm".into(),
    }
}

/// Per-step closed contacts (body, letter) from time-ordered spans, at the step midpoints.
fn steps_from_spans(
    spans: &[(f64, f64, &ModeLabel)],
    n_steps: usize,
    dt: f64,
    lpf: &[usize],
) -> Vec<Vec<(BodyId, char)>> {
    let mut out = Vec::with_capacity(n_steps);
    let mut s = 0;
    for k in 0..n_steps {
        let t = (k as f64 + 0.5) * dt;
        while s + 1 < spans.len() && spans[s].1 <= t {
            s += 1;
        }
        out.push(match spans.get(s) {
            Some(sp) if sp.0 <= t && t < sp.1 + 0.5 * dt => closed_bodies(sp.2, lpf),
            _ => Vec::new(),
        });
    }
    out
}

fn mode_spans(spans: &[ModeSpan]) -> Vec<(f64, f64, &ModeLabel)> {
    spans.iter().map(|s| (s.t0_s, s.t1_s, &s.mode)).collect()
}

/// Final and worst errors of one simulator's execution.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulatorSummary {
    /// The rollout reached the end of the plan with a finite state.
    pub completed: bool,
    /// Distance of the final object position from the goal, m.
    pub final_position_error_m: f64,
    /// Final object angle minus the goal's, degrees (wrapped to ±180).
    pub final_angle_error_deg: f64,
    /// Largest distance from the planned object position over the plan's samples, m.
    pub max_position_deviation_from_plan_m: f64,
    /// Largest difference from the planned object angle over the plan's samples, degrees.
    pub max_angle_deviation_from_plan_deg: f64,
    /// Largest difference from the planned joint angles over the plan's samples, rad.
    pub max_joint_deviation_from_plan_rad: f64,
    /// Largest penetration seen, m.
    pub max_penetration_m: f64,
    /// Bodies the plan keeps closed that this simulator opened for more than
    /// `1 − stays_closed_fraction` of the steps.
    pub contacts_lost: Vec<String>,
    /// Bodies this simulator closed, where the plan has none, for more than
    /// `1 − stays_closed_fraction` of the steps.
    pub contacts_gained: Vec<String>,
    /// Plan steps at which the plan rolls at least one contact (each step
    /// counted once, however many contacts roll).
    pub planned_rolling_steps: usize,
    /// Of those, steps at which at least one of those contacts slips in this
    /// simulator (rapier: `|v_T|` above the slip threshold; Lemke: a sliding
    /// mode).
    pub slip_steps_where_plan_rolls: usize,
    /// rapier: largest `|v_T|` where the plan rolls, m/s (0 for Lemke, whose
    /// rolling contacts have `v_T` at round-off).
    pub max_slip_speed_where_plan_rolls_m_s: f64,
}

/// Contact agreement for one body.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BodyAgreement {
    /// `finger F link L` (1-based) or `palm`.
    pub body: String,
    /// Fraction of the steps at which the plan has the contact closed.
    pub planned_closed_fraction: f64,
    /// Fraction closed in the Lemke rollout.
    pub lemke_closed_fraction: f64,
    /// Fraction closed (force-carrying) in rapier.
    pub rapier_closed_fraction: f64,
    /// Fraction of the steps at which Lemke and rapier agree (both closed or both open).
    pub lemke_rapier_agreement_fraction: f64,
    /// Closed at least `stays_closed_fraction` of the steps in the plan.
    pub planned_stays_closed: bool,
    /// … in the Lemke rollout.
    pub lemke_stays_closed: bool,
    /// … in rapier.
    pub rapier_stays_closed: bool,
    /// Largest `|f_T|/(μ f_N)` rapier saw on this body.
    pub rapier_max_friction_ratio: f64,
}

/// One sample of the deviation series (at the plan's sample times).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviationSample {
    /// Time, s.
    pub t_s: f64,
    /// |rapier − Lemke| object position, m.
    pub rapier_vs_lemke_position_m: f64,
    /// rapier − Lemke object angle, degrees.
    pub rapier_vs_lemke_angle_deg: f64,
    /// |rapier − plan| object position, m.
    pub rapier_vs_plan_position_m: f64,
    /// rapier − plan object angle, degrees.
    pub rapier_vs_plan_angle_deg: f64,
    /// |Lemke − plan| object position, m.
    pub lemke_vs_plan_position_m: f64,
    /// Lemke − plan object angle, degrees.
    pub lemke_vs_plan_angle_deg: f64,
}

/// One execution (open loop or tracked) in both simulators.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExecutionComparison {
    /// PD gains, `None` for the open-loop replay.
    pub tracking: Option<Tracking>,
    /// rapier's errors.
    pub rapier: SimulatorSummary,
    /// The Lemke rollout's errors.
    pub lemke: SimulatorSummary,
    /// |rapier − Lemke| final object position, m.
    pub final_rapier_vs_lemke_position_m: f64,
    /// rapier − Lemke final object angle, degrees.
    pub final_rapier_vs_lemke_angle_deg: f64,
    /// Largest |rapier − Lemke| object position over all steps, m.
    pub max_rapier_vs_lemke_position_m: f64,
    /// Largest |rapier − Lemke| object angle over all steps, degrees.
    pub max_rapier_vs_lemke_angle_deg: f64,
    /// Per body that is closed at some step in the plan or either simulator.
    pub contacts: Vec<BodyAgreement>,
    /// Lemke and rapier agree, for every body, on whether it stays closed
    /// (a comparison of the two simulators, not with the plan: see
    /// [`BodyAgreement`] for the plan's fractions and [`ReferenceVerdict`]).
    pub stays_closed_agree: bool,
    /// Deviations at the plan's sample times.
    pub series: Vec<DeviationSample>,
}

/// The comparison of a plan's execution in rapier, in the verifier's Lemke
/// rollout and in the plan itself (serialised by the CLI as JSON).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComparisonReport {
    /// The rapier settings used.
    pub settings: ReferenceSettings,
    /// The verifier's substeps per plan step.
    pub verify_substeps: usize,
    /// Goal pose `(x m, z m, φ rad)`.
    pub goal: [f64; 3],
    /// The plan's torques replayed open loop.
    pub open_loop: ExecutionComparison,
    /// The plan executed with PD tracking ([`ReferenceSettings::tracking`]).
    pub tracked: ExecutionComparison,
    /// The open loop's sensitivity: how far the verifier's open-loop final
    /// object position moves when every torque is scaled by 1.001, m. A
    /// sliding contact has no stiffness along its slip, so there the
    /// response to a small difference of friction or contact model is of
    /// this order times the models' difference in ‰: the open loop is
    /// reported, not judged.
    pub open_loop_sensitivity_m_per_permille: f64,
    /// The rapier verdict on the tracked execution.
    pub verdict: ReferenceVerdict,
}

/// The rapier verdict, on the tracked execution (the open loop is only
/// reported, see [`ComparisonReport::open_loop_sensitivity_m_per_permille`]):
/// 1. the tracked rapier rollout completes and its final object pose is
///    within [`ReferenceSettings::tracked_position_envelope_m`] and
///    [`ReferenceSettings::tracked_angle_envelope_deg`] of the goal;
/// 2. every body's closed fraction of the steps in rapier is within
///    [`ReferenceSettings::closed_fraction_tolerance`] of the plan's;
/// 3. the mode verdict of the verifier ([`wholearm_verify::mode_verdict`],
///    with [`VerifySettings::modes`]) on rapier's modes ([`rapier_modes`]):
///    no unplanned or lost contact beyond the window, the agreement at least
///    its threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceVerdict {
    /// No failure.
    pub passed: bool,
    /// The mode verdict on the tracked rapier rollout.
    pub modes: ModeVerdict,
    /// Every failed check, each with its `kind`, fields and `message`.
    #[serde(serialize_with = "reference_failures_with_messages")]
    pub failures: Vec<ReferenceFailure>,
}

/// Why the rapier replay disagrees with the plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ReferenceFailure {
    /// The tracked rapier rollout stopped on a non-finite state.
    TrackedIncomplete,
    /// The tracked rapier rollout ends outside the envelope around the goal.
    TrackedGoalMissed {
        /// Final distance from the goal, m.
        position_error_m: f64,
        /// [`ReferenceSettings::tracked_position_envelope_m`], m.
        position_envelope_m: f64,
        /// Final angle error, degrees.
        angle_error_deg: f64,
        /// [`ReferenceSettings::tracked_angle_envelope_deg`], degrees.
        angle_envelope_deg: f64,
    },
    /// A body is closed for a different fraction of the steps in rapier than in the plan.
    ClosedFraction {
        /// `finger F link L` or `palm`.
        body: String,
        /// The plan's fraction.
        planned_closed_fraction: f64,
        /// rapier's (tracked).
        rapier_closed_fraction: f64,
        /// [`ReferenceSettings::closed_fraction_tolerance`].
        tolerance: f64,
    },
    /// The mode verdict on rapier's modes failed.
    Mode {
        /// The verifier's failure, on rapier's modes.
        failure: VerifyFailure,
    },
}

impl fmt::Display for ReferenceFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReferenceFailure::TrackedIncomplete => write!(f, "rapier (tracked): the state became non-finite"),
            ReferenceFailure::TrackedGoalMissed {
                position_error_m,
                position_envelope_m,
                angle_error_deg,
                angle_envelope_deg,
            } => write!(
                f,
                "rapier (tracked): final error {position_error_m:.5} m, {angle_error_deg:+.3}° outside the envelope \
                 {position_envelope_m} m, {angle_envelope_deg}°"
            ),
            ReferenceFailure::ClosedFraction {
                body,
                planned_closed_fraction,
                rapier_closed_fraction,
                tolerance,
            } => write!(
                f,
                "rapier (tracked): {body} closed {:.1} % of the steps, the plan {:.1} % (tolerance {:.1} points)",
                100.0 * rapier_closed_fraction,
                100.0 * planned_closed_fraction,
                100.0 * tolerance
            ),
            ReferenceFailure::Mode { failure } => write!(f, "rapier (tracked): {failure}"),
        }
    }
}

/// Serialise the failures as objects with their `message` beside the fields.
fn reference_failures_with_messages<S: serde::Serializer>(
    failures: &[ReferenceFailure],
    s: S,
) -> Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct Described<'a> {
        #[serde(flatten)]
        failure: &'a ReferenceFailure,
        message: String,
    }
    s.collect_seq(failures.iter().map(|failure| Described {
        failure,
        message: failure.to_string(),
    }))
}

/// The realised mode spans of a rapier rollout: over step `[k·dt, (k+1)·dt)`
/// the label of the contacts that carried force during it (`S` where the
/// contact slips, `|v_T|` above [`ReferenceSettings::slip_velocity_m_s`],
/// else `R`), equal neighbours joined.
pub fn rapier_modes(traj: &ReferenceTrajectory, links_per_finger: &[usize]) -> Vec<ModeSpan> {
    let steps = traj.steps.iter().skip(1).map(|s| s.contacts.as_slice());
    modes_of_steps(steps, traj.dt_s, links_per_finger)
}

/// [`rapier_modes`] from the contacts of each step (the step ending at
/// `(k + 1)·dt` first), however the rollout stored them.
pub fn modes_of_steps<'a>(
    steps: impl Iterator<Item = &'a [ReferenceContact]>,
    dt_s: f64,
    links_per_finger: &[usize],
) -> Vec<ModeSpan> {
    let mut spans: Vec<ModeSpan> = Vec::new();
    for (k, contacts) in steps.enumerate().map(|(i, c)| (i + 1, c)) {
        let mut tokens: Vec<ModeToken> = contacts
            .iter()
            .map(|c| ModeToken {
                kind: if c.slipping {
                    ContactKind::Sliding
                } else {
                    ContactKind::Rolling
                },
                body: match c.finger.zip(c.link) {
                    Some((finger, link)) => ModeBody::of_link(
                        LinkRef { finger, link },
                        links_per_finger.get(finger).copied().unwrap_or(0),
                    ),
                    None => ModeBody::Palm,
                },
            })
            .collect();
        tokens.sort_by_key(|t| match t.body {
            ModeBody::Link { finger, link } => (finger, link.map_or(usize::MAX - 1, |l| l)),
            ModeBody::Palm => (usize::MAX, 0),
        });
        tokens.dedup_by_key(|t| t.body);
        let mut mode = ModeLabel::new();
        tokens.into_iter().for_each(|t| mode.push(t));
        let (t0_s, t1_s) = ((k - 1) as f64 * dt_s, k as f64 * dt_s);
        match spans.last_mut() {
            Some(last) if last.mode == mode => last.t1_s = t1_s,
            _ => spans.push(ModeSpan { t0_s, t1_s, mode }),
        }
    }
    spans
}

/// The rapier verdict (see [`ReferenceVerdict`]) on the tracked execution
/// `tracked` (its comparison) and `rapier` (its rollout).
fn reference_verdict(
    plan: &Plan,
    verify: &VerifySettings,
    settings: &ReferenceSettings,
    tracked: &ExecutionComparison,
    rapier: &ReferenceTrajectory,
) -> ReferenceVerdict {
    let mut failures = Vec::new();
    let r = &tracked.rapier;
    if !r.completed {
        failures.push(ReferenceFailure::TrackedIncomplete);
    } else if r.final_position_error_m > settings.tracked_position_envelope_m
        || r.final_angle_error_deg.abs() > settings.tracked_angle_envelope_deg
    {
        failures.push(ReferenceFailure::TrackedGoalMissed {
            position_error_m: r.final_position_error_m,
            position_envelope_m: settings.tracked_position_envelope_m,
            angle_error_deg: r.final_angle_error_deg,
            angle_envelope_deg: settings.tracked_angle_envelope_deg,
        });
    }
    for c in &tracked.contacts {
        if (c.rapier_closed_fraction - c.planned_closed_fraction).abs() > settings.closed_fraction_tolerance {
            failures.push(ReferenceFailure::ClosedFraction {
                body: c.body.clone(),
                planned_closed_fraction: c.planned_closed_fraction,
                rapier_closed_fraction: c.rapier_closed_fraction,
                tolerance: settings.closed_fraction_tolerance,
            });
        }
    }
    let modes = mode_verdict(
        plan,
        &rapier_modes(rapier, &plan.links_per_finger()),
        plan.dt_s,
        &verify.modes,
    );
    failures.extend(
        mode_failures(&modes, &verify.modes)
            .into_iter()
            .map(|failure| ReferenceFailure::Mode { failure }),
    );
    ReferenceVerdict {
        passed: failures.is_empty(),
        modes,
        failures,
    }
}

/// How far the verifier's open-loop final object position moves when every
/// torque of `plan` is scaled by 1.001, m (`open`: the unscaled rollout).
fn open_loop_sensitivity(plan: &Plan, verify: &VerifySettings, open: &Trajectory) -> f64 {
    let scaled: Vec<Vec<f64>> = plan
        .tau
        .iter()
        .map(|row| row.iter().map(|t| t * 1.001).collect())
        .collect();
    let moved = rollout(&plan.scenario, &plan.initial_state, &scaled, plan.dt_s, verify);
    let (a, b) = (
        open.states.last().expect("the initial state is recorded").object,
        moved.states.last().expect("the initial state is recorded").object,
    );
    pos_dist(&a, &b)
}

/// Compare a plan's execution in rapier with the Lemke rollout and the plan,
/// open loop and tracked. Precondition: `plan` validated.
pub fn compare(plan: &Plan, verify: &VerifySettings, reference: &ReferenceSettings) -> ComparisonReport {
    let open_lemke = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, verify);
    let open_rapier = rapier_rollout(plan, reference, None);
    let gains = reference.tracking;
    let tracked_lemke = lemke_rollout(plan, verify, Some(&gains));
    let tracked_rapier = rapier_rollout(plan, reference, Some(&gains));
    let g = plan.scenario.task.goal;
    let tracked = execution(plan, reference, Some(gains), &tracked_lemke, &tracked_rapier);
    let verdict = reference_verdict(plan, verify, reference, &tracked, &tracked_rapier);
    ComparisonReport {
        settings: reference.clone(),
        verify_substeps: verify.substeps.max(1),
        goal: [g.x_m, g.z_m, g.angle_deg.to_radians()],
        open_loop: execution(plan, reference, None, &open_lemke, &open_rapier),
        tracked,
        open_loop_sensitivity_m_per_permille: open_loop_sensitivity(plan, verify, &open_lemke),
        verdict,
    }
}

fn pos_dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn ang_deg(a: f64, b: f64) -> f64 {
    let w = (a - b).to_degrees().rem_euclid(360.0);
    if w > 180.0 { w - 360.0 } else { w }
}

/// Object pose, joint angles of a state sequence at step `k` (clamped to the last).
trait States {
    fn len(&self) -> usize;
    fn object(&self, k: usize) -> [f64; 3];
    fn joints(&self, k: usize) -> &[f64];
}

impl States for [State] {
    fn len(&self) -> usize {
        <[State]>::len(self)
    }
    fn object(&self, k: usize) -> [f64; 3] {
        self[k.min(self.len() - 1)].object
    }
    fn joints(&self, k: usize) -> &[f64] {
        &self[k.min(self.len() - 1)].joint_angles_rad
    }
}

impl States for ReferenceTrajectory {
    fn len(&self) -> usize {
        self.steps.len()
    }
    fn object(&self, k: usize) -> [f64; 3] {
        self.steps[k.min(self.steps.len() - 1)].object
    }
    fn joints(&self, k: usize) -> &[f64] {
        &self.steps[k.min(self.steps.len() - 1)].joint_angles_rad
    }
}

/// Final errors and deviations from the plan of one state sequence.
fn summary_errors<S: States + ?Sized>(plan: &Plan, s: &S, completed: bool) -> SimulatorSummary {
    let g = plan.scenario.task.goal;
    let last = s.object(s.len() - 1);
    let goal = [g.x_m, g.z_m, g.angle_deg.to_radians()];
    let (mut dp, mut da, mut dj) = (0.0f64, 0.0f64, 0.0f64);
    for p in &plan.states {
        let k = (p.t_s / plan.dt_s).round() as usize;
        if k >= s.len() {
            continue;
        }
        let o = s.object(k);
        dp = dp.max(pos_dist(&o, &p.state.object));
        da = da.max(ang_deg(o[2], p.state.object[2]).abs());
        for (a, b) in s.joints(k).iter().zip(&p.state.joint_angles_rad) {
            dj = dj.max((a - b).abs());
        }
    }
    SimulatorSummary {
        completed,
        final_position_error_m: pos_dist(&last, &goal),
        final_angle_error_deg: ang_deg(last[2], goal[2]),
        max_position_deviation_from_plan_m: dp,
        max_angle_deviation_from_plan_deg: da,
        max_joint_deviation_from_plan_rad: dj,
        max_penetration_m: 0.0,
        contacts_lost: Vec::new(),
        contacts_gained: Vec::new(),
        planned_rolling_steps: 0,
        slip_steps_where_plan_rolls: 0,
        max_slip_speed_where_plan_rolls_m_s: 0.0,
    }
}

fn execution(
    plan: &Plan,
    settings: &ReferenceSettings,
    tracking: Option<Tracking>,
    lemke: &Trajectory,
    rapier: &ReferenceTrajectory,
) -> ExecutionComparison {
    let n = plan.tau.len();
    let dt = plan.dt_s;
    let lpf: Vec<usize> = plan.scenario.fingers.iter().map(|f| f.links.len()).collect();
    let lemke_done = lemke.non_finite_at_s.is_none() && lemke.states.len() == n + 1;
    let rapier_done = rapier.non_finite_at_s.is_none() && rapier.steps.len() == n + 1;
    let mut ls = summary_errors(plan, lemke.states.as_slice(), lemke_done);
    let mut rs = summary_errors(plan, rapier, rapier_done);
    ls.max_penetration_m = lemke.max_penetration_m;
    rs.max_penetration_m = rapier.max_penetration_m;

    // Contact states per step.
    let seg: Vec<(f64, f64, &ModeLabel)> = plan.segments.iter().map(|s| (s.t0_s, s.t1_s, &s.mode)).collect();
    let steps = ContactSteps {
        planned: steps_from_spans(&seg, n, dt, &lpf),
        lemke: steps_from_spans(&mode_spans(&lemke.modes), n, dt, &lpf),
        rapier,
    };
    let contacts: Vec<BodyAgreement> = steps
        .bodies()
        .into_iter()
        .map(|b| steps.agreement(b, settings.stays_closed_fraction, &mut ls, &mut rs))
        .collect();
    steps.rolling_slip(&mut ls, &mut rs);
    let stays_closed_agree = contacts.iter().all(|c| c.lemke_stays_closed == c.rapier_stays_closed);
    let (max_p, max_a) = largest_rapier_vs_lemke(lemke, rapier);
    let last_r = rapier.object(rapier.steps.len() - 1);
    let last_l = lemke.states.as_slice().object(lemke.states.len() - 1);
    ExecutionComparison {
        tracking,
        rapier: rs,
        lemke: ls,
        final_rapier_vs_lemke_position_m: pos_dist(&last_r, &last_l),
        final_rapier_vs_lemke_angle_deg: ang_deg(last_r[2], last_l[2]),
        max_rapier_vs_lemke_position_m: max_p,
        max_rapier_vs_lemke_angle_deg: max_a,
        contacts,
        stays_closed_agree,
        series: deviation_series(plan, lemke, rapier),
    }
}

/// Per plan step, the closed contacts (body and `'R'`/`'S'`) of the plan
/// and of the verifier's rollout, and rapier's trajectory.
struct ContactSteps<'a> {
    planned: Vec<Vec<(BodyId, char)>>,
    lemke: Vec<Vec<(BodyId, char)>>,
    rapier: &'a ReferenceTrajectory,
}

impl ContactSteps<'_> {
    /// Every body in contact at some step in any of the three, fingers and
    /// links in order, the palm last.
    fn bodies(&self) -> Vec<BodyId> {
        let mut bodies: Vec<BodyId> = Vec::new();
        let mut add = |b: BodyId| {
            if !bodies.contains(&b) {
                bodies.push(b);
            }
        };
        for step in self.planned.iter().chain(&self.lemke) {
            for (b, _) in step {
                add(*b);
            }
        }
        for st in &self.rapier.steps {
            for c in &st.contacts {
                add(c.finger.zip(c.link));
            }
        }
        bodies.sort_by_key(|b| b.map_or((usize::MAX, 0), |x| x));
        bodies
    }

    /// Counts the steps at which the plan rolls a contact and those at which
    /// one of its rolling contacts slips, into `ls` (verifier) and `rs`
    /// (rapier), with rapier's largest slip speed there.
    fn rolling_slip(&self, ls: &mut SimulatorSummary, rs: &mut SimulatorSummary) {
        for (k, planned_k) in self.planned.iter().enumerate() {
            let rolling = |b: BodyId| planned_k.iter().any(|&(x, c)| x == b && c == 'R');
            if !planned_k.iter().any(|&(_, c)| c == 'R') {
                continue;
            }
            ls.planned_rolling_steps += 1;
            rs.planned_rolling_steps += 1;
            let lemke_slips = self
                .lemke
                .get(k)
                .is_some_and(|s| s.iter().any(|&(b, c)| c == 'S' && rolling(b)));
            ls.slip_steps_where_plan_rolls += lemke_slips as usize;
            let mut rapier_slips = false;
            for c in self.rapier.steps.get(k + 1).map_or(&[][..], |s| &s.contacts) {
                if rolling(c.finger.zip(c.link)) {
                    rapier_slips |= c.slipping;
                    rs.max_slip_speed_where_plan_rolls_m_s = rs.max_slip_speed_where_plan_rolls_m_s.max(c.v_t.abs());
                }
            }
            rs.slip_steps_where_plan_rolls += rapier_slips as usize;
        }
    }

    /// How plan, verifier and rapier agree on body `b`'s contact over the
    /// steps (`frac`: [`ReferenceSettings::stays_closed_fraction`]); adds its
    /// lost or gained contact to the summaries `ls` (verifier) and `rs`
    /// (rapier).
    fn agreement(&self, b: BodyId, frac: f64, ls: &mut SimulatorSummary, rs: &mut SimulatorSummary) -> BodyAgreement {
        let n = self.planned.len();
        let (mut np, mut nl, mut nr, mut agree) = (0usize, 0usize, 0usize, 0usize);
        let (mut l_lost, mut l_gain, mut r_lost, mut r_gain) = (0usize, 0usize, 0usize, 0usize);
        let mut max_ratio = 0.0f64;
        for (k, planned_k) in self.planned.iter().enumerate() {
            let p = planned_k.iter().find(|(x, _)| *x == b).map(|x| x.1);
            let l = self
                .lemke
                .get(k)
                .and_then(|s| s.iter().find(|(x, _)| *x == b).map(|x| x.1));
            let r = self
                .rapier
                .steps
                .get(k + 1)
                .and_then(|s| s.contacts.iter().find(|c| c.finger.zip(c.link) == b));
            np += p.is_some() as usize;
            nl += l.is_some() as usize;
            nr += r.is_some() as usize;
            agree += (l.is_some() == r.is_some()) as usize;
            l_lost += (p.is_some() && l.is_none()) as usize;
            l_gain += (p.is_none() && l.is_some()) as usize;
            r_lost += (p.is_some() && r.is_none()) as usize;
            r_gain += (p.is_none() && r.is_some()) as usize;
            if let Some(c) = r {
                max_ratio = max_ratio.max(c.friction_ratio);
            }
        }
        let nf = n.max(1) as f64;
        let limit = (1.0 - frac) * nf;
        for (count, list) in [
            (l_lost, &mut ls.contacts_lost),
            (l_gain, &mut ls.contacts_gained),
            (r_lost, &mut rs.contacts_lost),
            (r_gain, &mut rs.contacts_gained),
        ] {
            if count as f64 > limit {
                list.push(body_name(b));
            }
        }
        BodyAgreement {
            body: body_name(b),
            planned_closed_fraction: np as f64 / nf,
            lemke_closed_fraction: nl as f64 / nf,
            rapier_closed_fraction: nr as f64 / nf,
            lemke_rapier_agreement_fraction: agree as f64 / nf,
            planned_stays_closed: np as f64 >= frac * nf,
            lemke_stays_closed: nl as f64 >= frac * nf,
            rapier_stays_closed: nr as f64 >= frac * nf,
            rapier_max_friction_ratio: max_ratio,
        }
    }
}

/// The largest object position (m) and angle (degrees) differences between
/// rapier and the verifier over the steps both reached.
fn largest_rapier_vs_lemke(lemke: &Trajectory, rapier: &ReferenceTrajectory) -> (f64, f64) {
    let steps = lemke.states.len().min(rapier.steps.len());
    let (mut max_p, mut max_a) = (0.0f64, 0.0f64);
    for k in 0..steps {
        let (a, b) = (rapier.steps[k].object, lemke.states[k].object);
        max_p = max_p.max(pos_dist(&a, &b));
        max_a = max_a.max(ang_deg(a[2], b[2]).abs());
    }
    (max_p, max_a)
}

/// Rapier, verifier and plan against each other at the plan's samples
/// (those both simulators reached).
fn deviation_series(plan: &Plan, lemke: &Trajectory, rapier: &ReferenceTrajectory) -> Vec<DeviationSample> {
    let steps = lemke.states.len().min(rapier.steps.len());
    plan.states
        .iter()
        .filter_map(|p| {
            let k = (p.t_s / plan.dt_s).round() as usize;
            if k >= steps {
                return None;
            }
            let (r, l, o) = (rapier.steps[k].object, lemke.states[k].object, p.state.object);
            Some(DeviationSample {
                t_s: p.t_s,
                rapier_vs_lemke_position_m: pos_dist(&r, &l),
                rapier_vs_lemke_angle_deg: ang_deg(r[2], l[2]),
                rapier_vs_plan_position_m: pos_dist(&r, &o),
                rapier_vs_plan_angle_deg: ang_deg(r[2], o[2]),
                lemke_vs_plan_position_m: pos_dist(&l, &o),
                lemke_vs_plan_angle_deg: ang_deg(l[2], o[2]),
            })
        })
        .collect()
}

impl fmt::Display for ExecutionComparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.tracking {
            None => writeln!(f, "open loop:")?,
            Some(g) => writeln!(f, "tracked (kp {} N·m/rad, kd {} N·m·s/rad):", g.kp, g.kd)?,
        }
        for (name, s) in [("rapier", &self.rapier), ("lemke ", &self.lemke)] {
            writeln!(
                f,
                "  {name}: final error {:.5} m, {:+.3}°; max deviation from plan {:.5} m, {:.3}°{}{}{}",
                s.final_position_error_m,
                s.final_angle_error_deg,
                s.max_position_deviation_from_plan_m,
                s.max_angle_deviation_from_plan_deg,
                if s.completed { "" } else { " (did not complete)" },
                if s.contacts_lost.is_empty() {
                    String::new()
                } else {
                    format!("; lost {}", s.contacts_lost.join(", "))
                },
                if s.contacts_gained.is_empty() {
                    String::new()
                } else {
                    format!("; gained {}", s.contacts_gained.join(", "))
                },
            )?;
        }
        writeln!(
            f,
            "  rapier vs lemke: final {:.5} m, {:+.3}°; max {:.5} m, {:.3}°",
            self.final_rapier_vs_lemke_position_m,
            self.final_rapier_vs_lemke_angle_deg,
            self.max_rapier_vs_lemke_position_m,
            self.max_rapier_vs_lemke_angle_deg
        )?;
        writeln!(
            f,
            "  slip where the plan rolls: rapier {}/{} steps (max {:.2e} m/s), lemke {}/{}",
            self.rapier.slip_steps_where_plan_rolls,
            self.rapier.planned_rolling_steps,
            self.rapier.max_slip_speed_where_plan_rolls_m_s,
            self.lemke.slip_steps_where_plan_rolls,
            self.lemke.planned_rolling_steps
        )?;
        write!(f, "  contacts, closed fraction of the steps:")?;
        for c in &self.contacts {
            write!(
                f,
                "\n    {:<16} plan {:5.1}%  lemke {:5.1}%  rapier {:5.1}%  (lemke-rapier agree {:5.1}%, max |fT|/μfN {:.2})",
                c.body,
                100.0 * c.planned_closed_fraction,
                100.0 * c.lemke_closed_fraction,
                100.0 * c.rapier_closed_fraction,
                100.0 * c.lemke_rapier_agreement_fraction,
                c.rapier_max_friction_ratio
            )?;
        }
        Ok(())
    }
}

impl fmt::Display for ComparisonReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.settings;
        writeln!(
            f,
            "rapier reference: {}-gon, {} substeps, contacts {} Hz / ζ {}; verifier {} substeps",
            s.polygon_vertices,
            s.substeps,
            s.contact_natural_frequency_hz,
            s.contact_damping_ratio,
            self.verify_substeps
        )?;
        writeln!(
            f,
            "(open loop: reported, not judged; 0.1 % more torque moves the verifier's open-loop final position by {:.2} mm)",
            1e3 * self.open_loop_sensitivity_m_per_permille
        )?;
        writeln!(f, "{}", self.open_loop)?;
        writeln!(f, "{}", self.tracked)?;
        let m = &self.verdict.modes;
        writeln!(
            f,
            "rapier (tracked) modes: agreement {:.2} %, {} unplanned and {} lost contact intervals",
            100.0 * m.mode_agreement,
            m.unplanned_contacts.len(),
            m.lost_contacts.len()
        )?;
        write!(
            f,
            "rapier verdict: {}",
            if self.verdict.passed { "PASSED" } else { "FAILED" }
        )?;
        for failure in &self.verdict.failures {
            write!(f, "\nrapier failure: {failure}")?;
        }
        Ok(())
    }
}

/// The settings a sensitivity sweep varies, one at a time from the base settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepAxes {
    /// Polygon resolutions to try (an ellipse's; a disk is an exact ball, so
    /// these points repeat the base point).
    pub polygon_vertices: Vec<usize>,
    /// Solver substeps to try.
    pub substeps: Vec<usize>,
    /// Contact softness `(natural frequency Hz, damping ratio)` pairs to try.
    pub contact_softness: Vec<(f64, f64)>,
}

impl Default for SweepAxes {
    fn default() -> Self {
        SweepAxes {
            polygon_vertices: vec![32, 64, 128, 256],
            substeps: vec![1, 2, 4, 8],
            contact_softness: vec![(15.0, 10.0), (30.0, 10.0), (60.0, 10.0), (120.0, 5.0), (240.0, 1.0)],
        }
    }
}

/// One rapier run of a sweep, against the (fixed) Lemke rollout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepPoint {
    /// Which axis was varied (`base`, `polygon`, `substeps`, `softness`).
    pub varied: String,
    /// Polygon vertices.
    pub polygon_vertices: usize,
    /// Solver substeps.
    pub substeps: usize,
    /// Contact natural frequency, Hz.
    pub contact_natural_frequency_hz: f64,
    /// Contact damping ratio.
    pub contact_damping_ratio: f64,
    /// |rapier − Lemke| final object position, m.
    pub final_position_deviation_m: f64,
    /// Largest |rapier − Lemke| object position, m.
    pub max_position_deviation_m: f64,
    /// rapier − Lemke final angle, degrees.
    pub final_angle_deviation_deg: f64,
    /// Largest |rapier − Lemke| angle, degrees.
    pub max_angle_deviation_deg: f64,
    /// rapier's final distance from the goal, m.
    pub final_position_error_m: f64,
    /// rapier's largest penetration, m.
    pub max_penetration_m: f64,
    /// rapier completed the rollout with a finite state.
    pub completed: bool,
}

/// How the rapier–Lemke deviation changes with rapier's settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepReport {
    /// PD gains of the executions, `None`: open loop.
    pub tracking: Option<Tracking>,
    /// The Lemke rollout's final distance from the goal, m.
    pub lemke_final_position_error_m: f64,
    /// One point per setting tried (the base first).
    pub points: Vec<SweepPoint>,
}

/// Run rapier at `base` and at each value of each axis (one axis varied at a
/// time), open loop or tracked, against one Lemke rollout of the same
/// execution. Cost: `1 + Σ |axis|` rapier rollouts and one Lemke rollout.
pub fn sensitivity_sweep(
    plan: &Plan,
    verify: &VerifySettings,
    base: &ReferenceSettings,
    axes: &SweepAxes,
    tracking: Option<&Tracking>,
) -> SweepReport {
    let lemke = lemke_rollout(plan, verify, tracking);
    let mut runs: Vec<(String, ReferenceSettings)> = vec![("base".into(), base.clone())];
    for &n in &axes.polygon_vertices {
        runs.push((
            "polygon".into(),
            ReferenceSettings {
                polygon_vertices: n,
                ..base.clone()
            },
        ));
    }
    for &s in &axes.substeps {
        runs.push((
            "substeps".into(),
            ReferenceSettings {
                substeps: s,
                ..base.clone()
            },
        ));
    }
    for &(hz, zeta) in &axes.contact_softness {
        runs.push((
            "softness".into(),
            ReferenceSettings {
                contact_natural_frequency_hz: hz,
                contact_damping_ratio: zeta,
                ..base.clone()
            },
        ));
    }
    let g = plan.scenario.task.goal;
    let goal = [g.x_m, g.z_m, g.angle_deg.to_radians()];
    let last_l = lemke.states.last().expect("the initial state is recorded").object;
    let points = runs
        .into_iter()
        .map(|(varied, s)| {
            let r = rapier_rollout(plan, &s, tracking);
            let steps = r.steps.len().min(lemke.states.len());
            let (mut mp, mut ma) = (0.0f64, 0.0f64);
            for k in 0..steps {
                let (a, b) = (r.steps[k].object, lemke.states[k].object);
                mp = mp.max(pos_dist(&a, &b));
                ma = ma.max(ang_deg(a[2], b[2]).abs());
            }
            let last = r.steps.last().expect("the initial state is recorded").object;
            SweepPoint {
                varied,
                polygon_vertices: s.polygon_vertices,
                substeps: s.substeps,
                contact_natural_frequency_hz: s.contact_natural_frequency_hz,
                contact_damping_ratio: s.contact_damping_ratio,
                final_position_deviation_m: pos_dist(&last, &last_l),
                max_position_deviation_m: mp,
                final_angle_deviation_deg: ang_deg(last[2], last_l[2]),
                max_angle_deviation_deg: ma,
                final_position_error_m: pos_dist(&last, &goal),
                max_penetration_m: r.max_penetration_m,
                completed: r.non_finite_at_s.is_none() && r.steps.len() == plan.tau.len() + 1,
            }
        })
        .collect();
    SweepReport {
        tracking: tracking.copied(),
        lemke_final_position_error_m: pos_dist(&last_l, &goal),
        points,
    }
}

impl fmt::Display for SweepReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.tracking {
            None => writeln!(
                f,
                "sensitivity sweep, open loop (lemke final error {:.5} m)",
                self.lemke_final_position_error_m
            )?,
            Some(g) => writeln!(
                f,
                "sensitivity sweep, tracked kp {} kd {} (lemke final error {:.5} m)",
                g.kp, g.kd, self.lemke_final_position_error_m
            )?,
        }
        write!(
            f,
            "{:<9} {:>5} {:>4} {:>6} {:>5} | {:>10} {:>10} {:>9} {:>9} | {:>10} {:>10}",
            "varied",
            "verts",
            "sub",
            "Hz",
            "ζ",
            "final Δp m",
            "max Δp m",
            "final Δφ°",
            "max Δφ°",
            "goal err m",
            "max pen m"
        )?;
        for p in &self.points {
            write!(
                f,
                "\n{:<9} {:>5} {:>4} {:>6} {:>5} | {:>10.2e} {:>10.2e} {:>9.4} {:>9.4} | {:>10.2e} {:>10.2e}{}",
                p.varied,
                p.polygon_vertices,
                p.substeps,
                p.contact_natural_frequency_hz,
                p.contact_damping_ratio,
                p.final_position_deviation_m,
                p.max_position_deviation_m,
                p.final_angle_deviation_deg,
                p.max_angle_deviation_deg,
                p.final_position_error_m,
                p.max_penetration_m,
                if p.completed { "" } else { " (incomplete)" }
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{closed_bodies, rapier_modes};
    use crate::{ReferenceContact, ReferenceStep, ReferenceTrajectory};

    fn contact(finger: Option<usize>, link: Option<usize>, slipping: bool) -> ReferenceContact {
        ReferenceContact {
            finger,
            link,
            f_n: 1.0,
            f_t: 0.0,
            friction_ratio: 0.0,
            v_t: if slipping { 0.01 } else { 0.0 },
            slipping,
            gap_m: 0.0,
            point_m: [0.0; 2],
            normal: [0.0, 1.0],
        }
    }

    fn step(k: usize, contacts: Vec<ReferenceContact>) -> ReferenceStep {
        ReferenceStep {
            t_s: k as f64 * 1e-3,
            object: [0.0; 3],
            object_velocity: [0.0; 3],
            joint_angles_rad: vec![],
            joint_velocities_rad_s: vec![],
            tau: vec![],
            contacts,
        }
    }

    #[test]
    fn rapier_steps_become_labelled_spans_in_label_order() {
        let (f1l2, f2l2) = ((Some(0), Some(1)), (Some(1), Some(1)));
        let c = |b: (Option<usize>, Option<usize>), s| contact(b.0, b.1, s);
        let traj = ReferenceTrajectory {
            dt_s: 1e-3,
            steps: vec![
                step(0, vec![]),
                step(1, vec![c(f2l2, false), c(f1l2, false)]),
                step(2, vec![c(f1l2, false), c(f2l2, false)]),
                step(
                    3,
                    vec![
                        c((None, None), false),
                        c(f1l2, true),
                        c(f2l2, false),
                        c((Some(0), Some(0)), false),
                    ],
                ),
                step(4, vec![]),
            ],
            non_finite_at_s: None,
            max_penetration_m: 0.0,
            tracked: true,
            saturation: vec![],
        };
        let spans = rapier_modes(&traj, &[2, 2]);
        let text: Vec<String> = spans
            .iter()
            .map(|s| format!("{} {:.3} {:.3}", s.mode, s.t0_s, s.t1_s))
            .collect();
        assert_eq!(text, ["R1R2 0.000 0.002", "R1.1S1R2RP 0.002 0.003", "- 0.003 0.004"]);
    }

    #[test]
    fn mode_labels_resolve_to_bodies() {
        let lpf = [2, 2];
        let bodies = |s: &str| closed_bodies(&s.parse().unwrap(), &lpf);
        assert_eq!(bodies("R1R2"), vec![(Some((0, 1)), 'R'), (Some((1, 1)), 'R')]);
        assert_eq!(
            bodies("S1.1S1R2RP"),
            vec![
                (Some((0, 0)), 'S'),
                (Some((0, 1)), 'S'),
                (Some((1, 1)), 'R'),
                (None, 'R')
            ]
        );
        assert!(bodies("-").is_empty());
    }
}
