//! The inverse problem (section 4.3): given the object's motion and a contact
//! mode, the joint accelerations (33), the contact forces (32) and the joint
//! torques (13), instant by instant over a rest-to-rest segment.
//!
//! Two levels:
//! - [`InverseInstant`] solves one instant: given the state, the desired
//!   object acceleration `q̈`, the mode (with each contact's side of its link)
//!   and the sliding directions, it returns `θ̈` (33), `f_A` (32) and `τ` (13)
//!   with the margins of (22)–(28). It keeps its scratch between calls, so a
//!   caller stepping along a trajectory (the segment runner here, or a
//!   closed-loop controller) allocates little per instant.
//! - [`run_segment`] runs a [`SegmentProblem`] — one mode over one segment —
//!   in the stages `kinematic_pass`, `sliding_directions` and
//!   `dynamic_pass`.
//!
//! Discretisation: the plan holds each step's accelerations and torque over
//! the step, and is meant to be consistent with the continuous-time
//! dynamics under those held torques, to second order in `dt`. At step `k`
//! the state is `(q_k, q̇_k, θ_k, θ̇_k)`; the object's acceleration `q̈_k`
//! lands its velocity on the segment's blend at `t_{k+1}`
//! ([`SegmentProblem::object_acceleration`]); the instant is solved at
//! mid-step (the midpoint rule): `θ̈` (33) at the state predicts the
//! mid-step state, and the kinematics, `θ̈`, forces and torque there are the
//! step's ([`InverseInstant::mid_step`]); positions and velocities advance
//! exactly for the held accelerations ([`integrate`]). The verifier's
//! semi-implicit Euler is first order in its substep: its rollout of the
//! plan converges to the plan as its substeps grow (measured on the paper
//! plan: 103 / 55 / 29 / 13 / 6.3 µm at 1 / 2 / 4 / 8 / 16 substeps).

use std::fmt;
use std::marker::PhantomData;

use nalgebra::{DMatrix, DVector, DVectorView, SMatrix, SVector, Vector3};
use wholearm_formats::scenario::{CostKind, LinkRef, PlannerSettings};

use crate::actuator::{limited_contact_forces, torque_limits, worst_excess};
use crate::contact_mode::{ContactKind, Mode};
use crate::force_qp::contact_forces_fast;
use crate::geometry::{ContactKinematics, JacobianRow, StackRow, contact_kinematics_at};
use crate::geometry_check::check_geometry_at;
use crate::grasp::{
    ConditionFailure, ConditionMargins, GraspMatrices, check_conditions, constraint_matrices_into, grasp_matrices_into,
};
use crate::model::{Frames, Model, joint_torques_fast};
use crate::robust::{checks_friction_worlds, correction_rolling_cone, planned_rolling_cones};
use crate::trajectory::{RestToRest, min_jerk_derivatives};

/// Object and hand state.
#[derive(Debug, Clone, PartialEq)]
pub struct HandObjectState {
    /// Object pose `(x, z, φ)`.
    pub q: [f64; 3],
    /// Object velocity.
    pub q_dot: [f64; 3],
    /// Joint angles, rad.
    pub theta: Vec<f64>,
    /// Joint velocities, rad/s.
    pub theta_dot: Vec<f64>,
}

/// A body of the scene, for naming penetrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Body {
    /// The object.
    Object,
    /// The palm.
    Palm,
    /// A link.
    Link(LinkRef),
}

impl fmt::Display for Body {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Body::Object => f.write_str("object"),
            Body::Palm => f.write_str("palm"),
            Body::Link(l) => write!(f, "link {}.{}", l.finger + 1, l.link + 1),
        }
    }
}

/// Why a segment failed.
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    /// No force inside the friction cones balances the object (QP (32)
    /// infeasible); the contact whose cone the least-norm force violates most.
    FrictionCone {
        /// The contact's link.
        link: LinkRef,
    },
    /// The contact point left its link (or came within the end margin).
    ContactOffLink {
        /// The link.
        link: LinkRef,
        /// Position along the link, m.
        s: f64,
    },
    /// Two bodies overlap.
    Penetration {
        /// One body.
        a: Body,
        /// The other.
        b: Body,
        /// Overlap depth, m.
        depth: f64,
    },
    /// A link that is not in contact touches the object (a whole-arm contact).
    NewContact {
        /// The link.
        link: LinkRef,
    },
    /// A rank condition (24)–(27) fails.
    Rank {
        /// Which matrix.
        matrix: &'static str,
        /// Its relative smallest singular value.
        sigma: f64,
    },
    /// (28): `A` is not a P-matrix.
    NotPMatrix {
        /// Smallest principal minor.
        min_minor: f64,
    },
    /// (22)/(23) rule the mode out.
    Counts,
    /// The QP solver did not converge.
    QpFailed {
        /// clarabel's status.
        status: String,
    },
    /// A sliding contact's direction reverses inside the segment.
    SlidingReversal {
        /// The link.
        link: LinkRef,
    },
    /// A contact declared sliding does not slide.
    NoSlip {
        /// The link.
        link: LinkRef,
    },
    /// No contact force within the friction cones keeps every joint torque
    /// (13) within its actuator limit (`max_torque_n_m`); the joint whose
    /// limit the unlimited optimum of (32) exceeds most.
    TorqueLimit {
        /// Joint index in θ.
        joint: usize,
    },
    /// A joint leaves its limits.
    JointLimit {
        /// Joint index in θ.
        joint: usize,
    },
    /// A whole-arm touch of `link` comes so soon after the segment's start,
    /// or so shortly before the goal, that the segment ending at it or the
    /// one after it would be shorter than `segment_min_s`.
    ShortSegment {
        /// The link that touches.
        link: LinkRef,
    },
    /// A non-finite number appeared.
    NonFinite {
        /// Stage where it was seen.
        stage: &'static str,
    },
}

impl Failure {
    /// A short name of the cause, for failure tables.
    pub fn cause(&self) -> String {
        match self {
            Failure::FrictionCone { link } => format!("friction cone at link {}.{}", link.finger + 1, link.link + 1),
            Failure::ContactOffLink { link, .. } => format!("contact off link {}.{}", link.finger + 1, link.link + 1),
            Failure::Penetration { a, b, .. } => format!("penetration of {a} into {b}"),
            Failure::NewContact { link } => format!("new contact of link {}.{}", link.finger + 1, link.link + 1),
            Failure::Rank { matrix, .. } => format!("rank of {matrix}"),
            Failure::NotPMatrix { .. } => "A not a P-matrix".into(),
            Failure::Counts => "contact counts (22)-(23)".into(),
            Failure::QpFailed { .. } => "QP".into(),
            Failure::SlidingReversal { link } => {
                format!("sliding reverses at link {}.{}", link.finger + 1, link.link + 1)
            }
            Failure::NoSlip { link } => format!("no slip at sliding link {}.{}", link.finger + 1, link.link + 1),
            Failure::JointLimit { joint } => format!("joint limit of joint {}", joint + 1),
            Failure::TorqueLimit { joint } => format!("torque limit of joint {}", joint + 1),
            Failure::ShortSegment { link } => format!(
                "touch of link {}.{} leaves a segment shorter than segment_min_s",
                link.finger + 1,
                link.link + 1
            ),
            Failure::NonFinite { stage } => format!("non-finite value in {stage}"),
        }
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::ContactOffLink { s, .. } => write!(f, "{} (s = {s:.4} m)", self.cause()),
            Failure::Penetration { depth, .. } => write!(f, "{} by {depth:.2e} m", self.cause()),
            Failure::Rank { sigma, .. } => write!(f, "{} (relative smallest singular value {sigma:.2e})", self.cause()),
            Failure::NotPMatrix { min_minor } => {
                write!(f, "{} (smallest principal minor {min_minor:.3e})", self.cause())
            }
            Failure::QpFailed { status } => write!(f, "QP failed: {status}"),
            _ => f.write_str(&self.cause()),
        }
    }
}

/// A failure with the time at which it happened.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedFailure {
    /// Time, s.
    pub t: f64,
    /// What failed.
    pub failure: Failure,
}

impl fmt::Display for TimedFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} at t = {:.3} s", self.failure, self.t)
    }
}

/// A planned contact force at a step.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactForce {
    /// Link.
    pub link: LinkRef,
    /// Rolling or sliding.
    pub kind: ContactKind,
    /// Normal force on the object, N.
    pub f_n: f64,
    /// Tangential force on the object along `T`, N.
    pub f_t: f64,
    /// Contact point on the object.
    pub point: [f64; 2],
}

/// One planned step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// Time at the start of the step, s.
    pub t: f64,
    /// State at `t`.
    pub state: HandObjectState,
    /// State at mid-step, `t + dt/2`, where the step's instant was solved
    /// ([`InverseInstant::mid_step`]): the accelerations, forces and torques
    /// below are those of this state.
    pub mid: HandObjectState,
    /// Object acceleration over the step.
    pub q_ddot: [f64; 3],
    /// Joint accelerations over the step.
    pub theta_ddot: Vec<f64>,
    /// Joint torques over the step.
    pub tau: Vec<f64>,
    /// Contact forces.
    pub contacts: Vec<ContactForce>,
}

/// Extremes seen over a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentStats {
    /// Smallest friction margin `1 − |f_T|/(μ f_N)` of rolling contacts.
    pub min_friction_margin: f64,
    /// Smallest principal minor of `A`.
    pub min_principal_minor: f64,
    /// Smallest relative singular value over the rank tests.
    pub min_sigma: f64,
    /// Largest |gap| of a contact, m.
    pub max_gap: f64,
}

impl SegmentStats {
    /// Nothing seen yet: the minima `+∞`, the maximum 0.
    pub const EMPTY: SegmentStats = SegmentStats {
        min_friction_margin: f64::INFINITY,
        min_principal_minor: f64::INFINITY,
        min_sigma: f64::INFINITY,
        max_gap: 0.0,
    };

    /// Fold `other` into `self`.
    pub fn merge(&mut self, other: &SegmentStats) {
        self.min_friction_margin = self.min_friction_margin.min(other.min_friction_margin);
        self.min_principal_minor = self.min_principal_minor.min(other.min_principal_minor);
        self.min_sigma = self.min_sigma.min(other.min_sigma);
        self.max_gap = self.max_gap.max(other.max_gap);
    }
}

/// A feasible segment.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentOutcome {
    /// One record per step.
    pub steps: Vec<StepRecord>,
    /// State at the segment's end.
    pub end: HandObjectState,
    /// `Σ τᵀτ dt` over the segment.
    pub cost_tau_squared: f64,
    /// `Σ |τᵀθ̇| dt` over the segment.
    pub cost_abs_power: f64,
    /// Extremes.
    pub stats: SegmentStats,
}

impl SegmentOutcome {
    /// The segment's cost (31) of kind `kind`.
    pub fn cost(&self, kind: CostKind) -> f64 {
        match kind {
            CostKind::TauSquared => self.cost_tau_squared,
            CostKind::AbsPower => self.cost_abs_power,
        }
    }
}

/// Velocity below which a sliding contact counts as not (yet) sliding, m/s:
/// `SLIP_REL` times the segment's peak slip speed, within
/// `[SLIP_EPS, SLIP_EPS_MAX]`.
const SLIP_EPS: f64 = 1e-9;
/// See [`SLIP_EPS`].
const SLIP_REL: f64 = 1e-2;
/// See [`SLIP_EPS`]; ten times below the verifier's default stick speed.
const SLIP_EPS_MAX: f64 = 1e-6;
/// A contact whose gap exceeds this at a segment's start is closed along the
/// segment's blend, m (see [`GapSteering`]); at most this, it counts as
/// closed. A whole-arm touch is closed to within it
/// ([`crate::sequence::close_touch`]).
pub const OPEN_GAP: f64 = 1e-9;
/// Largest slip speed a sliding contact may inherit at a segment's start and
/// still take its direction from the motion that follows, m/s: the
/// verifier's default stick speed, below which a contact may stick or slide
/// either way.
const INHERITED_SLIP_MAX: f64 = 1e-5;
/// Relative singular-value cut-off of the pseudo-inverse `J_A⁺` of (33).
const PINV_TOL: f64 = 1e-12;
/// Gram–Schmidt in [`min_norm_solve_in`] gives up (and the SVD decides) when a
/// row of `J_A` keeps less than this fraction of its norm after removing
/// its components along the earlier rows.
const GRAM_SCHMIDT_DEPENDENCE: f64 = 1e-8;

/// The cost integrand `P` of (31) at one instant: `τᵀτ` (N²·m²) for
/// [`CostKind::TauSquared`], `|τᵀθ̇|` (W) for [`CostKind::AbsPower`]; `tau`
/// and `theta_dot` have length nθ. A segment's cost is `Σ P dt` over its steps
/// ([`SegmentOutcome`]), a sequence's the sum over its segments.
pub fn cost_integrand(kind: CostKind, tau: &[f64], theta_dot: &[f64]) -> f64 {
    let n = tau.len();
    let tau = DVectorView::from_slice(tau, n);
    match kind {
        CostKind::TauSquared => tau.norm_squared(),
        CostKind::AbsPower => tau.dot(&DVectorView::from_slice(theta_dot, n)).abs(),
    }
}

/// The right-hand side of (33) with the constraint stabilisation:
/// `G_Aᵀ q̈ + Ġ_Aᵀq̇ − J̇_Aθ̇ − a*`, `a* = −2ω v − ω² d + r` (length k; `v`,
/// `d` the rows' velocities and gaps, `r` = `gap_reference`).
fn stabilised_rhs(
    settings: &PlannerSettings,
    g: &GraspMatrices,
    gap_reference: &[f64],
    q_ddot: [f64; 3],
) -> DVector<f64> {
    let w = settings.stabilisation_omega;
    let target = &g.velocity * (-2.0 * w) - &g.gap * (w * w) + DVector::from_column_slice(gap_reference);
    g.G_A.transpose() * Vector3::from(q_ddot) + &g.bias - target
}

/// The null-space motion of (33) in redundant modes, `−c θ̇` (c =
/// `nullspace_damping`; length nθ).
fn nullspace_motion(settings: &PlannerSettings, theta_dot: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(theta_dot) * (-settings.nullspace_damping)
}

/// Joint accelerations (33): `θ̈ = J_A⁺ (G_Aᵀ q̈ + Ġ_Aᵀq̇ − J̇_Aθ̇ − a*) + (I − J_A⁺J_A)(−c θ̇)`,
/// where `a* = −2ω v − ω² d + r` stabilises gaps and velocities and the last
/// term damps null-space joint motion in redundant modes (c =
/// `nullspace_damping`). `g` holds the k constrained directions (`G_A`,
/// `J_A`, velocities, gaps, velocity products of (20));
/// `gap_reference` (`r`, one per row) steers a gap to its reference instead
/// of zero: `r = d̈_ref + 2ω ḋ_ref + ω² d_ref`. Returns `θ̈` (length nθ),
/// computed with the SVD pseudo-inverse.
pub fn joint_accelerations(
    settings: &PlannerSettings,
    g: &GraspMatrices,
    gap_reference: &[f64],
    q_ddot: [f64; 3],
    theta_dot: &[f64],
) -> Result<Vec<f64>, Failure> {
    let rhs = stabilised_rhs(settings, g, gap_reference, q_ddot);
    let v = nullspace_motion(settings, theta_dot);
    pseudo_inverse_step(&g.J_A, &rhs, &v).ok_or(Failure::NonFinite {
        stage: "pseudo-inverse",
    })
}

/// Fast path of [`joint_accelerations`] (33), the one the planner runs:
/// Gram–Schmidt on the rows of `J_A` on the stack when they are clearly
/// independent (`joint_accelerations_gram_schmidt`), else the SVD with
/// fixed-size matrices for the paper hand's sizes (3 × 4, 4 × 4; the same
/// bits as the dynamic SVD), else [`joint_accelerations`]' SVD. Agrees with
/// [`joint_accelerations`] to round-off (test
/// `fast_paths::joint_accelerations_fast_matches_pseudo_inverse`).
pub fn joint_accelerations_fast(
    settings: &PlannerSettings,
    g: &GraspMatrices,
    gap_reference: &[f64],
    q_ddot: [f64; 3],
    theta_dot: &[f64],
) -> Result<Vec<f64>, Failure> {
    let mut theta_ddot = Vec::new();
    joint_accelerations_fast_into(settings, g, gap_reference, q_ddot, theta_dot, &mut theta_ddot)?;
    Ok(theta_ddot)
}

/// [`joint_accelerations_fast`] into `theta_ddot` (its buffer reused).
pub fn joint_accelerations_fast_into(
    settings: &PlannerSettings,
    g: &GraspMatrices,
    gap_reference: &[f64],
    q_ddot: [f64; 3],
    theta_dot: &[f64],
    theta_ddot: &mut Vec<f64>,
) -> Result<(), Failure> {
    if joint_accelerations_gram_schmidt((settings, g, gap_reference, q_ddot, theta_dot), theta_ddot) {
        return Ok(());
    }
    let rhs = stabilised_rhs(settings, g, gap_reference, q_ddot);
    let v = nullspace_motion(settings, theta_dot);
    let x = match g.J_A.shape() {
        (3, 4) => pseudo_inverse_step_3x4(&g.J_A, &rhs, &v),
        (4, 4) => pseudo_inverse_step_4x4(&g.J_A, &rhs, &v),
        _ => pseudo_inverse_step(&g.J_A, &rhs, &v),
    };
    *theta_ddot = x.ok_or(Failure::NonFinite {
        stage: "pseudo-inverse",
    })?;
    Ok(())
}

/// (33) as `θ̈ = v + J_A⁺ (rhs − J_A v)` with `v = −c θ̇` (the same
/// solution), the least-norm step by [`min_norm_solve_in`], into
/// `theta_ddot`; on the stack, each sum taken in the order nalgebra's
/// products use. False (`theta_ddot` untouched) when the sizes exceed the
/// stack buffers, `J_A` has more rows than columns or a row of `J_A` is
/// nearly dependent.
fn joint_accelerations_gram_schmidt(step: StepInputs, theta_ddot: &mut Vec<f64>) -> bool {
    // The paper hand's shapes compiled for their size (the loops unroll),
    // others in the smallest stack buffers that fit: the same arithmetic.
    match step.1.J_A.shape() {
        (2, 4) => gram_schmidt_step::<2, 4>(step, 2, 4, theta_ddot),
        (3, 4) => gram_schmidt_step::<3, 4>(step, 3, 4, theta_ddot),
        (4, 4) => gram_schmidt_step::<4, 4>(step, 4, 4, theta_ddot),
        (k, n) if k > n => false,
        (k, n) if n <= 4 => gram_schmidt_step::<4, 4>(step, k, n, theta_ddot),
        (k, n) if n <= 8 => gram_schmidt_step::<8, 8>(step, k, n, theta_ddot),
        (k, n) if k <= MN_ROWS && n <= MN_COLS => gram_schmidt_step::<MN_ROWS, MN_COLS>(step, k, n, theta_ddot),
        _ => false,
    }
}

/// The inputs of [`joint_accelerations_fast`]: settings, `g`, gap references, `q̈`, `θ̇`.
type StepInputs<'a> = (&'a PlannerSettings, &'a GraspMatrices, &'a [f64], [f64; 3], &'a [f64]);

/// [`joint_accelerations_gram_schmidt`] for `J_A` of `k ≤ R` rows and
/// `k ≤ n ≤ C` columns, in buffers of those sizes.
#[inline(always)]
fn gram_schmidt_step<const R: usize, const C: usize>(
    (settings, g, gap_reference, q_ddot, theta_dot): StepInputs,
    k: usize,
    n: usize,
    theta_ddot: &mut Vec<f64>,
) -> bool {
    let w = settings.stabilisation_omega;
    let damping = -settings.nullspace_damping;
    let mut v = [0.0; C];
    for (vj, &td) in v[..n].iter_mut().zip(theta_dot) {
        *vj = td * damping;
    }
    let mut r = [0.0; R];
    for (i, ri) in r[..k].iter_mut().enumerate() {
        let target = g.velocity[i] * (-2.0 * w) - g.gap[i] * (w * w) + gap_reference[i];
        let mut gq = g.G_A[(0, i)] * q_ddot[0];
        gq += g.G_A[(1, i)] * q_ddot[1];
        gq += g.G_A[(2, i)] * q_ddot[2];
        let rhs = gq + g.bias[i] - target;
        let mut jv = 0.0;
        if n > 0 {
            jv = g.J_A[(i, 0)] * v[0];
            for (j, &vj) in v[..n].iter().enumerate().skip(1) {
                jv += g.J_A[(i, j)] * vj;
            }
        }
        *ri = rhs - jv;
    }
    let mut x = [0.0; C];
    if !min_norm_solve_in::<R, C>(&g.J_A, k, n, &r[..k], &mut x) {
        return false;
    }
    theta_ddot.clear();
    theta_ddot.extend(v[..n].iter().zip(&x[..n]).map(|(a, b)| a + b));
    true
}

/// `J⁺ rhs + (I − J⁺J) v` for a `k × n` matrix `J` by the SVD (`None` if
/// the pseudo-inverse fails).
fn pseudo_inverse_step(J: &DMatrix<f64>, rhs: &DVector<f64>, v: &DVector<f64>) -> Option<Vec<f64>> {
    let n = J.ncols();
    let pinv = J.clone().svd(true, true).pseudo_inverse(PINV_TOL).ok()?;
    let null = DMatrix::identity(n, n) - &pinv * J;
    Some((&pinv * rhs + null * v).iter().copied().collect())
}

/// [`pseudo_inverse_step`] with fixed-size matrices: `$name(J, rhs, v)` for
/// a `$k × $n` matrix `J`.
macro_rules! pseudo_inverse_step_fixed {
    ($name:ident, $k:literal, $n:literal) => {
        fn $name(J: &DMatrix<f64>, rhs: &DVector<f64>, v: &DVector<f64>) -> Option<Vec<f64>> {
            let j = SMatrix::<f64, $k, $n>::from_fn(|r, c| J[(r, c)]);
            let rhs = SVector::<f64, $k>::from_fn(|r, _| rhs[r]);
            let v = SVector::<f64, $n>::from_fn(|r, _| v[r]);
            let pinv = j.svd(true, true).pseudo_inverse(PINV_TOL).ok()?;
            let null = SMatrix::<f64, $n, $n>::identity() - pinv * j;
            Some((pinv * rhs + null * v).iter().copied().collect())
        }
    };
}
pseudo_inverse_step_fixed!(pseudo_inverse_step_3x4, 3, 4);
pseudo_inverse_step_fixed!(pseudo_inverse_step_4x4, 4, 4);

/// Largest number of rows [`min_norm_solve_in`] handles on the stack.
const MN_ROWS: usize = 16;
/// Largest number of columns [`min_norm_solve_in`] handles on the stack.
const MN_COLS: usize = 32;

/// The least-norm solution `x = J⁺ b` of `J x = b` for the `k × n` matrix
/// `J` (`k ≤ n`, `b` length k) of full row rank, by classical Gram–Schmidt
/// applied twice to the rows of `J` (`J = L Qᵀ`, `x = Q L⁻¹ b`), into `x`
/// (length ≥ n), in buffers for `k ≤ R` rows and `n ≤ C` columns. False
/// when a row is within a relative [`GRAM_SCHMIDT_DEPENDENCE`] of the span
/// of the earlier ones (then the caller uses the SVD) or the solution is
/// not finite.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN fails too.
#[inline(always)]
fn min_norm_solve_in<const R: usize, const C: usize>(
    J: &DMatrix<f64>,
    k: usize,
    n: usize,
    b: &[f64],
    x: &mut [f64],
) -> bool {
    let mut q = [[0.0; C]; R];
    let mut l = [[0.0; R]; R];
    for i in 0..k {
        let mut u = [0.0; C];
        for (c, x) in u[..n].iter_mut().enumerate() {
            *x = J[(i, c)];
        }
        let norm0 = u[..n].iter().map(|x| x * x).sum::<f64>().sqrt();
        for _ in 0..2 {
            for p in 0..i {
                let d: f64 = q[p][..n].iter().zip(&u[..n]).map(|(a, b)| a * b).sum();
                l[i][p] += d;
                for (x, &qp) in u[..n].iter_mut().zip(&q[p][..n]) {
                    *x -= d * qp;
                }
            }
        }
        let norm = u[..n].iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(norm > GRAM_SCHMIDT_DEPENDENCE * norm0) {
            return false;
        }
        l[i][i] = norm;
        for (qc, x) in q[i][..n].iter_mut().zip(&u[..n]) {
            *qc = x / norm;
        }
    }
    let mut y = [0.0; R];
    for i in 0..k {
        let mut s = b[i];
        for p in 0..i {
            s -= l[i][p] * y[p];
        }
        y[i] = s / l[i][i];
    }
    for (c, xc) in x[..n].iter_mut().enumerate() {
        *xc = (0..k).map(|i| q[i][c] * y[i]).sum();
    }
    x[..n].iter().all(|v| v.is_finite())
}

/// Scratch reused from instant to instant (one mode, so every size stays
/// the same): no allocation per instant for these.
struct Workspace {
    /// Link and object frames of the current instant.
    frames: Frames,
    /// Grasp matrices of the current instant.
    g: GraspMatrices,
    /// `Ma(θ)`.
    ma: DMatrix<f64>,
    /// `Ma(θ)⁻¹`.
    ma_inv: DMatrix<f64>,
    /// Coriolis matrix (scratch of `ga`).
    coriolis: DMatrix<f64>,
    /// `ga(θ, θ̇)`.
    ga: DVector<f64>,
    /// `A` of (21).
    a: DMatrix<f64>,
    /// The joint accelerations (33) that predict the mid-step state
    /// ([`InverseInstant::mid_step`]).
    predicted: Vec<f64>,
}

impl Workspace {
    fn new() -> Self {
        Workspace {
            frames: Frames::default(),
            g: GraspMatrices::empty(),
            ma: DMatrix::zeros(0, 0),
            ma_inv: DMatrix::zeros(0, 0),
            coriolis: DMatrix::zeros(0, 0),
            ga: DVector::zeros(0),
            a: DMatrix::zeros(0, 0),
            predicted: Vec::new(),
        }
    }
}

/// The dynamic half of one instant's inverse problem ([`InverseInstant::dynamics`]).
#[derive(Debug, Clone, PartialEq)]
pub struct InstantDynamics {
    /// Contact forces `f_A` of (32) (length k, ordered as in [`crate::grasp`]), N.
    pub f_A: DVector<f64>,
    /// Joint torques `τ` of (13) (length nθ), N·m.
    pub tau: Vec<f64>,
    /// Margins of the conditions (24)–(28) at the instant.
    pub margins: ConditionMargins,
}

/// A step's instant at mid-step ([`InverseInstant::mid_step`]).
pub struct MidStep<J> {
    /// The state at mid-step.
    pub state: HandObjectState,
    /// Its contact kinematics.
    pub kin: Vec<ContactKinematics<J>>,
    /// The joint accelerations (33) there, held over the step.
    pub theta_ddot: Vec<f64>,
}

/// One instant's inverse problem solved whole ([`InverseInstant::solve_step`]).
#[derive(Debug, Clone)]
pub struct InstantSolution<J = DVector<f64>> {
    /// The contacts' kinematics (15)–(20), one per mode contact.
    pub kin: Vec<ContactKinematics<J>>,
    /// Joint accelerations `θ̈` of (33) (length nθ), rad/s².
    pub theta_ddot: Vec<f64>,
    /// Forces, torques and margins.
    pub dynamics: InstantDynamics,
}

/// The inverse problem at one instant (section 4.3) for a fixed contact
/// mode: "given the object's motion `q̈, q̇, q` and the mode, find `τ`".
///
/// Built once per mode (`sides`: each mode contact's side of its link, ±1,
/// in the mode's order) and called instant by instant; the scratch (frames,
/// grasp matrices, `Ma`, `A`) is reused. The stages, callable one by one or
/// together by [`InverseInstant::solve_step`]:
/// 1. [`InverseInstant::contact_kinematics`]: frames and contact kinematics
///    (15)–(20) at the state;
/// 2. [`InverseInstant::check_geometry`]: the state's geometry
///    ([`crate::geometry_check`]);
/// 3. [`InverseInstant::joint_accelerations`]: `θ̈` (33) for the desired `q̈`;
/// 4. [`InverseInstant::dynamics`]: conditions (22)–(28), forces (32) and
///    torques (13), given the sliding directions `σ = sgn(v_T)` (19) of the
///    sliding contacts.
///
/// `J` stores the Jacobian rows: [`StackRow`] (no allocation, nθ ≤
/// [`StackRow::CAPACITY`]) or `DVector<f64>`; the numbers are the same.
pub struct InverseInstant<'a, J: JacobianRow = DVector<f64>> {
    model: &'a Model,
    settings: &'a PlannerSettings,
    mode: &'a Mode,
    links: Vec<LinkRef>,
    sides: &'a [f64],
    /// The joints' torque limits ([`torque_limits`]), if any.
    torque_limits: Option<Vec<f64>>,
    ws: Workspace,
    rows: PhantomData<J>,
}

impl<'a, J: JacobianRow> InverseInstant<'a, J> {
    /// A solver for `mode` with contact sides `sides` (one per mode contact).
    pub fn new(model: &'a Model, settings: &'a PlannerSettings, mode: &'a Mode, sides: &'a [f64]) -> Self {
        InverseInstant {
            model,
            settings,
            mode,
            links: mode.links(),
            sides,
            torque_limits: torque_limits(model),
            ws: Workspace::new(),
            rows: PhantomData,
        }
    }

    /// Stage 1: the frames of `s` (kept for the stages that follow) and the
    /// kinematics (15)–(20) of every mode contact, in the mode's order.
    pub fn contact_kinematics(&mut self, s: &HandObjectState) -> Vec<ContactKinematics<J>> {
        let mut kin = Vec::with_capacity(self.links.len());
        self.contact_kinematics_into(s, &mut kin);
        kin
    }

    /// [`InverseInstant::contact_kinematics`] into `kin` (its buffer reused).
    pub fn contact_kinematics_into(&mut self, s: &HandObjectState, kin: &mut Vec<ContactKinematics<J>>) {
        let (model, fr) = (self.model, &mut self.ws.frames);
        model.update_frames(fr, s.q, s.q_dot, &s.theta, &s.theta_dot);
        kin.clear();
        kin.extend(
            self.links
                .iter()
                .zip(self.sides)
                .map(|(&l, &side)| contact_kinematics_at(model, fr, l, side, s.q_dot, &s.theta_dot)),
        );
    }

    /// Stage 2: the geometry check ([`check_geometry_at`]) of the state whose
    /// kinematics `kin` the last [`InverseInstant::contact_kinematics`] call
    /// gave (joint angles `theta`).
    pub fn check_geometry(&self, kin: &[ContactKinematics<J>], theta: &[f64]) -> Result<(), Failure> {
        check_geometry_at(self.model, self.settings, &self.links, kin, &self.ws.frames, theta)
    }

    /// Stage 3: the joint accelerations (33) ([`joint_accelerations_fast`])
    /// that give the object the acceleration `q_ddot` with the contacts of
    /// `kin` held (velocities `theta_dot`); `gap_reference` as in
    /// [`joint_accelerations`] (length k; zeros hold every gap at zero).
    pub fn joint_accelerations(
        &mut self,
        kin: &[ContactKinematics<J>],
        q_ddot: [f64; 3],
        theta_dot: &[f64],
        gap_reference: &[f64],
    ) -> Result<Vec<f64>, Failure> {
        let mut theta_ddot = Vec::new();
        self.joint_accelerations_into(kin, q_ddot, theta_dot, gap_reference, &mut theta_ddot)?;
        Ok(theta_ddot)
    }

    /// [`InverseInstant::joint_accelerations`] into `theta_ddot` (its buffer reused).
    pub fn joint_accelerations_into(
        &mut self,
        kin: &[ContactKinematics<J>],
        q_ddot: [f64; 3],
        theta_dot: &[f64],
        gap_reference: &[f64],
        theta_ddot: &mut Vec<f64>,
    ) -> Result<(), Failure> {
        constraint_matrices_into(&mut self.ws.g, self.mode, kin);
        joint_accelerations_fast_into(self.settings, &self.ws.g, gap_reference, q_ddot, theta_dot, theta_ddot)?;
        if theta_ddot.iter().any(|x| !x.is_finite()) {
            return Err(Failure::NonFinite {
                stage: "joint accelerations (33)",
            });
        }
        Ok(())
    }

    /// Stages 1 and 3 over a step of `dt` from state `s` (kinematics
    /// `start_kin`, from the last [`InverseInstant::contact_kinematics`]
    /// call) under the object acceleration `q_ddot` held over it, solved at
    /// mid-step so that the accelerations held over the step give the
    /// continuous-time motion to second order (the midpoint rule): `θ̈` (33)
    /// at `s` predicts the mid-step state ([`integrate`] over `dt/2`), and
    /// the kinematics and `θ̈` at that state are the step's. `fill(r, at)`
    /// writes into `r` the gap references at `at` seconds into the step
    /// (`0`, then `dt/2`). Returns the mid-step state, its kinematics and
    /// `θ̈`; stage 4 ([`InverseInstant::dynamics`]) is then called at the
    /// mid-step state with them.
    pub fn mid_step(
        &mut self,
        s: &HandObjectState,
        start_kin: &[ContactKinematics<J>],
        q_ddot: [f64; 3],
        dt: f64,
        fill: impl Fn(&mut [f64], f64),
        reference: &mut [f64],
    ) -> Result<MidStep<J>, Failure> {
        fill(reference, 0.0);
        // The prediction's θ̈ in the workspace's buffer.
        let mut predicted = std::mem::take(&mut self.ws.predicted);
        self.joint_accelerations_into(start_kin, q_ddot, &s.theta_dot, reference, &mut predicted)?;
        let mid = integrate(s, q_ddot, &predicted, 0.5 * dt);
        self.ws.predicted = predicted;
        let kin = self.contact_kinematics(&mid);
        fill(reference, 0.5 * dt);
        let theta_ddot = self.joint_accelerations(&kin, q_ddot, &mid.theta_dot, reference)?;
        Ok(MidStep {
            state: mid,
            kin,
            theta_ddot,
        })
    }

    /// Stage 4 at state `s` (contact kinematics `kin`, sliding directions
    /// `sigma`, one per mode contact, ignored for rolling ones): the grasp
    /// matrices, `Ma(θ)⁻¹`, the conditions (22)–(28) ([`check_conditions`]),
    /// the contact forces (32) for the wrench (12) of `q_ddot`
    /// ([`contact_forces_fast`], in the first of the planned rolling cones
    /// that holds, [`planned_rolling_cones`]) and the torques (13) with
    /// `theta_ddot` ([`joint_torques_fast`]). In a mode with sliding
    /// contacts and a declared friction set, the conditions and the
    /// feasibility of (32) are first checked in the worlds at the set's
    /// ends ([`crate::robust`]).
    pub fn dynamics(
        &mut self,
        s: &HandObjectState,
        kin: &[ContactKinematics<J>],
        sigma: &[f64],
        q_ddot: [f64; 3],
        theta_ddot: &[f64],
    ) -> Result<InstantDynamics, Failure> {
        let (model, settings, mode) = (self.model, self.settings, self.mode);
        let ws = &mut self.ws;
        model.update_frames(&mut ws.frames, s.q, s.q_dot, &s.theta, &s.theta_dot);
        model.mass_matrix_into(&ws.frames, &mut ws.ma);
        invert_mass_matrix(&ws.ma, &mut ws.ma_inv)?;
        let wrench = model.required_contact_wrench(q_ddot);
        let margin = settings.rolling_friction_margin;
        let f_min = settings.min_normal_force_n;
        if checks_friction_worlds(model, mode) {
            // The worlds at the ends of the friction set (crate::robust):
            // sliding at their μ', rolling inside m μ' and inside the widest
            // cone the controller commands.
            let widest = correction_rolling_cone(model, mode, margin);
            for mu in model.mu_set {
                grasp_matrices_into(&mut ws.g, mode, kin, sigma, mu);
                check_conditions(model, mode, &ws.g, &ws.ma_inv, settings.rank_tolerance, &mut ws.a)
                    .map_err(condition_failure)?;
                contact_forces_fast(mode, &ws.g.G_Amu, &wrench, (margin * mu).min(widest), f_min)?;
            }
        }
        grasp_matrices_into(&mut ws.g, mode, kin, sigma, model.mu);
        let margins = check_conditions(model, mode, &ws.g, &ws.ma_inv, settings.rank_tolerance, &mut ws.a)
            .map_err(condition_failure)?;
        // The planned forces: the first of the planned rolling cones that holds.
        let (cones, n) = planned_rolling_cones(model, mode, margin);
        let mut mu_r = cones[0];
        let mut f_A = contact_forces_fast(mode, &ws.g.G_Amu, &wrench, mu_r, f_min);
        for &wider in &cones[1..n] {
            if matches!(f_A, Err(Failure::FrictionCone { .. })) {
                mu_r = wider;
                f_A = contact_forces_fast(mode, &ws.g.G_Amu, &wrench, mu_r, f_min);
            }
        }
        let f_A = f_A?;
        model.bias_torques_into(&ws.frames, &s.theta_dot, &mut ws.coriolis, &mut ws.ga);
        let mut f_A = f_A;
        let mut tau = joint_torques_fast(&ws.ma, theta_ddot, &ws.g.J_Amu, &f_A, &ws.ga);
        if tau.iter().any(|x| !x.is_finite()) {
            return Err(Failure::NonFinite { stage: "torques (13)" });
        }
        if let Some(limits) = &self.torque_limits
            && worst_excess(&tau, limits).is_some()
        {
            // The limits bind: (32) again with them as constraints (crate::actuator).
            let tau0 = joint_torques_fast(&ws.ma, theta_ddot, &ws.g.J_Amu, &DVector::zeros(f_A.len()), &ws.ga);
            f_A = limited_contact_forces(
                mode,
                &ws.g.G_Amu,
                &wrench,
                mu_r,
                f_min,
                &ws.g.J_Amu,
                &tau0,
                limits,
                &tau,
            )?;
            tau = joint_torques_fast(&ws.ma, theta_ddot, &ws.g.J_Amu, &f_A, &ws.ga);
            if let Some((joint, _)) = worst_excess(&tau, limits) {
                return Err(Failure::TorqueLimit { joint });
            }
        }
        Ok(InstantDynamics { f_A, tau, margins })
    }

    /// The whole step of `dt` from state `s` as the segment runner solves
    /// it: stages 1–4 at mid-step ([`InverseInstant::mid_step`], then
    /// [`InverseInstant::dynamics`] at the mid-step state) for the object
    /// acceleration `q_ddot` and sliding directions `sigma`, every gap held
    /// at zero. The solution's kinematics are the mid-step state's.
    pub fn solve_step(
        &mut self,
        s: &HandObjectState,
        q_ddot: [f64; 3],
        sigma: &[f64],
        dt: f64,
    ) -> Result<InstantSolution<J>, Failure> {
        let start_kin = self.contact_kinematics(s);
        self.check_geometry(&start_kin, &s.theta)?;
        let mut reference = vec![0.0; self.mode.k()];
        let MidStep {
            state: mid,
            kin,
            theta_ddot,
        } = self.mid_step(s, &start_kin, q_ddot, dt, |_, _| {}, &mut reference)?;
        let dynamics = self.dynamics(&mid, &kin, sigma, q_ddot, &theta_ddot)?;
        Ok(InstantSolution {
            kin,
            theta_ddot,
            dynamics,
        })
    }
}

/// `Ma⁻¹` into `ma_inv` (resized if needed).
fn invert_mass_matrix(ma: &DMatrix<f64>, ma_inv: &mut DMatrix<f64>) -> Result<(), Failure> {
    if ma_inv.shape() == ma.shape() {
        ma_inv.copy_from(ma);
    } else {
        *ma_inv = ma.clone();
    }
    if !ma_inv.try_inverse_mut() {
        return Err(Failure::NonFinite { stage: "Ma inverse" });
    }
    Ok(())
}

fn condition_failure(e: ConditionFailure) -> Failure {
    match e {
        ConditionFailure::Counts => Failure::Counts,
        ConditionFailure::Rank(matrix, sigma) => Failure::Rank { matrix, sigma },
        ConditionFailure::NotPMatrix(min_minor) => Failure::NotPMatrix { min_minor },
    }
}

/// The inverse problem over one segment in one mode: what [`run_segment`]
/// is given.
#[derive(Debug, Clone, Copy)]
pub struct SegmentProblem<'a> {
    /// The hand and the object.
    pub model: &'a Model,
    /// Planner settings: `dt_s`, stabilisation, tolerances.
    pub settings: &'a PlannerSettings,
    /// The contact mode held over the segment.
    pub mode: &'a Mode,
    /// Each mode contact's side of its link (±1), in the mode's order.
    pub sides: &'a [f64],
    /// The object's rest-to-rest motion (29), (30).
    pub traj: &'a RestToRest<'a>,
    /// First global step index (`t = k0·dt`).
    pub k0: usize,
    /// One past the last step index; the segment ends at `k1·dt`.
    pub k1: usize,
}

impl SegmentProblem<'_> {
    /// Time of global step `k`, s.
    fn time(&self, k: usize) -> f64 {
        k as f64 * self.settings.dt_s
    }

    /// The object's acceleration held over global step `k` from `state`:
    /// the `q̈` that lands the velocity on the segment's blend at step
    /// `k + 1` ([`RestToRest::acceleration_at_step`]), so that the motion
    /// integrated exactly ([`integrate`]) meets (29), (30).
    pub fn object_acceleration(&self, k: usize, state: &HandObjectState) -> [f64; 3] {
        self.traj
            .acceleration_at_step(k - self.k0, self.k1 - self.k0, self.settings.dt_s, state.q_dot)
    }
}

/// The state `dt` after `s` under the accelerations `q_ddot`, `theta_ddot`
/// held over the step, integrated exactly: `x += dt ẋ + dt²/2 ẍ`,
/// `ẋ += dt ẍ`.
pub fn integrate(s: &HandObjectState, q_ddot: [f64; 3], theta_ddot: &[f64], dt: f64) -> HandObjectState {
    let mut next = s.clone();
    advance_held(&mut next.q, &mut next.q_dot, &q_ddot, dt);
    advance_held(&mut next.theta, &mut next.theta_dot, theta_ddot, dt);
    next
}

/// Positions `x` and velocities `v` `dt` on under the accelerations `a`
/// held over the step, exactly: `x += dt v + dt²/2 a`, `v += dt a`.
pub fn advance_held(x: &mut [f64], v: &mut [f64], a: &[f64], dt: f64) {
    for ((x, v), a) in x.iter_mut().zip(v.iter_mut()).zip(a) {
        *x += dt * *v + 0.5 * dt * dt * a;
        *v += dt * a;
    }
}

/// Run the inverse problem over a segment in one mode.
///
/// Steps `k0..k1` of `problem` are planned from `start`, the state at
/// `k0·dt`. Returns every step's torque and the state at `k1·dt`, or the
/// first failure with its time. Stages:
/// 1. `kinematic_pass`: per step the contact kinematics (15)–(20), the
///    geometry check, the object's acceleration, the joint accelerations
///    (33) and the integration; then the end state's geometry;
/// 2. `sliding_directions`: one sign `σ` of the sliding velocity (19) per
///    sliding contact for the whole segment;
/// 3. `dynamic_pass`: per step the conditions (22)–(28), the forces (32),
///    the torques (13) and the cost (31).
pub fn run_segment(problem: &SegmentProblem, start: &HandObjectState) -> Result<SegmentOutcome, TimedFailure> {
    finish_segment(problem, segment_kinematics(problem, start)?)
}

/// The kinematic pass of [`run_segment`] alone (stage 1: contact
/// kinematics, geometry checks, joint accelerations (33), integration), its
/// steps kept: [`KinematicRun::end`] is the end state, and
/// [`finish_segment`] runs stages 2 and 3 on it, giving exactly what
/// [`run_segment`] gives. Cheaper than the whole run where only the end
/// pose matters (closing a whole-arm touch,
/// [`crate::sequence::close_touch`], or bracketing one,
/// [`crate::refine::evaluate`]); the conditions (22)–(28) are not checked.
pub fn segment_kinematics(problem: &SegmentProblem, start: &HandObjectState) -> Result<KinematicRun, TimedFailure> {
    fn pass<J: JacobianRow>(
        problem: &SegmentProblem,
        start: &HandObjectState,
    ) -> Result<(Vec<KinematicStep<J>>, HandObjectState), TimedFailure> {
        let mut solver = InverseInstant::<J>::new(problem.model, problem.settings, problem.mode, problem.sides);
        kinematic_pass(problem, &mut solver, start)
    }
    Ok(if problem.model.n_joints <= StackRow::CAPACITY {
        let (steps, end) = pass::<StackRow>(problem, start)?;
        KinematicRun {
            steps: KinematicSteps::Stack(steps),
            end,
        }
    } else {
        let (steps, end) = pass::<DVector<f64>>(problem, start)?;
        KinematicRun {
            steps: KinematicSteps::Heap(steps),
            end,
        }
    })
}

/// A segment's kinematic pass ([`segment_kinematics`]): its steps and end state.
pub struct KinematicRun {
    steps: KinematicSteps,
    /// The state at the segment's end.
    pub end: HandObjectState,
}

/// The kinematic pass's steps, with the Jacobian rows [`run_segment`] picks.
enum KinematicSteps {
    Stack(Vec<KinematicStep<StackRow>>),
    Heap(Vec<KinematicStep<DVector<f64>>>),
}

/// Stages 2 and 3 of [`run_segment`] (sliding directions, then conditions
/// (22)–(28), forces, torques and cost) on the kinematic pass `run` of the
/// same `problem`: the same outcome as [`run_segment`].
pub fn finish_segment(problem: &SegmentProblem, run: KinematicRun) -> Result<SegmentOutcome, TimedFailure> {
    fn finish<J: JacobianRow>(
        problem: &SegmentProblem,
        steps: Vec<KinematicStep<J>>,
        end: HandObjectState,
    ) -> Result<SegmentOutcome, TimedFailure> {
        let mut solver = InverseInstant::<J>::new(problem.model, problem.settings, problem.mode, problem.sides);
        let sigma = sliding_directions(problem, &steps)?;
        dynamic_pass(problem, &mut solver, steps, end, &sigma)
    }
    match run.steps {
        KinematicSteps::Stack(steps) => finish(problem, steps, run.end),
        KinematicSteps::Heap(steps) => finish(problem, steps, run.end),
    }
}

/// Everything the kinematic pass stores for one step.
struct KinematicStep<J> {
    t: f64,
    state: HandObjectState,
    /// The state at mid-step, where the instant is solved.
    mid: HandObjectState,
    q_ddot: [f64; 3],
    theta_ddot: Vec<f64>,
    kin: Vec<ContactKinematics<J>>,
}

/// The gap references of a segment: a contact that starts the segment open
/// by more than [`OPEN_GAP`] (one just made by a whole-arm touch, within
/// `touch_tolerance_m`) has its gap steered to zero along the segment's
/// blend, `d_ref(t) = d₀ (1 − s(τ))`, rather than pulled shut at the
/// stabilisation's rate, which would jolt the hand; the others are held
/// closed by the stabilisation alone (reference 0).
struct GapSteering<'a> {
    mode: &'a Mode,
    /// Each contact's gap to close, m (0: held closed).
    start_gaps: Vec<f64>,
    /// Segment start time, s.
    t0: f64,
    /// Segment duration, s.
    duration: f64,
    /// Stabilisation rate ω, 1/s.
    omega: f64,
    /// Whether any contact has a gap to close.
    any_open: bool,
}

impl<'a> GapSteering<'a> {
    fn new<J>(problem: &SegmentProblem<'a>, start_kin: &[ContactKinematics<J>]) -> Self {
        let start_gaps: Vec<f64> = start_kin
            .iter()
            .map(|c| if c.gap > OPEN_GAP { c.gap } else { 0.0 })
            .collect();
        GapSteering {
            mode: problem.mode,
            any_open: start_gaps.iter().any(|&d0| d0 != 0.0),
            start_gaps,
            t0: problem.time(problem.k0),
            duration: (problem.k1 - problem.k0) as f64 * problem.settings.dt_s,
            omega: problem.settings.stabilisation_omega,
        }
    }

    /// The references `r = d̈_ref + 2ω ḋ_ref + ω² d_ref` at time `t` into
    /// `r` (one per constrained row; tangential rows stay 0). Nothing is
    /// written when every contact starts closed.
    fn fill(&self, r: &mut [f64], t: f64) {
        if !self.any_open {
            return;
        }
        let (duration, omega) = (self.duration, self.omega);
        let (s, s1, s2) = min_jerk_derivatives((t - self.t0) / duration);
        let (d, dd, ddd) = (1.0 - s, -s1 / duration, -s2 / (duration * duration));
        let mut row = 0;
        for (c, &d0) in self.mode.contacts.iter().zip(&self.start_gaps) {
            r[row] = d0 * (ddd + 2.0 * omega * dd + omega * omega * d);
            row += if c.kind == ContactKind::Rolling { 2 } else { 1 };
        }
    }
}

/// Stage 1 of [`run_segment`]: per step `k0..k1` the contact kinematics,
/// the geometry check, the object's acceleration
/// ([`SegmentProblem::object_acceleration`]), the joint accelerations (33)
/// with the gap references of [`GapSteering`], solved at mid-step
/// ([`InverseInstant::mid_step`]), and the step's exact integration of the
/// held accelerations ([`integrate`]); then the end state's geometry.
/// Returns the steps and the end state.
fn kinematic_pass<J: JacobianRow>(
    problem: &SegmentProblem,
    solver: &mut InverseInstant<J>,
    start: &HandObjectState,
) -> Result<(Vec<KinematicStep<J>>, HandObjectState), TimedFailure> {
    let dt = problem.settings.dt_s;
    // The start's kinematics give the gap references and serve the first
    // step; each later step's start fills the same buffer.
    let mut start_kin = solver.contact_kinematics(start);
    let steering = GapSteering::new(problem, &start_kin);
    let mut reference = vec![0.0; problem.mode.k()];
    let mut state = start.clone();
    let mut steps = Vec::with_capacity(problem.k1 - problem.k0);
    for k in problem.k0..problem.k1 {
        let t = problem.time(k);
        let fail = |failure| TimedFailure { t, failure };
        if k > problem.k0 {
            solver.contact_kinematics_into(&state, &mut start_kin);
        }
        solver.check_geometry(&start_kin, &state.theta).map_err(fail)?;
        let q_ddot = problem.object_acceleration(k, &state);
        let MidStep {
            state: mid,
            kin,
            theta_ddot,
        } = solver
            .mid_step(
                &state,
                &start_kin,
                q_ddot,
                dt,
                |r, at| steering.fill(r, t + at),
                &mut reference,
            )
            .map_err(fail)?;
        let next = integrate(&state, q_ddot, &theta_ddot, dt);
        steps.push(KinematicStep {
            t,
            state,
            mid,
            q_ddot,
            theta_ddot,
            kin,
        });
        state = next;
    }
    solver.contact_kinematics_into(&state, &mut start_kin);
    solver
        .check_geometry(&start_kin, &state.theta)
        .map_err(|failure| TimedFailure {
            t: problem.time(problem.k1),
            failure,
        })?;
    Ok((steps, state))
}

/// Stage 2 of [`run_segment`]: the sliding directions, one sign of `v_T`
/// (19) per contact for the whole segment (0 for rolling contacts); see
/// [`sliding_direction`].
fn sliding_directions<J>(problem: &SegmentProblem, steps: &[KinematicStep<J>]) -> Result<Vec<f64>, TimedFailure> {
    let t0 = problem.time(problem.k0);
    let mut sigma = vec![0.0; problem.mode.contacts.len()];
    for (i, c) in problem.mode.contacts.iter().enumerate() {
        if c.kind == ContactKind::Sliding {
            sigma[i] = sliding_direction(steps, i, c.link, t0)?;
        }
    }
    Ok(sigma)
}

/// The sliding direction of contact `i` (on `link`): the sign of `v_T` once
/// it is clear of round-off and of the stabilisation's residual drift (a
/// threshold relative to the segment's largest slip speed, capped well below
/// the speed at which a forward simulation stops treating the contact as
/// possibly sticking); the first steps, at rest, take the sign the motion
/// then takes. A slip speed inherited at the start (the previous segment's
/// stabilisation lag, up to a stick speed) decays before the motion takes
/// over: the direction is the one the motion then takes.
///
/// Errors: [`Failure::NoSlip`] (at the segment's start `t0`) when the
/// contact never slides, [`Failure::SlidingReversal`] at the step where the
/// direction reverses.
fn sliding_direction<J>(steps: &[KinematicStep<J>], i: usize, link: LinkRef, t0: f64) -> Result<f64, TimedFailure> {
    let peak = steps.iter().fold(0.0f64, |m, s| m.max(s.kin[i].v_t.abs()));
    let eps = (SLIP_REL * peak).clamp(SLIP_EPS, SLIP_EPS_MAX);
    let inherited = steps.first().map_or(0.0, |s| s.kin[i].v_t.abs());
    let eps_start = if inherited <= INHERITED_SLIP_MAX {
        eps.max(inherited)
    } else {
        eps
    };
    let Some(first) = steps.iter().position(|s| s.kin[i].v_t.abs() > eps_start) else {
        return Err(TimedFailure {
            t: t0,
            failure: Failure::NoSlip { link },
        });
    };
    let sign = steps[first].kin[i].v_t.signum();
    if let Some((_, step)) = steps
        .iter()
        .enumerate()
        .find(|(k, step)| step.kin[i].v_t * sign < -(if *k < first { eps_start } else { eps }))
    {
        return Err(TimedFailure {
            t: step.t,
            failure: Failure::SlidingReversal { link },
        });
    }
    Ok(sign)
}

/// Stage 3 of [`run_segment`]: per step the dynamics of the instant
/// ([`InverseInstant::dynamics`]: conditions (22)–(28), forces (32), torques
/// (13)), the step's record with its contact forces, the segment's extremes
/// and its costs (31) ([`cost_integrand`]).
fn dynamic_pass<J: JacobianRow>(
    problem: &SegmentProblem,
    solver: &mut InverseInstant<J>,
    kinematic_steps: Vec<KinematicStep<J>>,
    end: HandObjectState,
    sigma: &[f64],
) -> Result<SegmentOutcome, TimedFailure> {
    let dt = problem.settings.dt_s;
    let mut steps = Vec::with_capacity(kinematic_steps.len());
    let mut stats = SegmentStats::EMPTY;
    let (mut cost_sq, mut cost_pow) = (0.0, 0.0);
    for step in kinematic_steps {
        let fail = |failure| TimedFailure { t: step.t, failure };
        let dynamics = solver
            .dynamics(&step.mid, &step.kin, sigma, step.q_ddot, &step.theta_ddot)
            .map_err(fail)?;
        let contacts = contact_records(problem, &step.kin, sigma, &dynamics.f_A, &mut stats);
        note_margins(&mut stats, &dynamics.margins);
        let theta_dot = &step.mid.theta_dot;
        cost_sq += cost_integrand(CostKind::TauSquared, &dynamics.tau, theta_dot) * dt;
        cost_pow += cost_integrand(CostKind::AbsPower, &dynamics.tau, theta_dot) * dt;
        steps.push(StepRecord {
            t: step.t,
            state: step.state,
            mid: step.mid,
            q_ddot: step.q_ddot,
            theta_ddot: step.theta_ddot,
            tau: dynamics.tau,
            contacts,
        });
    }
    Ok(SegmentOutcome {
        steps,
        end,
        cost_tau_squared: cost_sq,
        cost_abs_power: cost_pow,
        stats,
    })
}

/// The contact forces of one step as records (a sliding contact's `f_T =
/// −μ σ f_N`), noting each contact's friction margin and gap in `stats`.
fn contact_records<J>(
    problem: &SegmentProblem,
    kin: &[ContactKinematics<J>],
    sigma: &[f64],
    f: &DVector<f64>,
    stats: &mut SegmentStats,
) -> Vec<ContactForce> {
    let mu = problem.model.mu;
    let mut contacts = Vec::with_capacity(problem.mode.contacts.len());
    let mut row = 0;
    for ((c, kc), s) in problem.mode.contacts.iter().zip(kin).zip(sigma) {
        let f_n = f[row];
        let f_t = match c.kind {
            ContactKind::Rolling => {
                let f_t = f[row + 1];
                row += 2;
                if f_n > 0.0 {
                    stats.min_friction_margin = stats.min_friction_margin.min(1.0 - f_t.abs() / (mu * f_n));
                }
                f_t
            }
            ContactKind::Sliding => {
                row += 1;
                -mu * s * f_n
            }
        };
        stats.max_gap = stats.max_gap.max(kc.gap.abs());
        contacts.push(ContactForce {
            link: c.link,
            kind: c.kind,
            f_n,
            f_t,
            point: kc.point,
        });
    }
    contacts
}

/// Note an instant's condition margins (24)–(28) in `stats`.
fn note_margins(stats: &mut SegmentStats, margins: &ConditionMargins) {
    stats.min_principal_minor = stats.min_principal_minor.min(margins.pmatrix.min_minor);
    stats.min_sigma = stats.min_sigma.min(
        margins
            .sigma_J_A
            .min(margins.sigma_J_Amu)
            .min(margins.sigma_G_A)
            .min(margins.sigma_G_Amu),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fixed-size pseudo-inverse step of (33) gives the same bits as the
    /// dynamic one, on full-rank and rank-deficient matrices.
    #[test]
    fn fixed_size_pseudo_inverse_step_matches_dynamic() {
        let mut next = crate::test_rng::centred_uniform(0x2545_f491_4f6c_dd1d);
        for case in 0..2000 {
            let k = 3 + case % 2;
            let mut j = DMatrix::from_fn(k, 4, |_, _| next());
            match case % 5 {
                // A zero column, a repeated row, a row in the span of two others.
                1 => j.column_mut(3).fill(0.0),
                2 => {
                    let r = j.row(0).clone_owned();
                    j.set_row(1, &r);
                }
                3 => {
                    let r = j.row(0) * 0.3 - j.row(1) * 1.7;
                    j.set_row(2, &r);
                }
                _ => {}
            }
            let rhs = DVector::from_fn(k, |_, _| next());
            let v = DVector::from_fn(4, |_, _| next());
            let dynamic = pseudo_inverse_step(&j, &rhs, &v).expect("solves");
            let fixed = if k == 3 {
                pseudo_inverse_step_3x4(&j, &rhs, &v)
            } else {
                pseudo_inverse_step_4x4(&j, &rhs, &v)
            }
            .expect("solves");
            let bits = |x: &[f64]| x.iter().map(|y| y.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&dynamic), bits(&fixed), "case {case}: {j}");
        }
    }
}
