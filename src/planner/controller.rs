//! A closed-loop controller built on the inverse problem (issue 13): the
//! controller a robot would run to execute a plan.
//!
//! At every step `k` (period `dt`):
//! 1. [`PlanController::estimate`]: the object's velocity from the joint
//!    velocities through the planned mode's contact constraints
//!    (`G_Aᵀ q̇ = J_A θ̇`, (18), least squares; rank `G_A` = 3 by (25)), and
//!    its pose by a complementary filter: `q̂⁻ = q̂ + dt·q̂̇`,
//!    `q̂ = q̂⁻ + α (q_meas − q̂⁻)` with `α = estimator_gain · dt`;
//! 2. the desired object acceleration: the plan's `q̈_k` corrected by the
//!    tracking error, `q̈_des = q̈_k + kp (q_k − q̂) + kd (q̇_k − q̂̇)`
//!    (`q_k, q̇_k, q̈_k` the planned object motion, rebuilt exactly as the
//!    planner integrated it);
//! 3. [`PlanController::inverse_torque`]: the inverse problem at the
//!    estimated state in the planned mode — joint accelerations (33),
//!    contact forces (32) against the planner's friction cone, torques (13).
//!    When the QP is infeasible (the correction asks for a force outside the
//!    cones), the largest fraction of it that is feasible is found by
//!    bisection (to 1/64), else it is dropped;
//!    when even the plan's own acceleration is infeasible at the estimated
//!    state, or the state is singular, the plan's feed-forward row is used.
//!
//! Contacts and posture:
//! - a contact the mode carries over from the previous segment (or the
//!   initial grasp) is held closed whatever gap the estimated pose shows
//!   (the estimate's noise is of the size of the activation gap); only a
//!   planned touch (a contact new in its segment) is open until it is seen
//!   within the activation gap, and an open one is brought to the object
//!   without overshoot and carries no force;
//! - a touch of the next segment that comes early (imminent at the
//!   estimated state while not at the planned one) switches to the next
//!   segment's mode at once, so that the link lands on the object in the
//!   mode that has the contact instead of hitting it in one that ignores it;
//! - in redundant modes the null-space term of (33) also pulls the joints
//!   to the planned posture ([`planned_joint_motion`]), critically damped
//!   at `nullspace_damping / 2`.
//!
//! The controller knows only the plan's (nominal) model; the true world it
//! runs in may differ within the declared uncertainty. It implements
//! [`wholearm_formats::control::Controller`], the contract through which the
//! verifier runs it without depending on the planner.

use nalgebra::{DMatrix, DVector, Vector3};
use wholearm_formats::control::{Controller, Measurement};
use wholearm_formats::plan::Plan;

use crate::contact_mode::{ContactKind, Mode};
use crate::dense_qp::QpOutcome;
use crate::force_qp::force_qp;
use crate::geometry::{ContactKinematics, contact_kinematics_at, contact_side};
use crate::grasp::{GraspMatrices, constraint_matrices_into, grasp_matrices_into};
use crate::inverse::{HandObjectState, advance_held, integrate, joint_accelerations_fast};
use crate::model::{Frames, Model};
use crate::robust::{correction_rolling_cone, planned_rolling_cones};
use crate::trajectory::{NominalTrajectory, RestToRest, TimingLaw, min_jerk_derivatives};

/// A planned contact whose gap exceeds this at the estimated state is open:
/// it carries no force until it closes, m (the verifier's contact
/// activation gap).
const OPEN_CONTACT_GAP_M: f64 = wholearm_formats::scenario::CONTACT_ACTIVATION_GAP_M;
/// A contact open by more than this at a segment's start has its gap
/// steered to zero along the blend (the planner's threshold), m.
const STEER_GAP_M: f64 = 1e-9;
/// Natural frequency at which an open planned contact is closed, rad/s.
const APPROACH_OMEGA: f64 = 30.0;

/// Gains of the closed-loop controller. Every field has a default (in brackets).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerGains {
    /// Stiffness of the object pose error, 1/s² [900] (30 rad/s).
    pub kp: f64,
    /// Damping of the object velocity error, 1/s [60] (critical with `kp`).
    pub kd: f64,
    /// Bandwidth of the pose filter, 1/s [400]: `α = estimator_gain · dt`.
    /// Low values trust the contact kinematics' velocity more, which is
    /// wrong while a contact slips that the plan has rolling; measured on
    /// the data/ scenarios (N = 40 each), 400 beat 50, 100, 200 and 1000.
    pub estimator_gain: f64,
}

impl Default for ControllerGains {
    fn default() -> Self {
        Self {
            kp: 900.0,
            kd: 60.0,
            estimator_gain: 400.0,
        }
    }
}

/// One planned segment as the controller uses it.
#[derive(Debug, Clone)]
struct ControlSegment {
    /// First step.
    k0: usize,
    /// One past the last step.
    k1: usize,
    /// The planned mode.
    mode: Mode,
    /// Sliding signs `σ` per mode contact (0 for rolling ones), from the
    /// plan's sampled sliding forces (`f_T = −μ σ f_N`).
    sigma: Vec<f64>,
    /// Per mode contact: the plan makes it at this segment's start (its link
    /// is not in the previous segment's mode: a whole-arm touch).
    touches: Vec<bool>,
    /// The touches of the next segment (its contacts whose links this
    /// segment does not have) as a mode; `None` when it has none.
    next_touches: Option<Mode>,
}

/// The planned object motion at a step: pose, velocity, acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedObjectStep {
    /// `q_k`.
    pub q: [f64; 3],
    /// `q̇_k`.
    pub q_dot: [f64; 3],
    /// `q̈_k`, held over the step.
    pub q_ddot: [f64; 3],
}

/// Why a plan cannot be executed by the controller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    /// A segment's mode label does not parse for the plan's hand.
    #[error("segments[{segment}].mode: {reason}")]
    Mode {
        /// Segment index.
        segment: usize,
        /// Why.
        reason: String,
    },
}

/// Scratch of the inverse problem (sizes fixed by the mode).
#[derive(Clone)]
struct Scratch {
    frames: Frames,
    g: GraspMatrices,
    ma: DMatrix<f64>,
    coriolis: DMatrix<f64>,
    ga: DVector<f64>,
}

/// The closed-loop controller of one plan (module docs). Create one per
/// execution (or clone a fresh one): it carries the estimator's state.
#[derive(Clone)]
pub struct PlanController {
    model: Model,
    settings: wholearm_formats::scenario::PlannerSettings,
    gains: ControllerGains,
    /// The plan's segments (shared by the clones: one per execution).
    segments: std::sync::Arc<[ControlSegment]>,
    reference: Vec<PlannedObjectStep>,
    /// The planned joint angles and velocities per step ([`planned_joint_motion`]).
    joint_reference: std::sync::Arc<Vec<(Vec<f64>, Vec<f64>)>>,
    /// Estimated object pose and velocity after the last call.
    estimate: Option<([f64; 3], [f64; 3])>,
    /// First step of the current segment and its contacts' start gaps.
    start_gaps: Option<(usize, Vec<f64>)>,
    /// A segment entered before its planned start, because one of its
    /// touches came early ([`PlanController::active_segment`]).
    early: Option<usize>,
    /// Per step: bit `j` set when the `j`-th touch of the next segment is
    /// imminent at the planned state ([`touch_imminent`]).
    planned_touches: std::sync::Arc<Vec<u64>>,
    /// The segment whose touches were seen closed, and which were.
    touched: (usize, Vec<bool>),
    scratch: Scratch,
    /// What the control law did so far.
    pub stats: ControlStats,
}

/// Counts of what the control law did, step by step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControlStats {
    /// Steps controlled.
    pub steps: usize,
    /// Steps whose correction had to be scaled down (QP infeasible at full correction).
    pub scaled: usize,
    /// Steps that fell back to the plan's feed-forward row.
    pub feedforward: usize,
    /// Segments entered before their planned start because a touch came
    /// early ([`PlanController::control`]).
    pub early_touches: usize,
}

impl PlanController {
    /// The controller of `plan` (validated) with `gains`.
    pub fn new(plan: &Plan, gains: ControllerGains) -> Result<Self, ControllerError> {
        let scenario = &plan.scenario;
        let model = Model::new(scenario);
        let dt = plan.dt_s;
        let mut segments: Vec<ControlSegment> = Vec::with_capacity(plan.segments.len());
        for (i, s) in plan.segments.iter().enumerate() {
            let mode =
                Mode::from_label(&s.mode, &model).map_err(|reason| ControllerError::Mode { segment: i, reason })?;
            let (k0, k1) = ((s.t0_s / dt).round() as usize, (s.t1_s / dt).round() as usize);
            let sigma = mode
                .contacts
                .iter()
                .map(|c| {
                    if c.kind == ContactKind::Rolling {
                        return 0.0;
                    }
                    plan.states
                        .iter()
                        .filter(|p| p.t_s >= s.t0_s - 0.5 * dt && p.t_s < s.t1_s - 0.5 * dt)
                        .flat_map(|p| &p.contacts)
                        .find(|pc| {
                            pc.finger == c.link.finger
                                && pc.link == c.link.link
                                && pc.mode == ContactKind::Sliding
                                && pc.f_t != 0.0
                        })
                        .map_or(1.0, |pc| -pc.f_t.signum())
                })
                .collect();
            let touches = match segments.last() {
                None => vec![false; mode.contacts.len()],
                Some(prev) => mode
                    .contacts
                    .iter()
                    .map(|c| prev.mode.contacts.iter().all(|p| p.link != c.link))
                    .collect(),
            };
            segments.push(ControlSegment {
                k0,
                k1,
                mode,
                sigma,
                touches,
                next_touches: None,
            });
        }
        for i in 1..segments.len() {
            let next = &segments[i];
            let contacts: Vec<_> = next
                .mode
                .contacts
                .iter()
                .zip(&next.touches)
                .filter(|(_, t)| **t)
                .map(|(c, _)| *c)
                .collect();
            segments[i - 1].next_touches = (!contacts.is_empty()).then_some(Mode { contacts });
        }
        let reference = planned_object_motion(plan);
        let joint_reference = std::sync::Arc::new(planned_joint_motion(plan));
        let mut controller = Self {
            settings: scenario.planner.clone(),
            model,
            gains,
            segments: segments.into(),
            reference,
            joint_reference,
            estimate: None,
            start_gaps: None,
            early: None,
            planned_touches: std::sync::Arc::new(Vec::new()),
            touched: (usize::MAX, Vec::new()),
            stats: ControlStats::default(),
            scratch: Scratch {
                frames: Frames::default(),
                g: GraspMatrices::empty(),
                ma: DMatrix::zeros(0, 0),
                coriolis: DMatrix::zeros(0, 0),
                ga: DVector::zeros(0),
            },
        };
        controller.planned_touches = std::sync::Arc::new(controller.planned_touches());
        Ok(controller)
    }

    /// Which touches of the next segment are imminent at `state`, a bit
    /// per touch ([`touch_imminent`]); 0 when the segment `i` after has none.
    fn imminent_touches(&mut self, i: usize, state: ([f64; 3], [f64; 3], &[f64], &[f64])) -> u64 {
        let segments = std::sync::Arc::clone(&self.segments);
        let Some(touching) = &segments[i].next_touches else {
            return 0;
        };
        let (q, q_dot, theta, theta_dot) = state;
        let w = self.settings.stabilisation_omega;
        self.kinematics(touching, q, q_dot, theta, theta_dot)
            .iter()
            .enumerate()
            .filter(|(_, c)| touch_imminent(c, w))
            .fold(0u64, |m, (j, _)| m | (1 << j.min(63)))
    }

    /// Which touches of the next segment are imminent at each planned state
    /// ([`touch_imminent`]): a bit mask per step.
    fn planned_touches(&mut self) -> Vec<u64> {
        let joints = std::sync::Arc::clone(&self.joint_reference);
        (0..self.reference.len())
            .map(|k| {
                let i = self.planned_segment(k);
                let Some((theta, theta_dot)) = joints.get(k) else {
                    return 0;
                };
                let r = self.reference[k];
                self.imminent_touches(i, (r.q, r.q_dot, theta, theta_dot))
            })
            .collect()
    }

    /// The planned object motion, one entry per step.
    pub fn reference(&self) -> &[PlannedObjectStep] {
        &self.reference
    }

    /// The index of the segment planned at step `k`.
    fn planned_segment(&self, k: usize) -> usize {
        self.segments
            .iter()
            .position(|s| k >= s.k0 && k < s.k1)
            .unwrap_or(self.segments.len() - 1)
    }

    /// The segment run at step `k`: the planned one, or the next one entered early.
    fn current_segment(&self, k: usize) -> usize {
        let i = self.planned_segment(k);
        self.early.filter(|&e| e == i + 1).unwrap_or(i)
    }

    /// The segment the controller runs at step `k`, at the estimated state:
    /// the planned one, or the next one when a touch the next one plans
    /// comes early — it is imminent at the estimated state
    /// ([`touch_imminent`]) and not at the planned state of this step. The
    /// physics makes that contact whatever the plan says; the next segment's
    /// mode is the one with it, and in it the approaching contact is brought
    /// to rest on the object ([`PlanController::inverse_torque`]). Once
    /// entered, the next segment stays until its planned end.
    fn active_segment(&mut self, k: usize, state: ([f64; 3], [f64; 3], &[f64], &[f64])) -> usize {
        let i = self.planned_segment(k);
        if self.early.is_some_and(|e| e <= i) {
            self.early = None;
        }
        if let Some(e) = self.early {
            return e;
        }
        let planned = self.planned_touches.get(k).copied().unwrap_or(0);
        if self.imminent_touches(i, state) & !planned != 0 {
            self.stats.early_touches += 1;
            self.early = Some(i + 1);
            return i + 1;
        }
        i
    }

    /// The contacts' kinematics of `mode` at `(q, q̇, θ, θ̇)` (frames into the scratch).
    fn kinematics(
        &mut self,
        mode: &Mode,
        q: [f64; 3],
        q_dot: [f64; 3],
        theta: &[f64],
        theta_dot: &[f64],
    ) -> Vec<ContactKinematics> {
        let model = &self.model;
        model.update_frames(&mut self.scratch.frames, q, q_dot, theta, theta_dot);
        mode.contacts
            .iter()
            .map(|c| {
                let side = contact_side(model, c.link, q, theta);
                contact_kinematics_at(model, &self.scratch.frames, c.link, side, q_dot, theta_dot)
            })
            .collect()
    }

    /// The object velocity that satisfies the constrained directions of
    /// `mode` at the pose `q` best: `q̇ = (G_A G_Aᵀ)⁻¹ G_A J_A θ̇` (18).
    fn kinematic_velocity(&mut self, mode: &Mode, q: [f64; 3], theta: &[f64], theta_dot: &[f64]) -> Option<[f64; 3]> {
        let kin = self.kinematics(mode, q, [0.0; 3], theta, theta_dot);
        constraint_matrices_into(&mut self.scratch.g, mode, &kin);
        let g = &self.scratch.g;
        let rhs = &g.J_A * DVector::from_column_slice(theta_dot);
        let normal = &g.G_A * g.G_A.transpose();
        let v = normal.lu().solve(&(&g.G_A * rhs))?;
        let v = [v[0], v[1], v[2]];
        v.iter().all(|x| x.is_finite()).then_some(v)
    }

    /// Step 1: the estimated object pose and velocity at step `k` from the
    /// measured pose and joint state.
    pub fn estimate(&mut self, measured: &Measurement<'_>) -> ([f64; 3], [f64; 3]) {
        let k = measured.step;
        let index = self.current_segment(k);
        let seg = &self.segments[index];
        // The contacts known closed: a touch not yet seen closed constrains nothing.
        let mode = Mode {
            contacts: seg
                .mode
                .contacts
                .iter()
                .enumerate()
                .filter(|&(i, _)| !seg.touches[i] || (self.touched.0 == index && self.touched.1[i]))
                .map(|(_, c)| *c)
                .collect(),
        };
        let (th, thd) = (measured.joint_angles_rad, measured.joint_velocities_rad_s);
        let Some((q_prev, v_prev)) = self.estimate else {
            // First call: the pose as measured, the velocity from the joints.
            let q = measured.object_pose;
            let v = self.kinematic_velocity(&mode, q, th, thd).unwrap_or([0.0; 3]);
            self.estimate = Some((q, v));
            return (q, v);
        };
        let dt = self.settings.dt_s;
        let provisional: [f64; 3] = std::array::from_fn(|i| q_prev[i] + dt * v_prev[i]);
        let v = self.kinematic_velocity(&mode, provisional, th, thd).unwrap_or(v_prev);
        let alpha = (self.gains.estimator_gain * dt).clamp(0.0, 1.0);
        let q: [f64; 3] = std::array::from_fn(|i| {
            let predicted = q_prev[i] + dt * v[i];
            predicted + alpha * (measured.object_pose[i] - predicted)
        });
        self.estimate = Some((q, v));
        (q, v)
    }

    /// Step 3: the inverse problem over step `k` from `(q, q̇, θ, θ̇)` for
    /// the object acceleration `q_ddot` in the mode planned at step `k`,
    /// solved at mid-step as the planner does
    /// ([`crate::inverse::InverseInstant::mid_step`]): joint accelerations
    /// (33) at the state predict the mid-step state; there the joint
    /// accelerations again, the contact forces (32) and the torques (13)
    /// into `tau`. `None` when the QP is infeasible or a stage is singular.
    pub fn inverse_torque(
        &mut self,
        k: usize,
        state: ([f64; 3], [f64; 3], &[f64], &[f64]),
        q_ddot: [f64; 3],
        tau: &mut [f64],
    ) -> Option<()> {
        let (q, q_dot, theta, theta_dot) = state;
        let index = self.current_segment(k);
        let segments = std::sync::Arc::clone(&self.segments);
        let seg = &segments[index];
        let kin = self.kinematics(&seg.mode, q, q_dot, theta, theta_dot);
        if self.touched.0 != index {
            self.touched = (index, vec![false; kin.len()]);
        }
        // A planned contact that is open here (a whole-arm touch that has not
        // happened yet, or a contact that came loose) is closed gently, at
        // `APPROACH_OMEGA` instead of the stabilisation's rate, and carries
        // no force until it is closed.
        // A contact that starts the segment slightly open (within the
        // activation gap) has its gap steered to zero along the segment's
        // blend, as the planner does ([`crate::inverse::run_segment`]).
        // Only a touch can be open: a contact the mode carries over from the
        // previous segment (or the initial grasp) is closed in the world; a
        // gap at the estimated state is the estimate's error (its noise is
        // of the size of the activation gap), so it keeps its force. A touch
        // counts as closed from the first step its gap is within the
        // activation gap.
        for ((seen, c), &t) in self.touched.1.iter_mut().zip(&kin).zip(&seg.touches) {
            *seen |= !t || c.gap <= OPEN_CONTACT_GAP_M;
        }
        let open: Vec<bool> = self.touched.1.iter().map(|&seen| !seen).collect();
        if self.start_gaps.as_ref().is_none_or(|(s0, _)| *s0 != seg.k0) {
            let gaps = kin
                .iter()
                .map(|c| {
                    if c.gap > STEER_GAP_M && c.gap <= OPEN_CONTACT_GAP_M {
                        c.gap
                    } else {
                        0.0
                    }
                })
                .collect();
            self.start_gaps = Some((seg.k0, gaps));
        }
        // Null-space tracking of the planned joint motion: (33)'s null-space
        // term `−c θ̇` becomes `−c θ̇ + kθ (θ_k − θ)` with `kθ = c²/4`
        // (critically damped at `c/2`, c = `nullspace_damping`), passed to
        // (33) as the velocity it damps, `θ̇ − kθ (θ_k − θ)/c`. A redundant
        // finger then returns to its planned posture instead of keeping
        // whatever posture the world's start and the corrections gave it; at
        // the planned state the term is (33)'s own. The pull is the step's
        // (from the state at `k`), at both the state and mid-step.
        let c = self.settings.nullspace_damping;
        let pull: Vec<f64> = match self.joint_reference.get(k) {
            Some((theta_k, _)) if c > 0.0 => {
                let k_theta = 0.25 * c * c;
                (0..theta.len())
                    .map(|j| k_theta * (theta_k[j] - theta[j]) / c)
                    .collect()
            }
            _ => vec![0.0; theta.len()],
        };
        let dt = self.settings.dt_s;
        let predicted = self.joint_accelerations(seg, (k, 0.0), &kin, &open, q_ddot, theta_dot, &pull)?;
        let start = HandObjectState {
            q,
            q_dot,
            theta: theta.to_vec(),
            theta_dot: theta_dot.to_vec(),
        };
        let mid = integrate(&start, q_ddot, &predicted, 0.5 * dt);
        let kin = self.kinematics(&seg.mode, mid.q, mid.q_dot, &mid.theta, &mid.theta_dot);
        let theta_ddot = self.joint_accelerations(seg, (k, 0.5 * dt), &kin, &open, q_ddot, &mid.theta_dot, &pull)?;
        let model = &self.model;
        let wrench = model.object_mass_matrix() * Vector3::from(q_ddot) - model.object_gravity();
        let f = if open.iter().any(|&o| o) {
            // Forces in the mode of the closed contacts only.
            let keep = |i: usize| !open[i];
            let closed = Mode {
                contacts: (0..kin.len())
                    .filter(|&i| keep(i))
                    .map(|i| seg.mode.contacts[i])
                    .collect(),
            };
            let kin_closed: Vec<ContactKinematics> =
                (0..kin.len()).filter(|&i| keep(i)).map(|i| kin[i].clone()).collect();
            let sigma: Vec<f64> = (0..kin.len()).filter(|&i| keep(i)).map(|i| seg.sigma[i]).collect();
            if closed.contacts.is_empty() {
                return None;
            }
            grasp_matrices_into(&mut self.scratch.g, &closed, &kin_closed, &sigma, model.mu);
            controller_forces(model, &self.settings, &closed, &self.scratch.g.G_Amu, &wrench)?
        } else {
            grasp_matrices_into(&mut self.scratch.g, &seg.mode, &kin, &seg.sigma, model.mu);
            controller_forces(model, &self.settings, &seg.mode, &self.scratch.g.G_Amu, &wrench)?
        };
        let s = &mut self.scratch;
        model.mass_matrix_into(&s.frames, &mut s.ma);
        model.bias_torques_into(&s.frames, &mid.theta_dot, &mut s.coriolis, &mut s.ga);
        let n = model.n_joints;
        for (i, t) in tau.iter_mut().enumerate().take(n) {
            let m_a: f64 = (0..n).map(|j| s.ma[(i, j)] * theta_ddot[j]).sum();
            let j_f: f64 = (0..f.len()).map(|r| s.g.J_Amu[(r, i)] * f[r]).sum();
            *t = m_a + j_f + s.ga[i];
        }
        tau.iter().all(|x| x.is_finite()).then_some(())
    }

    /// The joint accelerations (33) of segment `seg` at `at.1` seconds into
    /// step `at.0`, for contacts `kin` (the `open` ones approached, the
    /// others held closed with the segment's gap steering), the object
    /// acceleration `q_ddot`, the joint velocities `theta_dot` and the
    /// posture pull `pull` (see [`PlanController::inverse_torque`]).
    #[allow(clippy::too_many_arguments)]
    fn joint_accelerations(
        &mut self,
        seg: &ControlSegment,
        at: (usize, f64),
        kin: &[ContactKinematics],
        open: &[bool],
        q_ddot: [f64; 3],
        theta_dot: &[f64],
        pull: &[f64],
    ) -> Option<Vec<f64>> {
        let start_gaps = &self.start_gaps.as_ref().expect("set by inverse_torque").1;
        let w = self.settings.stabilisation_omega;
        let dt = self.settings.dt_s;
        let duration = (seg.k1 - seg.k0) as f64 * dt;
        let elapsed = at.0.saturating_sub(seg.k0) as f64 * dt + at.1;
        let (b, b1, b2) = min_jerk_derivatives(elapsed / duration);
        let (d, dd, ddd) = (1.0 - b, -b1 / duration, -b2 / (duration * duration));
        let mut reference = Vec::with_capacity(seg.mode.k());
        for (((c, kc), &is_open), &d0) in seg.mode.contacts.iter().zip(kin).zip(open).zip(start_gaps) {
            let r = if is_open {
                // Critically damped at `ωc`, fast enough not to overshoot:
                // `ġ + ωc g ≥ 0` at the start keeps `g > 0` until it closes.
                let wc = if kc.v_n < 0.0 {
                    APPROACH_OMEGA.max(-kc.v_n / kc.gap.max(OPEN_CONTACT_GAP_M)).min(w)
                } else {
                    APPROACH_OMEGA
                };
                (w * w - wc * wc) * kc.gap + 2.0 * (w - wc) * kc.v_n
            } else {
                d0 * (ddd + 2.0 * w * dd + w * w * d)
            };
            reference.push(r);
            if c.kind == ContactKind::Rolling {
                reference.push(0.0);
            }
        }
        constraint_matrices_into(&mut self.scratch.g, &seg.mode, kin);
        let damped: Vec<f64> = theta_dot.iter().zip(pull).map(|(v, p)| v - p).collect();
        joint_accelerations_fast(&self.settings, &self.scratch.g, &reference, q_ddot, &damped).ok()
    }

    /// The full control law at step `k` for an estimated object state
    /// (steps 2 and 3 of the module docs); `feedforward` is the plan's row.
    pub fn control(
        &mut self,
        k: usize,
        estimate: ([f64; 3], [f64; 3]),
        joints: (&[f64], &[f64]),
        feedforward: &[f64],
        tau: &mut [f64],
    ) {
        let Some(r) = self.reference.get(k).copied() else {
            tau.copy_from_slice(feedforward);
            return;
        };
        let (q, v) = estimate;
        let correction: [f64; 3] = std::array::from_fn(|i| {
            let mut e = r.q[i] - q[i];
            if i == 2 {
                e = (e + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            }
            self.gains.kp * e + self.gains.kd * (r.q_dot[i] - v[i])
        });
        self.stats.steps += 1;
        self.active_segment(k, (q, v, joints.0, joints.1));
        let state = (q, v, joints.0, joints.1);
        let solve = |c: &mut Self, scale: f64, tau: &mut [f64]| {
            let q_ddot: [f64; 3] = std::array::from_fn(|i| r.q_ddot[i] + scale * correction[i]);
            c.inverse_torque(k, state, q_ddot, tau).is_some()
        };
        if solve(self, 1.0, tau) {
            return;
        }
        // The largest fraction of the correction the cones hold, to
        // 1/2^CORRECTION_BISECTIONS, by bisection on [0, 1].
        let (mut held, mut refused) = (None, 1.0);
        let mut last_held = false;
        for _ in 0..CORRECTION_BISECTIONS {
            let scale = 0.5 * (held.unwrap_or(0.0) + refused);
            last_held = solve(self, scale, tau);
            if last_held {
                held = Some(scale);
            } else {
                refused = scale;
            }
        }
        let scale = match held {
            Some(scale) => scale,
            None if solve(self, 0.0, tau) => {
                last_held = true;
                0.0
            }
            None => {
                self.stats.feedforward += 1;
                tau.copy_from_slice(feedforward);
                return;
            }
        };
        if !last_held {
            // `tau` holds a refused try: solve the held fraction again.
            let again = solve(self, scale, tau);
            debug_assert!(again, "a held correction holds again");
        }
        self.stats.scaled += 1;
    }
}

impl Controller for PlanController {
    fn torque(&mut self, measured: &Measurement<'_>, feedforward: &[f64], tau: &mut [f64]) {
        let estimate = self.estimate(measured);
        let joints = (measured.joint_angles_rad, measured.joint_velocities_rad_s);
        self.control(measured.step, estimate, joints, feedforward, tau);
    }
}

/// Bisections of [`PlanController::control`] for the largest fraction of
/// a correction the friction cones hold (to 1/64 of it).
const CORRECTION_BISECTIONS: usize = 6;

/// A contact that is not yet in the mode is touching or about to: within the
/// activation gap, or closing so fast that it would close within `1/ω` (the
/// gap stabilisation's time constant, `planner.stabilisation_omega`):
/// `g + v_N/ω ≤ 0`.
fn touch_imminent(c: &ContactKinematics, w: f64) -> bool {
    c.gap <= OPEN_CONTACT_GAP_M || c.gap + c.v_n / w <= 0.0
}

/// The contact forces the controller applies in `mode` for `wrench` (12):
/// QP (32) in the planned rolling cones, in the planner's order (so that at
/// the planned states they are the planned forces), then in the wider cone
/// a correction may use ([`crate::robust::correction_rolling_cone`]: the
/// planner keeps the room between them for the controller). `None` when
/// none holds.
fn controller_forces(
    model: &Model,
    settings: &wholearm_formats::scenario::PlannerSettings,
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
) -> Option<Vec<f64>> {
    let margin = settings.rolling_friction_margin;
    let (cones, n) = planned_rolling_cones(model, mode, margin);
    cones[..n]
        .iter()
        .chain(std::iter::once(&correction_rolling_cone(model, mode, margin)))
        .find_map(|&mu_r| dense_contact_forces(mode, G_Amu, wrench, mu_r, settings.min_normal_force_n))
}

/// The contact forces of QP (32) by the dense active-set solver alone
/// ([`crate::force_qp::force_qp`]; the planner's [`crate::force_qp::contact_forces`]
/// takes the same path whenever that solver decides): `None` when it finds
/// the QP infeasible or cannot decide. A controller runs every millisecond;
/// an undecided QP is treated as infeasible (the correction is reduced)
/// rather than handed to the interior-point solver.
fn dense_contact_forces(
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
    f_min: f64,
) -> Option<Vec<f64>> {
    match force_qp(mode, G_Amu, wrench, mu_r, f_min)?.solve() {
        QpOutcome::Solved(f) => Some(f[..mode.k()].to_vec()),
        QpOutcome::Infeasible | QpOutcome::Undecided => None,
    }
}

/// The planned joint angles and velocities of `plan` at every step: the
/// plan's samples (every `planner.sample_every` steps) joined by cubic
/// Hermite pieces through their angles and velocities. One entry per torque
/// row; empty when the plan has fewer than two samples.
pub fn planned_joint_motion(plan: &Plan) -> Vec<(Vec<f64>, Vec<f64>)> {
    let dt = plan.dt_s;
    let samples = &plan.states;
    if samples.len() < 2 {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(plan.tau.len());
    let mut i = 0;
    for k in 0..plan.tau.len() {
        let t = k as f64 * dt;
        while i + 2 < samples.len() && samples[i + 1].t_s <= t {
            i += 1;
        }
        let (a, b) = (&samples[i], &samples[i + 1]);
        let h = b.t_s - a.t_s;
        let s = ((t - a.t_s) / h).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        let (d00, d10, d01, d11) = (
            6.0 * s2 - 6.0 * s,
            3.0 * s2 - 4.0 * s + 1.0,
            -6.0 * s2 + 6.0 * s,
            3.0 * s2 - 2.0 * s,
        );
        let (pa, pb) = (&a.state.joint_angles_rad, &b.state.joint_angles_rad);
        let (va, vb) = (&a.state.joint_velocities_rad_s, &b.state.joint_velocities_rad_s);
        let theta = (0..pa.len())
            .map(|j| h00 * pa[j] + h10 * h * va[j] + h01 * pb[j] + h11 * h * vb[j])
            .collect();
        let theta_dot = (0..pa.len())
            .map(|j| (d00 * pa[j] + d01 * pb[j]) / h + d10 * va[j] + d11 * vb[j])
            .collect();
        out.push((theta, theta_dot));
    }
    out
}

/// The planned object motion of `plan`, step by step, integrated exactly as
/// the planner does ([`crate::inverse::run_segment`]): along each segment's
/// rest-to-rest blend, `q̈_k` lands the velocity on the blend's
/// ([`RestToRest::acceleration_at_step`]) and
/// [`crate::inverse::advance_held`] advances the pose. One entry per torque row.
pub fn planned_object_motion(plan: &Plan) -> Vec<PlannedObjectStep> {
    let scenario = &plan.scenario;
    let dt = plan.dt_s;
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let (mut q, mut q_dot) = (plan.initial_state.object, plan.initial_state.object_velocity);
    let mut out = Vec::with_capacity(plan.tau.len());
    for s in &plan.segments {
        let (k0, k1) = ((s.t0_s / dt).round() as usize, (s.t1_s / dt).round() as usize);
        let (t0, t1) = (k0 as f64 * dt, k1 as f64 * dt);
        let traj = RestToRest::between_poses(&nominal, t0, t1, [t0 + s.pose_shift_s[0], t1 + s.pose_shift_s[1]])
            .with_law(TimingLaw::from_pair(s.timing_law));
        for k in k0..k1 {
            let q_ddot = traj.acceleration_at_step(k - k0, k1 - k0, dt, q_dot);
            out.push(PlannedObjectStep { q, q_dot, q_ddot });
            advance_held(&mut q, &mut q_dot, &q_ddot, dt);
        }
    }
    out
}
