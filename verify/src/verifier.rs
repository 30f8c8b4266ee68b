//! The verdict on a plan: roll the plan's torques out through the forward
//! hybrid dynamics ([`crate::forward`]), check every step, compare with the
//! goal and with the planner's expectations.
//!
//! [`rollout`] integrates with semi-implicit Euler (`v += a h; x += v h`),
//! `h = dt / substeps`; torque row `tau[k]` is held over `[k·dt, (k+1)·dt)`.
//! At each substep: the LCP with stabilisation (gap Baumgarte `ω`, slip
//! velocity gain `1/h`; an open body, not carrying force, is not pulled
//! across its gap: [`ForwardOptions::open_gap_step_s`]) and predictive
//! activation (a body whose gap closes within `h` joins); a sliding contact whose slip velocity would reverse
//! within the step is re-solved as a stick candidate (so it may stick or slide
//! back, as the LCP says). The paper's `A` (21) of the realised mode is tested
//! at every substep. Each LCP is first tried on the complementary basis of
//! the previous substep's solution ([`Forward::set_warm_start`]; accepted
//! only if it passes the full solution check, else Lemke runs as usual):
//! where the LCP has several solutions, the previous contact mode persists
//! while it remains one of them.
//!
//! The applied torque of every limited joint saturates at its
//! `max_torque_n_m` ([`crate::saturation`]), after any feedback.
//!
//! The verifier reads only the scenario, `dt_s`, the initial state and the
//! torques of a plan; the planned states and segments are used only to
//! compare afterwards (the goal, the trajectory, and the mode verdict of
//! [`crate::mode_verdict`]).

use serde::Serialize;

use crate::contact::ContactBody;
use crate::forward::{
    ContactMode, Forward, ForwardOptions, InstantResult, MODE_TOLERANCE, STICK_VELOCITY_M_S, StateRef, TangentialHint,
};
use crate::lemke::LcpStatus;
use crate::mode_verdict::{ContactInterval, ModeVerdict, ModeVerdictSettings, mode_failures, mode_verdict};
use crate::saturation::{JointSaturation, TorqueLimits};
use crate::world::Model;
use wholearm_formats::mode::ModeLabel;
use wholearm_formats::plan::{Plan, State};
use wholearm_formats::scenario::Scenario;

/// Integration substeps per plan step of the verdict, 32 (`h` = 31.25 µs at
/// the paper's 1 ms step).
///
/// The plan holds each torque over its step and its instants are solved at
/// mid-step, so that the plan is consistent with the continuous-time
/// dynamics to second order in `dt` (the planner's `inverse` module). The
/// verifier's semi-implicit Euler is first order in `h`: its own error
/// halves with every doubling of the substeps (measured on the paper plan:
/// the object's largest deviation from the plan is 103 / 55 / 29 / 13 / 6.3 /
/// 3.1 µm at 1 / 2 / 4 / 8 / 16 / 32 substeps). That error must stay small
/// against what the mode verdict resolves: an object or link arriving at
/// rest closes its gap as `τ³`, so tens of µm move a touch by more than the
/// 10 ms window. At one substep the paper plan's links touch 50 ms early;
/// at 16 `three_links` (43 µm) still touched the palm 10.9 ms early, at 32
/// (22 µm) and 64 (9.7 µm) it passes, as every data/ plan does. A verify
/// then takes about 32 × 5 ms.
pub const DEFAULT_SUBSTEPS: usize = 32;

/// Settings of the verifier. Every field has a default (in brackets).
#[derive(Debug, Clone, PartialEq)]
pub struct VerifySettings {
    /// The object's final position must be within this of the goal, m [0.002].
    pub position_tolerance_m: f64,
    /// The object's final angle must be within this of the goal, degrees [0.5].
    pub angle_tolerance_deg: f64,
    /// Integration substeps per plan step (`h = dt / substeps`)
    /// [[`DEFAULT_SUBSTEPS`]].
    pub substeps: usize,
    /// Natural frequency of the critically damped gap stabilisation, rad/s
    /// [50]. Must satisfy `ω·h ≪ 1`.
    pub gap_omega_rad_s: f64,
    /// A body with gap at most this is a contact, m [1e-4].
    pub activation_gap_m: f64,
    /// Contacts with `|v_T|` at most this are stick candidates, m/s [1e-5].
    pub stick_velocity_m_s: f64,
    /// Relative tolerance of the mode decision (see [`ForwardOptions`]) [1e-9].
    pub mode_tolerance: f64,
    /// Penetration beyond this fails the plan, m [0.001].
    pub max_penetration_m: f64,
    /// The object must follow the planned trajectory: a deviation from the
    /// planned samples beyond this fails the plan, m [0.005]. (A plan that
    /// reaches the goal along another path — torques shifted in time, say —
    /// is not the plan that was verified.)
    pub trajectory_tolerance_m: f64,
    /// The same for the object's angle, degrees [2].
    pub trajectory_tolerance_deg: f64,
    /// Realised mode spans shorter than this many plan steps are merged into
    /// the span before them (chatter at a switching time) [3].
    pub min_span_steps: usize,
    /// Test `A` (21) for the P-matrix property at every substep [true].
    pub check_pmatrix: bool,
    /// The verdict on the modes ([`ModeVerdictSettings::default`]).
    pub modes: ModeVerdictSettings,
}

impl Default for VerifySettings {
    fn default() -> Self {
        VerifySettings {
            position_tolerance_m: 0.002,
            angle_tolerance_deg: 0.5,
            substeps: DEFAULT_SUBSTEPS,
            gap_omega_rad_s: 50.0,
            activation_gap_m: wholearm_formats::scenario::CONTACT_ACTIVATION_GAP_M,
            stick_velocity_m_s: STICK_VELOCITY_M_S,
            mode_tolerance: MODE_TOLERANCE,
            max_penetration_m: 1e-3,
            trajectory_tolerance_m: 0.005,
            trajectory_tolerance_deg: 2.0,
            min_span_steps: 3,
            check_pmatrix: true,
            modes: ModeVerdictSettings::default(),
        }
    }
}

/// A time span in one contact mode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeSpan {
    /// Start, s.
    pub t0_s: f64,
    /// End, s.
    pub t1_s: f64,
    /// Mode label (see [`crate::forward::mode_label`]).
    pub mode: ModeLabel,
}

impl ModeSpan {
    /// The plan's mode sequence: one span per segment.
    pub fn planned(plan: &Plan) -> Vec<ModeSpan> {
        plan.segments
            .iter()
            .map(|s| ModeSpan {
                t0_s: s.t0_s,
                t1_s: s.t1_s,
                mode: s.mode.clone(),
            })
            .collect()
    }
}

/// The per-step states of a rollout and what was seen along it.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Plan step, s.
    pub dt_s: f64,
    /// States at `t = k·dt`, `k = 0 …` (one more than the torque rows, unless
    /// the rollout stopped on a non-finite state).
    pub states: Vec<State>,
    /// Realised mode spans, merged as [`VerifySettings::min_span_steps`] says.
    pub modes: Vec<ModeSpan>,
    /// Realised mode spans as they happened (one per change of label, at
    /// substep resolution, not merged): what the mode verdict judges. Empty
    /// when the rollout did not record modes (then there is no mode verdict).
    pub raw_modes: Vec<ModeSpan>,
    /// Per torque-limited joint, what the saturation did (empty without limits).
    pub saturation: Vec<JointSaturation>,
    /// Substeps whose LCP was not solved.
    pub lcp_failures: usize,
    /// First LCP failure: time and status.
    pub first_lcp_failure: Option<(f64, LcpStatus)>,
    /// Substeps at which `A` (21) of the realised mode was not a P-matrix.
    pub pmatrix_failures: usize,
    /// First such substep: time and mode label.
    pub first_pmatrix_failure: Option<(f64, ModeLabel)>,
    /// Smallest principal minor of `A` over the rollout (`+∞` if never formed).
    pub min_principal_minor: f64,
    /// Smallest principal minor of `A / max|aᵢⱼ|` (scale-free margin).
    pub min_scaled_principal_minor: f64,
    /// Largest penetration seen, m (≥ 0).
    pub max_penetration_m: f64,
    /// Largest positive gap of a closed (force-carrying) contact, m.
    pub max_closed_gap_m: f64,
    /// Time at which the state became non-finite, if it did.
    pub non_finite_at_s: Option<f64>,
    /// Substeps integrated.
    pub substeps: usize,
}

/// The verifier's report (serialised by the CLI with `--json`).
#[derive(Debug, Clone, Serialize)]
pub struct VerifyReport {
    /// Object pose at `t_goal` within tolerance of the goal.
    pub reached: bool,
    /// Distance of the final object position from the goal, m.
    pub final_position_error_m: f64,
    /// Final angle error, degrees (wrapped to ±180).
    pub final_angle_error_deg: f64,
    /// Final object speed `|(ẋ, ż)|`, m/s (informative; the task ends at rest).
    pub final_object_speed_m_s: f64,
    /// `A` (21) of the realised mode was a P-matrix at every substep.
    pub pmatrix_held: bool,
    /// Substeps at which it was not.
    pub pmatrix_failures: usize,
    /// Smallest principal minor of `A` seen (`null`/∞ if `A` was never formed).
    pub min_principal_minor: f64,
    /// Smallest principal minor of the normalised `A / max|aᵢⱼ|`.
    pub min_scaled_principal_minor: f64,
    /// Substeps whose LCP was not solved.
    pub lcp_failures: usize,
    /// Largest penetration between the object and a link or the palm, m.
    pub max_penetration_m: f64,
    /// Largest gap of a force-carrying contact, m.
    pub max_closed_gap_m: f64,
    /// The realised mode sequence.
    pub realised_modes: Vec<ModeSpan>,
    /// The plan's mode sequence (its segments).
    pub planned_modes: Vec<ModeSpan>,
    /// The verdict on the modes: `mode_agreement`, `unplanned_contacts`,
    /// `lost_contacts` ([`crate::mode_verdict`]); absent when the rollout
    /// recorded no modes.
    #[serde(flatten)]
    pub modes: Option<ModeVerdict>,
    /// Per torque-limited joint: the limit, the peak `|τ_commanded|/max` and
    /// the fraction of substeps saturated. Absent (in JSON) without limits.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub saturation: Vec<JointSaturation>,
    /// Largest distance between realised and planned object positions over
    /// the planned samples, m.
    pub max_object_deviation_m: f64,
    /// Largest difference of realised and planned object angles, degrees.
    pub max_object_angle_deviation_deg: f64,
    /// Largest difference of realised and planned joint angles, rad.
    pub max_joint_deviation_rad: f64,
    /// Plan steps integrated.
    pub steps: usize,
    /// Substeps per plan step.
    pub substeps: usize,
    /// Every check passed.
    pub passed: bool,
    /// Why it failed, one entry per failed check (in JSON: objects with
    /// `kind`, the variant's fields and a human-readable `message`).
    #[serde(serialize_with = "failures_with_messages")]
    pub failures: Vec<VerifyFailure>,
}

/// Roll out the torques `tau` (one row of `nθ` per step of `dt_s`) from
/// `initial`, with the forward hybrid dynamics. Preconditions: `scenario`
/// validated, `initial` and every row sized for its `nθ`, `dt_s > 0`,
/// `settings.substeps ≥ 1` (0 is treated as 1).
pub fn rollout(
    scenario: &Scenario,
    initial: &State,
    tau: &[Vec<f64>],
    dt_s: f64,
    settings: &VerifySettings,
) -> Trajectory {
    rollout_with_feedback(scenario, initial, tau, dt_s, settings, &mut |_, _, _, _| {})
}

/// A torque feedback for [`rollout_with_feedback`]: `(t, θ, θ̇, τ)`, adding
/// to `τ` in place.
pub type TorqueFeedback<'a> = dyn FnMut(f64, &[f64], &[f64], &mut [f64]) + 'a;

/// [`rollout`] with a torque feedback: at the start of every substep
/// `feedback(t, θ, θ̇, τ)` may add to `τ`, which holds the plan's row for the
/// step (joint PD tracking uses this). With a feedback that changes nothing
/// it is [`rollout`].
pub fn rollout_with_feedback(
    scenario: &Scenario,
    initial: &State,
    tau: &[Vec<f64>],
    dt_s: f64,
    settings: &VerifySettings,
    feedback: &mut TorqueFeedback<'_>,
) -> Trajectory {
    let mut joint_feedback = |t: f64, s: &StateRef<'_>, torque: &mut [f64]| feedback(t, s.theta, s.theta_dot, torque);
    rollout_with_state_feedback(scenario, initial, tau, dt_s, settings, &mut joint_feedback)
}

/// A torque feedback for [`rollout_with_state_feedback`]: `(t, state, τ)`,
/// rewriting `τ` in place from the full (true) state.
pub type StateFeedback<'a> = dyn FnMut(f64, &StateRef<'_>, &mut [f64]) + 'a;

/// [`rollout`] with a feedback that sees the whole state: at the start of
/// every substep `feedback(t, state, τ)` may rewrite `τ`, which holds the
/// plan's row for the step (a closed-loop controller, an actuator's delay
/// and noise use this). With a feedback that changes nothing it is
/// [`rollout`].
pub fn rollout_with_state_feedback(
    scenario: &Scenario,
    initial: &State,
    tau: &[Vec<f64>],
    dt_s: f64,
    settings: &VerifySettings,
    feedback: &mut StateFeedback<'_>,
) -> Trajectory {
    let mut fw = Forward::new(Model::new(scenario));
    fw.set_warm_start(true);
    let substeps = settings.substeps.max(1);
    let h = dt_s / substeps as f64;
    let opts = rollout_options(settings, h);
    let mut traj = Trajectory::start(dt_s, initial, tau.len());
    let mut x = initial.clone();
    let mut hints = vec![TangentialHint::Auto; fw.bodies().len()];
    let mut raw_modes: Vec<(usize, ModeLabel)> = Vec::new(); // (substep index of start, label)
    let mut torque = vec![0.0; fw.model.n_joints];
    let mut res = InstantResult::empty();
    let mut limits = TorqueLimits::new(scenario);
    'steps: for (k, row) in tau.iter().enumerate() {
        for sub in 0..substeps {
            let t = (k * substeps + sub) as f64 * h;
            torque.copy_from_slice(row);
            feedback(t, &StateRef::of(&x), &mut torque);
            limits.apply(&mut torque);
            solve_substep(&mut fw, &x, &torque, &opts, h, &mut hints, &mut res);
            traj.observe(t, &res);
            if raw_modes.last().is_none_or(|(_, m)| *m != res.mode) {
                raw_modes.push((k * substeps + sub, res.mode.clone()));
            }
            let finite = integrate(&mut x, &res, h);
            traj.substeps += 1;
            if !finite {
                traj.non_finite_at_s = Some(t);
                break 'steps;
            }
        }
        traj.states.push(x.clone());
    }
    traj.modes = merge_spans(&raw_modes, traj.substeps, h, settings.min_span_steps * substeps);
    traj.raw_modes = merge_spans(&raw_modes, traj.substeps, h, 0);
    traj.saturation = limits.report();
    traj
}

/// The forward options of a rollout with substep `h`: the settings'
/// stabilisation and tolerances, slip-velocity gain `1/h`, the open-gap
/// rule over `h`.
pub fn rollout_options(settings: &VerifySettings, h: f64) -> ForwardOptions {
    ForwardOptions {
        gap_omega_rad_s: settings.gap_omega_rad_s,
        slip_gain_per_s: 1.0 / h,
        activation_gap_m: settings.activation_gap_m,
        stick_velocity_m_s: settings.stick_velocity_m_s,
        mode_tolerance: settings.mode_tolerance,
        check_pmatrix: settings.check_pmatrix,
        open_gap_step_s: h,
    }
}

/// One substep's contact LCP at state `x` under `torque` into `res`, with
/// predictive activation over `h`; a sliding contact whose slip would
/// reverse within `h` is re-solved as a stick candidate (`hints`, one per
/// body of [`Forward::bodies`], is scratch).
fn solve_substep(
    fw: &mut Forward,
    x: &State,
    torque: &[f64],
    opts: &ForwardOptions,
    h: f64,
    hints: &mut [TangentialHint],
    res: &mut InstantResult,
) {
    hints.fill(TangentialHint::Auto);
    let state = StateRef::of(x);
    fw.instant_into(state, torque, opts, hints, Some(h), res);
    let mut resolve = false;
    for c in &res.contacts {
        let sg = c.mode.sign();
        if sg != 0.0 && c.v_t.abs() > opts.stick_velocity_m_s && sg * (c.v_t + h * c.a_t) < 0.0 {
            let body = fw.bodies().iter().position(|b| match *b {
                ContactBody::Link { finger, link } => c.finger == Some(finger) && c.link == Some(link),
                ContactBody::Palm => c.finger.is_none(),
            });
            if let Some(i) = body {
                hints[i] = TangentialHint::Stick;
                resolve = true;
            }
        }
    }
    if resolve {
        fw.instant_into(state, torque, opts, hints, Some(h), res);
    }
}

/// Semi-implicit Euler over `h` with the accelerations of `res`:
/// `v += a h; x += v h`. False if an acceleration was not finite.
fn integrate(x: &mut State, res: &InstantResult, h: f64) -> bool {
    let a = res.object_acceleration;
    let mut finite = a.iter().all(|v| v.is_finite());
    for (i, ai) in a.iter().enumerate() {
        x.object_velocity[i] += h * ai;
        x.object[i] += h * x.object_velocity[i];
    }
    let (th, thd) = (&mut x.joint_angles_rad, &mut x.joint_velocities_rad_s);
    for (j, &aj) in res.joint_accelerations.iter().enumerate().take(th.len()) {
        finite &= aj.is_finite();
        thd[j] += h * aj;
        th[j] += h * thd[j];
    }
    finite
}

impl Trajectory {
    /// A trajectory holding only `initial`, room for `steps` more states
    /// (the start of every rollout, the verifier's and the reference's).
    pub fn start(dt_s: f64, initial: &State, steps: usize) -> Self {
        let mut states = Vec::with_capacity(steps + 1);
        states.push(initial.clone());
        Trajectory {
            dt_s,
            states,
            modes: Vec::new(),
            raw_modes: Vec::new(),
            saturation: Vec::new(),
            lcp_failures: 0,
            first_lcp_failure: None,
            pmatrix_failures: 0,
            first_pmatrix_failure: None,
            min_principal_minor: f64::INFINITY,
            min_scaled_principal_minor: f64::INFINITY,
            max_penetration_m: 0.0,
            max_closed_gap_m: 0.0,
            non_finite_at_s: None,
            substeps: 0,
        }
    }

    /// Record the checks of the substep at `t` (LCP status, the P-matrix
    /// test of `A` (21), penetration and closed gaps).
    fn observe(&mut self, t: f64, res: &InstantResult) {
        if res.status != LcpStatus::Solved {
            self.lcp_failures += 1;
            self.first_lcp_failure.get_or_insert((t, res.status));
        }
        if let Some(p) = &res.pmatrix {
            self.min_principal_minor = self.min_principal_minor.min(p.min_minor);
            self.min_scaled_principal_minor = self.min_scaled_principal_minor.min(p.min_scaled_minor);
            if !p.is_p {
                self.pmatrix_failures += 1;
                self.first_pmatrix_failure.get_or_insert_with(|| (t, res.mode.clone()));
            }
        }
        for c in &res.contacts {
            self.max_penetration_m = self.max_penetration_m.max(-c.gap_m);
            if c.mode != ContactMode::Separated {
                self.max_closed_gap_m = self.max_closed_gap_m.max(c.gap_m);
            }
        }
    }
}

/// Raw mode changes `(substep, label)` to spans; spans shorter than
/// `min_len` substeps are absorbed by the span before them (the first by the
/// one after), then equal neighbours are joined.
fn merge_spans(raw: &[(usize, ModeLabel)], total: usize, h: f64, min_len: usize) -> Vec<ModeSpan> {
    let mut spans: Vec<(usize, usize, ModeLabel)> = Vec::new();
    for (i, (s0, m)) in raw.iter().enumerate() {
        let s1 = raw.get(i + 1).map_or(total, |r| r.0);
        spans.push((*s0, s1, m.clone()));
    }
    let mut out: Vec<(usize, usize, ModeLabel)> = Vec::new();
    for (s0, s1, m) in spans {
        let short = s1 - s0 < min_len;
        match out.last_mut() {
            Some(last) if short || last.2 == m => last.1 = s1,
            _ => out.push((s0, s1, m)),
        }
    }
    // A short first span joins the next one.
    if out.len() > 1 && out[0].1 - out[0].0 < min_len {
        let first = out.remove(0);
        out[0].0 = first.0;
    }
    out.into_iter()
        .map(|(s0, s1, mode)| ModeSpan {
            t0_s: s0 as f64 * h,
            t1_s: s1 as f64 * h,
            mode,
        })
        .collect()
}

/// Why a plan failed verification: one variant per check of
/// [`verify_plan`], with the measured values and the limits. `Display`
/// gives one human-readable line; in the JSON report each failure is an
/// object with its `kind` (the variant in snake case), its fields and that
/// line as `message`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum VerifyFailure {
    /// The state became non-finite at `t_s` (s); the rollout stopped there.
    NonFinite {
        /// Time of the substep, s.
        t_s: f64,
    },
    /// The object's final pose is not within tolerance of the goal (or the
    /// rollout did not complete).
    GoalNotReached {
        /// Distance of the final position from the goal, m.
        position_error_m: f64,
        /// [`VerifySettings::position_tolerance_m`], m.
        position_tolerance_m: f64,
        /// Final angle error (wrapped to ±180), degrees.
        angle_error_deg: f64,
        /// [`VerifySettings::angle_tolerance_deg`], degrees.
        angle_tolerance_deg: f64,
    },
    /// The object left the planned trajectory.
    LeftPlannedTrajectory {
        /// Largest position deviation from the planned samples, m.
        deviation_m: f64,
        /// Largest angle deviation, degrees.
        deviation_deg: f64,
        /// [`VerifySettings::trajectory_tolerance_m`], m.
        tolerance_m: f64,
        /// [`VerifySettings::trajectory_tolerance_deg`], degrees.
        tolerance_deg: f64,
    },
    /// `A` (21) of the realised mode was not a P-matrix (28) at some substeps.
    NotPMatrix {
        /// Number of such substeps.
        substeps: usize,
        /// Time of the first, s.
        first_t_s: f64,
        /// Mode label at the first.
        first_mode: ModeLabel,
    },
    /// Some contact LCPs were not solved.
    LcpNotSolved {
        /// Number of such substeps.
        substeps: usize,
        /// Time of the first, s.
        first_t_s: f64,
        /// Status of the first.
        first_status: LcpStatus,
    },
    /// The largest penetration exceeds [`VerifySettings::max_penetration_m`].
    Penetration {
        /// Largest penetration seen, m.
        penetration_m: f64,
        /// The limit, m.
        tolerance_m: f64,
    },
    /// A body was in contact in the rollout, where the plan has it open, for
    /// longer than the window outside the grace periods ([`crate::mode_verdict`]).
    UnplannedContact {
        /// The body and the interval.
        #[serde(flatten)]
        interval: ContactInterval,
        /// [`ModeVerdictSettings::window_s`], s.
        window_s: f64,
        /// [`ModeVerdictSettings::grace_s`], s.
        grace_s: f64,
    },
    /// A contact of the plan opened in the rollout for longer than the window
    /// outside the grace periods.
    LostContact {
        /// The body and the interval.
        #[serde(flatten)]
        interval: ContactInterval,
        /// [`ModeVerdictSettings::window_s`], s.
        window_s: f64,
        /// [`ModeVerdictSettings::grace_s`], s.
        grace_s: f64,
    },
    /// The realised mode equals the planned one for too little of the time.
    ModeDisagreement {
        /// The measured fraction.
        mode_agreement: f64,
        /// [`ModeVerdictSettings::min_agreement`].
        min_agreement: f64,
    },
}

impl VerifyFailure {
    /// A failure of the mode verdict (unplanned or lost contact, agreement).
    pub fn is_mode(&self) -> bool {
        matches!(
            self,
            VerifyFailure::UnplannedContact { .. }
                | VerifyFailure::LostContact { .. }
                | VerifyFailure::ModeDisagreement { .. }
        )
    }
}

impl std::fmt::Display for VerifyFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VerifyFailure::NonFinite { t_s } => write!(f, "the state became non-finite at t = {t_s:.4} s"),
            VerifyFailure::GoalNotReached {
                position_error_m,
                position_tolerance_m,
                angle_error_deg,
                angle_tolerance_deg,
            } => write!(
                f,
                "goal not reached: final position error {position_error_m:.5} m (tolerance {position_tolerance_m} m), \
                 angle error {angle_error_deg:.3}° (tolerance {angle_tolerance_deg}°)"
            ),
            VerifyFailure::LeftPlannedTrajectory {
                deviation_m,
                deviation_deg,
                tolerance_m,
                tolerance_deg,
            } => write!(
                f,
                "the object leaves the planned trajectory: largest deviation {deviation_m:.5} m, {deviation_deg:.3}° \
                 (tolerance {tolerance_m} m, {tolerance_deg}°)"
            ),
            VerifyFailure::NotPMatrix {
                substeps,
                first_t_s,
                first_mode,
            } => write!(
                f,
                "A (21) was not a P-matrix at {substeps} substeps, first at t = {first_t_s:.4} s in mode {first_mode}"
            ),
            VerifyFailure::LcpNotSolved {
                substeps,
                first_t_s,
                first_status,
            } => write!(
                f,
                "{substeps} contact LCPs were not solved, first at t = {first_t_s:.4} s ({first_status:?})"
            ),
            VerifyFailure::Penetration {
                penetration_m,
                tolerance_m,
            } => write!(f, "penetration {penetration_m:.5} m exceeds {tolerance_m} m"),
            VerifyFailure::UnplannedContact {
                interval: i,
                window_s,
                grace_s,
            } => {
                write!(f, "unplanned contact of {} at ", i.body)?;
                write_interval(f, i, *grace_s, *window_s)
            }
            VerifyFailure::LostContact {
                interval: i,
                window_s,
                grace_s,
            } => {
                write!(f, "planned contact of {} lost at ", i.body)?;
                write_interval(f, i, *grace_s, *window_s)
            }
            VerifyFailure::ModeDisagreement {
                mode_agreement,
                min_agreement,
            } => write!(
                f,
                "the realised mode equals the planned one for {:.2} % of the time (at least {:.2} % needed)",
                100.0 * mode_agreement,
                100.0 * min_agreement
            ),
        }
    }
}

/// `t0–t1 s (duration, time outside the grace; window)` of a contact interval.
fn write_interval(
    f: &mut std::fmt::Formatter<'_>,
    i: &ContactInterval,
    grace_s: f64,
    window_s: f64,
) -> std::fmt::Result {
    write!(
        f,
        "{:.3}–{:.3} s ({:.1} ms, {:.1} ms outside the ±{:.0} ms grace at planned switches; window {:.0} ms)",
        i.t0_s,
        i.t1_s,
        1e3 * i.duration_s,
        1e3 * i.outside_grace_s,
        1e3 * grace_s,
        1e3 * window_s
    )
}

/// Serialise the failures as objects with their `message` (the `Display`
/// line) beside the variant's fields.
fn failures_with_messages<S: serde::Serializer>(failures: &[VerifyFailure], s: S) -> Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct Described<'a> {
        #[serde(flatten)]
        failure: &'a VerifyFailure,
        message: String,
    }
    s.collect_seq(failures.iter().map(|failure| Described {
        failure,
        message: failure.to_string(),
    }))
}

/// How far a rollout strayed from the planned samples.
#[derive(Debug, Clone, Copy, Default)]
struct Deviation {
    /// Largest object position distance, m.
    position_m: f64,
    /// Largest object angle difference, degrees.
    angle_deg: f64,
    /// Largest joint angle difference, rad.
    joint_rad: f64,
}

/// The largest differences between the rollout's states `traj.states` (one
/// per plan step `dt_s`) and the planned samples `(t_s, state)`.
fn deviation_from_plan<'a>(
    samples: impl IntoIterator<Item = (f64, &'a State)>,
    dt_s: f64,
    traj: &Trajectory,
) -> Deviation {
    let mut dev = Deviation::default();
    for (t_s, planned) in samples {
        let k = (t_s / dt_s).round() as usize;
        let Some(r) = traj.states.get(k) else {
            continue;
        };
        let (p, o) = (&planned.object, &r.object);
        dev.position_m = dev
            .position_m
            .max(((o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2)).sqrt());
        dev.angle_deg = dev.angle_deg.max(wrap_deg((o[2] - p[2]).to_degrees()).abs());
        for (a, b) in r.joint_angles_rad.iter().zip(&planned.joint_angles_rad) {
            dev.joint_rad = dev.joint_rad.max((a - b).abs());
        }
    }
    dev
}

/// The final pose's errors from the goal: position (m) and angle (degrees,
/// wrapped to ±180).
fn goal_errors(scenario: &Scenario, last: &State) -> (f64, f64) {
    let goal = scenario.task.goal;
    let pos_err = ((last.object[0] - goal.x_m).powi(2) + (last.object[1] - goal.z_m).powi(2)).sqrt();
    let ang_err = wrap_deg((last.object[2] - goal.angle_deg.to_radians()).to_degrees());
    (pos_err, ang_err)
}

/// Every failed check, in the order of [`verify_plan`]'s doc.
fn failed_checks(
    traj: &Trajectory,
    reached: bool,
    goal_errors: (f64, f64),
    dev: &Deviation,
    settings: &VerifySettings,
) -> Vec<VerifyFailure> {
    let mut failures = Vec::new();
    if let Some(t_s) = traj.non_finite_at_s {
        failures.push(VerifyFailure::NonFinite { t_s });
    }
    if !reached {
        failures.push(VerifyFailure::GoalNotReached {
            position_error_m: goal_errors.0,
            position_tolerance_m: settings.position_tolerance_m,
            angle_error_deg: goal_errors.1,
            angle_tolerance_deg: settings.angle_tolerance_deg,
        });
    }
    if dev.position_m > settings.trajectory_tolerance_m || dev.angle_deg > settings.trajectory_tolerance_deg {
        failures.push(VerifyFailure::LeftPlannedTrajectory {
            deviation_m: dev.position_m,
            deviation_deg: dev.angle_deg,
            tolerance_m: settings.trajectory_tolerance_m,
            tolerance_deg: settings.trajectory_tolerance_deg,
        });
    }
    if traj.pmatrix_failures > 0 {
        let (first_t_s, first_mode) = traj.first_pmatrix_failure.clone().unwrap_or_default();
        failures.push(VerifyFailure::NotPMatrix {
            substeps: traj.pmatrix_failures,
            first_t_s,
            first_mode,
        });
    }
    if traj.lcp_failures > 0 {
        let (first_t_s, first_status) = traj.first_lcp_failure.unwrap_or((0.0, LcpStatus::Solved));
        failures.push(VerifyFailure::LcpNotSolved {
            substeps: traj.lcp_failures,
            first_t_s,
            first_status,
        });
    }
    if traj.max_penetration_m > settings.max_penetration_m {
        failures.push(VerifyFailure::Penetration {
            penetration_m: traj.max_penetration_m,
            tolerance_m: settings.max_penetration_m,
        });
    }
    failures
}

/// Verify a plan: roll out its torques from its initial state and judge.
/// Precondition: `plan` validated ([`Plan::validate`]).
///
/// Checks (each failing one adds a [`VerifyFailure`] to
/// [`VerifyReport::failures`]): a finite state throughout, the final pose
/// within tolerance of the goal, the object on the planned trajectory, `A`
/// (21) a P-matrix at every substep, no LCP failure, penetration within
/// [`VerifySettings::max_penetration_m`], and the mode verdict
/// ([`crate::mode_verdict`]: no unplanned or lost contact beyond the window,
/// `mode_agreement` at least its threshold).
pub fn verify_plan(plan: &Plan, settings: &VerifySettings) -> VerifyReport {
    let traj = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, settings);
    judge(plan, &traj, settings)
}

/// The verdict of [`verify_plan`] on a rollout `traj` of `plan` (its own, or
/// one in another world or under feedback): the same checks against the
/// plan's goal and planned samples.
pub fn judge(plan: &Plan, traj: &Trajectory, settings: &VerifySettings) -> VerifyReport {
    let scenario = &plan.scenario;
    let last = traj.states.last().expect("the initial state is always recorded");
    let (pos_err, ang_err) = goal_errors(scenario, last);
    let complete = traj.non_finite_at_s.is_none() && traj.states.len() == plan.tau.len() + 1;
    let reached = complete && pos_err <= settings.position_tolerance_m && ang_err.abs() <= settings.angle_tolerance_deg;
    let samples = plan.states.iter().map(|s| (s.t_s, &s.state));
    let dev = deviation_from_plan(samples, plan.dt_s, traj);
    let mut failures = failed_checks(traj, reached, (pos_err, ang_err), &dev, settings);
    let modes = (!traj.raw_modes.is_empty()).then(|| {
        let unit_s = plan.dt_s / settings.substeps.max(1) as f64;
        mode_verdict(plan, &traj.raw_modes, unit_s, &settings.modes)
    });
    if let Some(m) = &modes {
        failures.extend(mode_failures(m, &settings.modes));
    }
    let final_speed = (last.object_velocity[0].powi(2) + last.object_velocity[1].powi(2)).sqrt();
    VerifyReport {
        reached,
        final_position_error_m: pos_err,
        final_angle_error_deg: ang_err,
        final_object_speed_m_s: final_speed,
        pmatrix_held: traj.pmatrix_failures == 0,
        pmatrix_failures: traj.pmatrix_failures,
        min_principal_minor: traj.min_principal_minor,
        min_scaled_principal_minor: traj.min_scaled_principal_minor,
        lcp_failures: traj.lcp_failures,
        max_penetration_m: traj.max_penetration_m,
        max_closed_gap_m: traj.max_closed_gap_m,
        realised_modes: traj.modes.clone(),
        planned_modes: ModeSpan::planned(plan),
        modes,
        saturation: traj.saturation.clone(),
        max_object_deviation_m: dev.position_m,
        max_object_angle_deviation_deg: dev.angle_deg,
        max_joint_deviation_rad: dev.joint_rad,
        steps: traj.states.len() - 1,
        substeps: settings.substeps.max(1),
        passed: failures.is_empty(),
        failures,
    }
}

/// An angle difference in degrees wrapped to `(−180, 180]`.
fn wrap_deg(d: f64) -> f64 {
    let w = d.rem_euclid(360.0);
    if w > 180.0 { w - 360.0 } else { w }
}
