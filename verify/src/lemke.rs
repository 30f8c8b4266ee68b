//! Lemke's complementary pivoting method for the linear complementarity
//! problem LCP(M, q):
//!
//! ```text
//!     find z ∈ Rⁿ  with  w = M z + q,  z ≥ 0,  w ≥ 0,  zᵀ w = 0.
//! ```
//!
//! The verifier's forward step forms one such problem per time step from the
//! acceleration-level contact conditions (normal complementarity plus the 2D
//! friction complementarity with `f_T = f_T⁺ − f_T⁻` and slack `λ`; DESIGN.md,
//! "Verifier"). Its matrix is built from the same blocks as the paper's `A`
//! (21): a Delassus matrix `D = J W⁻¹ Jᵀ`, `±E` and `μ` blocks and zero blocks,
//! so it is neither symmetric nor a P-matrix and is often degenerate.
//!
//! Two layers:
//! * [`Lemke::solve_plain`]: textbook Lemke with covering vector `d = 1`, a
//!   lexicographic ratio test (so degenerate problems cannot cycle), a pivot
//!   limit and a status. One attempt.
//! * [`Lemke::solve`]: the robust driver the verifier uses. Trivial check,
//!   plain Lemke, then retries on the regularised matrix `M + δ·I` and with
//!   other covering vectors (each candidate judged against the *original*
//!   problem after a polish on its complementary basis), then exact
//!   enumeration of complementary bases for `n ≤ ENUMERATION_MAX_N`. Plain
//!   lexicographic Lemke can stop on a secondary ray although a solution
//!   exists; this driver does not give up on a solvable problem of that size.
//! * [`Lemke::solve_warm_in_place`]: a guessed complementary basis (the
//!   support of the previous solution of a slowly changing problem) solved
//!   directly and checked like every other answer; [`Lemke::solve`]'s
//!   stages run unchanged when the guess fails. Where LCP(M, q) has a
//!   unique solution the answer is Lemke's up to rounding; where it has
//!   several (degenerate problems) a guess that is one of them is kept,
//!   which may not be the one Lemke would pivot to: a mode-persistence
//!   choice (the verifier's contact mode of the previous step persists
//!   while it is consistent).
//!
//! Every result called [`LcpStatus::Solved`] has passed [`check_solution`]
//! against the original `M` and `q`.
//!
//! # Numerics
//! The pivoting runs on a normalised copy of the data, `M' = M / s_M`,
//! `q' = q / s_q` (`s_M = max|M_ij|`, `s_q = max|q_i|`), whose solution is
//! `z' = z · s_M / s_q`; all pivoting tolerances are therefore relative
//! ([`PIVOT_TOL`], [`TIE_TOL`]). The tableau is the condensed (Tucker) form
//! `x_B + T x_N = b`, an `n × (n + 2)` row-major block of one preallocated
//! `Vec<f64>` (n + 1 non-basic columns and the right-hand side); a pivot is
//! one rank-one update of it and allocates nothing.
//!
//! # Speed
//! [`Lemke::solve_in_place`] leaves `z` and `w` in the workspace and
//! allocates nothing (the verifier's entry point); [`Lemke::solve`] copies
//! them into a [`LcpSolution`]. The pivoting and the solution check are
//! compiled once per size for `n ≤` [`SIZED_MAX_N`] (the loops then have
//! constant trip counts and unroll) and once for any size; both versions do
//! the same floating-point operations in the same order, so they return
//! bit-identical results (property test `sized_kernels_match_generic`).

use nalgebra::{DMatrix, DVector};

/// Relative tolerance of [`check_solution`]: see [`LcpResidual`].
pub const CHECK_TOL: f64 = 1e-9;

/// Pivot tolerance of the ratio test, relative to `max(1, max_i |T_ic|)` of
/// the entering column of the normalised tableau: entries at or below it are
/// treated as zero (they neither block nor get pivoted on).
pub const PIVOT_TOL: f64 = 1e-12;

/// Tie tolerance of the lexicographic ratio test: two ratios `r`, `r_min`
/// tie when `r − r_min ≤ TIE_TOL · max(1, |r_min|)` (normalised units).
pub const TIE_TOL: f64 = 1e-12;

/// Largest `n` for which [`solve_by_enumeration`] runs (2ⁿ bases) and for
/// which [`Lemke::solve`] falls back to it.
pub const ENUMERATION_MAX_N: usize = 12;

/// Regularisation shifts `δ / s_M` of the continuation in [`Lemke::solve`],
/// in order, on `M + δ·I` (`s_M = max|M_ij|`): the first run starts cold,
/// each later one from the complementary basis the previous one ended on;
/// the last, `δ = 0`, is the original problem.
pub const REGULARISATION_SHIFTS: [f64; 8] = [10.0, 1.0, 1e-1, 1e-2, 1e-4, 1e-6, 1e-8, 0.0];

/// Number of extra covering vectors (deterministic, entries in `[0.5, 1.5]`)
/// tried by [`Lemke::solve`] after the regularised retries.
pub const EXTRA_COVERING_VECTORS: usize = 4;

/// Largest `n` for which the pivoting and the check run in a version
/// compiled for that size (see the module doc, "Speed").
pub const SIZED_MAX_N: usize = 12;

/// How one solve ended (serialised in snake case, e.g. `pivot_limit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LcpStatus {
    /// A solution was found and passed [`check_solution`] against the
    /// original problem.
    Solved,
    /// Lemke stopped on a secondary ray: the entering column had no positive
    /// entry. For copositive-plus `M` this proves the LCP infeasible; in
    /// general it does not. From [`Lemke::solve`] with `n ≤`
    /// [`ENUMERATION_MAX_N`] it means that no complementary basis gives a
    /// solution (proved by enumeration).
    RayTermination,
    /// The pivot limit was reached before termination.
    PivotLimit,
    /// `M` or `q` held NaN or ±∞, or the pivoting overflowed.
    NonFinite,
    /// Lemke terminated (the artificial variable left the basis) but the
    /// candidate failed [`check_solution`] even after a polish on its
    /// complementary basis: the pivoting lost too much accuracy. Such a
    /// candidate is never reported as `Solved` nor mislabelled as a ray.
    Inaccurate,
}

/// Which path of [`Lemke::solve`] produced the answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolvePath {
    /// `q ≥ 0`: `z = 0` solves it.
    Trivial,
    /// Plain lexicographic Lemke with covering vector of ones.
    Lemke,
    /// A retry: Lemke on `M + δ·I` or with another covering vector, its
    /// candidate polished and checked on the original problem.
    Regularised,
    /// Exhaustive search over complementary bases ([`solve_by_enumeration`]).
    Enumeration,
    /// Nothing produced a checked solution.
    None,
    /// The guessed complementary basis of [`Lemke::solve_warm_in_place`],
    /// solved directly and checked; no pivoting.
    WarmStart,
}

/// Residuals of a candidate `z` of LCP(M, q), all in the units of the
/// problem, with the scales the acceptance test uses.
///
/// The test is relative, hence invariant under scaling `M`, `q` and `z`.
/// With `τ = tolerance` and `Z = ‖z‖∞`, let `z̄` be `z` with its
/// rounding-level entries (`|zᵢ| ≤ τ Z`) set to exactly zero, `w = M z̄ + q`
/// and `rᵢ = |qᵢ| + Σⱼ |Mᵢⱼ z̄ⱼ|` the size of the terms summed into `wᵢ`; `wᵢ`
/// counts as zero when `|wᵢ| ≤ τ rᵢ` (zero up to cancellation). The
/// candidate is accepted ([`check_solution`]'s `ok`) when every entry is
/// finite and for every `i`: `z̄ᵢ ≥ 0`; `wᵢ ≥ 0` or `wᵢ` zero; `z̄ᵢ = 0` or
/// `wᵢ` zero. In short `z ≥ −τ Z`, `wᵢ ≥ −τ rᵢ`, complementarity row by row.
/// The solvers of this module return `z = z̄`.
///
/// One more condition, `τ · maxᵢ rᵢ ≤ ‖q‖∞`: a candidate whose terms are so
/// large that the rounding allowance `τ rᵢ` exceeds the data itself cannot
/// be certified. Without it a "solution at infinity" passes: on a singular
/// `M_αα` (e.g. a skew-symmetric or rank-deficient Delassus block) an LU
/// solve returns `z ~ 10¹⁶` whose residual is small relative to `|M||z|`
/// although the LCP has no solution (regression test
/// `check_rejects_solutions_at_infinity`). Consequence: for `q = 0` only
/// `z = 0` is accepted.
///
/// `w` is judged row by row on purpose: with one global scale such as
/// `maxᵢ rᵢ`, a huge component of `z` would make a clearly negative `wᵢ` in
/// an unrelated row pass (regression test
/// `check_rejects_huge_z_hiding_a_negative_w`).
#[derive(Debug, Clone, Copy)]
pub struct LcpResidual {
    /// `minᵢ zᵢ` of the candidate as given (`+∞` for `n = 0`).
    pub min_z: f64,
    /// `minᵢ wᵢ` with `w = M z̄ + q` (`+∞` for `n = 0`).
    pub min_w: f64,
    /// `Σᵢ |z̄ᵢ wᵢ|` (≥ `|z̄ᵀw|`), reported; the test itself is row by row.
    pub complementarity: f64,
    /// The relative tolerance, [`CHECK_TOL`].
    pub tolerance: f64,
    /// `‖z‖∞`, the scale of `min_z`.
    pub z_scale: f64,
    /// `maxₖ rₖ`, the largest row scale.
    pub w_scale: f64,
}

/// Result of an LCP solve.
#[derive(Debug, Clone)]
pub struct LcpSolution {
    /// `z` (length n). A checked solution if `status` is `Solved`; otherwise
    /// the last iterate of the plain attempt (not a solution).
    pub z: DVector<f64>,
    /// `w = M z + q` (length n), computed from the original data.
    pub w: DVector<f64>,
    /// How the solve ended.
    pub status: LcpStatus,
    /// Which path produced `z`.
    pub path: SolvePath,
    /// Pivots over all Lemke attempts of this solve, including those that
    /// move a warm start into its basis (enumeration adds none).
    pub pivots: usize,
    /// Residuals of `z` against the original problem.
    pub residual: LcpResidual,
}

/// Result of [`Lemke::solve_in_place`]: an [`LcpSolution`] whose `z` and `w`
/// stay in the solver ([`Lemke::z`], [`Lemke::w`]) until its next solve.
#[derive(Debug, Clone, Copy)]
pub struct LcpOutcome {
    /// How the solve ended.
    pub status: LcpStatus,
    /// Which path produced `z`.
    pub path: SolvePath,
    /// Pivots over all Lemke attempts of this solve.
    pub pivots: usize,
    /// Residuals of `z` against the original problem.
    pub residual: LcpResidual,
}

/// Check a candidate `z` of LCP(M, q) (`M` n×n, `q`, `z` length n): returns
/// `w = M z̄ + q` (`z̄` = `z` with rounding-level entries set to zero; `z̄ = z`
/// for this module's solutions), the residuals and whether it is accepted:
/// `z ≥ −ε`, `w ≥ −ε` and `zᵢwᵢ ≈ 0` row by row, with ε scaled to the data
/// as documented on [`LcpResidual`]. Non-finite entries are never accepted.
///
/// # Panics
/// If the sizes disagree (a programming error, not a numerical outcome).
pub fn check_solution(M: &DMatrix<f64>, q: &DVector<f64>, z: &DVector<f64>) -> (DVector<f64>, LcpResidual, bool) {
    let n = q.len();
    assert_dims(M, q);
    assert_eq!(z.len(), n, "check_solution: z has length {}, expected {n}", z.len());
    let mut w = DVector::zeros(n);
    let (mut zbar, mut r) = (vec![0.0; n], vec![0.0; n]);
    let (res, ok) = check_into(M, q, z.as_slice(), &mut zbar, w.as_mut_slice(), &mut r);
    (w, res, ok)
}

/// Calls `$f::<n>(args)` for `n ≤ SIZED_MAX_N` (`n = q.len()`), `$f::<0>`
/// (any size) otherwise or when `$generic`.
macro_rules! sized {
    ($generic:expr, $n:expr, $($f:ident)::+ ( $($arg:expr),* )) => {
        match if $generic { 0 } else { $n } {
            1 => $($f)::+::<1>($($arg),*),
            2 => $($f)::+::<2>($($arg),*),
            3 => $($f)::+::<3>($($arg),*),
            4 => $($f)::+::<4>($($arg),*),
            5 => $($f)::+::<5>($($arg),*),
            6 => $($f)::+::<6>($($arg),*),
            7 => $($f)::+::<7>($($arg),*),
            8 => $($f)::+::<8>($($arg),*),
            9 => $($f)::+::<9>($($arg),*),
            10 => $($f)::+::<10>($($arg),*),
            11 => $($f)::+::<11>($($arg),*),
            12 => $($f)::+::<12>($($arg),*),
            _ => $($f)::+::<0>($($arg),*),
        }
    };
}

/// [`check_solution`] writing `w` into a caller buffer (no allocation).
fn check_into(
    M: &DMatrix<f64>,
    q: &DVector<f64>,
    z: &[f64],
    zbar: &mut [f64],
    w: &mut [f64],
    r: &mut [f64],
) -> (LcpResidual, bool) {
    check_into_dispatch(false, M, q, z, zbar, w, r)
}

fn check_into_dispatch(
    generic: bool,
    M: &DMatrix<f64>,
    q: &DVector<f64>,
    z: &[f64],
    zbar: &mut [f64],
    w: &mut [f64],
    r: &mut [f64],
) -> (LcpResidual, bool) {
    sized!(generic, q.len(), check_into_sized(M, q, z, zbar, w, r))
}

/// [`check_into`] for `n = N` (`N = 0`: any `n`).
fn check_into_sized<const N: usize>(
    M: &DMatrix<f64>,
    q: &DVector<f64>,
    z: &[f64],
    zbar: &mut [f64],
    w: &mut [f64],
    r: &mut [f64],
) -> (LcpResidual, bool) {
    let n = if N == 0 { q.len() } else { N };
    let (z, zbar, w, r) = (&z[..n], &mut zbar[..n], &mut w[..n], &mut r[..n]);
    let q = &q.as_slice()[..n];
    let tol = CHECK_TOL;
    let mut finite = true;
    let mut z_scale = 0.0_f64;
    let mut min_z = f64::INFINITY;
    for &zi in &z[..n] {
        finite &= zi.is_finite();
        z_scale = z_scale.max(zi.abs());
        min_z = min_z.min(zi);
    }
    for (zb, &zi) in zbar[..n].iter_mut().zip(&z[..n]) {
        *zb = if zi.abs() <= tol * z_scale { 0.0 } else { zi };
    }
    // w = q + Σⱼ M[:, j] z̄ⱼ and r = |q| + Σⱼ |M[:, j] z̄ⱼ|, column by column
    // (M is column-major; zero entries of z̄ skipped).
    for i in 0..n {
        w[i] = q[i];
        r[i] = q[i].abs();
    }
    let data = M.as_slice();
    for (j, &zj) in zbar[..n].iter().enumerate() {
        if zj != 0.0 {
            let col = &data[j * n..(j + 1) * n];
            for ((wi, ri), &m) in w[..n].iter_mut().zip(r[..n].iter_mut()).zip(col) {
                let t = m * zj;
                *wi += t;
                *ri += t.abs();
            }
        }
    }
    let mut w_scale = 0.0_f64;
    for i in 0..n {
        w_scale = w_scale.max(r[i]);
        finite &= w[i].is_finite() && r[i].is_finite();
    }
    let mut min_w = f64::INFINITY;
    let mut complementarity = 0.0;
    // Certifiable only while the tolerance τ rᵢ stays below the data ‖q‖∞.
    let mut ok = finite && tol * w_scale <= amax(q);
    for i in 0..n {
        min_w = min_w.min(w[i]);
        complementarity += (zbar[i] * w[i]).abs();
        let w_zero = w[i].abs() <= tol * r[i];
        ok &= zbar[i] >= 0.0 && (w[i] >= 0.0 || w_zero) && (zbar[i] == 0.0 || w_zero);
    }
    (
        LcpResidual {
            min_z,
            min_w,
            complementarity,
            tolerance: tol,
            z_scale,
            w_scale,
        },
        ok,
    )
}

fn assert_dims(M: &DMatrix<f64>, q: &DVector<f64>) {
    let n = q.len();
    assert!(
        M.nrows() == n && M.ncols() == n,
        "LCP: M is {}×{}, q has length {n}",
        M.nrows(),
        M.ncols()
    );
}

/// `max |xᵢ|` (0 when empty; NaN entries ignored), as `nalgebra`'s `amax`.
fn amax(x: &[f64]) -> f64 {
    x.iter().fold(0.0_f64, |a, &b| a.max(b.abs()))
}

fn all_finite(M: &DMatrix<f64>, q: &DVector<f64>) -> bool {
    M.as_slice().iter().all(|x| x.is_finite()) && q.as_slice().iter().all(|x| x.is_finite())
}

/// How one pivoting run ended (before the check).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RunEnd {
    /// The artificial variable left the basis: a complementary basis.
    Terminated,
    Ray,
    PivotLimit,
    NonFinite,
}

/// Sentinel for "not in the basis" / "not a column".
const NONE: usize = usize::MAX;

/// Reusable Lemke solver with a preallocated workspace.
///
/// Sizes up to `capacity` solve without allocating anything but the two
/// returned vectors of [`LcpSolution`]; a larger problem grows the workspace
/// once. The rare retries of [`Lemke::solve`] and the enumeration fallback
/// reuse the same workspace (polishing and enumeration need an extra
/// `n × n` block, also kept here).
#[derive(Debug, Clone)]
pub struct Lemke {
    /// Pivot limit; `None` = `50·n + 100`.
    pivot_limit: Option<usize>,
    /// Condensed tableau, n rows × (n + 2) columns, row-major: columns
    /// 0..=n are the non-basic variables, column n + 1 the right-hand side.
    tab: Vec<f64>,
    /// Variable basic in each row. Variables: `wᵢ = i`, `zᵢ = n + i`, `z₀ = 2n`.
    basic: Vec<usize>,
    /// Variable in each non-basic column (n + 1 of them).
    nonbasic: Vec<usize>,
    /// Row of each variable (or `NONE`), length 2n + 1.
    row_of: Vec<usize>,
    /// Column of each variable (or `NONE`), length 2n + 1.
    col_of: Vec<usize>,
    /// Covering vector `d` (length n).
    cover: Vec<f64>,
    /// Candidate rows of the ratio test.
    ties: Vec<usize>,
    /// `z` of the last run in original units (length n).
    z: Vec<f64>,
    /// `w` scratch (length n).
    w: Vec<f64>,
    /// `n × n` scratch for the polish / enumeration linear solves.
    lu: Vec<f64>,
    /// Right-hand side scratch (length n).
    rhs: Vec<f64>,
    /// Index scratch (length n).
    idx: Vec<usize>,
    /// Row scales of the check (length n).
    rowscale: Vec<f64>,
    /// Cleaned candidate of the check (length n).
    zbar: Vec<f64>,
    /// Variables of the lexicographic reference basis, by row (length n).
    lexref: Vec<usize>,
    /// Size of the support `self.idx[..support_len]` of the last judged
    /// complementary basis.
    support_len: usize,
    /// Variable that found no blocking row in the last ray termination.
    ray_entering: usize,
    /// `self.z` is unchanged since [`Lemke::check_z`] accepted it; then
    /// `self.rhs` holds its `w` and this its residual (a repeated check of
    /// the cleaned `z` gives exactly these).
    checked: Option<LcpResidual>,
    /// Ratios of the ratio test (length n).
    ratio: Vec<f64>,
    /// `z` and `w` of the plain attempt, kept while [`Lemke::solve`] retries
    /// (length n each).
    plain_z: Vec<f64>,
    plain_w: Vec<f64>,
    /// Largest `n` the buffers fit.
    capacity: usize,
    /// Size of the last solve (the length of [`Lemke::z`], [`Lemke::w`]).
    n: usize,
    /// Use only the any-size kernels (for tests: see the module doc, "Speed").
    generic: bool,
}

impl Lemke {
    /// A solver whose workspace fits problems with `n ≤ capacity`.
    pub fn new(capacity: usize) -> Self {
        let mut s = Lemke {
            pivot_limit: None,
            tab: Vec::new(),
            basic: Vec::new(),
            nonbasic: Vec::new(),
            row_of: Vec::new(),
            col_of: Vec::new(),
            cover: Vec::new(),
            ties: Vec::new(),
            z: Vec::new(),
            w: Vec::new(),
            lu: Vec::new(),
            rhs: Vec::new(),
            idx: Vec::new(),
            rowscale: Vec::new(),
            zbar: Vec::new(),
            lexref: Vec::new(),
            support_len: 0,
            ray_entering: NONE,
            checked: None,
            ratio: Vec::new(),
            plain_z: Vec::new(),
            plain_w: Vec::new(),
            capacity: 0,
            n: 0,
            generic: false,
        };
        s.reserve(capacity);
        s
    }

    /// Run only the kernels compiled for any size, never those compiled for
    /// one `n` (see the module doc, "Speed"); results are the same bit for
    /// bit. For tests that compare the two.
    #[doc(hidden)]
    pub fn with_generic_kernels(mut self) -> Self {
        self.generic = true;
        self
    }

    /// `z` of the last solve (length n): see [`LcpSolution::z`].
    pub fn z(&self) -> &[f64] {
        &self.z[..self.n]
    }

    /// `w = M z + q` of the last solve (length n): see [`LcpSolution::w`].
    pub fn w(&self) -> &[f64] {
        &self.w[..self.n]
    }

    /// Set the pivot limit of every Lemke attempt (default `50·n + 100`).
    pub fn with_pivot_limit(mut self, limit: usize) -> Self {
        self.pivot_limit = Some(limit);
        self
    }

    fn reserve(&mut self, n: usize) {
        if n <= self.capacity {
            return;
        }
        self.capacity = n;
        fn grow<T: Clone>(v: &mut Vec<T>, len: usize, fill: T) {
            if v.len() < len {
                v.resize(len, fill);
            }
        }
        grow(&mut self.tab, n * (n + 2), 0.0);
        grow(&mut self.basic, n, NONE);
        grow(&mut self.nonbasic, n + 1, NONE);
        grow(&mut self.row_of, 2 * n + 1, NONE);
        grow(&mut self.col_of, 2 * n + 1, NONE);
        grow(&mut self.cover, n, 1.0);
        if self.ties.capacity() < n {
            self.ties.reserve(n - self.ties.len());
        }
        grow(&mut self.z, n, 0.0);
        grow(&mut self.w, n, 0.0);
        grow(&mut self.lu, n * n, 0.0);
        grow(&mut self.rhs, n, 0.0);
        grow(&mut self.idx, n, 0);
        grow(&mut self.rowscale, n, 0.0);
        grow(&mut self.zbar, n, 0.0);
        grow(&mut self.lexref, n, 0);
        grow(&mut self.ratio, n, 0.0);
        grow(&mut self.plain_z, n, 0.0);
        grow(&mut self.plain_w, n, 0.0);
    }

    /// Plain lexicographic Lemke on LCP(M, q) (`M` n×n, `q` length n) with
    /// covering vector of ones: one attempt. `Solved` only if the candidate
    /// passes [`check_solution`] (after a polish on its complementary basis if
    /// the raw pivoting result does not); `q ≥ 0` returns `z = 0` at once
    /// (path `Trivial`), otherwise the path is `Lemke` when solved and `None`
    /// when not.
    ///
    /// # Panics
    /// If the sizes of `M` and `q` disagree.
    pub fn solve_plain(&mut self, M: &DMatrix<f64>, q: &DVector<f64>) -> LcpSolution {
        let out = self.plain_in_place(M, q);
        self.package(out)
    }

    /// [`Lemke::solve_plain`] leaving `z`, `w` in the workspace.
    fn plain_in_place(&mut self, M: &DMatrix<f64>, q: &DVector<f64>) -> LcpOutcome {
        assert_dims(M, q);
        let n = q.len();
        self.reserve(n);
        self.n = n;
        // One pass: finiteness and s_M = max|Mᵢⱼ|.
        let (mut finite, mut s_M) = (true, 0.0_f64);
        for &m in M.as_slice() {
            finite &= m.is_finite();
            s_M = s_M.max(m.abs());
        }
        let (mut q_finite, mut q_nonneg) = (true, true);
        for &x in q.as_slice() {
            q_finite &= x.is_finite();
            q_nonneg &= x >= 0.0;
        }
        if !(finite && q_finite) {
            return self.finish(M, q, LcpStatus::NonFinite, SolvePath::None, 0);
        }
        if q_nonneg {
            self.z[..n].fill(0.0);
            self.checked = None;
            return self.finish(M, q, LcpStatus::Solved, SolvePath::Trivial, 0);
        }
        self.cover[..n].fill(1.0);
        let (end, pivots) = self.run(M, q, 0.0, None, s_M);
        let status = self.judge(M, q, end, 0.0);
        let path = if status == LcpStatus::Solved {
            SolvePath::Lemke
        } else {
            SolvePath::None
        };
        self.finish(M, q, status, path, pivots)
    }

    /// Copy an outcome's `z`, `w` out of the workspace.
    fn package(&self, out: LcpOutcome) -> LcpSolution {
        LcpSolution {
            z: DVector::from_column_slice(self.z()),
            w: DVector::from_column_slice(self.w()),
            status: out.status,
            path: out.path,
            pivots: out.pivots,
            residual: out.residual,
        }
    }

    /// Robust solve of LCP(M, q) (`M` n×n, `q` length n), the verifier's
    /// entry point for the contact LCP (DESIGN.md, "Verifier"; the blocks of
    /// its `M` are those of the paper's (21)).
    ///
    /// Stages, first checked solution wins:
    /// 1. non-finite data → `NonFinite`; `q ≥ 0` → `z = 0` (`Trivial`);
    /// 2. plain lexicographic Lemke, covering vector of ones (`Lemke`);
    /// 3. retries, all reported as `Regularised`; every candidate is polished
    ///    on its complementary basis with the original `M` and checked
    ///    against the original problem:
    ///    - after a secondary ray, Lemke restarted from the two
    ///      complementary bases next to the ray (the artificial variable
    ///      replaced by either member of the missing pair);
    ///    - continuation on `M + δ·I`, `δ / s_M` running down
    ///      [`REGULARISATION_SHIFTS`] to 0, each run warm-started from the
    ///      complementary basis the previous one ended on;
    ///    - [`EXTRA_COVERING_VECTORS`] other covering vectors, cold start;
    /// 4. for `n ≤` [`ENUMERATION_MAX_N`], exhaustive enumeration of the
    ///    complementary bases (`Enumeration`).
    ///
    /// Measured on the frictional-contact test set (`tests/lemke.rs`), the
    /// retries rescue about half of the rare plain failures; the rest need
    /// stage 4, so for `n > ENUMERATION_MAX_N` a solvable problem can still
    /// come back unsolved.
    ///
    /// If nothing is found the status is that of the plain attempt, except
    /// that for `n ≤ ENUMERATION_MAX_N` it is `RayTermination` (enumeration
    /// proved that no complementary basis solves it); the path is `None` and
    /// `z` is the plain attempt's last iterate.
    ///
    /// # Panics
    /// If the sizes of `M` and `q` disagree.
    pub fn solve(&mut self, M: &DMatrix<f64>, q: &DVector<f64>) -> LcpSolution {
        let out = self.solve_in_place(M, q);
        self.package(out)
    }

    /// [`Lemke::solve`] without allocating: `z` and `w` stay in the
    /// workspace, read them with [`Lemke::z`] and [`Lemke::w`]. The same
    /// stages, results and panics.
    pub fn solve_in_place(&mut self, M: &DMatrix<f64>, q: &DVector<f64>) -> LcpOutcome {
        let plain = self.plain_in_place(M, q);
        if plain.status == LcpStatus::Solved || plain.status == LcpStatus::NonFinite {
            return plain;
        }
        let n = q.len();
        self.plain_z[..n].copy_from_slice(&self.z[..n]);
        self.plain_w[..n].copy_from_slice(&self.w[..n]);
        let mut pivots = plain.pivots;
        let s_M = M.amax();
        // Stage 3, first retry: restart from the two complementary bases next to the
        // plain run's secondary ray (z₀ replaced by wₚ or zₚ, p the pair of
        // the entering variable).
        if plain.status == LcpStatus::RayTermination {
            let p_pair = self.ray_entering % n;
            let mut base = Vec::with_capacity(n);
            for j in 0..n {
                if self.row_of[n + j] != NONE {
                    base.push(j);
                }
            }
            for with_p in [true, false] {
                let mut k = 0;
                for &j in base.iter().chain(if with_p { Some(&p_pair) } else { None }) {
                    self.idx[k] = j;
                    k += 1;
                }
                self.cover[..n].fill(1.0);
                let (end, p) = self.run(M, q, 0.0, Some(k), s_M);
                pivots += p;
                if self.judge(M, q, end, 0.0) == LcpStatus::Solved {
                    return self.finish(M, q, LcpStatus::Solved, SolvePath::Regularised, pivots);
                }
            }
        }
        // Stage 3, second retry: continuation on M + δI, δ decreasing to 0, each run warm
        // started from the complementary basis the previous one ended on.
        self.cover[..n].fill(1.0);
        let mut support = None;
        for &rel in REGULARISATION_SHIFTS.iter() {
            let (end, p) = self.run(M, q, rel * s_M, support, s_M);
            pivots += p;
            if self.judge(M, q, end, rel * s_M) == LcpStatus::Solved {
                return self.finish(M, q, LcpStatus::Solved, SolvePath::Regularised, pivots);
            }
            if end == RunEnd::Terminated {
                support = Some(self.support_len);
            }
        }
        // Stage 3, third retry: other covering vectors, original matrix.
        let mut seed = 0x9E37_79B9_7F4A_7C15_u64;
        for _ in 0..EXTRA_COVERING_VECTORS {
            for i in 0..n {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                self.cover[i] = 0.5 + (seed >> 11) as f64 / (1u64 << 53) as f64;
            }
            let (end, p) = self.run(M, q, 0.0, None, s_M);
            pivots += p;
            if self.judge(M, q, end, 0.0) == LcpStatus::Solved {
                return self.finish(M, q, LcpStatus::Solved, SolvePath::Regularised, pivots);
            }
        }
        // Stage 4: exact enumeration.
        if n <= ENUMERATION_MAX_N && self.enumerate(M, q) {
            return self.finish(M, q, LcpStatus::Solved, SolvePath::Enumeration, pivots);
        }
        // Nothing: the plain attempt's iterate.
        self.z[..n].copy_from_slice(&self.plain_z[..n]);
        self.w[..n].copy_from_slice(&self.plain_w[..n]);
        let mut out = plain;
        if n <= ENUMERATION_MAX_N {
            out.status = LcpStatus::RayTermination;
        }
        out.pivots = pivots;
        out
    }

    /// [`Lemke::solve_in_place`] with a guess of the solution's support
    /// (`guess[i]`: `zᵢ > 0`, `wᵢ = 0`), typically the support of the
    /// previous solution of a slowly changing problem (the verifier's
    /// rollout). First, as in [`Lemke::solve_in_place`], non-finite data and
    /// `q ≥ 0` are settled; then the guessed complementary basis
    /// `α = {i : guess[i]}` is solved directly, `z_α = −M_αα⁻¹ q_α` (LU with
    /// partial pivoting), `z = 0` elsewhere, and the point is accepted only
    /// if it passes [`check_solution`] against `M` and `q`, the same test
    /// every answer of [`Lemke::solve`] passes (path
    /// [`SolvePath::WarmStart`], no pivots). Otherwise — an empty guess, a
    /// singular `M_αα`, a failed check — [`Lemke::solve_in_place`] runs
    /// exactly as without a guess.
    ///
    /// When LCP(M, q) has a unique solution (e.g. `M` a P-matrix) the answer
    /// is Lemke's up to rounding. When it has several, the guess picks the
    /// one on the guessed basis if that is one of them, which need not be
    /// the one Lemke would pivot to (for the verifier: the previous step's
    /// contact mode persists while it stays consistent). Deterministic: the
    /// answer depends only on `M`, `q` and `guess`.
    ///
    /// # Panics
    /// If the sizes of `M`, `q` and `guess` disagree.
    pub fn solve_warm_in_place(&mut self, M: &DMatrix<f64>, q: &DVector<f64>, guess: &[bool]) -> LcpOutcome {
        assert_dims(M, q);
        let n = q.len();
        assert_eq!(
            guess.len(),
            n,
            "solve_warm_in_place: guess has length {}, expected {n}",
            guess.len()
        );
        self.reserve(n);
        self.n = n;
        // (A fold without early exit: vectorised.)
        let mut finite = M.as_slice().iter().fold(true, |f, m| f & m.is_finite());
        let mut q_nonneg = true;
        for &x in q.as_slice() {
            finite &= x.is_finite();
            q_nonneg &= x >= 0.0;
        }
        // Non-finite data and q ≥ 0 take the cold path's answers (NonFinite,
        // Trivial); so does an empty guess (z = 0 fails when q ≱ 0).
        if finite && !q_nonneg {
            let mut k = 0;
            for (j, _) in guess.iter().enumerate().filter(|(_, g)| **g) {
                self.idx[k] = j;
                k += 1;
            }
            if k > 0 && self.solve_on_support(M, q, k) && self.check_z(M, q) {
                return self.finish(M, q, LcpStatus::Solved, SolvePath::WarmStart, 0);
            }
        }
        self.solve_in_place(M, q)
    }

    /// Finish a solve with `z = self.z[..n]`: `w` into `self.w` and the
    /// residual (NaN for non-finite data).
    fn finish(
        &mut self,
        M: &DMatrix<f64>,
        q: &DVector<f64>,
        status: LcpStatus,
        path: SolvePath,
        pivots: usize,
    ) -> LcpOutcome {
        let n = q.len();
        if status == LcpStatus::NonFinite && !all_finite(M, q) {
            self.z[..n].fill(f64::NAN);
            self.w[..n].fill(f64::NAN);
            let residual = LcpResidual {
                min_z: f64::NAN,
                min_w: f64::NAN,
                complementarity: f64::NAN,
                tolerance: CHECK_TOL,
                z_scale: f64::NAN,
                w_scale: f64::NAN,
            };
            return LcpOutcome {
                status,
                path,
                pivots,
                residual,
            };
        }
        if let Some(residual) = self.checked.take().filter(|_| status == LcpStatus::Solved) {
            self.w[..n].copy_from_slice(&self.rhs[..n]);
            return LcpOutcome {
                status,
                path,
                pivots,
                residual,
            };
        }
        let (residual, _) = check_into_dispatch(
            self.generic,
            M,
            q,
            &self.z[..n],
            &mut self.zbar[..n],
            &mut self.w[..n],
            &mut self.rowscale[..n],
        );
        LcpOutcome {
            status,
            path,
            pivots,
            residual,
        }
    }

    /// Decide the status of a finished run: check its candidate (`self.z`)
    /// against the original problem; if it fails, or if the run was on the
    /// shifted matrix `M + shift·I` (whose raw candidate solves a perturbed
    /// problem and is never accepted as such: with a tiny shift it passes a
    /// relative check even where the original problem has no solution),
    /// polish it: re-solve its complementary basis with the original data.
    /// Leaves the accepted candidate in `self.z`.
    fn judge(&mut self, M: &DMatrix<f64>, q: &DVector<f64>, end: RunEnd, shift: f64) -> LcpStatus {
        let n = q.len();
        match end {
            RunEnd::Ray => return LcpStatus::RayTermination,
            RunEnd::PivotLimit => return LcpStatus::PivotLimit,
            RunEnd::NonFinite => return LcpStatus::NonFinite,
            RunEnd::Terminated => {}
        }
        if shift == 0.0 && self.check_z(M, q) {
            return LcpStatus::Solved;
        }
        // Polish: z_α solves M_αα z_α = −q_α on the final basis' z-set α
        // (left in `self.idx[..self.support_len]` for a warm start).
        let mut k = 0;
        for j in 0..n {
            if self.row_of[n + j] != NONE {
                self.idx[k] = j;
                k += 1;
            }
        }
        self.support_len = k;
        if self.solve_on_support(M, q, k) && self.check_z(M, q) {
            return LcpStatus::Solved;
        }
        LcpStatus::Inaccurate
    }

    /// [`check_into`] on `self.z` (`self.rhs` holds `w`); if accepted,
    /// `self.z` becomes the cleaned `z̄`.
    fn check_z(&mut self, M: &DMatrix<f64>, q: &DVector<f64>) -> bool {
        let n = q.len();
        let (mut res, ok) = check_into_dispatch(
            self.generic,
            M,
            q,
            &self.z[..n],
            &mut self.zbar[..n],
            &mut self.rhs[..n],
            &mut self.rowscale[..n],
        );
        self.checked = None;
        if ok {
            self.z[..n].copy_from_slice(&self.zbar[..n]);
            // Checking the cleaned z again changes only min_z.
            res.min_z = self.z[..n].iter().fold(f64::INFINITY, |m, &v| m.min(v));
            self.checked = Some(res);
        }
        ok
    }

    /// Set `self.z` to the complementary-basis point with support
    /// `self.idx[..k]`: `z_α = −M_αα⁻¹ q_α`, zero elsewhere. False if
    /// `M_αα` is (numerically) singular.
    fn solve_on_support(&mut self, M: &DMatrix<f64>, q: &DVector<f64>, k: usize) -> bool {
        let n = q.len();
        self.checked = None;
        let (data, idx) = (&M.as_slice()[..n * n], &self.idx[..k]);
        for (a, &i) in idx.iter().enumerate() {
            self.rhs[a] = -q[i];
            for (x, &j) in self.lu[a * k..(a + 1) * k].iter_mut().zip(idx) {
                *x = data[j * n + i];
            }
        }
        if !sized!(self.generic, k, lu_solve(&mut self.lu[..k * k], k, &mut self.rhs[..k])) {
            return false;
        }
        self.z[..n].fill(0.0);
        for a in 0..k {
            self.z[self.idx[a]] = self.rhs[a];
        }
        true
    }

    /// Enumerate the complementary bases; on success the solution is left in
    /// `self.z`.
    fn enumerate(&mut self, M: &DMatrix<f64>, q: &DVector<f64>) -> bool {
        let n = q.len();
        for mask in 0u32..(1u32 << n) {
            let mut k = 0;
            for j in 0..n {
                if mask & (1 << j) != 0 {
                    self.idx[k] = j;
                    k += 1;
                }
            }
            if self.solve_on_support(M, q, k) && self.check_z(M, q) {
                return true;
            }
        }
        false
    }

    /// One run of lexicographic Lemke on LCP(M + shift·I, q); leaves `z`
    /// (original units, clamped at 0) in `self.z`. Preconditions: data
    /// finite, `min q < 0`, workspace reserved.
    ///
    /// Cold start (`warm = false`): basis `w`, covering vector `self.cover`.
    /// Warm start (`warm = true`): first pivot into the complementary basis
    /// with `z_α` basic, `α = self.idx[..k]` (a principal pivot transform of
    /// the problem, done as Gaussian elimination with complete pivoting on
    /// the `α` block), then run Lemke on the transformed problem with
    /// covering vector of ones; if that basis is already feasible the run
    /// ends at once. A (numerically) singular `M_αα` falls back to a cold
    /// start. `s_M0 = max|Mᵢⱼ|` of the original `M`.
    fn run(
        &mut self,
        M: &DMatrix<f64>,
        q: &DVector<f64>,
        shift: f64,
        warm: Option<usize>,
        s_M0: f64,
    ) -> (RunEnd, usize) {
        sized!(self.generic, q.len(), Self::run_sized(self, M, q, shift, warm, s_M0))
    }

    /// [`Lemke::run`] for `n = N` (`N = 0`: any `n`): normalise, set up the
    /// (possibly warm) start tableau, the first pivot (`z₀` enters), then
    /// complementary pivots until `z₀` leaves, a ray, the pivot limit or a
    /// non-finite column.
    fn run_sized<const N: usize>(
        &mut self,
        M: &DMatrix<f64>,
        q: &DVector<f64>,
        shift: f64,
        warm: Option<usize>,
        s_M0: f64,
    ) -> (RunEnd, usize) {
        let n = if N == 0 { q.len() } else { N };
        self.checked = None;
        // Normalise: M' = (M + shift I)/s_M, q' = q/s_q.
        let data = &M.as_slice()[..n * n];
        let mut s_M = s_M0;
        if shift != 0.0 {
            s_M = (0..n).fold(s_M, |a, i| a.max((data[i * n + i] + shift).abs()));
        }
        if s_M == 0.0 {
            s_M = 1.0;
        }
        let s_q = amax(q.as_slice());
        let mut pivots = self.start_tableau::<N>(n, M, q, shift, warm, (1.0 / s_M, 1.0 / s_q));
        // Lexicographic reference: the variables basic at the start, in row
        // order (the identity of the possibly transformed problem).
        for r in 0..n {
            self.lexref[r] = self.basic[r];
        }
        let Some(r) = self.first_pivot_row::<N>(n) else {
            // Only after a warm start: the start basis is feasible.
            return (self.extract::<N>(n, s_q / s_M, RunEnd::Terminated), pivots);
        };
        let limit = pivots + self.pivot_limit.unwrap_or(50 * n + 100);
        let leaving = self.pivot::<N>(n, r, n);
        pivots += 1;
        let end = self.complementary_pivots::<N>(n, leaving, limit, &mut pivots);
        (self.extract::<N>(n, s_q / s_M, end), pivots)
    }

    /// The start tableau `x_B + T x_N = b` of [`Lemke::run_sized`] with
    /// `x_B = w`, `x_N = (z, z₀)`: `w − M' z − d z₀ = q'`, i.e.
    /// `T = [−M', −d]`, `b = q'` (`inv = (1/s_M, 1/s_q)`); with a warm start
    /// (`warm = Some(k)`) `z_α` brought in for `w_α`, `α = self.idx[..k]`
    /// (largest available pivot first; a pivot at or below [`PIVOT_TOL`]
    /// falls back to the cold start) and the covering column set to ones.
    /// Returns the pivots made.
    #[inline(always)]
    fn start_tableau<const N: usize>(
        &mut self,
        n: usize,
        M: &DMatrix<f64>,
        q: &DVector<f64>,
        shift: f64,
        warm: Option<usize>,
        inv: (f64, f64),
    ) -> usize {
        let n = if N == 0 { n } else { N };
        let (stride, rhs, z0) = (n + 2, n + 1, 2 * n);
        let data = &M.as_slice()[..n * n];
        let (inv_M, inv_q) = inv;
        let mut pivots = 0;
        let mut warm = warm;
        'fill: loop {
            for (i, row) in self.tab[..n * stride].chunks_exact_mut(stride).enumerate() {
                for (j, x) in row[..n].iter_mut().enumerate() {
                    *x = -data[j * n + i] * inv_M;
                }
                row[i] -= shift * inv_M;
                row[n] = -self.cover[i];
                row[rhs] = q[i] * inv_q;
            }
            for i in 0..n {
                self.basic[i] = i;
                self.row_of[i] = i;
                self.col_of[i] = NONE;
                self.nonbasic[i] = n + i;
                self.col_of[n + i] = i;
                self.row_of[n + i] = NONE;
            }
            self.nonbasic[n] = z0;
            self.col_of[z0] = n;
            self.row_of[z0] = NONE;
            if let Some(k) = warm {
                // Bring z_α in and w_α out, largest available pivot first.
                for _ in 0..k {
                    let (mut best, mut at) = (0.0_f64, (0, 0));
                    for &i in &self.idx[..k] {
                        let r = self.row_of[i];
                        if r == NONE {
                            continue;
                        }
                        for &j in &self.idx[..k] {
                            let c = self.col_of[n + j];
                            if c != NONE && self.tab[r * stride + c].abs() > best {
                                best = self.tab[r * stride + c].abs();
                                at = (r, c);
                            }
                        }
                    }
                    if best <= PIVOT_TOL {
                        warm = None;
                        continue 'fill;
                    }
                    self.pivot::<N>(n, at.0, at.1);
                    pivots += 1;
                }
                for r in 0..n {
                    self.tab[r * stride + n] = -1.0;
                }
            }
            return pivots;
        }
    }

    /// The row of the first pivot (`z₀` enters): the row of min `bᵢ/dᵢ`,
    /// among ties the largest (it keeps the tableau lexicographically
    /// positive); `None` when every ratio is `≥ 0` (the start basis is
    /// feasible).
    #[inline(always)]
    fn first_pivot_row<const N: usize>(&mut self, n: usize) -> Option<usize> {
        let n = if N == 0 { n } else { N };
        let (stride, rhs) = (n + 2, n + 1);
        let mut best = f64::INFINITY;
        {
            let (tab, ratio) = (&self.tab[..n * stride], &mut self.ratio[..n]);
            for (row, x) in tab.chunks_exact(stride).zip(ratio.iter_mut()) {
                *x = row[rhs] / -row[n];
                best = best.min(*x);
            }
        }
        if best >= 0.0 {
            return None;
        }
        let band = TIE_TOL * best.abs().max(1.0);
        let mut r = 0;
        for (i, &x) in self.ratio[..n].iter().enumerate() {
            if x <= best + band {
                r = i;
            }
        }
        Some(r)
    }

    /// Complementary pivoting from the basis after the first pivot (`leaving`
    /// left it): the complement of the variable that left enters, the
    /// lexicographic ratio test picks the row, until `z₀` leaves
    /// (`Terminated`), a ray, `limit` pivots in all or a non-finite column.
    #[inline(always)]
    fn complementary_pivots<const N: usize>(
        &mut self,
        n: usize,
        mut leaving: usize,
        limit: usize,
        pivots: &mut usize,
    ) -> RunEnd {
        let n = if N == 0 { n } else { N };
        let z0 = 2 * n;
        loop {
            let entering = if leaving < n { leaving + n } else { leaving - n };
            if *pivots >= limit {
                return RunEnd::PivotLimit;
            }
            let c = self.col_of[entering];
            let r = match self.ratio_test::<N>(n, c) {
                Ok(Some(r)) => r,
                Ok(None) => {
                    self.ray_entering = entering;
                    return RunEnd::Ray;
                }
                Err(()) => return RunEnd::NonFinite,
            };
            leaving = self.pivot::<N>(n, r, c);
            *pivots += 1;
            if leaving == z0 {
                return RunEnd::Terminated;
            }
        }
    }

    /// Read `z = z' · back` off the tableau into `self.z` (clamped at 0);
    /// `NonFinite` if it is not finite, else `end`.
    #[inline(always)]
    fn extract<const N: usize>(&mut self, n: usize, back: f64, end: RunEnd) -> RunEnd {
        let n = if N == 0 { n } else { N };
        let stride = n + 2;
        let mut finite = true;
        for j in 0..n {
            let r = self.row_of[n + j];
            let v = if r == NONE { 0.0 } else { self.tab[r * stride + n + 1] };
            finite &= v.is_finite();
            self.z[j] = v.max(0.0) * back;
        }
        if finite { end } else { RunEnd::NonFinite }
    }

    /// Lexicographic minimum-ratio test on column `c`: the blocking row, or
    /// `None` on a ray, `Err` on a non-finite column.
    #[inline(always)]
    fn ratio_test<const N: usize>(&mut self, n: usize, c: usize) -> Result<Option<usize>, ()> {
        let n = if N == 0 { n } else { N };
        let stride = n + 2;
        let rhs = n + 1;
        let tab = &self.tab[..n * stride];
        let ratio = &mut self.ratio[..n];
        let mut colmax = 0.0_f64;
        for row in tab.chunks_exact(stride) {
            colmax = colmax.max(row[c].abs());
        }
        if !colmax.is_finite() {
            return Err(());
        }
        let tol = PIVOT_TOL * colmax.max(1.0);
        // Ratios of the eligible rows (a > tol); the others are never read.
        let mut best = f64::INFINITY;
        for (row, x) in tab.chunks_exact(stride).zip(ratio.iter_mut()) {
            let a = row[c];
            if a > tol {
                *x = row[rhs].max(0.0) / a;
                best = best.min(*x);
            }
        }
        if best == f64::INFINITY {
            return Ok(None);
        }
        let band = TIE_TOL * best.abs().max(1.0);
        let (mut count, mut first) = (0, 0);
        for (i, row) in tab.chunks_exact(stride).enumerate() {
            if row[c] > tol && ratio[i] <= best + band {
                if count == 0 {
                    first = i;
                }
                count += 1;
            }
        }
        if count == 1 {
            return Ok(Some(first));
        }
        self.ties.clear();
        for (i, row) in tab.chunks_exact(stride).enumerate() {
            if row[c] > tol && ratio[i] <= best + band {
                self.ties.push(i);
            }
        }
        // The artificial variable leaving ends the run: prefer it.
        let z0_row = self.row_of[2 * n];
        if z0_row != NONE && self.ties.contains(&z0_row) {
            return Ok(Some(z0_row));
        }
        // Break ties on the columns of B⁻¹ relative to the start basis (the
        // columns of its variables `lexref`; for a cold start w₀, w₁, ...):
        // the column of a variable is e_k if it is basic in row k, else its
        // T column.
        for j in 0..n {
            let v = self.lexref[j];
            let (kr, kc) = (self.row_of[v], self.col_of[v]);
            let value = |i: usize| -> f64 {
                let b = if kc != NONE {
                    tab[i * stride + kc]
                } else if i == kr {
                    1.0
                } else {
                    0.0
                };
                b / tab[i * stride + c]
            };
            let mut best = f64::INFINITY;
            for &i in &self.ties {
                best = best.min(value(i));
            }
            let band = TIE_TOL * best.abs().max(1.0);
            self.ties.retain(|&i| value(i) <= best + band);
            if self.ties.len() == 1 {
                break;
            }
        }
        Ok(Some(self.ties[0]))
    }

    /// Pivot on row `r`, column `c` of the condensed tableau; returns the
    /// variable that left the basis (now non-basic in column `c`).
    #[inline(always)]
    fn pivot<const N: usize>(&mut self, n: usize, r: usize, c: usize) -> usize {
        let n = if N == 0 { n } else { N };
        let stride = n + 2;
        let p = self.tab[r * stride + c];
        let inv = 1.0 / p;
        {
            let row_r = &mut self.tab[r * stride..(r + 1) * stride];
            for x in row_r.iter_mut() {
                *x *= inv;
            }
            row_r[c] = inv;
        }
        let (before, rest) = self.tab[..n * stride].split_at_mut(r * stride);
        let (row_r, after) = rest.split_at_mut(stride);
        let row_r = &*row_r;
        let update = |row: &mut [f64]| {
            let f = row[c];
            if f != 0.0 {
                for (x, &y) in row.iter_mut().zip(row_r.iter()) {
                    *x -= f * y;
                }
                row[c] = -f * inv;
            }
        };
        before.chunks_exact_mut(stride).for_each(update);
        after.chunks_exact_mut(stride).for_each(update);
        let entering = self.nonbasic[c];
        let leaving = self.basic[r];
        self.basic[r] = entering;
        self.row_of[entering] = r;
        self.col_of[entering] = NONE;
        self.nonbasic[c] = leaving;
        self.col_of[leaving] = c;
        self.row_of[leaving] = NONE;
        leaving
    }
}

/// Solve `A x = b` in place by Gaussian elimination with partial pivoting
/// (`A` k×k row-major, overwritten; `b` overwritten by `x`). False if a pivot
/// is zero or the result is not finite. Compiled for `k = K` (`K = 0`: any
/// `k`; the same operations).
fn lu_solve<const K: usize>(a: &mut [f64], k: usize, b: &mut [f64]) -> bool {
    let k = if K == 0 { k } else { K };
    let (a, b) = (&mut a[..k * k], &mut b[..k]);
    for col in 0..k {
        let mut p = col;
        let mut pmax = a[col * k + col].abs();
        for i in col + 1..k {
            let v = a[i * k + col].abs();
            if v > pmax {
                pmax = v;
                p = i;
            }
        }
        if pmax == 0.0 || !pmax.is_finite() {
            return false;
        }
        if p != col {
            for j in 0..k {
                a.swap(p * k + j, col * k + j);
            }
            b.swap(p, col);
        }
        let inv = 1.0 / a[col * k + col];
        for i in col + 1..k {
            let f = a[i * k + col] * inv;
            if f != 0.0 {
                for j in col + 1..k {
                    a[i * k + j] -= f * a[col * k + j];
                }
                b[i] -= f * b[col];
            }
        }
    }
    for col in (0..k).rev() {
        let mut s = b[col];
        for j in col + 1..k {
            s -= a[col * k + j] * b[j];
        }
        b[col] = s / a[col * k + col];
    }
    b[..k].iter().all(|x| x.is_finite())
}

/// Robust solve of LCP(M, q) with a fresh workspace:
/// `Lemke::new(q.len()).solve(M, q)` (see [`Lemke::solve`]).
pub fn solve_lcp(M: &DMatrix<f64>, q: &DVector<f64>) -> LcpSolution {
    Lemke::new(q.len()).solve(M, q)
}

/// Brute-force solvability oracle for LCP(M, q) (`M` n×n, `q` length n):
/// tries all 2ⁿ complementary bases — for each support set α, `z_α` solves
/// `M_αα z_α = −q_α` (LU with partial pivoting), `z = 0` off α — and returns
/// the first `z` that passes [`check_solution`], or `None` if none does.
///
/// It shares no pivoting code with Lemke. Every solution Lemke can return
/// sits at a nonsingular complementary basis, so `None` proves that no method
/// of this module can succeed; an LCP whose only solutions need a singular
/// `M_αα` (possible only in degenerate cases) is reported unsolvable. For
/// `n >` [`ENUMERATION_MAX_N`] it does not run and returns `None`; non-finite
/// data also give `None`.
///
/// # Panics
/// If the sizes of `M` and `q` disagree.
pub fn solve_by_enumeration(M: &DMatrix<f64>, q: &DVector<f64>) -> Option<DVector<f64>> {
    assert_dims(M, q);
    let n = q.len();
    if n > ENUMERATION_MAX_N || !all_finite(M, q) {
        return None;
    }
    let mut lemke = Lemke::new(n);
    if lemke.enumerate(M, q) {
        Some(DVector::from_column_slice(&lemke.z[..n]))
    } else {
        None
    }
}
