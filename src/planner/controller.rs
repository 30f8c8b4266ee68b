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
//!    cones), the correction is halved, up to three times, then dropped;
//!    when even the plan's own acceleration is infeasible at the estimated
//!    state, or the state is singular, the plan's feed-forward row is used.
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
use crate::inverse::joint_accelerations_fast;
use crate::model::{Frames, Model};
use crate::robust::planning_friction;
use crate::trajectory::{NominalTrajectory, RestToRest, min_jerk_derivatives};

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
    mu_r: f64,
    /// The wider cone a correction may use when the planned one cannot
    /// hold it ([`correction_friction`]).
    mu_correction: f64,
    gains: ControllerGains,
    segments: Vec<ControlSegment>,
    reference: Vec<PlannedObjectStep>,
    /// Estimated object pose and velocity after the last call.
    estimate: Option<([f64; 3], [f64; 3])>,
    /// First step of the current segment and its contacts' start gaps.
    start_gaps: Option<(usize, Vec<f64>)>,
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
}

impl PlanController {
    /// The controller of `plan` (validated) with `gains`.
    pub fn new(plan: &Plan, gains: ControllerGains) -> Result<Self, ControllerError> {
        let scenario = &plan.scenario;
        let model = Model::new(scenario);
        let dt = plan.dt_s;
        let mut segments = Vec::with_capacity(plan.segments.len());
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
            segments.push(ControlSegment { k0, k1, mode, sigma });
        }
        let reference = planned_object_motion(plan);
        Ok(Self {
            mu_r: scenario.planner.rolling_friction_margin * planning_friction(scenario),
            mu_correction: correction_friction(scenario),
            settings: scenario.planner.clone(),
            model,
            gains,
            segments,
            reference,
            estimate: None,
            start_gaps: None,
            stats: ControlStats::default(),
            scratch: Scratch {
                frames: Frames::default(),
                g: GraspMatrices::empty(),
                ma: DMatrix::zeros(0, 0),
                coriolis: DMatrix::zeros(0, 0),
                ga: DVector::zeros(0),
            },
        })
    }

    /// The planned object motion, one entry per step.
    pub fn reference(&self) -> &[PlannedObjectStep] {
        &self.reference
    }

    fn segment_at(&self, k: usize) -> &ControlSegment {
        self.segments
            .iter()
            .find(|s| k >= s.k0 && k < s.k1)
            .unwrap_or_else(|| self.segments.last().expect("a plan has segments"))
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
        let mode = self.segment_at(k).mode.clone();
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

    /// Step 3: the inverse problem at `(q, q̇, θ, θ̇)` for the object
    /// acceleration `q_ddot` in the mode planned at step `k`: joint
    /// accelerations (33), contact forces (32), torques (13) into `tau`.
    /// `None` when the QP is infeasible or a stage is singular.
    pub fn inverse_torque(
        &mut self,
        k: usize,
        state: ([f64; 3], [f64; 3], &[f64], &[f64]),
        q_ddot: [f64; 3],
        tau: &mut [f64],
    ) -> Option<()> {
        let (q, q_dot, theta, theta_dot) = state;
        let seg = self.segment_at(k).clone();
        let kin = self.kinematics(&seg.mode, q, q_dot, theta, theta_dot);
        // A planned contact that is open here (a whole-arm touch that has not
        // happened yet, or a contact that came loose) is closed gently, at
        // `APPROACH_OMEGA` instead of the stabilisation's rate, and carries
        // no force until it is closed.
        // A contact that starts the segment slightly open (within the
        // activation gap) has its gap steered to zero along the segment's
        // blend, as the planner does ([`crate::inverse::run_segment`]).
        let open: Vec<bool> = kin.iter().map(|c| c.gap > OPEN_CONTACT_GAP_M).collect();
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
        let start_gaps = &self.start_gaps.as_ref().expect("set above").1;
        let (w, wc) = (self.settings.stabilisation_omega, APPROACH_OMEGA);
        let dt = self.settings.dt_s;
        let duration = (seg.k1 - seg.k0) as f64 * dt;
        let (b, b1, b2) = min_jerk_derivatives((k - seg.k0) as f64 * dt / duration);
        let (d, dd, ddd) = (1.0 - b, -b1 / duration, -b2 / (duration * duration));
        let mut reference = Vec::with_capacity(seg.mode.k());
        for (((c, kc), &is_open), &d0) in seg.mode.contacts.iter().zip(&kin).zip(&open).zip(start_gaps) {
            let r = if is_open {
                (w * w - wc * wc) * kc.gap + 2.0 * (w - wc) * kc.v_n
            } else {
                d0 * (ddd + 2.0 * w * dd + w * w * d)
            };
            reference.push(r);
            if c.kind == ContactKind::Rolling {
                reference.push(0.0);
            }
        }
        constraint_matrices_into(&mut self.scratch.g, &seg.mode, &kin);
        let theta_ddot =
            joint_accelerations_fast(&self.settings, &self.scratch.g, &reference, q_ddot, theta_dot).ok()?;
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
            dense_contact_forces(&closed, &self.scratch.g.G_Amu, &wrench, self.mu_r)
                .or_else(|| dense_contact_forces(&closed, &self.scratch.g.G_Amu, &wrench, self.mu_correction))?
        } else {
            grasp_matrices_into(&mut self.scratch.g, &seg.mode, &kin, &seg.sigma, model.mu);
            dense_contact_forces(&seg.mode, &self.scratch.g.G_Amu, &wrench, self.mu_r)
                .or_else(|| dense_contact_forces(&seg.mode, &self.scratch.g.G_Amu, &wrench, self.mu_correction))?
        };
        let s = &mut self.scratch;
        model.mass_matrix_into(&s.frames, &mut s.ma);
        model.bias_torques_into(&s.frames, theta_dot, &mut s.coriolis, &mut s.ga);
        let n = model.n_joints;
        for (i, t) in tau.iter_mut().enumerate().take(n) {
            let m_a: f64 = (0..n).map(|j| s.ma[(i, j)] * theta_ddot[j]).sum();
            let j_f: f64 = (0..f.len()).map(|r| s.g.J_Amu[(r, i)] * f[r]).sum();
            *t = m_a + j_f + s.ga[i];
        }
        tau.iter().all(|x| x.is_finite()).then_some(())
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
        for scale in [1.0, 0.5, 0.25, 0.125, 0.0] {
            let q_ddot: [f64; 3] = std::array::from_fn(|i| r.q_ddot[i] + scale * correction[i]);
            if self
                .inverse_torque(k, (q, v, joints.0, joints.1), q_ddot, tau)
                .is_some()
            {
                self.stats.scaled += usize::from(scale < 1.0);
                return;
            }
        }
        self.stats.feedforward += 1;
        tau.copy_from_slice(feedforward);
    }
}

impl Controller for PlanController {
    fn torque(&mut self, measured: &Measurement<'_>, feedforward: &[f64], tau: &mut [f64]) {
        let estimate = self.estimate(measured);
        let joints = (measured.joint_angles_rad, measured.joint_velocities_rad_s);
        self.control(measured.step, estimate, joints, feedforward, tau);
    }
}

/// The friction coefficient of the rolling cones a correction may use when
/// the planned cone (`rolling_friction_margin · μ_min`) cannot hold it: half
/// way from the planned cone to the smallest μ of the declared set,
/// `½ (1 + margin) μ_min` (0.95 μ_min by default), so that even a corrected
/// rolling force sticks in every world of the set with a margin. The
/// planner keeps the room between the two for the controller.
pub fn correction_friction(scenario: &wholearm_formats::scenario::Scenario) -> f64 {
    0.5 * (1.0 + scenario.planner.rolling_friction_margin) * planning_friction(scenario)
}

/// The contact forces of QP (32) by the dense active-set solver alone
/// ([`crate::force_qp::force_qp`]; the planner's [`crate::force_qp::contact_forces`]
/// takes the same path whenever that solver decides): `None` when it finds
/// the QP infeasible or cannot decide. A controller runs every millisecond;
/// an undecided QP is treated as infeasible (the correction is reduced)
/// rather than handed to the interior-point solver.
fn dense_contact_forces(mode: &Mode, G_Amu: &DMatrix<f64>, wrench: &Vector3<f64>, mu_r: f64) -> Option<Vec<f64>> {
    match force_qp(mode, G_Amu, wrench, mu_r)?.solve() {
        QpOutcome::Solved(f) => Some(f[..mode.k()].to_vec()),
        QpOutcome::Infeasible | QpOutcome::Undecided => None,
    }
}

/// The planned object motion of `plan`, step by step, integrated exactly as
/// the planner does ([`crate::inverse::run_segment`]): along each segment's
/// rest-to-rest blend, `q̈_k = (q̃_{k+1} − q_k)/dt² − q̇_k/dt`,
/// `q̇_{k+1} = q̇_k + dt q̈_k`, `q_{k+1} = q_k + dt q̇_{k+1}`. One entry per
/// torque row.
pub fn planned_object_motion(plan: &Plan) -> Vec<PlannedObjectStep> {
    let scenario = &plan.scenario;
    let dt = plan.dt_s;
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let (mut q, mut q_dot) = (plan.initial_state.object, plan.initial_state.object_velocity);
    let mut out = Vec::with_capacity(plan.tau.len());
    for s in &plan.segments {
        let (k0, k1) = ((s.t0_s / dt).round() as usize, (s.t1_s / dt).round() as usize);
        let (t0, t1) = (k0 as f64 * dt, k1 as f64 * dt);
        let traj = RestToRest::between_poses(&nominal, t0, t1, [t0 + s.pose_shift_s[0], t1 + s.pose_shift_s[1]]);
        for k in k0..k1 {
            let next = traj.at_step(k + 1 - k0, k1 - k0);
            let q_ddot: [f64; 3] = std::array::from_fn(|i| (next[i] - q[i]) / (dt * dt) - q_dot[i] / dt);
            out.push(PlannedObjectStep { q, q_dot, q_ddot });
            for i in 0..3 {
                q_dot[i] += dt * q_ddot[i];
                q[i] += dt * q_dot[i];
            }
        }
    }
    out
}
