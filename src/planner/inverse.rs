//! The inverse problem (section 4.3): given the object's motion and a contact
//! mode, the joint accelerations (33), the contact forces (32) and the joint
//! torques (13), instant by instant over a rest-to-rest segment.
//!
//! Discretisation (shared with the verifier's semi-implicit Euler, so that a
//! forward rollout with the same step reproduces the plan): at step `k` the
//! state is `(q_k, q̇_k, θ_k, θ̇_k)`; the object's acceleration is chosen so
//! that `q_{k+1} = q_k + dt (q̇_k + dt q̈_k)` lands on the segment's pose at
//! `t_{k+1}`; the hand integrates `θ̇_{k+1} = θ̇_k + dt θ̈_k`,
//! `θ_{k+1} = θ_k + dt θ̇_{k+1}`; the torque `τ_k` is held over the step.

use std::fmt;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT, ZeroConeT,
};
use nalgebra::{DMatrix, DVector, DVectorView, SMatrix, SVector, Vector3};
use wholearm_formats::scenario::{LinkRef, PlannerSettings};

use crate::contact_mode::{ContactKind, Mode, contact_token};
use crate::dense_qp::{KMAX, QpOutcome, SmallQp};
use crate::dual::V2;
use crate::geometry::{
    ContactKinematics, JacobianRow, StackRow, contact_kinematics_at, link_object_distance_at, palm_object_distance_at,
    segment_distance,
};
use crate::grasp::{ConditionFailure, GraspMatrices, check_conditions, constraint_matrices_into, grasp_matrices_into};
use crate::model::{Frames, Model};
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
    /// A joint leaves its limits.
    JointLimit {
        /// Joint index in θ.
        joint: usize,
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

/// Velocity below which a sliding contact counts as not (yet) sliding, m/s:
/// `SLIP_REL` times the segment's peak slip speed, within
/// `[SLIP_EPS, SLIP_EPS_MAX]`.
const SLIP_EPS: f64 = 1e-9;
/// See [`SLIP_EPS`].
const SLIP_REL: f64 = 1e-2;
/// See [`SLIP_EPS`]; ten times below the verifier's default stick speed.
const SLIP_EPS_MAX: f64 = 1e-6;
/// A contact whose gap exceeds this at a segment's start is closed along the
/// segment's blend, m (see [`run_segment`]).
const OPEN_GAP: f64 = 1e-9;
/// Largest slip speed a sliding contact may inherit at a segment's start and
/// still take its direction from the motion that follows, m/s: the
/// verifier's default stick speed, below which a contact may stick or slide
/// either way.
const INHERITED_SLIP_MAX: f64 = 1e-5;
/// Largest relative angle between jointed links (170°): beyond it the two
/// links fold onto each other.
pub const MAX_FOLD_RAD: f64 = 170.0 * std::f64::consts::PI / 180.0;
/// A link not in contact that is found this little inside the object has
/// just touched it (within a step): a new contact, not a penetration, m.
pub const TOUCH_DEPTH: f64 = 1e-4;
/// Penetration depth tolerated as round-off, m.
const PENETRATION_TOL: f64 = 1e-9;

/// Check the geometry of a state: contacts on their links, no penetration of
/// any other body, no new contact, joint limits.
pub fn check_geometry(
    model: &Model,
    settings: &PlannerSettings,
    contacts: &[LinkRef],
    kin: &[ContactKinematics],
    q: [f64; 3],
    theta: &[f64],
) -> Result<(), Failure> {
    let zero = vec![0.0; theta.len()];
    let fr = model.frames(q, [0.0; 3], theta, &zero);
    check_geometry_at(model, settings, contacts, kin, &fr, theta)
}

/// [`check_geometry`] at the instant of `fr` (joint angles `theta`).
pub fn check_geometry_at<J>(
    model: &Model,
    settings: &PlannerSettings,
    contacts: &[LinkRef],
    kin: &[ContactKinematics<J>],
    fr: &Frames,
    theta: &[f64],
) -> Result<(), Failure> {
    for kc in kin {
        let len = model.link(kc.link).length;
        if kc.s < settings.link_end_margin_m || kc.s > len - settings.link_end_margin_m {
            return Err(Failure::ContactOffLink { link: kc.link, s: kc.s });
        }
    }
    let (c, u) = (V2::new(fr.q[0].re, fr.q[1].re), fr.u.value());
    let palm_gap = palm_object_distance_at(model, c, u);
    if palm_gap < -PENETRATION_TOL {
        return Err(Failure::Penetration {
            a: Body::Object,
            b: Body::Palm,
            depth: -palm_gap,
        });
    }
    // Every link's segment, from the frames.
    let segment = |l: LinkRef| {
        let j = model.joint_index(l);
        (fr.p[j].value().re(), fr.tip[j].value().re())
    };
    for l in model.links() {
        if let Some((lo, hi)) = model.link(l).limits {
            let j = model.joint_index(l);
            if theta[j] < lo || theta[j] > hi {
                return Err(Failure::JointLimit { joint: j });
            }
        }
        if !contacts.contains(&l) {
            let d = link_object_distance_at(model, fr, l);
            if d < -TOUCH_DEPTH {
                return Err(Failure::Penetration {
                    a: Body::Link(l),
                    b: Body::Object,
                    depth: -d,
                });
            }
            if d <= 0.0 {
                return Err(Failure::NewContact { link: l });
            }
        }
        let (mut a0, a1) = segment(l);
        if l.link == 0 {
            // The first link is jointed to the palm at its base: test from just past it.
            let trim = 1e-6;
            a0 = [a0[0] + trim * (a1[0] - a0[0]), a0[1] + trim * (a1[1] - a0[1])];
        }
        let radius = model.link(l).radius;
        if boxes_apart(a0, a1, model.palm[0], model.palm[1], radius) {
            continue;
        }
        let d = segment_distance(a0, a1, model.palm[0], model.palm[1]) - radius;
        if d <= 0.0 {
            return Err(Failure::Penetration {
                a: Body::Link(l),
                b: Body::Palm,
                depth: -d,
            });
        }
    }
    for (i, la) in model.links().enumerate() {
        for lb in model.links().skip(i + 1) {
            if la.finger == lb.finger && lb.link == la.link + 1 {
                // Jointed neighbours may not fold onto each other.
                if folded(theta[model.joint_index(lb)]) {
                    return Err(Failure::Penetration {
                        a: Body::Link(la),
                        b: Body::Link(lb),
                        depth: 0.0,
                    });
                }
                continue;
            }
            let (a0, a1) = segment(la);
            let (b0, b1) = segment(lb);
            let (ra, rb) = (model.link(la).radius, model.link(lb).radius);
            if boxes_apart(a0, a1, b0, b1, ra + rb) {
                continue;
            }
            let d = segment_distance(a0, a1, b0, b1) - ra - rb;
            if d <= 0.0 {
                return Err(Failure::Penetration {
                    a: Body::Link(la),
                    b: Body::Link(lb),
                    depth: -d,
                });
            }
        }
    }
    Ok(())
}

/// Whether the bounding boxes of segments `[a0, a1]` and `[b0, b1]` are
/// clearly farther apart than `clearance`: then so are the segments (the box
/// gap is a lower bound of their distance), and the computed
/// [`segment_distance`] exceeds `clearance` too (the relative margin 1e-6
/// and absolute 1e-12 m dwarf its round-off), so the exact test can be skipped
/// without changing its outcome.
fn boxes_apart(a0: [f64; 2], a1: [f64; 2], b0: [f64; 2], b1: [f64; 2], clearance: f64) -> bool {
    let gap = |i: usize| {
        let (alo, ahi) = (a0[i].min(a1[i]), a0[i].max(a1[i]));
        let (blo, bhi) = (b0[i].min(b1[i]), b0[i].max(b1[i]));
        (blo - ahi).max(alo - bhi).max(0.0)
    };
    let (gx, gz) = (gap(0), gap(1));
    let bound = clearance * (1.0 + 1e-6) + 1e-12;
    gx * gx + gz * gz > bound * bound
}

/// Whether the relative joint angle `theta` folds two jointed links onto
/// each other: `|atan2(sin θ, cos θ)| > MAX_FOLD_RAD`. An angle clearly
/// inside `±MAX_FOLD_RAD` (by far more than the round-off of that
/// expression) is decided without the trigonometry.
fn folded(theta: f64) -> bool {
    if theta.abs() < MAX_FOLD_RAD - 1e-9 {
        return false;
    }
    theta.sin().atan2(theta.cos()).abs() > MAX_FOLD_RAD
}

/// Joint accelerations (33): `θ̈ = J_A⁺ (G_Aᵀ q̈ + Ġ_Aᵀq̇ − J̇_Aθ̇ − a*) + (I − J_A⁺J_A)(−c θ̇)`,
/// where `a* = −2ω v − ω² d + r` stabilises gaps and velocities and the last
/// term damps null-space joint motion in redundant modes (c =
/// `nullspace_damping`). `g` holds the k constrained directions;
/// `gap_reference` (`r`, one per row) steers a gap to its reference instead
/// of zero: `r = d̈_ref + 2ω ḋ_ref + ω² d_ref`. Returns `θ̈` (length nθ).
fn joint_accelerations(
    settings: &PlannerSettings,
    g: &GraspMatrices,
    gap_reference: &[f64],
    q_ddot: [f64; 3],
    theta_dot: &[f64],
) -> Result<Vec<f64>, Failure> {
    let w = settings.stabilisation_omega;
    let damping = -settings.nullspace_damping;
    let (k, n) = g.J_A.shape();
    // θ̈ = v + J_A⁺ (rhs − J_A v) with v = −c θ̇, the same as (33); by
    // Gram–Schmidt on the rows of J_A when they are clearly independent.
    // On the stack; each sum is taken in the order nalgebra's products use.
    if k <= MN_ROWS && n <= MN_COLS {
        let mut v = [0.0; MN_COLS];
        for (vj, &td) in v.iter_mut().zip(theta_dot) {
            *vj = td * damping;
        }
        let mut r = [0.0; MN_ROWS];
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
        if let Some(x) = min_norm_solve(&g.J_A, &r[..k]) {
            return Ok(v[..n].iter().zip(&x[..n]).map(|(a, b)| a + b).collect());
        }
    }
    let (G_A, J_A) = (&g.G_A, &g.J_A);
    let target = &g.velocity * (-2.0 * w) - &g.gap * (w * w) + DVector::from_column_slice(gap_reference);
    let rhs = G_A.transpose() * Vector3::from(q_ddot) + &g.bias - target;
    let v = DVector::from_column_slice(theta_dot) * damping;
    let x = match (k, n) {
        // The paper hand's sizes with fixed-size matrices (no allocation);
        // nalgebra runs the same arithmetic for either (test
        // `fixed_size_pseudo_inverse_step_matches_dynamic`).
        (3, 4) => pseudo_inverse_step_3x4(J_A, &rhs, &v),
        (4, 4) => pseudo_inverse_step_4x4(J_A, &rhs, &v),
        _ => pseudo_inverse_step(J_A, &rhs, &v),
    };
    x.ok_or(Failure::NonFinite {
        stage: "pseudo-inverse",
    })
}

/// `J⁺ rhs + (I − J⁺J) v` for a `k × n` matrix `J` by the SVD (`None` if
/// the pseudo-inverse fails).
fn pseudo_inverse_step(J: &DMatrix<f64>, rhs: &DVector<f64>, v: &DVector<f64>) -> Option<Vec<f64>> {
    let n = J.ncols();
    let pinv = J.clone().svd(true, true).pseudo_inverse(1e-12).ok()?;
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
            let pinv = j.svd(true, true).pseudo_inverse(1e-12).ok()?;
            let null = SMatrix::<f64, $n, $n>::identity() - pinv * j;
            Some((pinv * rhs + null * v).iter().copied().collect())
        }
    };
}
pseudo_inverse_step_fixed!(pseudo_inverse_step_3x4, 3, 4);
pseudo_inverse_step_fixed!(pseudo_inverse_step_4x4, 4, 4);

/// Largest sizes [`min_norm_solve`] handles on the stack.
const MN_ROWS: usize = 16;
const MN_COLS: usize = 32;

/// The least-norm solution `x = J⁺ b` of `J x = b` for a `k × n` matrix `J`
/// (`b` length k) of full row rank, by classical Gram–Schmidt applied twice
/// to the rows of `J` (`J = L Qᵀ`, `x = Q L⁻¹ b`). `None` when a row is
/// within a relative 1e-8 of the span of the earlier ones (then the caller
/// uses the SVD), or the sizes exceed the stack buffers.
fn min_norm_solve(J: &DMatrix<f64>, b: &[f64]) -> Option<[f64; MN_COLS]> {
    let (k, n) = J.shape();
    if k > MN_ROWS || n > MN_COLS || k > n || b.len() != k {
        return None;
    }
    // The smallest stack buffers that fit (the same arithmetic either way).
    let mut x = [0.0; MN_COLS];
    let solved = if n <= 4 {
        min_norm_solve_in::<4, 4>(J, b, &mut x)
    } else if n <= 8 {
        min_norm_solve_in::<8, 8>(J, b, &mut x)
    } else {
        min_norm_solve_in::<MN_ROWS, MN_COLS>(J, b, &mut x)
    };
    solved.then_some(x)
}

/// [`min_norm_solve`] with buffers for `k ≤ R` rows and `n ≤ C` columns,
/// into `x` (length ≥ n); false where it returns `None`.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN fails too.
fn min_norm_solve_in<const R: usize, const C: usize>(J: &DMatrix<f64>, b: &[f64], x: &mut [f64]) -> bool {
    let (k, n) = J.shape();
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
        if !(norm > 1e-8 * norm0) {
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

/// Contact forces by QP (32): `min ½ f_Aᵀ f_A` s.t. `G_Aμ f_A = Mo q̈ − go`
/// (12) and the friction constraints (14): `f_N ≥ 0`, and for rolling
/// contacts `|f_T| ≤ μ_r f_N`. `G_Aμ` is 3 × k, `wrench` the right-hand side
/// `Mo q̈ − go`; returns `f_A` (length k).
///
/// Solved by the small dense active-set method of [`crate::dense_qp`]; when
/// that cannot certify its answer (sizes beyond [`crate::dense_qp::KMAX`], a
/// singular equality block, the iteration limit), by clarabel, the solver of
/// record ([`contact_forces_clarabel`]). The two agree to 1e-8 on random
/// instances, infeasible ones included (`tests/dense_qp.rs`).
pub fn contact_forces(
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
) -> Result<DVector<f64>, Failure> {
    let k = mode.k();
    let rows: usize = 3 + mode
        .contacts
        .iter()
        .map(|c| if c.kind == ContactKind::Rolling { 3 } else { 1 })
        .sum::<usize>();
    // Small problems (the paper hand's) in small buffers: the same arithmetic.
    let dense = if k <= 4 && rows <= 9 {
        force_qp_in::<4, 9, 9>(mode, G_Amu, wrench, mu_r).map(|qp| dense_forces(mode, &qp, mu_r))
    } else if k <= 8 && rows <= 12 {
        force_qp_in::<8, 12, 12>(mode, G_Amu, wrench, mu_r).map(|qp| dense_forces(mode, &qp, mu_r))
    } else {
        force_qp(mode, G_Amu, wrench, mu_r).map(|qp| dense_forces(mode, &qp, mu_r))
    };
    match dense {
        Some(Some(outcome)) => outcome,
        _ => contact_forces_clarabel(mode, G_Amu, wrench, mu_r),
    }
}

/// The dense solver's answer for [`contact_forces`]: `None` when it is
/// undecided (then clarabel decides).
fn dense_forces<const K: usize, const R: usize, const A: usize>(
    mode: &Mode,
    qp: &SmallQp<K, R, A>,
    mu_r: f64,
) -> Option<Result<DVector<f64>, Failure>> {
    let k = mode.k();
    match qp.solve() {
        QpOutcome::Solved(f) => Some(Ok(DVector::from_column_slice(&f[..k]))),
        QpOutcome::Infeasible => {
            let f0 = qp.equality_least_norm()?;
            let violation = cone_violations(mode, &DVector::from_column_slice(&f0[..k]), mu_r);
            Some(Err(Failure::FrictionCone {
                link: mode.contacts[worst_index(&violation)].link,
            }))
        }
        QpOutcome::Undecided => None,
    }
}

/// The QP (32) as a [`SmallQp`]: the three rows of (12) as equalities, then
/// per contact `−f_N ≤ 0` and, rolling, `±f_T − μ_r f_N ≤ 0`. `None` if it
/// does not fit.
pub fn force_qp(mode: &Mode, G_Amu: &DMatrix<f64>, wrench: &Vector3<f64>, mu_r: f64) -> Option<SmallQp> {
    force_qp_in(mode, G_Amu, wrench, mu_r)
}

/// [`force_qp`] with the capacities of `SmallQp<K, R, A>`.
fn force_qp_in<const K: usize, const R: usize, const A: usize>(
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
) -> Option<SmallQp<K, R, A>> {
    let k = mode.k();
    if k > K || G_Amu.ncols() != k {
        return None;
    }
    let mut qp = SmallQp::new(k);
    let mut row = [0.0; KMAX];
    for i in 0..3 {
        for (c, r) in row[..k].iter_mut().enumerate() {
            *r = G_Amu[(i, c)];
        }
        if !qp.equality(&row[..k], wrench[i]) {
            return None;
        }
    }
    let mut at = 0;
    for c in &mode.contacts {
        row.fill(0.0);
        row[at] = -1.0;
        let mut ok = qp.inequality(&row[..k]);
        if c.kind == ContactKind::Rolling {
            row[at] = -mu_r;
            row[at + 1] = 1.0;
            ok &= qp.inequality(&row[..k]);
            row[at + 1] = -1.0;
            ok &= qp.inequality(&row[..k]);
            at += 2;
        } else {
            at += 1;
        }
        if !ok {
            return None;
        }
    }
    Some(qp)
}

fn worst_index(violation: &[f64]) -> usize {
    violation
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
        .unwrap_or(0)
}

/// [`contact_forces`] by clarabel alone, the solver of record of (32): the
/// least-norm solution of the equality is taken when it already satisfies
/// the cones (then it is the QP's optimum); otherwise clarabel's interior
/// point, polished onto its active set.
pub fn contact_forces_clarabel(
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
) -> Result<DVector<f64>, Failure> {
    let k = mode.k();
    let pinv = G_Amu.clone().pseudo_inverse(1e-12).map_err(|_| Failure::NonFinite {
        stage: "force pseudo-inverse",
    })?;
    let f0 = pinv * wrench;
    let violation = cone_violations(mode, &f0, mu_r);
    let eq_residual = (G_Amu * &f0 - wrench).norm();
    if eq_residual <= 1e-9 * (1.0 + wrench.norm()) && violation.iter().all(|&v| v <= 0.0) {
        return Ok(f0);
    }
    // Inequalities A_in f ≤ 0.
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut row = 0;
    for c in &mode.contacts {
        let mut r = vec![0.0; k];
        r[row] = -1.0;
        rows.push(r);
        if c.kind == ContactKind::Rolling {
            let mut up = vec![0.0; k];
            up[row + 1] = 1.0;
            up[row] = -mu_r;
            let mut lo = vec![0.0; k];
            lo[row + 1] = -1.0;
            lo[row] = -mu_r;
            rows.push(up);
            rows.push(lo);
            row += 2;
        } else {
            row += 1;
        }
    }
    let mut all: Vec<Vec<f64>> = (0..3).map(|i| G_Amu.row(i).iter().copied().collect()).collect();
    all.extend(rows.iter().cloned());
    let a = CscMatrix::from(all.iter().map(|r| r.iter()));
    let mut b = vec![wrench[0], wrench[1], wrench[2]];
    b.extend(std::iter::repeat_n(0.0, rows.len()));
    let p = CscMatrix::identity(k);
    let cones: [SupportedConeT<f64>; 2] = [ZeroConeT(3), NonnegativeConeT(rows.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("valid clarabel settings");
    let mut solver =
        DefaultSolver::new(&p, &vec![0.0; k], &a, &b, &cones, settings).map_err(|e| Failure::QpFailed {
            status: format!("{e:?}"),
        })?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = DVector::from_vec(solver.solution.x.clone());
            Ok(polish(G_Amu, wrench, &rows, x))
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Err(Failure::FrictionCone {
            link: mode.contacts[worst_index(&violation)].link,
        }),
        s => Err(Failure::QpFailed {
            status: format!("{s:?}"),
        }),
    }
}

/// Polish an interior-point solution of (32): take the inequality rows
/// `rows` (`r·f ≤ 0`) that are active at `x` (within `1e-4·(1 + |x|∞)`:
/// clarabel's default tolerances leave active rows only that close), and solve the equality
/// problem `min ½|f|²` s.t. `G f = w`, `r·f = 0` (active) exactly by the
/// least-norm solution. A row taken as active whose KKT multiplier comes out
/// negative (`f = −Gᵀλ − Σ μᵢ rᵢ` with `μᵢ < 0`: only nearly active at `x`, and
/// holding it at equality costs optimality) is released and the polish
/// repeated. The polished point is kept only if it satisfies every
/// constraint to round-off; otherwise `x` is returned as it is.
fn polish(G: &DMatrix<f64>, w: &Vector3<f64>, rows: &[Vec<f64>], x: DVector<f64>) -> DVector<f64> {
    let k = x.len();
    let scale = 1.0 + x.amax();
    let mut active: Vec<&Vec<f64>> = rows
        .iter()
        .filter(|r| r.iter().zip(x.iter()).map(|(a, b)| a * b).sum::<f64>() > -1e-4 * scale)
        .collect();
    loop {
        let m = 3 + active.len();
        let mut a = DMatrix::zeros(m, k);
        let mut b = DVector::zeros(m);
        for i in 0..3 {
            a.set_row(i, &G.row(i));
            b[i] = w[i];
        }
        for (j, r) in active.iter().enumerate() {
            for c in 0..k {
                a[(3 + j, c)] = r[c];
            }
        }
        let Ok(f) = a.clone().svd(true, true).solve(&b, 1e-12) else {
            return x;
        };
        // Multipliers: aᵀ [λ; μ] = −f in the least-squares sense.
        let Ok(mult) = a.transpose().svd(true, true).solve(&(-&f), 1e-12) else {
            return x;
        };
        let tol = 1e-9 * (1.0 + mult.amax());
        let negative = (0..active.len())
            .filter(|&j| mult[3 + j] < -tol)
            .min_by(|&i, &j| mult[3 + i].total_cmp(&mult[3 + j]));
        if let Some(j) = negative {
            active.remove(j);
            continue;
        }
        let eq_ok = (G * &f - w).norm() <= 1e-10 * (1.0 + w.norm());
        let ineq_ok = rows
            .iter()
            .all(|r| r.iter().zip(f.iter()).map(|(a, b)| a * b).sum::<f64>() <= 1e-12 * scale);
        return if eq_ok && ineq_ok && (&f - &x).amax() <= 1e-4 * scale {
            f
        } else {
            x
        };
    }
}

/// Per contact of `mode`: how far `f` is outside its friction constraints
/// (positive: violated), relative to `f_N`'s scale.
fn cone_violations(mode: &Mode, f: &DVector<f64>, mu_r: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(mode.contacts.len());
    let mut row = 0;
    for c in &mode.contacts {
        let f_n = f[row];
        let mut v = -f_n;
        if c.kind == ContactKind::Rolling {
            v = v.max(f[row + 1].abs() - mu_r * f_n);
            row += 2;
        } else {
            row += 1;
        }
        out.push(v);
    }
    out
}

/// Everything the kinematic pass stores for one step.
struct KinematicStep<J> {
    t: f64,
    state: HandObjectState,
    q_ddot: [f64; 3],
    theta_ddot: Vec<f64>,
    kin: Vec<ContactKinematics<J>>,
}

/// Scratch reused from instant to instant along a segment (one mode, so
/// every size stays the same): no allocation per instant for these.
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
}

/// Run the inverse problem over a segment in one mode.
///
/// `sides` gives each mode contact's side of its link (±1). Steps `k0..k1`
/// (global step indices, `t = k·dt`) are planned; `start` is the state at
/// `k0·dt`. The object follows `traj`. Returns every step's torque and the
/// state at `k1·dt`, or the first failure with its time.
#[allow(clippy::too_many_arguments)]
pub fn run_segment(
    model: &Model,
    settings: &PlannerSettings,
    mode: &Mode,
    sides: &[f64],
    traj: &RestToRest,
    k0: usize,
    k1: usize,
    start: &HandObjectState,
) -> Result<SegmentOutcome, TimedFailure> {
    // Jacobian rows on the stack when they fit (the same numbers either way).
    if model.n_joints <= StackRow::CAPACITY {
        run_segment_with::<StackRow>(model, settings, mode, sides, traj, k0, k1, start)
    } else {
        run_segment_with::<DVector<f64>>(model, settings, mode, sides, traj, k0, k1, start)
    }
}

/// [`run_segment`] with the contacts' Jacobian rows stored as `J`.
#[allow(clippy::too_many_arguments)]
fn run_segment_with<J: JacobianRow>(
    model: &Model,
    settings: &PlannerSettings,
    mode: &Mode,
    sides: &[f64],
    traj: &RestToRest,
    k0: usize,
    k1: usize,
    start: &HandObjectState,
) -> Result<SegmentOutcome, TimedFailure> {
    let dt = settings.dt_s;
    let links = mode.links();
    let mut state = start.clone();
    let mut pass1: Vec<KinematicStep<J>> = Vec::with_capacity(k1 - k0);
    let mut ws = Workspace {
        frames: Frames::default(),
        g: GraspMatrices::empty(),
        ma: DMatrix::zeros(0, 0),
        ma_inv: DMatrix::zeros(0, 0),
        coriolis: DMatrix::zeros(0, 0),
        ga: DVector::zeros(0),
        a: DMatrix::zeros(0, 0),
    };
    // The frames of `s` into `fr`, then the contacts' kinematics from them.
    let kin_of = |fr: &mut Frames, s: &HandObjectState| -> Vec<ContactKinematics<J>> {
        model.update_frames(fr, s.q, s.q_dot, &s.theta, &s.theta_dot);
        links
            .iter()
            .zip(sides)
            .map(|(&l, &side)| contact_kinematics_at(model, fr, l, side, s.q_dot, &s.theta_dot))
            .collect()
    };
    // A contact that starts the segment open by more than round-off (one
    // just made by a whole-arm touch, within `touch_tolerance_m`) has its gap
    // steered to zero along the segment's blend, rather than pulled shut at
    // the stabilisation's rate, which would jolt the hand; the others are
    // held closed by the stabilisation alone.
    // The start's kinematics serve the first step too (`ws.frames` holds its frames).
    let mut start_kin = Some(kin_of(&mut ws.frames, &state));
    let start_gaps: Vec<f64> = start_kin
        .iter()
        .flatten()
        .map(|c| if c.gap > OPEN_GAP { c.gap } else { 0.0 })
        .collect();
    let duration = (k1 - k0) as f64 * dt;
    let omega = settings.stabilisation_omega;
    let any_open = start_gaps.iter().any(|&d0| d0 != 0.0);
    let mut reference = vec![0.0; mode.k()];
    let fill_reference = |r: &mut [f64], t: f64| {
        let (s, s1, s2) = min_jerk_derivatives((t - k0 as f64 * dt) / duration);
        let (d, dd, ddd) = (1.0 - s, -s1 / duration, -s2 / (duration * duration));
        let mut row = 0;
        for (c, &d0) in mode.contacts.iter().zip(&start_gaps) {
            r[row] = d0 * (ddd + 2.0 * omega * dd + omega * omega * d);
            row += if c.kind == ContactKind::Rolling { 2 } else { 1 };
        }
    };
    // Pass 1: kinematics, (33), integration, geometry.
    for k in k0..k1 {
        let t = k as f64 * dt;
        let fail = |failure| TimedFailure { t, failure };
        let kin = start_kin.take().unwrap_or_else(|| kin_of(&mut ws.frames, &state));
        check_geometry_at(model, settings, &links, &kin, &ws.frames, &state.theta).map_err(fail)?;
        let next = traj.at_step(k + 1 - k0, k1 - k0);
        let q_ddot: [f64; 3] = std::array::from_fn(|i| (next[i] - state.q[i]) / (dt * dt) - state.q_dot[i] / dt);
        constraint_matrices_into(&mut ws.g, mode, &kin);
        if any_open {
            fill_reference(&mut reference, t);
        }
        let theta_ddot = joint_accelerations(settings, &ws.g, &reference, q_ddot, &state.theta_dot).map_err(fail)?;
        if theta_ddot.iter().any(|x| !x.is_finite()) {
            return Err(fail(Failure::NonFinite {
                stage: "joint accelerations (33)",
            }));
        }
        let mut nxt = state.clone();
        for ((v, x), a) in nxt.q_dot.iter_mut().zip(nxt.q.iter_mut()).zip(q_ddot) {
            *v += dt * a;
            *x += dt * *v;
        }
        for ((v, x), a) in nxt.theta_dot.iter_mut().zip(nxt.theta.iter_mut()).zip(&theta_ddot) {
            *v += dt * a;
            *x += dt * *v;
        }
        pass1.push(KinematicStep {
            t,
            state,
            q_ddot,
            theta_ddot,
            kin,
        });
        state = nxt;
    }
    let t_end = k1 as f64 * dt;
    let end_kin = kin_of(&mut ws.frames, &state);
    check_geometry_at(model, settings, &links, &end_kin, &ws.frames, &state.theta)
        .map_err(|failure| TimedFailure { t: t_end, failure })?;

    // Sliding directions: the sign of v_T once it is clear of round-off and
    // of the stabilisation's residual drift (a threshold relative to the
    // segment's largest slip speed, capped well below the speed at which a
    // forward simulation stops treating the contact as possibly sticking);
    // the first steps, at rest, take the sign the motion then takes. One
    // sign per contact for the whole segment (0 for rolling contacts).
    let mut sigma = vec![0.0; links.len()];
    for (i, c) in mode.contacts.iter().enumerate() {
        if c.kind != ContactKind::Sliding {
            continue;
        }
        let peak = pass1.iter().fold(0.0f64, |m, s| m.max(s.kin[i].v_t.abs()));
        let eps = (SLIP_REL * peak).clamp(SLIP_EPS, SLIP_EPS_MAX);
        // A slip speed inherited at the start (the previous segment's
        // stabilisation lag, up to a stick speed) decays before the motion
        // takes over: the direction is the one the motion then takes.
        let inherited = pass1.first().map_or(0.0, |s| s.kin[i].v_t.abs());
        let eps_start = if inherited <= INHERITED_SLIP_MAX {
            eps.max(inherited)
        } else {
            eps
        };
        let Some(first) = pass1.iter().position(|s| s.kin[i].v_t.abs() > eps_start) else {
            return Err(TimedFailure {
                t: k0 as f64 * dt,
                failure: Failure::NoSlip { link: c.link },
            });
        };
        let sign = pass1[first].kin[i].v_t.signum();
        if let Some((_, step)) = pass1
            .iter()
            .enumerate()
            .find(|(k, step)| step.kin[i].v_t * sign < -(if *k < first { eps_start } else { eps }))
        {
            return Err(TimedFailure {
                t: step.t,
                failure: Failure::SlidingReversal { link: c.link },
            });
        }
        sigma[i] = sign;
    }

    // Pass 2: conditions (22)–(28), forces (32), torques (13).
    let mu_r = settings.rolling_friction_margin * model.mu;
    let mo = model.object_mass_matrix();
    let go = model.object_gravity();
    let n = model.n_joints;
    let mut steps = Vec::with_capacity(pass1.len());
    let mut stats = SegmentStats {
        min_friction_margin: f64::INFINITY,
        min_principal_minor: f64::INFINITY,
        min_sigma: f64::INFINITY,
        max_gap: 0.0,
    };
    let (mut cost_sq, mut cost_pow) = (0.0, 0.0);
    for step in pass1 {
        let fail = |failure| TimedFailure { t: step.t, failure };
        let st = &step.state;
        grasp_matrices_into(&mut ws.g, mode, &step.kin, &sigma, model.mu);
        let g = &ws.g;
        model.update_frames(&mut ws.frames, st.q, st.q_dot, &st.theta, &st.theta_dot);
        model.mass_matrix_into(&ws.frames, &mut ws.ma);
        if ws.ma_inv.shape() == ws.ma.shape() {
            ws.ma_inv.copy_from(&ws.ma);
        } else {
            ws.ma_inv = ws.ma.clone();
        }
        if !ws.ma_inv.try_inverse_mut() {
            return Err(fail(Failure::NonFinite { stage: "Ma inverse" }));
        }
        let margins =
            check_conditions(model, mode, g, &ws.ma_inv, settings.rank_tolerance, &mut ws.a).map_err(|e| {
                fail(match e {
                    ConditionFailure::Counts => Failure::Counts,
                    ConditionFailure::Rank(matrix, sigma) => Failure::Rank { matrix, sigma },
                    ConditionFailure::NotPMatrix(min_minor) => Failure::NotPMatrix { min_minor },
                })
            })?;
        let wrench = mo * Vector3::from(step.q_ddot) - go;
        let f = contact_forces(mode, &g.G_Amu, &wrench, mu_r).map_err(fail)?;
        model.bias_torques_into(&ws.frames, &st.theta_dot, &mut ws.coriolis, &mut ws.ga);
        // τ = Ma θ̈ + J_Aμᵀ f + ga (13), each product summed in the order nalgebra's use.
        let k = f.len();
        let tau: Vec<f64> = (0..n)
            .map(|i| {
                let mut m_a = ws.ma[(i, 0)] * step.theta_ddot[0];
                for j in 1..n {
                    m_a += ws.ma[(i, j)] * step.theta_ddot[j];
                }
                let mut j_f = g.J_Amu[(0, i)] * f[0];
                for r in 1..k {
                    j_f += g.J_Amu[(r, i)] * f[r];
                }
                m_a + j_f + ws.ga[i]
            })
            .collect();
        if tau.iter().any(|x| !x.is_finite()) {
            return Err(fail(Failure::NonFinite { stage: "torques (13)" }));
        }
        // Record.
        let mut contacts = Vec::with_capacity(mode.contacts.len());
        let mut row = 0;
        for ((c, kc), s) in mode.contacts.iter().zip(&step.kin).zip(&sigma) {
            let f_n = f[row];
            let f_t = match c.kind {
                ContactKind::Rolling => {
                    let f_t = f[row + 1];
                    row += 2;
                    if f_n > 0.0 {
                        stats.min_friction_margin = stats.min_friction_margin.min(1.0 - f_t.abs() / (model.mu * f_n));
                    }
                    f_t
                }
                ContactKind::Sliding => {
                    row += 1;
                    -model.mu * s * f_n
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
        stats.min_principal_minor = stats.min_principal_minor.min(margins.pmatrix.min_minor);
        stats.min_sigma = stats.min_sigma.min(
            margins
                .sigma_J_A
                .min(margins.sigma_J_Amu)
                .min(margins.sigma_G_A)
                .min(margins.sigma_G_Amu),
        );
        let tau_v = DVectorView::from_slice(&tau, n);
        cost_sq += tau_v.norm_squared() * dt;
        cost_pow += tau_v.dot(&DVectorView::from_slice(&st.theta_dot, n)).abs() * dt;
        steps.push(StepRecord {
            t: step.t,
            state: step.state,
            q_ddot: step.q_ddot,
            theta_ddot: step.theta_ddot,
            tau,
            contacts,
        });
    }
    Ok(SegmentOutcome {
        steps,
        end: state,
        cost_tau_squared: cost_sq,
        cost_abs_power: cost_pow,
        stats,
    })
}

/// Label of a contact, for messages: `R1`, `S2.1`, …
pub fn contact_label(model: &Model, c: &ContactForce) -> String {
    contact_token(model, c.link, c.kind)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fixed-size pseudo-inverse step of (33) gives the same bits as the
    /// dynamic one, on full-rank and rank-deficient matrices.
    #[test]
    fn fixed_size_pseudo_inverse_step_matches_dynamic() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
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
