//! The forward hybrid dynamics at one instant: the acceleration-level
//! contact LCP, solved with Lemke's method, and the paper's `A` (21) for the
//! realised contact mode.
//!
//! Stages of [`Forward::instant`] (a recipe, in order; each is one function
//! of [`Forward`], named here):
//! 1. `solve_free_motion`: `M = diag(Mo, Ma(θ))` and the free generalised
//!    force `F₀ = [go; τ − ga(θ, θ̇)]` of (12), (13) (`assemble_dynamics`),
//!    the block Cholesky factor of `M` and `ẍ₀ = M⁻¹ F₀`. Readable version:
//!    [`Model::equations_of_motion`].
//! 2. `detect_contacts`: every link and the palm whose gap is at most the
//!    activation gap becomes a contact, with its frame ([`crate::contact`]:
//!    `G`, `J`, the relative velocities (15) and the velocity-product terms
//!    `b` of (20)).
//! 3. `classify`: a contact whose relative tangential velocity is at most
//!    [`ForwardOptions::stick_velocity_m_s`] (or that the caller forces) is a
//!    *stick candidate*, with unknowns `f_N, f_T⁺, f_T⁻, λ`; any other is
//!    *sliding* with `f_T = −μ f_N sgn(v_T)` (9)–(11) and the single unknown
//!    `f_N` ([`LcpKind`]).
//! 4. `contact_columns`, `delassus_into`, `build_lcp`: with
//!    `W_N = [G_N; −J_Nᵀ]`, `W_T = [G_T; −J_Tᵀ]`, `Y = M⁻¹ W`, the Delassus
//!    matrix `D = Wᵀ Y` and `ẍ = ẍ₀ + M⁻¹ Σ W f`, the relative accelerations
//!    `a_N = W_Nᵀẍ + b_N`, `a_T = W_Tᵀẍ + b_T` (20) give the LCP
//!    `w = 𝕄 z + 𝕢`, `z ≥ 0, w ≥ 0, zᵀw = 0`, rows per stick candidate
//!    `w_N = a_N + s_N`, `w_T⁺ = λ + a_T + s_T`, `w_T⁻ = λ − a_T − s_T`,
//!    `w_λ = μ f_N − f_T⁺ − f_T⁻`, and per sliding contact `w_N = a_N + s_N`,
//!    with the stabilisation `s_N = 2ω v_N + ω² d` (Baumgarte) and
//!    `s_T = β v_T`, both zero when switched off. Readable version:
//!    [`contact_lcp`].
//! 5. `solve_lcp`: [`Lemke::solve`]; with [`Forward::set_warm_start`] (the
//!    rollout) first [`Lemke::solve_warm_in_place`] from the support of the
//!    previous instant's solution.
//! 6. `extract_forces`, `accelerations_into`, `relative_accelerations`,
//!    `contact_results_into`: forces, accelerations and each contact's
//!    mode: separated (`f_N ≈ 0`), sliding (`λ > 0`: sliding starts in the
//!    direction the LCP picks; or already sliding), otherwise rolling.
//! 7. `realised_pmatrix`: the paper's `A = [G_Aᵀ, −J_A] M⁻¹ [G_Aμᵀ, −J_Aμ]ᵀ`
//!    (21) over the non-separated contacts (rolling: `N` and `T` rows/columns;
//!    sliding: the `N` row and the column `W_N − μ sgn(v_T) W_T`) from `D`
//!    ([`a_matrix_from_delassus`]; readable version [`a_matrix`] of
//!    [`mode_matrices`]), tested by [`pmatrix_certified`] (for `k ≤ 6`: every
//!    principal minor by Schur complements, certified, with the exhaustive
//!    LU test deciding any doubtful case; the same decision as
//!    [`pmatrix_test`]), else [`pmatrix_test`].

use nalgebra::{DMatrix, DVector};

use crate::contact::{
    ContactBody, ContactFrame, ContactScratch, GapGeometry, all_bodies, contact_frame_rotated, segment_gap_rotated,
};
use crate::jet::Real;
use crate::lemke::{LcpStatus, Lemke, SolvePath};
#[cfg(doc)]
use crate::pmatrix::pmatrix_test;
use crate::pmatrix::{AUTO_EXHAUSTIVE_MAX_N, PMatrixReport, pmatrix_certified, pmatrix_small_certified};
use crate::world::{ChainPose, Model, perp, sub};
use wholearm_formats::mode::{ContactKind, ModeBody, ModeLabel, ModeToken};
use wholearm_formats::plan::State;
use wholearm_formats::scenario::{LinkRef, Scenario};

/// The mode a contact is in, as the LCP solution says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactMode {
    /// `f_N = 0`: the bodies are apart or separating.
    Separated,
    /// Relative tangential velocity and acceleration zero, `|f_T| ≤ μ f_N`.
    Rolling,
    /// Sliding with `v_T > 0` (object moves along `+T` relative to the link),
    /// `f_T = −μ f_N`.
    SlidingPositive,
    /// Sliding with `v_T < 0`, `f_T = +μ f_N`.
    SlidingNegative,
}

impl ContactMode {
    /// Rolling or sliding, or `None` when separated.
    pub fn kind(self) -> Option<ContactKind> {
        match self {
            ContactMode::Separated => None,
            ContactMode::Rolling => Some(ContactKind::Rolling),
            ContactMode::SlidingPositive | ContactMode::SlidingNegative => Some(ContactKind::Sliding),
        }
    }

    /// `+1` sliding positive, `−1` sliding negative, `0` otherwise.
    pub fn sign(self) -> f64 {
        match self {
            ContactMode::SlidingPositive => 1.0,
            ContactMode::SlidingNegative => -1.0,
            _ => 0.0,
        }
    }
}

/// Default of [`ForwardOptions::stick_velocity_m_s`] and
/// [`crate::VerifySettings::stick_velocity_m_s`]: a contact whose relative
/// tangential speed is at most this is a stick candidate, m/s.
pub const STICK_VELOCITY_M_S: f64 = 1e-5;

/// Default of [`ForwardOptions::mode_tolerance`] and
/// [`crate::VerifySettings::mode_tolerance`] (relative).
pub const MODE_TOLERANCE: f64 = 1e-9;

/// Margin of the cheap contact pre-filter of stage 2 (`detect_contacts`),
/// m: a body whose gap (or a lower bound of it) exceeds the activation gap
/// by more than this is no contact, and no frame is computed for it. Far
/// larger than any gap a step can close; it also bounds how far from the
/// object a link's candidate contact point can lie (`surely_open`).
pub const PREFILTER_MARGIN_M: f64 = 0.05;

/// Margin of the plain-gap rejection of predicted contacts, m: a body whose
/// plain gap plus predicted closing exceeds the activation gap by more than
/// this is rejected without its full frame. Far above round-off: the
/// frame's gap and normal velocity agree with the plain ones to round-off,
/// so the frame's own test would reject it as well.
pub const PLAIN_GAP_MARGIN_M: f64 = 1e-9;

/// Relative slack on the speed bound of `surely_open` (rounding of the bound).
const SPEED_BOUND_SLACK: f64 = 1e-6;

/// Absolute slack of `surely_open` beyond [`PLAIN_GAP_MARGIN_M`], m
/// (rounding of its lower bounds of the gap).
const SURELY_OPEN_SLACK_M: f64 = 1e-12;

/// Options of the forward LCP. Defaults ([`Default`]) are those of an exact
/// instant: no stabilisation.
#[derive(Debug, Clone, PartialEq)]
pub struct ForwardOptions {
    /// Natural frequency ω of the critically damped gap stabilisation
    /// `s_N = 2ω v_N + ω² d`, rad/s; 0 switches it off [0].
    pub gap_omega_rad_s: f64,
    /// Gain β of the tangential slip-velocity stabilisation of stick
    /// candidates `s_T = β v_T`, 1/s; 0 switches it off [0]. The rollout uses
    /// `1/h` (a residual slip is stopped within one step if friction allows).
    pub slip_gain_per_s: f64,
    /// A link or the palm with gap `d ≤` this is a contact, m [1e-4].
    pub activation_gap_m: f64,
    /// Contacts with `|v_T| ≤` this are stick candidates, m/s [1e-5].
    pub stick_velocity_m_s: f64,
    /// Relative tolerance of the mode decision from the LCP solution: a
    /// contact is separated when `f_N ≤ tol·(1 + max f_N)` and starts to slide
    /// when `λ > tol·(1 + max |a|)` [1e-9].
    pub mode_tolerance: f64,
    /// Form `A` (21) of the realised mode and test the P-matrix property [true].
    pub check_pmatrix: bool,
    /// Step `h` of the rollout, s, for the open-gap rule of the gap
    /// stabilisation; 0 switches the rule off [0]. An *open* contact (gap
    /// above [`CLOSED_GAP_M`], and no normal force at the previous instant
    /// of a warm-started rollout, [`Forward::set_warm_start`]; a contact that
    /// carries force is a persistent one, its gap held by the Baumgarte law
    /// alone, as before) whose Baumgarte term `2ω v_N + ω² d` is
    /// negative (it approaches faster than the critically damped closing)
    /// would otherwise be pulled shut across its gap: a force before the
    /// bodies meet. With the rule it gets `s_N = max(2ω v_N + ω² d,
    /// (d + h v_N)/h²)` instead, so the LCP pushes only when the motion
    /// would close the gap within the step (`d + h v_N + h² a_N < 0`), and
    /// then by the softer of the two laws (Baumgarte, or meeting exactly at
    /// the end of the step).
    pub open_gap_step_s: f64,
}

/// A contact whose gap is at most this is *closed* and its gap held by the
/// Baumgarte stabilisation alone; above it, the open-gap rule of
/// [`ForwardOptions::open_gap_step_s`] applies, m. A planned closed contact
/// sits within round-off of zero gap (the planner closes whole-arm touches to
/// 1 nm); 0.1 µm is far below any gap that a drift of the rollout opens.
pub const CLOSED_GAP_M: f64 = 1e-7;

impl Default for ForwardOptions {
    fn default() -> Self {
        ForwardOptions {
            gap_omega_rad_s: 0.0,
            slip_gain_per_s: 0.0,
            activation_gap_m: wholearm_formats::scenario::CONTACT_ACTIVATION_GAP_M,
            stick_velocity_m_s: STICK_VELOCITY_M_S,
            mode_tolerance: MODE_TOLERANCE,
            check_pmatrix: true,
            open_gap_step_s: 0.0,
        }
    }
}

/// One contact in the solution of an instant.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ContactResult {
    /// Finger index, 0-based (`None` for the palm).
    pub finger: Option<usize>,
    /// Link index, 0-based (`None` for the palm).
    pub link: Option<usize>,
    /// The mode from the LCP solution.
    pub mode: ContactMode,
    /// Normal force on the object along `N`, N.
    pub f_n: f64,
    /// Tangential force on the object along `T`, N.
    pub f_t: f64,
    /// Contact point on the object, world frame, m.
    pub point_m: [f64; 2],
    /// Inward normal `N` of the object.
    pub normal: [f64; 2],
    /// Signed gap, m.
    pub gap_m: f64,
    /// Relative normal velocity (object minus link), m/s.
    pub v_n: f64,
    /// Relative tangential velocity, m/s.
    pub v_t: f64,
    /// Relative normal acceleration `a_N` (20), without stabilisation, m/s².
    pub a_n: f64,
    /// Relative tangential acceleration `a_T` of the material points, m/s².
    pub a_t: f64,
}

/// The result of one forward instant.
#[derive(Debug, Clone)]
pub struct InstantResult {
    /// Object acceleration `q̈ = (ẍ, z̈, φ̈)`.
    pub object_acceleration: [f64; 3],
    /// Joint accelerations `θ̈` (`nθ`), rad/s².
    pub joint_accelerations: Vec<f64>,
    /// Every contact that took part in the LCP, in (finger, link) order, palm last.
    pub contacts: Vec<ContactResult>,
    /// Status of the LCP solve (`Solved` when there are no contacts).
    pub status: LcpStatus,
    /// Which path of the solver produced the solution.
    pub path: SolvePath,
    /// Size of the LCP.
    pub lcp_size: usize,
    /// The P-matrix test of `A` (21) for the realised mode; `None` when not
    /// asked for or when no contact is closed.
    pub pmatrix: Option<PMatrixReport>,
    /// Mode label of the realised mode (see [`mode_label`]).
    pub mode: ModeLabel,
    /// Delassus matrix `D = Wᵀ M⁻¹ W` of the contacts (`2nc × 2nc`; rows and
    /// columns `N, T` per contact in the order of `contacts`), for
    /// [`a_matrix_from_delassus`] with other modes.
    pub delassus: DMatrix<f64>,
}

impl InstantResult {
    /// A result with empty storage, to be filled by [`Forward::instant_into`].
    pub fn empty() -> Self {
        InstantResult {
            object_acceleration: [0.0; 3],
            joint_accelerations: Vec::new(),
            contacts: Vec::new(),
            status: LcpStatus::Solved,
            path: SolvePath::Trivial,
            lcp_size: 0,
            pmatrix: None,
            mode: ModeLabel::new(),
            delassus: DMatrix::zeros(0, 0),
        }
    }
}

/// How the caller wants a body's tangential behaviour treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TangentialHint {
    /// Decide from `|v_T|` ([`ForwardOptions::stick_velocity_m_s`]).
    Auto,
    /// Treat as a stick candidate regardless of `v_T` (a sliding contact whose
    /// slip velocity would reverse within the step).
    Stick,
}

/// The mode label of a set of contacts ([`wholearm_formats::mode`]): in
/// (finger, link) order, each closed contact gives its kind and body (a palm
/// contact last); separated contacts give nothing. Examples: `R1R2`, `S1R2`,
/// `S1.1S1R2`, `RP`; no closed contact is `-`.
pub fn mode_label(model: &Model, contacts: &[ContactResult]) -> ModeLabel {
    let mut label = ModeLabel::new();
    mode_label_into(model, contacts, &mut label);
    label
}

/// [`mode_label`] into `label` (cleared first, its storage kept).
fn mode_label_into(model: &Model, contacts: &[ContactResult], label: &mut ModeLabel) {
    label.clear();
    for c in contacts {
        let Some(kind) = c.mode.kind() else {
            continue;
        };
        let body = match (c.finger, c.link) {
            (Some(finger), Some(link)) => {
                ModeBody::of_link(LinkRef { finger, link }, model.fingers[finger].links.len())
            }
            _ => ModeBody::Palm,
        };
        label.push(ModeToken { kind, body });
    }
}

/// How a contact enters the LCP: a stick candidate (unknowns `f_N, f_T⁺,
/// f_T⁻, λ`) or sliding with `sgn(v_T) = σ` (unknown `f_N`,
/// `f_T = −μ σ f_N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LcpKind {
    /// A stick candidate: `f_N, f_T⁺, f_T⁻, λ`.
    Stick,
    /// Sliding with `σ = sgn(v_T)` (`+1` or `−1`): `f_N`.
    Slide(i8),
}

impl LcpKind {
    /// Number of LCP variables of the contact.
    fn n_vars(self) -> usize {
        match self {
            LcpKind::Stick => 4,
            LcpKind::Slide(_) => 1,
        }
    }

    /// The generalised-force effect of variable `v` of contact `cj` as a
    /// combination of Delassus columns (`2cj`: `f_N`, `2cj + 1`: `f_T`):
    /// `(terms, count)`. Stick: `f_N → N`, `f_T⁺ → +T`, `f_T⁻ → −T`, `λ` no
    /// column; sliding: `f_N → N − μσ T`.
    fn force_columns(self, cj: usize, v: usize, mu: f64) -> ([(usize, f64); 2], usize) {
        match (self, v) {
            (LcpKind::Stick, 0) => ([(2 * cj, 1.0), (0, 0.0)], 1),
            (LcpKind::Stick, 1) => ([(2 * cj + 1, 1.0), (0, 0.0)], 1),
            (LcpKind::Stick, 2) => ([(2 * cj + 1, -1.0), (0, 0.0)], 1),
            (LcpKind::Stick, _) => ([(0, 0.0), (0, 0.0)], 0),
            (LcpKind::Slide(sg), _) => ([(2 * cj, 1.0), (2 * cj + 1, -mu * sg as f64)], 2),
        }
    }
}

/// The stabilisation terms of a contact's LCP rows: `s_N = 2ω v_N + ω² d`
/// (critically damped gap, Baumgarte), for an open contact no less than the
/// gap's closing within the step, `(d + h v_N)/h²`
/// ([`ForwardOptions::open_gap_step_s`]), and `s_T = β v_T` (slip
/// velocity), in m/s²; all zero with the default options.
fn stabilisation(opts: &ForwardOptions, fr: &ContactFrame, carried: bool) -> (f64, f64) {
    let mut sN = opts.gap_omega_rad_s * (2.0 * fr.v_N + opts.gap_omega_rad_s * fr.gap);
    let h = opts.open_gap_step_s;
    if h > 0.0 && !carried && fr.gap > CLOSED_GAP_M && sN < 0.0 {
        sN = sN.max((fr.gap + h * fr.v_N) / (h * h));
    }
    let sT = opts.slip_gain_per_s * fr.v_T;
    (sN, sT)
}

/// `xᵀ y` over the object rows `0..3` and the rows `a..e`, in row order:
/// for two columns of `W` or `Y = M⁻¹ W` that are zero elsewhere (the exact
/// zeros left out).
fn dot_object_and_rows(x: &[f64], y: &[f64], a: usize, e: usize) -> f64 {
    let mut s = x[..3].iter().zip(&y[..3]).map(|(u, v)| u * v).sum::<f64>();
    for i in a..e {
        s += x[i] * y[i];
    }
    s
}

/// Reusable workspace of the forward dynamics for one model.
#[derive(Debug, Clone)]
pub struct Forward {
    /// The model.
    pub model: Model,
    bodies: Vec<ContactBody>,
    frames: Vec<ContactFrame>,
    active: Vec<(usize, LcpKind)>,
    poses: Vec<ChainPose>,
    scratch: ContactScratch,
    M: DMatrix<f64>,
    bias: DVector<f64>,
    lemke: Lemke,
    /// Cholesky factor `L` of `M` (`n × n`, row-major, lower triangle).
    chol: Vec<f64>,
    /// `ẍ₀ = M⁻¹ F₀`.
    x0: Vec<f64>,
    /// Columns of `W` (`n` each, `2nc` of them).
    w_cols: Vec<f64>,
    /// Columns of `Y = M⁻¹ W`.
    y_cols: Vec<f64>,
    /// `Wᵀ ẍ₀`.
    a_free: Vec<f64>,
    /// First LCP variable of each contact.
    var0: Vec<usize>,
    /// The LCP matrix and vector (reused while the size stays).
    lcp_m: DMatrix<f64>,
    lcp_q: DVector<f64>,
    /// The LCP solution `z` (clamped at 0).
    z: Vec<f64>,
    /// Forces `(f_N, f_T)` per contact.
    f: Vec<f64>,
    /// Relative accelerations `Wᵀ ẍ` per contact.
    a_rel: Vec<f64>,
    /// Radius of the object's bounding circle, `max(a, b)`, m.
    bounding_radius: f64,
    /// Block structure of `M = diag(Mo, Ma)` (`Mo` diagonal, `Ma` block
    /// diagonal by finger): first and one-past-last index of each row's block.
    block_lo: Vec<usize>,
    block_hi: Vec<usize>,
    /// Warm-start the LCP from the previous instant's solution (see
    /// [`Forward::set_warm_start`]).
    warm_start: bool,
    /// Per body: its kind and the support of its LCP variables (bit `v` set
    /// when variable `v` of its block was positive) in the last solved
    /// instant, `None` if it was no contact then or that LCP failed.
    history: Vec<Option<(LcpKind, u8)>>,
    /// The support guess of the warm start (length of the LCP).
    guess: Vec<bool>,
    /// Per body: whether it was a contact at the last instant (its frame is
    /// then computed directly, without the plain gap first; the same
    /// decision, see [`Forward::detect_contacts`]).
    was_active: Vec<bool>,
    /// Per contact: the rows `lo..hi` of its finger's joints (empty for the
    /// palm). Its columns of `W` and `Y = M⁻¹ W` are zero outside the
    /// object rows `0..3` and these.
    hand_rows: Vec<(usize, usize)>,
    /// `M⁻¹ W f` (`n`).
    acc: Vec<f64>,
}

/// A state by reference: `q, q̇` (3 each), `θ, θ̇` (`nθ` each).
#[derive(Debug, Clone, Copy)]
pub struct StateRef<'a> {
    /// Object pose.
    pub q: &'a [f64; 3],
    /// Object velocity.
    pub qd: &'a [f64; 3],
    /// Joint angles.
    pub theta: &'a [f64],
    /// Joint velocities.
    pub theta_dot: &'a [f64],
}

impl<'a> StateRef<'a> {
    /// View a plan-file state.
    pub fn of(s: &'a State) -> Self {
        StateRef {
            q: &s.object,
            qd: &s.object_velocity,
            theta: &s.joint_angles_rad,
            theta_dot: &s.joint_velocities_rad_s,
        }
    }
}

impl Forward {
    /// A workspace for `model`.
    pub fn new(model: Model) -> Self {
        let bodies = all_bodies(&model);
        let bodies_len = bodies.len();
        let n = model.n_dof();
        let (mut block_lo, mut block_hi): (Vec<usize>, Vec<usize>) = (0..3).map(|i| (i, i + 1)).unzip();
        for chain in &model.fingers {
            let (a, b) = (3 + chain.offset, 3 + chain.offset + chain.links.len());
            block_lo.extend(std::iter::repeat_n(a, b - a));
            block_hi.extend(std::iter::repeat_n(b, b - a));
        }
        let frames = bodies.iter().map(|_| ContactFrame::empty(model.n_joints)).collect();
        Forward {
            bodies,
            frames,
            active: Vec::new(),
            poses: Vec::new(),
            scratch: ContactScratch::default(),
            M: DMatrix::zeros(n, n),
            bias: DVector::zeros(n),
            lemke: Lemke::new(4 * (model.n_joints + 1)),
            chol: vec![0.0; n * n],
            x0: vec![0.0; n],
            w_cols: Vec::new(),
            y_cols: Vec::new(),
            a_free: Vec::new(),
            var0: Vec::new(),
            lcp_m: DMatrix::zeros(0, 0),
            lcp_q: DVector::zeros(0),
            z: Vec::new(),
            f: Vec::new(),
            a_rel: Vec::new(),
            bounding_radius: model.object.a.max(model.object.b),
            block_lo,
            block_hi,
            warm_start: false,
            history: vec![None; bodies_len],
            guess: Vec::new(),
            was_active: vec![false; bodies_len],
            hand_rows: Vec::new(),
            acc: Vec::new(),
            model,
        }
    }

    /// Warm-start each contact LCP from the solution of the previous instant
    /// of this workspace [off]: the support of each contact's variables,
    /// for the contacts that were contacts of the same kind (stick candidate
    /// or sliding in the same direction) then (others: guessed separated),
    /// is tried first with [`Lemke::solve_warm_in_place`], which accepts it
    /// only if it passes the full solution check and else runs Lemke as
    /// usual. With it on, an instant's result depends on the instants before
    /// it (deterministically); where the contact LCP has several solutions
    /// the previous instant's mode persists while it stays one of them.
    /// The rollout ([`crate::verifier::rollout`]) turns it on.
    pub fn set_warm_start(&mut self, on: bool) {
        self.warm_start = on;
        self.history.fill(None);
    }

    /// Fill `self.guess` for the current contacts from `self.history`;
    /// false if nothing is guessed positive.
    fn fill_guess(&mut self) -> bool {
        self.guess.clear();
        let mut any = false;
        for &(i, kind) in &self.active {
            let nv = kind.n_vars();
            let bits = match self.history[i] {
                Some((k, bits)) if k == kind => bits,
                _ => 0,
            };
            any |= bits != 0;
            self.guess.extend((0..nv).map(|v| bits & (1 << v) != 0));
        }
        any
    }

    /// Record the supports of the solution `z` (or forget everything when
    /// `solved` is false) for the next instant's warm start.
    fn record_history(&mut self, solved: bool) {
        self.history.fill(None);
        if !solved {
            return;
        }
        for (ci, &(i, kind)) in self.active.iter().enumerate() {
            let nv = kind.n_vars();
            let r0 = self.var0[ci];
            let bits = (0..nv).fold(0u8, |b, v| if self.z[r0 + v] > 0.0 { b | (1 << v) } else { b });
            self.history[i] = Some((kind, bits));
        }
    }

    /// The bodies in label order (links by finger and link, then the palm);
    /// `hints` passed to [`Forward::instant`] are indexed like this list.
    pub fn bodies(&self) -> &[ContactBody] {
        &self.bodies
    }

    /// The last instant's mass matrix `M = diag(Mo, Ma(θ))` (12), (13)
    /// (`n × n`, `n = 3 + nθ`). This and the accessors below describe the
    /// last instant that got past stage 1 (whose status is not
    /// [`LcpStatus::NonFinite`] from a singular `M`).
    pub fn mass_matrix(&self) -> &DMatrix<f64> {
        &self.M
    }

    /// The last instant's free acceleration `ẍ₀ = M⁻¹ F₀` (`n`): the motion
    /// without contact forces.
    pub fn free_acceleration(&self) -> &[f64] {
        &self.x0
    }

    /// The last instant's contacts: their frames and how they entered the
    /// LCP, in the order of [`InstantResult::contacts`].
    pub fn contacts(&self) -> impl Iterator<Item = (&ContactFrame, LcpKind)> {
        self.active.iter().map(|&(i, kind)| (&self.frames[i], kind))
    }

    /// The last instant's contact LCP `(𝕄, 𝕢)` (`m × m`, `m`; see
    /// [`contact_lcp`]).
    pub fn lcp(&self) -> (&DMatrix<f64>, &DVector<f64>) {
        (&self.lcp_m, &self.lcp_q)
    }

    /// The forward LCP at state `s` under joint torques `tau` (`nθ`, N·m),
    /// stages 1–7 of the module doc. `hints`: one per body of
    /// [`Forward::bodies`], or empty for all [`TangentialHint::Auto`].
    /// `predict_s`: when `Some(h)`, a body also becomes a contact if its gap
    /// would close within `h` at the current normal velocity.
    pub fn instant(
        &mut self,
        s: StateRef<'_>,
        tau: &[f64],
        opts: &ForwardOptions,
        hints: &[TangentialHint],
        predict_s: Option<f64>,
    ) -> InstantResult {
        let mut out = InstantResult::empty();
        self.instant_into(s, tau, opts, hints, predict_s, &mut out);
        out
    }

    /// [`Forward::instant`] into `out`, reusing its storage (the rollout's
    /// loop allocates nothing once the sizes settle). Every field of `out` is
    /// overwritten. The body is the recipe of the module doc, one stage
    /// function per step.
    pub fn instant_into(
        &mut self,
        s: StateRef<'_>,
        tau: &[f64],
        opts: &ForwardOptions,
        hints: &[TangentialHint],
        predict_s: Option<f64>,
        out: &mut InstantResult,
    ) {
        // 1. Dynamics (12), (13): M, F₀ and ẍ₀ = M⁻¹ F₀.
        if !self.solve_free_motion(s, tau) {
            self.history.fill(None);
            Self::failed_into(LcpStatus::NonFinite, self.model.n_joints, out);
            return;
        }
        // 2. Contacts and their frames (15), (20).
        self.detect_contacts(s, opts, predict_s);
        // 3. Stick candidates and sliding contacts.
        self.classify(opts, hints);
        // 4. W, Y = M⁻¹ W, the Delassus matrix and the contact LCP.
        self.contact_columns();
        self.delassus_into(&mut out.delassus);
        self.build_lcp(opts, &out.delassus);
        // 5. Lemke.
        let (status, path) = self.solve_lcp();
        // 6. Forces, accelerations, modes.
        self.extract_forces();
        self.accelerations_into(out);
        self.relative_accelerations(&out.delassus);
        self.contact_results_into(opts, &mut out.contacts);
        // 7. A (21) of the realised mode and its P-matrix test (28).
        out.pmatrix = realised_pmatrix(opts, &out.contacts, &out.delassus, self.model.mu);
        mode_label_into(&self.model, &out.contacts, &mut out.mode);
        out.status = status;
        out.path = path;
        out.lcp_size = self.lcp_q.len();
    }

    fn failed_into(status: LcpStatus, nj: usize, out: &mut InstantResult) {
        out.object_acceleration = [f64::NAN; 3];
        out.joint_accelerations.clear();
        out.joint_accelerations.resize(nj, f64::NAN);
        out.contacts.clear();
        out.status = status;
        out.path = SolvePath::None;
        out.lcp_size = 0;
        out.pmatrix = None;
        out.mode.clear();
        out.delassus = DMatrix::zeros(0, 0);
    }

    /// Stage 1: `M`, `F₀` ([`Forward::assemble_dynamics`]), the block
    /// Cholesky factor of `M` into `self.chol` and the free acceleration
    /// `ẍ₀ = M⁻¹ F₀` (`n = 3 + nθ`) into `self.x0`. False when `M` is not
    /// positive definite (or NaN). The readable version:
    /// [`Model::equations_of_motion`] and a dense Cholesky solve.
    fn solve_free_motion(&mut self, s: StateRef<'_>, tau: &[f64]) -> bool {
        self.assemble_dynamics(s, tau);
        if !cholesky(&self.M, &self.block_lo, &self.block_hi, &mut self.chol) {
            return false;
        }
        self.x0.copy_from_slice(self.bias.as_slice());
        chol_solve(&self.chol, &self.block_lo, &self.block_hi, &mut self.x0);
        true
    }

    /// Stage 3: each contact a stick candidate (a [`TangentialHint::Stick`]
    /// or `|v_T| ≤` [`ForwardOptions::stick_velocity_m_s`]) or sliding in the
    /// direction of `v_T`.
    fn classify(&mut self, opts: &ForwardOptions, hints: &[TangentialHint]) {
        for (i, kind) in self.active.iter_mut() {
            let fr = &self.frames[*i];
            let hint = hints.get(*i).copied().unwrap_or(TangentialHint::Auto);
            *kind = if hint == TangentialHint::Stick || fr.v_T.abs() <= opts.stick_velocity_m_s {
                LcpKind::Stick
            } else {
                LcpKind::Slide(if fr.v_T > 0.0 { 1 } else { -1 })
            };
        }
    }

    /// Stage 4a: the columns `W_N = [G_N; −J_Nᵀ]`, `W_T = [G_T; −J_Tᵀ]` of
    /// each contact (`n` each, `2nc` of them) into `self.w_cols`, the rows of
    /// its finger into `self.hand_rows`, and `Y = M⁻¹ W` into `self.y_cols`
    /// (only the rows where a column can be nonzero are solved).
    fn contact_columns(&mut self) {
        let n = self.model.n_dof();
        let nj = self.model.n_joints;
        let nw = 2 * self.active.len();
        // Every entry is written below: no clearing.
        self.w_cols.resize(n * nw, 0.0);
        self.y_cols.resize(n * nw, 0.0);
        self.hand_rows.clear();
        for (ci, (i, _)) in self.active.iter().enumerate() {
            let fr = &self.frames[*i];
            self.hand_rows.push(match fr.body {
                ContactBody::Link { finger, .. } => {
                    let chain = &self.model.fingers[finger];
                    (3 + chain.offset, 3 + chain.offset + chain.links.len())
                }
                ContactBody::Palm => (3, 3),
            });
            let (wn, wt) = self.w_cols[2 * ci * n..(2 * ci + 2) * n].split_at_mut(n);
            wn[..3].copy_from_slice(&fr.G_N);
            wt[..3].copy_from_slice(&fr.G_T);
            for j in 0..nj {
                wn[3 + j] = -fr.J_N[j];
                wt[3 + j] = -fr.J_T[j];
            }
        }
        self.y_cols.copy_from_slice(&self.w_cols);
        for (ci, y) in self.y_cols.chunks_exact_mut(2 * n).enumerate() {
            let (a, e) = self.hand_rows[ci];
            let (yn, yt) = y.split_at_mut(n);
            chol_solve_part2(&self.chol, &self.block_lo, &self.block_hi, yn, yt, a, e);
        }
    }

    /// Stage 4b: the Delassus matrix `D = Wᵀ M⁻¹ W = Wᵀ Y` (`2nc × 2nc`;
    /// rows `a_N, a_T`, columns `f_N, f_T` per contact) into `delassus` and
    /// the free relative accelerations `Wᵀ ẍ₀` into `self.a_free`.
    fn delassus_into(&mut self, delassus: &mut DMatrix<f64>) {
        let n = self.model.n_dof();
        let nw = 2 * self.active.len();
        if delassus.shape() != (nw, nw) {
            *delassus = DMatrix::zeros(nw, nw);
        }
        // (`nw.max(1)`: no contact, no columns.)
        let dm = delassus.as_mut_slice();
        for (c, (dcol, y)) in dm
            .chunks_exact_mut(nw.max(1))
            .zip(self.y_cols.chunks_exact(n))
            .enumerate()
        {
            let (ca, ce) = self.hand_rows[c / 2];
            for (r, (dv, w)) in dcol.iter_mut().zip(self.w_cols.chunks_exact(n)).enumerate() {
                let (ra, re) = self.hand_rows[r / 2];
                *dv = dot_object_and_rows(w, y, ca.max(ra), ce.min(re));
            }
        }
        self.a_free.clear();
        for r in 0..nw {
            let (a, e) = self.hand_rows[r / 2];
            self.a_free
                .push(dot_object_and_rows(&self.w_cols[r * n..(r + 1) * n], &self.x0, a, e));
        }
    }

    /// Stage 4c: the contact LCP `w = 𝕄 z + 𝕢` of the module doc into
    /// `self.lcp_m`, `self.lcp_q`, with the first variable of each contact in
    /// `self.var0`, the same entries as the readable [`contact_lcp`].
    fn build_lcp(&mut self, opts: &ForwardOptions, D: &DMatrix<f64>) {
        let nw = 2 * self.active.len();
        let mu = self.model.mu;
        self.var0.clear();
        let mut m = 0;
        for (_, kind) in &self.active {
            self.var0.push(m);
            m += kind.n_vars();
        }
        if self.lcp_m.nrows() != m {
            self.lcp_m = DMatrix::zeros(m, m);
            self.lcp_q = DVector::zeros(m);
        } else {
            self.lcp_m.as_mut_slice().fill(0.0);
            self.lcp_q.as_mut_slice().fill(0.0);
        }
        let (var0, a_free) = (&self.var0, &self.a_free);
        let lq = &mut self.lcp_q;
        // Column-major storage of 𝕄 (m × m) and D (nw × nw): the same sums as
        // indexing them, without the bounds checks per entry.
        let (Ls, Ds) = (self.lcp_m.as_mut_slice(), D.as_slice());
        for (ci, &(i, kind)) in self.active.iter().enumerate() {
            let fr = &self.frames[i];
            // A persistent contact: normal force at the last instant.
            let carried = self.history[i].is_some_and(|(_, bits)| bits & 1 != 0);
            let (sN, sT) = stabilisation(opts, fr, carried);
            let r0 = var0[ci];
            let rowN = 2 * ci;
            let rowT = 2 * ci + 1;
            lq[r0] = a_free[rowN] + fr.b_N + sN;
            let stick = kind == LcpKind::Stick;
            if stick {
                lq[r0 + 1] = a_free[rowT] + fr.b_T + sT;
                lq[r0 + 2] = -(a_free[rowT] + fr.b_T + sT);
                Ls[(r0 + 3) * m + r0 + 1] = 1.0;
                Ls[(r0 + 3) * m + r0 + 2] = 1.0;
                Ls[r0 * m + r0 + 3] = mu;
                Ls[(r0 + 1) * m + r0 + 3] = -1.0;
                Ls[(r0 + 2) * m + r0 + 3] = -1.0;
            }
            for (cj, &(_, kj)) in self.active.iter().enumerate() {
                // The force variables of contact cj (λ has no force column).
                let nv = if kj == LcpKind::Stick { 3 } else { 1 };
                for v in 0..nv {
                    let c = var0[cj] + v;
                    let (terms, nt) = kj.force_columns(cj, v, mu);
                    let lc = &mut Ls[c * m..(c + 1) * m];
                    for &(dc, k) in &terms[..nt] {
                        let dcol = &Ds[dc * nw..(dc + 1) * nw];
                        lc[r0] += k * dcol[rowN];
                        if stick {
                            lc[r0 + 1] += k * dcol[rowT];
                            lc[r0 + 2] -= k * dcol[rowT];
                        }
                    }
                }
            }
        }
    }

    /// Stage 5: Lemke on the contact LCP (warm-started from the previous
    /// instant's support when [`Forward::set_warm_start`] is on); the
    /// solution, clamped at 0 (zeros when it is not finite), into `self.z`.
    fn solve_lcp(&mut self) -> (LcpStatus, SolvePath) {
        let m = self.lcp_q.len();
        self.z.clear();
        let (status, path) = if m == 0 {
            (LcpStatus::Solved, SolvePath::Trivial)
        } else {
            let sol = if self.warm_start && self.fill_guess() {
                self.lemke.solve_warm_in_place(&self.lcp_m, &self.lcp_q, &self.guess)
            } else {
                self.lemke.solve_in_place(&self.lcp_m, &self.lcp_q)
            };
            let zs = self.lemke.z();
            if sol.status == LcpStatus::Solved || zs.iter().all(|v| v.is_finite()) {
                self.z
                    .extend(zs.iter().map(|v| if v.is_finite() { v.max(0.0) } else { 0.0 }));
            } else {
                self.z.resize(m, 0.0);
            }
            (sol.status, sol.path)
        };
        if self.warm_start {
            self.record_history(status == LcpStatus::Solved);
        }
        (status, path)
    }

    /// Stage 6a: the forces `(f_N, f_T)` per contact from `z` into `self.f`:
    /// stick candidates `f_T = f_T⁺ − f_T⁻`, sliding `f_T = −μ σ f_N` (9)–(11).
    fn extract_forces(&mut self) {
        let mu = self.model.mu;
        let (z, var0, f) = (&self.z, &self.var0, &mut self.f);
        f.clear();
        for (ci, &(_, kind)) in self.active.iter().enumerate() {
            let r0 = var0[ci];
            f.push(z[r0]);
            f.push(match kind {
                LcpKind::Stick => z[r0 + 1] - z[r0 + 2],
                LcpKind::Slide(sg) => -mu * sg as f64 * z[r0],
            });
        }
    }

    /// Stage 6b: `ẍ = ẍ₀ + Y f` into `out.object_acceleration` and
    /// `out.joint_accelerations`.
    fn accelerations_into(&mut self, out: &mut InstantResult) {
        let n = self.model.n_dof();
        // Σ_c Y[:, c] f_c, column by column (for each row the same sum in
        // the same order as row by row).
        let acc = &mut self.acc;
        acc.clear();
        acc.resize(n, 0.0);
        for (y, fc) in self.y_cols.chunks_exact(n).zip(self.f.iter()) {
            for (a, yr) in acc.iter_mut().zip(y) {
                *a += yr * fc;
            }
        }
        let joint_accelerations = &mut out.joint_accelerations;
        joint_accelerations.clear();
        joint_accelerations.resize(self.model.n_joints, 0.0);
        for r in 0..n {
            let v = self.x0[r] + acc[r];
            if r < 3 {
                out.object_acceleration[r] = v;
            } else {
                joint_accelerations[r - 3] = v;
            }
        }
    }

    /// Stage 6c: the relative accelerations `Wᵀ ẍ = Wᵀ ẍ₀ + D f` (without
    /// the velocity-product terms `b`) into `self.a_rel`.
    fn relative_accelerations(&mut self, D: &DMatrix<f64>) {
        let nw = 2 * self.active.len();
        let a_rel = &mut self.a_rel;
        // D f column by column (per row the same sum in the same order).
        a_rel.clear();
        a_rel.resize(nw, 0.0);
        for (dc, fc) in D.as_slice().chunks_exact(nw.max(1)).zip(self.f.iter()) {
            for (a, d) in a_rel.iter_mut().zip(dc) {
                *a += d * fc;
            }
        }
        for (a, af) in a_rel.iter_mut().zip(&self.a_free) {
            *a += af;
        }
    }

    /// Stage 6d: one [`ContactResult`] per contact, with its mode decided
    /// from the LCP solution: separated when `f_N ≤ tol·(1 + max f_N)`,
    /// sliding when it was sliding or `λ > tol·(1 + max |a|)` (in the
    /// direction of the active `f_T±`), else rolling.
    fn contact_results_into(&self, opts: &ForwardOptions, contacts: &mut Vec<ContactResult>) {
        let (z, f, a_rel) = (&self.z, &self.f, &self.a_rel);
        let nc = self.active.len();
        let f_max = (0..nc).map(|ci| f[2 * ci]).fold(0.0f64, f64::max);
        let a_max = a_rel.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let f_tol = opts.mode_tolerance * (1.0 + f_max);
        let l_tol = opts.mode_tolerance * (1.0 + a_max);
        contacts.clear();
        for (ci, &(i, kind)) in self.active.iter().enumerate() {
            let fr = &self.frames[i];
            let r0 = self.var0[ci];
            let mode = if f[2 * ci] <= f_tol {
                ContactMode::Separated
            } else {
                match kind {
                    LcpKind::Slide(sg) if sg > 0 => ContactMode::SlidingPositive,
                    LcpKind::Slide(_) => ContactMode::SlidingNegative,
                    LcpKind::Stick if z[r0 + 3] > l_tol => {
                        // f_T⁻ active: friction along −T, the object slips along +T.
                        if z[r0 + 2] > z[r0 + 1] {
                            ContactMode::SlidingPositive
                        } else {
                            ContactMode::SlidingNegative
                        }
                    }
                    LcpKind::Stick => ContactMode::Rolling,
                }
            };
            let (finger, link) = match fr.body {
                ContactBody::Link { finger, link } => (Some(finger), Some(link)),
                ContactBody::Palm => (None, None),
            };
            contacts.push(ContactResult {
                finger,
                link,
                mode,
                f_n: f[2 * ci],
                f_t: f[2 * ci + 1],
                point_m: fr.point_object,
                normal: fr.normal,
                gap_m: fr.gap,
                v_n: fr.v_N,
                v_t: fr.v_T,
                a_n: a_rel[2 * ci] + fr.b_N,
                a_t: a_rel[2 * ci + 1] + fr.b_T,
            });
        }
    }

    /// Stage 1: `M` and `F₀ = [go; τ − ga]` into `self.M`, `self.bias`.
    fn assemble_dynamics(&mut self, s: StateRef<'_>, tau: &[f64]) {
        let mo = self.model.object_mass();
        let go = self.model.object_gravity();
        self.M.as_mut_slice().fill(0.0);
        for r in 0..3 {
            self.M[(r, r)] = mo[r];
            self.bias[r] = go[r];
        }
        let nf = self.model.fingers.len();
        if self.poses.len() != nf {
            self.poses = (0..nf)
                .map(|f| self.model.chain_pose(f, s.theta, s.theta_dot))
                .collect();
        } else {
            for (f, p) in self.poses.iter_mut().enumerate() {
                self.model.chain_pose_into(f, s.theta, s.theta_dot, p);
            }
        }
        self.model
            .hand_dynamics_posed(&self.poses, &mut self.M, &mut self.bias, 3);
        for (j, t) in tau.iter().enumerate().take(self.model.n_joints) {
            self.bias[3 + j] = t - self.bias[3 + j];
        }
    }

    /// Stage 2: contact candidates and their frames.
    fn detect_contacts(&mut self, s: StateRef<'_>, opts: &ForwardOptions, predict_s: Option<f64>) {
        self.active.clear();
        let rot = s.q[2].cos_sin();
        for i in 0..self.bodies.len() {
            let body = self.bodies[i];
            // A contact of the last instant: its frame straight away. The
            // plain-gap tests below only reject bodies whose gap (or
            // predicted gap) exceeds the activation gap by at least
            // PLAIN_GAP_MARGIN_M, which the frame's test then rejects as well.
            if self.was_active[i] {
                self.frame_test(i, body, s, opts, predict_s, rot);
                continue;
            }
            // Cheap pre-filter: anything farther than a generous bound is out.
            let bound = opts.activation_gap_m + PREFILTER_MARGIN_M;
            let (start, u, length, radius) = match body {
                ContactBody::Link { finger, link } => {
                    let pose = &self.poses[finger];
                    let l = self.model.fingers[finger].links[link];
                    (pose.joints[link], pose.dirs[link], l.length, l.radius)
                }
                ContactBody::Palm => {
                    let pm = &self.model.palm;
                    (pm.from, pm.dir, pm.length, 0.0)
                }
            };
            // The object lies in its bounding circle, so the gap is at least
            // the centre's distance from the segment less that radius and
            // the capsule's.
            let c = [s.q[0] - start[0], s.q[1] - start[1]];
            let along = (c[0] * u[0] + c[1] * u[1]).clamp(0.0, length);
            let e = [c[0] - along * u[0], c[1] - along * u[1]];
            let lower = (e[0] * e[0] + e[1] * e[1]).sqrt() - self.bounding_radius - radius;
            if lower > bound {
                continue;
            }
            if self.surely_open(body, s, opts, predict_s, rot, (start, u, radius), e) {
                continue;
            }
            let g = segment_gap_rotated(&self.model.object, *s.q, rot, start, u, length, radius);
            let d = g.d;
            if !d.is_finite() || d > bound {
                continue;
            }
            if d > opts.activation_gap_m {
                // Open: it becomes a contact only if predicted to close within
                // the step. The normal velocity of the plain geometry decides
                // (with a margin far above round-off); borderline cases get the
                // exact frame below.
                let ahead = predict_s.map_or(0.0, |h| (self.normal_velocity(body, s, &g) * h).min(0.0));
                if d + ahead > opts.activation_gap_m + PLAIN_GAP_MARGIN_M {
                    continue;
                }
            }
            self.frame_test(i, body, s, opts, predict_s, rot);
        }
        self.was_active.fill(false);
        for &(i, _) in &self.active {
            self.was_active[i] = true;
        }
    }

    /// The frame of body `i` at `s`; a contact if its (predicted) gap is at
    /// most the activation gap.
    fn frame_test(
        &mut self,
        i: usize,
        body: ContactBody,
        s: StateRef<'_>,
        opts: &ForwardOptions,
        predict_s: Option<f64>,
        rot: (f64, f64),
    ) {
        contact_frame_rotated(
            &self.model,
            body,
            s.q,
            s.qd,
            s.theta,
            s.theta_dot,
            &self.poses,
            rot,
            &mut self.scratch,
            &mut self.frames[i],
        );
        let fr = &self.frames[i];
        let ahead = predict_s.map_or(0.0, |h| (fr.v_N * h).min(0.0));
        if fr.gap + ahead <= opts.activation_gap_m {
            self.active.push((i, LcpKind::Stick));
        }
    }
}

impl Forward {
    /// True when `body` (segment `start → start + length·u`, capsule radius
    /// `radius`; `e` = centre minus the segment's point nearest to it) is
    /// certainly rejected by the plain-gap tests of
    /// [`Forward::detect_contacts`]: its gap `d` and predicted gap `d + h v_N`
    /// exceed the activation gap by more than [`PLAIN_GAP_MARGIN_M`]. Two lower bounds of the
    /// gap by separating axes (the ellipse lies within `h(n)` of its centre
    /// along any unit `n`): the direction from the centre to the nearest
    /// segment point (a lower bound of the distance to the segment, whichever
    /// feature is nearest) and the line's normal (the face formula itself);
    /// `|v_N|` is bounded by the velocities of the object and of the link's
    /// joints (the contact point lies within `max(a, b)` of the centre and
    /// the capsule point within the rejection bound of it).
    #[allow(clippy::too_many_arguments)]
    fn surely_open(
        &self,
        body: ContactBody,
        s: StateRef<'_>,
        opts: &ForwardOptions,
        predict_s: Option<f64>,
        rot: (f64, f64),
        seg: ([f64; 2], [f64; 2], f64),
        e: [f64; 2],
    ) -> bool {
        let (start, u, radius) = seg;
        let obj = &self.model.object;
        let (a2, b2) = (obj.a * obj.a, obj.b * obj.b);
        let support = |n: [f64; 2]| {
            let ne1 = n[0] * rot.0 + n[1] * rot.1;
            let ne2 = -n[0] * rot.1 + n[1] * rot.0;
            (a2 * ne1 * ne1 + b2 * ne2 * ne2).sqrt()
        };
        let dist = (e[0] * e[0] + e[1] * e[1]).sqrt();
        if dist.is_nan() || dist <= 0.0 {
            return false;
        }
        let lb_near = dist - support([e[0] / dist, e[1] / dist]) - radius;
        let cs = [s.q[0] - start[0], s.q[1] - start[1]];
        let line = (-u[1] * cs[0] + u[0] * cs[1]).abs();
        let lb_line = line - support([-u[1], u[0]]) - radius;
        let lb = lb_near.min(lb_line);
        // Largest |v_N| · h.
        let ahead = match predict_s {
            None => 0.0,
            Some(h) => {
                let r = self.bounding_radius;
                let mut v = s.qd[0].abs() + s.qd[1].abs() + r * s.qd[2].abs();
                if let ContactBody::Link { finger, link } = body {
                    let pose = &self.poses[finger];
                    let off = self.model.fingers[finger].offset;
                    let reach = r + opts.activation_gap_m + PREFILTER_MARGIN_M;
                    for j in 0..=link {
                        let pj = pose.joints[j];
                        let cj = ((s.q[0] - pj[0]).powi(2) + (s.q[1] - pj[1]).powi(2)).sqrt();
                        v += (reach + cj) * s.theta_dot[off + j].abs();
                    }
                }
                h.abs() * v * (1.0 + SPEED_BOUND_SLACK)
            }
        };
        lb.is_finite()
            && ahead.is_finite()
            && lb - ahead > opts.activation_gap_m + PLAIN_GAP_MARGIN_M + SURELY_OPEN_SLACK_M
    }

    /// Relative normal velocity `G_Nᵀ q̇ − J_N θ̇` (15) of `body` from its
    /// plain gap geometry `g` at the state `s` (the same formula as
    /// [`crate::contact::contact_frame`], without the jets).
    fn normal_velocity(&self, body: ContactBody, s: StateRef<'_>, g: &GapGeometry<f64>) -> f64 {
        let n = g.normal;
        let p_o = g.p_object;
        let r = [p_o[0] - s.q[0], p_o[1] - s.q[1]];
        let mut v = n[0] * s.qd[0] + n[1] * s.qd[1] + (r[0] * n[1] - r[1] * n[0]) * s.qd[2];
        if let ContactBody::Link { finger, link } = body {
            let p_l = [p_o[0] - g.d * n[0], p_o[1] - g.d * n[1]];
            let pose = &self.poses[finger];
            let off = self.model.fingers[finger].offset;
            for j in 0..=link {
                let rj = perp(sub(p_l, pose.joints[j]));
                v -= (n[0] * rj[0] + n[1] * rj[1]) * s.theta_dot[off + j];
            }
        }
        v
    }
}

/// Cholesky factor `L` (`M = L Lᵀ`, row-major lower triangle into `l`,
/// `n × n`) of the SPD matrix `M`, whose row `i` is structurally zero left
/// of column `lo[i]` (`M` block diagonal: `lo[i]` is the first index of
/// row `i`'s block; so is `L`, and the exact zeros are skipped; `hi[j]` is
/// one past the last row of column `j`'s block). Entries of `l` outside the
/// blocks are not written (nor read by [`chol_solve`]): they keep the zeros
/// `l` was made with. False if a pivot is not positive (or NaN).
fn cholesky(M: &DMatrix<f64>, lo: &[usize], hi: &[usize], l: &mut [f64]) -> bool {
    let n = M.nrows();
    // Column-major storage: M (i, j) at j·n + i.
    let M = M.as_slice();
    for j in 0..n {
        let mut d = M[j * n + j];
        for k in lo[j]..j {
            d -= l[j * n + k] * l[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        l[j * n + j] = d;
        if j + 1 >= hi[j] {
            continue;
        }
        let inv = 1.0 / d;
        for i in j + 1..hi[j] {
            let mut v = M[j * n + i];
            for k in lo[i].max(lo[j])..j {
                v -= l[i * n + k] * l[j * n + k];
            }
            l[i * n + j] = v * inv;
        }
    }
    true
}

/// Solve `L Lᵀ x = b` in place (`l`, `lo` as in [`cholesky`]; `hi[i]` one
/// past the last row whose block contains column `i`).
fn chol_solve(l: &[f64], lo: &[usize], hi: &[usize], b: &mut [f64]) {
    let n = lo.len();
    for i in 0..n {
        let mut v = b[i];
        for k in lo[i]..i {
            v -= l[i * n + k] * b[k];
        }
        b[i] = v / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..hi[i] {
            v -= l[k * n + i] * b[k];
        }
        b[i] = v / l[i * n + i];
    }
}

/// [`chol_solve`] of two vectors `b1`, `b2` that are zero outside the
/// object rows `0..3` and one block `a..e` of `M` (`a = e`: none): only those
/// rows are solved (the others stay zero in exact arithmetic and are left as
/// they are), both vectors in one pass (the same operations on each; the two
/// chains of divisions overlap).
fn chol_solve_part2(l: &[f64], lo: &[usize], hi: &[usize], b1: &mut [f64], b2: &mut [f64], a: usize, e: usize) {
    let n = lo.len();
    let (b1, b2) = (&mut b1[..n], &mut b2[..n]);
    for i in (0..3).chain(a..e) {
        let (mut v1, mut v2) = (b1[i], b2[i]);
        for k in lo[i]..i {
            let lik = l[i * n + k];
            v1 -= lik * b1[k];
            v2 -= lik * b2[k];
        }
        let d = l[i * n + i];
        b1[i] = v1 / d;
        b2[i] = v2 / d;
    }
    for i in (a..e).rev().chain((0..3).rev()) {
        let (mut v1, mut v2) = (b1[i], b2[i]);
        for k in i + 1..hi[i] {
            let lki = l[k * n + i];
            v1 -= lki * b1[k];
            v2 -= lki * b2[k];
        }
        let d = l[i * n + i];
        b1[i] = v1 / d;
        b2[i] = v2 / d;
    }
}

/// Stage 7: the P-matrix test (28) of `A` (21) for the realised modes of
/// `contacts` ([`a_matrix_from_delassus`]): on stack storage with
/// [`pmatrix_small_certified`] for `A` up to [`AUTO_EXHAUSTIVE_MAX_N`], else
/// [`pmatrix_certified`]. `None` when not asked for or no contact is closed.
fn realised_pmatrix(
    opts: &ForwardOptions,
    contacts: &[ContactResult],
    D: &DMatrix<f64>,
    mu: f64,
) -> Option<PMatrixReport> {
    if !opts.check_pmatrix {
        None
    } else if 2 * contacts.len() <= AUTO_EXHAUSTIVE_MAX_N {
        a_matrix_small_pmatrix(contacts, D, mu)
    } else {
        a_matrix_from_delassus(contacts, D, mu).map(|A| pmatrix_certified(&A))
    }
}

/// The matrices of a contact mode (18) and their friction-weighted forms
/// (12), (13), with `k = 2 nR + nS` columns (2D: the paper's `U` direction
/// does not exist, the object has 3 DOF): per closed contact, in the order
/// given, a rolling one contributes its `N` and `T` columns, a sliding one
/// its `N` column; separated contacts none. (The paper groups the columns
/// by kind, `[NS, NR, TR]`; that is a permutation `P A Pᵀ` of the same
/// `A`, with the same principal minors.)
#[derive(Debug, Clone, PartialEq)]
pub struct ModeMatrices {
    /// `G_A` (`3 × k`): the wrench columns `G_N`, `G_T`.
    pub G_A: DMatrix<f64>,
    /// `J_A` (`k × nθ`): the rows `J_N`, `J_T`, so that `G_Aᵀ q̇ − J_A θ̇ = 0`
    /// (18) while the mode holds.
    pub J_A: DMatrix<f64>,
    /// `G_Aμ` (`3 × k`): as `G_A`, with a sliding contact's column
    /// `G_N − μ σ G_T` (`σ = sgn v_T`, [`ContactMode::sign`]).
    pub G_Amu: DMatrix<f64>,
    /// `J_Aμ` (`k × nθ`): as `J_A`, with a sliding row `J_N − μ σ J_T`.
    pub J_Amu: DMatrix<f64>,
}

/// [`ModeMatrices`] of the contacts with frames `frames` (their kinematics
/// at one state, [`crate::contact::contact_frame`]) in modes `modes` (one
/// per frame), friction `mu`. `None` when no contact is closed.
pub fn mode_matrices<'a>(
    frames: impl IntoIterator<Item = &'a ContactFrame>,
    modes: &[ContactMode],
    mu: f64,
) -> Option<ModeMatrices> {
    /// One column of the mode: `(G, J)` plain and friction-weighted.
    type Column = (([f64; 3], Vec<f64>), ([f64; 3], Vec<f64>));
    let mut cols: Vec<Column> = Vec::new();
    for (fr, &mode) in frames.into_iter().zip(modes) {
        match mode {
            ContactMode::Separated => {}
            ContactMode::Rolling => {
                cols.push(((fr.G_N, fr.J_N.clone()), (fr.G_N, fr.J_N.clone())));
                cols.push(((fr.G_T, fr.J_T.clone()), (fr.G_T, fr.J_T.clone())));
            }
            sliding => {
                let k = -mu * sliding.sign();
                let g_mu = [0, 1, 2].map(|r| fr.G_N[r] + k * fr.G_T[r]);
                let j_mu = fr.J_N.iter().zip(&fr.J_T).map(|(n, t)| n + k * t).collect();
                cols.push(((fr.G_N, fr.J_N.clone()), (g_mu, j_mu)));
            }
        }
    }
    let k = cols.len();
    let nj = cols.first()?.0.1.len();
    Some(ModeMatrices {
        G_A: DMatrix::from_fn(3, k, |r, c| cols[c].0.0[r]),
        J_A: DMatrix::from_fn(k, nj, |r, c| cols[r].0.1[c]),
        G_Amu: DMatrix::from_fn(3, k, |r, c| cols[c].1.0[r]),
        J_Amu: DMatrix::from_fn(k, nj, |r, c| cols[r].1.1[c]),
    })
}

/// The paper's `A = [G_Aᵀ, −J_A] M⁻¹ [G_Aμᵀ, −J_Aμ]ᵀ` (21), as written:
/// `M = diag(Mo, Ma)` (`n × n`, `n = 3 + nθ`, [`Model::equations_of_motion`])
/// and the mode's matrices; `k × k`. `None` if `M` is not positive definite.
/// The verifier's step computes the same entries from the Delassus matrix
/// ([`a_matrix_from_delassus`], [`Forward`] stage 7).
pub fn a_matrix(M: &DMatrix<f64>, mode: &ModeMatrices) -> Option<DMatrix<f64>> {
    let stack = |G: &DMatrix<f64>, J: &DMatrix<f64>| {
        let mut W = DMatrix::zeros(G.nrows() + J.ncols(), G.ncols());
        W.rows_mut(0, G.nrows()).copy_from(G);
        W.rows_mut(G.nrows(), J.ncols()).copy_from(&(-J.transpose()));
        W
    };
    // W_A = [G_Aᵀ, −J_A]ᵀ and W_Aμ = [G_Aμᵀ, −J_Aμ]ᵀ, both n × k.
    let W_A = stack(&mode.G_A, &mode.J_A);
    let W_Amu = stack(&mode.G_Amu, &mode.J_Amu);
    let Minv_W_Amu = M.clone().cholesky()?.solve(&W_Amu);
    Some(W_A.transpose() * Minv_W_Amu)
}

/// The paper's `A` (21) for the modes in `contacts` from the Delassus matrix
/// `D = Wᵀ M⁻¹ W` (`2nc × 2nc`, [`InstantResult::delassus`]) of the same
/// contacts: rows and columns as in [`ModeMatrices`] (rolling: `N`, `T`;
/// sliding `±`: the `N` row and the column `W_N ∓ μ W_T`). Size
/// `k = 2 nR + nS`; the same matrix as [`a_matrix`] (test
/// `a_matrix_from_delassus_matches_equation_21`). `None` when no contact is
/// closed.
pub fn a_matrix_from_delassus(contacts: &[ContactResult], D: &DMatrix<f64>, mu: f64) -> Option<DMatrix<f64>> {
    let (rows, cols): (Vec<usize>, Vec<[(usize, f64); 2]>) = a_matrix_layout(contacts, mu).unzip();
    if rows.is_empty() {
        return None;
    }
    let k = rows.len();
    Some(DMatrix::from_fn(k, k, |r, c| {
        cols[c].iter().map(|&(j, w)| w * D[(rows[r], j)]).sum()
    }))
}

/// The rows and columns of `A` of [`a_matrix_from_delassus`], in order: per
/// index of `A`, the row of `D` and the combination of (at most two) columns
/// of `D` (rolling contact `ci`: `(2ci, N)`, `(2ci + 1, T)`; sliding: `(2ci,
/// N − μσ T)`; separated: none).
fn a_matrix_layout(contacts: &[ContactResult], mu: f64) -> impl Iterator<Item = (usize, [(usize, f64); 2])> + '_ {
    contacts.iter().enumerate().flat_map(move |(ci, c)| {
        let (n, t) = (2 * ci, 2 * ci + 1);
        let entries = match c.mode {
            ContactMode::Separated => [None, None],
            ContactMode::Rolling => [Some((n, [(n, 1.0), (t, 0.0)])), Some((t, [(t, 1.0), (n, 0.0)]))],
            m => [Some((n, [(n, 1.0), (t, -mu * m.sign())])), None],
        };
        entries.into_iter().flatten()
    })
}

/// [`pmatrix_certified`] of [`a_matrix_from_delassus`] on stack storage, for
/// `A` of size at most `AUTO_EXHAUSTIVE_MAX_N` (the same entries, the same
/// report: test `small_pmatrix_path_matches_certified`).
fn a_matrix_small_pmatrix(contacts: &[ContactResult], D: &DMatrix<f64>, mu: f64) -> Option<PMatrixReport> {
    const N: usize = AUTO_EXHAUSTIVE_MAX_N;
    let mut rows = [0usize; N];
    let mut cols = [[(0usize, 0.0f64); 2]; N];
    let mut k = 0;
    for (row, col) in a_matrix_layout(contacts, mu) {
        rows[k] = row;
        cols[k] = col;
        k += 1;
    }
    if k == 0 {
        return None;
    }
    let mut a = [0.0; N * N];
    for r in 0..k {
        for c in 0..k {
            a[r * k + c] = cols[c].iter().map(|&(j, w)| w * D[(rows[r], j)]).sum();
        }
    }
    Some(pmatrix_small_certified(&a[..k * k], k))
}

/// The contact LCP `w = 𝕄 z + 𝕢` of stage 4 of the module doc, as matrices:
/// with the forces `f = B z` (per stick candidate `f_N = z₀`,
/// `f_T = z₁ − z₂`; per sliding contact `f_N = z₀`, `f_T = −μσ z₀`), the
/// relative accelerations `a = a₀ + D f` and the row selection `C` (stick:
/// `a_N, a_T, −a_T, 0`; sliding: `a_N`),
/// `𝕄 = C D B + K`, `𝕢 = C a₀`, where `K` holds the friction-cone rows
/// (`w_T± = λ ± a_T`, `w_λ = μ f_N − f_T⁺ − f_T⁻`).
///
/// `D`: the Delassus matrix (`2nc × 2nc`); `a0`: per contact
/// `(a_N, a_T)` at `f = 0` including the velocity-product terms `b` and the
/// stabilisation `s` (`2nc`); `kinds`: per contact. Sizes `m × m`, `m`
/// (`m = Σ 4 per stick candidate, 1 per sliding contact`). The verifier's
/// step fills the same entries in place ([`Forward::lcp`]; test
/// `contact_lcp_matches_the_step`).
pub fn contact_lcp(D: &DMatrix<f64>, a0: &[f64], kinds: &[LcpKind], mu: f64) -> (DMatrix<f64>, DVector<f64>) {
    let nw = 2 * kinds.len();
    let m: usize = kinds.iter().map(|k| k.n_vars()).sum();
    let mut B = DMatrix::zeros(nw, m);
    let mut C = DMatrix::zeros(m, nw);
    let mut K = DMatrix::zeros(m, m);
    let mut r0 = 0;
    for (ci, kind) in kinds.iter().enumerate() {
        let (n, t) = (2 * ci, 2 * ci + 1);
        B[(n, r0)] = 1.0;
        C[(r0, n)] = 1.0;
        match *kind {
            LcpKind::Stick => {
                B[(t, r0 + 1)] = 1.0;
                B[(t, r0 + 2)] = -1.0;
                C[(r0 + 1, t)] = 1.0;
                C[(r0 + 2, t)] = -1.0;
                // w_T± = λ ± a_T; w_λ = μ f_N − f_T⁺ − f_T⁻.
                K[(r0 + 1, r0 + 3)] = 1.0;
                K[(r0 + 2, r0 + 3)] = 1.0;
                K[(r0 + 3, r0)] = mu;
                K[(r0 + 3, r0 + 1)] = -1.0;
                K[(r0 + 3, r0 + 2)] = -1.0;
            }
            LcpKind::Slide(sg) => B[(t, r0)] = -mu * sg as f64,
        }
        r0 += kind.n_vars();
    }
    let a0 = DVector::from_column_slice(a0);
    (&C * D * &B + K, &C * a0)
}

/// One forward instant without integration (the forward/inverse consistency
/// check): at `state` under joint torques `tau` (`nθ`, N·m), the contact
/// LCP's accelerations, forces and modes. Pass `ForwardOptions::default()`
/// for the exact problem (no stabilisation, no smoothing). Precondition:
/// `scenario` is validated, `state` has `nθ` joints.
pub fn forward_instant(scenario: &Scenario, state: &State, tau: &[f64], opts: &ForwardOptions) -> InstantResult {
    let mut fw = Forward::new(Model::new(scenario));
    fw.instant(StateRef::of(state), tau, opts, &[], None)
}
