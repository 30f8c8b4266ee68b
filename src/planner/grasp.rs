//! Grasp quantities of a contact mode — `G_A`, `G_Aμ`, `J_A`, `J_Aμ` of
//! (12), (13), (18) — and the conditions (24)–(28) with their margins.
//!
//! Ordering of `f_A` (length `k = 2nR + nS`): contact by contact in the
//! mode's order, `f_N` then (rolling only) `f_T`. A sliding contact's
//! tangential force is `f_T = −μ σ f_N` with `σ = sgn(v_T)` (9)–(11).

use crate::pmatrix::{PMatrixReport, pmatrix_test};
use nalgebra::{DMatrix, DVector};

use crate::contact_mode::{ContactKind, Mode};
use crate::geometry::{ContactKinematics, JacobianRow};
use crate::model::Model;

/// The grasp matrices of a mode at an instant.
#[derive(Debug, Clone)]
pub struct GraspMatrices {
    /// `G_A` (3 × k): object wrenches of the constrained directions (18).
    pub G_A: DMatrix<f64>,
    /// `G_Aμ` (3 × k): object wrenches of the force components (12).
    pub G_Amu: DMatrix<f64>,
    /// `J_A` (k × nθ): hand Jacobian rows of the constrained directions (18).
    pub J_A: DMatrix<f64>,
    /// `J_Aμ` (k × nθ): hand Jacobian rows of the force components (13).
    pub J_Amu: DMatrix<f64>,
    /// Velocity-product terms `Ġ_Aᵀ q̇ − J̇_A θ̇` of (20) (length k).
    pub bias: DVector<f64>,
    /// Relative velocities of the constrained directions (length k).
    pub velocity: DVector<f64>,
    /// Gaps for the normal rows, 0 for tangential rows (length k).
    pub gap: DVector<f64>,
    /// For each row: `true` if it is a normal row.
    pub is_normal: Vec<bool>,
}

impl GraspMatrices {
    /// Empty matrices (0 × 0), to be filled by [`grasp_matrices_into`].
    pub fn empty() -> Self {
        GraspMatrices {
            G_A: DMatrix::zeros(0, 0),
            G_Amu: DMatrix::zeros(0, 0),
            J_A: DMatrix::zeros(0, 0),
            J_Amu: DMatrix::zeros(0, 0),
            bias: DVector::zeros(0),
            velocity: DVector::zeros(0),
            gap: DVector::zeros(0),
            is_normal: Vec::new(),
        }
    }
}

/// The grasp matrices of `mode` from the contacts' kinematics `kin` (one
/// per mode contact, same order) and the sliding signs `sigma` (`sgn(v_T)`
/// per contact, ignored for rolling ones), column by column as the paper
/// defines them: each contact's normal direction is constrained (16), a
/// rolling contact's tangential one too (17), giving `G_A`, `J_A` of (18);
/// the force components are `f_N`, `f_T` of a rolling contact and `f_N` of
/// a sliding one, whose friction `f_T = −μ σ f_N` (9)–(11) folds into its
/// column of `G_Aμ` (12) and row of `J_Aμ` (13).
pub fn grasp_matrices<J: JacobianRow>(
    mode: &Mode,
    kin: &[ContactKinematics<J>],
    sigma: &[f64],
    mu: f64,
) -> GraspMatrices {
    let k = mode.k();
    let n = kin.first().map_or(0, |c| c.j_n.as_slice().len());
    let row_of = |j: &J| DMatrix::from_row_slice(1, n, j.as_slice());
    let mut g = GraspMatrices {
        G_A: DMatrix::zeros(3, k),
        G_Amu: DMatrix::zeros(3, k),
        J_A: DMatrix::zeros(k, n),
        J_Amu: DMatrix::zeros(k, n),
        bias: DVector::zeros(k),
        velocity: DVector::zeros(k),
        gap: DVector::zeros(k),
        is_normal: Vec::with_capacity(k),
    };
    let mut row = 0;
    for (i, (c, kc)) in mode.contacts.iter().zip(kin).enumerate() {
        let (j_n, j_t) = (row_of(&kc.j_n), row_of(&kc.j_t));
        g.G_A.set_column(row, &kc.g_n);
        g.J_A.set_row(row, &j_n.row(0));
        (g.bias[row], g.velocity[row], g.gap[row]) = (kc.bias_n, kc.v_n, kc.gap);
        g.is_normal.push(true);
        match c.kind {
            ContactKind::Rolling => {
                g.G_Amu.set_column(row, &kc.g_n);
                g.J_Amu.set_row(row, &j_n.row(0));
                g.G_Amu.set_column(row + 1, &kc.g_t);
                g.J_Amu.set_row(row + 1, &j_t.row(0));
                row += 1;
                g.G_A.set_column(row, &kc.g_t);
                g.J_A.set_row(row, &j_t.row(0));
                (g.bias[row], g.velocity[row]) = (kc.bias_t, kc.v_t);
                g.is_normal.push(false);
            }
            ContactKind::Sliding => {
                let u = -mu * sigma[i];
                g.G_Amu.set_column(row, &(kc.g_n + kc.g_t * u));
                g.J_Amu.set_row(row, &(j_n + j_t * u).row(0));
            }
        }
        row += 1;
    }
    g
}

/// Fast path of [`grasp_matrices`]: written into `g`, whose buffers are
/// reused when their sizes already fit (as along a segment in one mode),
/// entry by entry on the column-major storage. The same bits (test
/// `fast_paths::grasp_matrices_into_matches_columns`).
pub fn grasp_matrices_into<J: JacobianRow>(
    g: &mut GraspMatrices,
    mode: &Mode,
    kin: &[ContactKinematics<J>],
    sigma: &[f64],
    mu: f64,
) {
    fill_grasp_matrices(g, mode, kin, Some((sigma, mu)));
}

/// The constrained directions only — `G_A`, `J_A`, `bias`, `velocity`,
/// `gap`, `is_normal` as [`grasp_matrices_into`] writes them — for the
/// joint accelerations (33), which need no force components; `G_Aμ`, `J_Aμ`
/// are left as they are.
pub fn constraint_matrices_into<J: JacobianRow>(g: &mut GraspMatrices, mode: &Mode, kin: &[ContactKinematics<J>]) {
    fill_grasp_matrices(g, mode, kin, None);
}

/// [`grasp_matrices_into`]; the force components `G_Aμ`, `J_Aμ` only when
/// `force` (the sliding signs and μ) is given.
fn fill_grasp_matrices<J: JacobianRow>(
    g: &mut GraspMatrices,
    mode: &Mode,
    kin: &[ContactKinematics<J>],
    force: Option<(&[f64], f64)>,
) {
    let k = mode.k();
    let n = kin.first().map_or(0, |c| c.j_n.as_slice().len());
    // Every entry of `G_A`, `J_A`, `bias`, `velocity` (and, with `force`,
    // of `G_Aμ`, `J_Aμ`) is written below, one column or row per force
    // component; only the gaps of tangential rows stay as they are, zero.
    let sized_matrix = |m: &mut DMatrix<f64>, r: usize, c: usize| {
        if m.shape() != (r, c) {
            *m = DMatrix::zeros(r, c);
        }
    };
    let sized_vector = |v: &mut DVector<f64>| {
        if v.len() != k {
            *v = DVector::zeros(k);
        }
    };
    sized_matrix(&mut g.G_A, 3, k);
    sized_matrix(&mut g.J_A, k, n);
    if force.is_some() {
        sized_matrix(&mut g.G_Amu, 3, k);
        sized_matrix(&mut g.J_Amu, k, n);
    }
    sized_vector(&mut g.bias);
    sized_vector(&mut g.velocity);
    sized_vector(&mut g.gap);
    g.gap.as_mut_slice().fill(0.0);
    g.is_normal.clear();
    // Column-major storage: `G` entry (i, c) at `3c + i`, `J` entry (r, j) at `jk + r`.
    let (G_A, G_Amu) = (g.G_A.as_mut_slice(), g.G_Amu.as_mut_slice());
    let (J_A, J_Amu) = (g.J_A.as_mut_slice(), g.J_Amu.as_mut_slice());
    let (bias, velocity, gap) = (g.bias.as_mut_slice(), g.velocity.as_mut_slice(), g.gap.as_mut_slice());
    let set_row = |m: &mut [f64], row: usize, v: &J| {
        for (j, &x) in v.as_slice().iter().enumerate() {
            m[j * k + row] = x;
        }
    };
    let mut row = 0;
    for (i, (c, kc)) in mode.contacts.iter().zip(kin).enumerate() {
        G_A[3 * row..3 * row + 3].copy_from_slice(kc.g_n.as_slice());
        set_row(J_A, row, &kc.j_n);
        bias[row] = kc.bias_n;
        velocity[row] = kc.v_n;
        gap[row] = kc.gap;
        g.is_normal.push(true);
        match (c.kind, force) {
            (ContactKind::Rolling, _) => {
                if force.is_some() {
                    G_Amu[3 * row..3 * row + 3].copy_from_slice(kc.g_n.as_slice());
                    set_row(J_Amu, row, &kc.j_n);
                    G_Amu[3 * row + 3..3 * row + 6].copy_from_slice(kc.g_t.as_slice());
                    set_row(J_Amu, row + 1, &kc.j_t);
                }
                row += 1;
                G_A[3 * row..3 * row + 3].copy_from_slice(kc.g_t.as_slice());
                set_row(J_A, row, &kc.j_t);
                bias[row] = kc.bias_t;
                velocity[row] = kc.v_t;
                g.is_normal.push(false);
            }
            (ContactKind::Sliding, None) => {}
            (ContactKind::Sliding, Some((sigma, mu))) => {
                let u = -mu * sigma[i];
                for r in 0..3 {
                    G_Amu[3 * row + r] = kc.g_n[r] + kc.g_t[r] * u;
                }
                for (j, (a, b)) in kc.j_n.as_slice().iter().zip(kc.j_t.as_slice()).enumerate() {
                    J_Amu[j * k + row] = a + b * u;
                }
            }
        }
        row += 1;
    }
}

/// The residual of the acceleration-level contact constraint (20),
/// `G_Aᵀ q̈ − J_A θ̈ + Ġ_Aᵀq̇ − J̇_Aθ̇` (length k; zero when `θ̈` keeps the
/// contacts of `g` closed and rolling ones rolling), for the object
/// acceleration `q_ddot` and joint accelerations `theta_ddot` (length nθ).
pub fn acceleration_constraint_residual(g: &GraspMatrices, q_ddot: [f64; 3], theta_ddot: &[f64]) -> DVector<f64> {
    g.G_A.transpose() * nalgebra::Vector3::from(q_ddot) - &g.J_A * DVector::from_column_slice(theta_ddot) + &g.bias
}

/// Margins of the conditions (22)–(28) at an instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConditionMargins {
    /// Smallest over largest singular value of `J_A` (24).
    pub sigma_J_A: f64,
    /// Same for `J_Aμ` (25).
    pub sigma_J_Amu: f64,
    /// Same for `G_A` (26).
    pub sigma_G_A: f64,
    /// Same for `G_Aμ` (27).
    pub sigma_G_Amu: f64,
    /// The P-matrix test of `A` (28), with its smallest principal minor.
    pub pmatrix: PMatrixReport,
}

/// Which of (24)–(28) failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConditionFailure {
    /// Counting conditions (22), (23).
    Counts,
    /// A rank condition: the matrix name and its relative smallest singular value.
    Rank(&'static str, f64),
    /// (28): `A` is not a P-matrix; its smallest principal minor.
    NotPMatrix(f64),
}

/// The rank margin of (24)–(27): the `want`-th largest singular value of
/// `m` over its largest (0 when `m` has fewer singular values or is zero),
/// by nalgebra's SVD.
pub fn relative_singular_value(m: &DMatrix<f64>, want: usize) -> f64 {
    let mut s: Vec<f64> = m.singular_values().iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    if s.len() < want || s[0] <= 0.0 {
        return 0.0;
    }
    s[want - 1] / s[0]
}

/// Fast path of [`relative_singular_value`]: a finite wide matrix whose
/// `want` is its row count (`J_A`, `G_A` of the paper hand) by one-sided
/// Jacobi on the stack (`relative_sigma_jacobi`), compiled for the paper
/// hand's shapes; anything else by [`relative_singular_value`]. Agrees to
/// round-off (test `fast_paths::jacobi_rank_margin_matches_svd`).
pub fn relative_singular_value_fast(m: &DMatrix<f64>, want: usize) -> f64 {
    if want == m.nrows()
        && m.nrows() <= m.ncols()
        && m.nrows() <= JACOBI_ROWS
        && m.ncols() <= JACOBI_COLS
        && m.as_slice().iter().all(|x| x.is_finite())
    {
        // The paper hand's shapes compiled for their size, others in the
        // smallest stack buffer that fits: the same arithmetic either way.
        return match m.shape() {
            (3, 3) => relative_sigma_jacobi::<3, 3>(m, 3, 3),
            (3, 4) => relative_sigma_jacobi::<3, 4>(m, 3, 4),
            (4, 4) => relative_sigma_jacobi::<4, 4>(m, 4, 4),
            (r, c) if r <= 4 && c <= 8 => relative_sigma_jacobi::<4, 8>(m, r, c),
            (r, c) => relative_sigma_jacobi::<JACOBI_ROWS, JACOBI_COLS>(m, r, c),
        };
    }
    relative_singular_value(m, want)
}

/// Largest row count of `relative_sigma_jacobi`'s stack buffer.
const JACOBI_ROWS: usize = 16;
/// Largest column count of `relative_sigma_jacobi`'s stack buffer.
const JACOBI_COLS: usize = 32;
/// Most sweeps of `relative_sigma_jacobi` (it converges quadratically;
/// a 4-row matrix needs a handful).
const JACOBI_MAX_SWEEPS: usize = 60;
/// Two rows count as orthogonal in `relative_sigma_jacobi` when
/// `|⟨u_p, u_q⟩| ≤ JACOBI_ORTHOGONAL · |u_p| |u_q|`.
const JACOBI_ORTHOGONAL: f64 = 1e-15;

/// `σ_min/σ_max` of the `r × c` matrix `m` with `r ≤ c ≤ C`, `r ≤ R` (its `r` singular
/// values), by one-sided (Hestenes) Jacobi on its rows: rotate pairs of rows
/// until they are mutually orthogonal; the row norms are then the singular
/// values, to high relative accuracy. On the stack, no allocation.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn relative_sigma_jacobi<const R: usize, const C: usize>(m: &DMatrix<f64>, r: usize, c: usize) -> f64 {
    let mut u = [[0.0; C]; R];
    for (i, row) in u[..r].iter_mut().enumerate() {
        for (j, x) in row[..c].iter_mut().enumerate() {
            *x = m[(i, j)];
        }
    }
    for _sweep in 0..JACOBI_MAX_SWEEPS {
        let mut rotated = false;
        for p in 0..r {
            for q in p + 1..r {
                let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                for j in 0..c {
                    alpha += u[p][j] * u[p][j];
                    beta += u[q][j] * u[q][j];
                    gamma += u[p][j] * u[q][j];
                }
                if gamma == 0.0 || gamma.abs() <= JACOBI_ORTHOGONAL * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let cs = 1.0 / (1.0 + t * t).sqrt();
                let sn = cs * t;
                for j in 0..c {
                    let (a, b) = (u[p][j], u[q][j]);
                    u[p][j] = cs * a - sn * b;
                    u[q][j] = sn * a + cs * b;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let norms = u[..r]
        .iter()
        .map(|row| row[..c].iter().map(|x| x * x).sum::<f64>().sqrt());
    let (lo, hi) = norms.fold((f64::INFINITY, 0.0_f64), |(lo, hi), s| (lo.min(s), hi.max(s)));
    if r == 0 || hi <= 0.0 { 0.0 } else { lo / hi }
}

/// Whether `a` and `b` have the same shape and the same bits in every entry.
fn same_bits(a: &DMatrix<f64>, b: &DMatrix<f64>) -> bool {
    a.shape() == b.shape()
        && a.as_slice()
            .iter()
            .zip(b.as_slice())
            .all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The matrix `A = [G_Aᵀ, −J_A] M⁻¹ [G_Aμᵀ, −J_Aμ]ᵀ` of the contact LCP
/// (21), k × k, with `M = diag(Mo, Ma)`:
/// `A = G_Aᵀ Mo⁻¹ G_Aμ + J_A Ma⁻¹ J_Aμᵀ`; `Ma_inv` is `Ma(θ)⁻¹` (nθ × nθ).
pub fn a_matrix(model: &Model, g: &GraspMatrices, Ma_inv: &DMatrix<f64>) -> DMatrix<f64> {
    let mo = model.object_mass_matrix();
    let mo_inv = DMatrix::from_diagonal(&DVector::from_vec(vec![
        1.0 / mo[(0, 0)],
        1.0 / mo[(1, 1)],
        1.0 / mo[(2, 2)],
    ]));
    g.G_A.transpose() * mo_inv * &g.G_Amu + &g.J_A * Ma_inv * g.J_Amu.transpose()
}

/// Above this many rows and joints nalgebra multiplies by another method
/// (matrixmultiply), whose sums [`a_matrix_into`] does not reproduce: it
/// calls [`a_matrix`] then.
const A_MATRIX_SMALL: usize = 5;

/// Joints of the row `J_A Ma⁻¹` that [`a_matrix_into`] holds on the stack.
const A_MATRIX_STACK: usize = 16;

/// Fast path of [`a_matrix`] (21), written into `a` (resized to k × k if
/// needed): `(G_Aᵀ Mo⁻¹) G_Aμ + (J_A Ma⁻¹) J_Aμᵀ` on the column-major
/// storage, each product summed over the inner index in order from its
/// first term, exactly as nalgebra's small-matrix products are (`Mo⁻¹`'s
/// zero off-diagonal terms included), so the entries are the same bits
/// (test `fast_paths::a_matrix_into_matches_a_matrix`).
pub fn a_matrix_into(model: &Model, g: &GraspMatrices, Ma_inv: &DMatrix<f64>, a: &mut DMatrix<f64>) {
    let mo = model.object_mass_matrix();
    let d = [1.0 / mo[(0, 0)], 1.0 / mo[(1, 1)], 1.0 / mo[(2, 2)]];
    let (k, n) = g.J_A.shape();
    if k > A_MATRIX_SMALL && n > A_MATRIX_SMALL {
        *a = a_matrix(model, g, Ma_inv);
        return;
    }
    if a.shape() != (k, k) {
        *a = DMatrix::zeros(k, k);
    }
    // The paper hand's shapes compiled for their size (the loops unroll),
    // others with the row `J_A Ma⁻¹` on the stack or the heap: the same sums.
    match (k, n) {
        (2, 4) => a_matrix_entries(d, g, Ma_inv, a, 2, &mut [0.0; 4]),
        (3, 4) => a_matrix_entries(d, g, Ma_inv, a, 3, &mut [0.0; 4]),
        (4, 4) => a_matrix_entries(d, g, Ma_inv, a, 4, &mut [0.0; 4]),
        _ if n <= A_MATRIX_STACK => a_matrix_entries(d, g, Ma_inv, a, k, &mut [0.0; A_MATRIX_STACK][..n]),
        _ => a_matrix_entries(d, g, Ma_inv, a, k, &mut vec![0.0; n]),
    }
}

/// The entries of [`a_matrix_into`] for `k` rows and `n = z.len()` joints
/// (`a` already k × k; `d` the diagonal of `Mo⁻¹`; `z` scratch for a row
/// of `J_A Ma⁻¹`).
#[inline(always)]
fn a_matrix_entries(
    d: [f64; 3],
    g: &GraspMatrices,
    Ma_inv: &DMatrix<f64>,
    a: &mut DMatrix<f64>,
    k: usize,
    z: &mut [f64],
) {
    let n = z.len();
    let mo_inv = |i: usize, j: usize| if i == j { d[i] } else { 0.0 };
    // Column-major storage: `G` (3 × k) entry (i, c) at `3c + i`, `J` (k × n)
    // entry (r, j) at `jk + r`, `Ma⁻¹` (n × n) entry (j, c) at `cn + j`.
    let (G_A, G_Amu) = (g.G_A.as_slice(), g.G_Amu.as_slice());
    let (J_A, J_Amu, Mi) = (g.J_A.as_slice(), g.J_Amu.as_slice(), Ma_inv.as_slice());
    let out = a.as_mut_slice();
    let mut x = [0.0; 3];
    for i in 0..k {
        let gi = &G_A[3 * i..3 * i + 3];
        for (c, xc) in x.iter_mut().enumerate() {
            let mut s = gi[0] * mo_inv(0, c);
            s += gi[1] * mo_inv(1, c);
            s += gi[2] * mo_inv(2, c);
            *xc = s;
        }
        for (c, zc) in z.iter_mut().enumerate() {
            let mc = &Mi[c * n..c * n + n];
            let mut s = J_A[i] * mc[0];
            for j in 1..n {
                s += J_A[j * k + i] * mc[j];
            }
            *zc = s;
        }
        for c in 0..k {
            let gc = &G_Amu[3 * c..3 * c + 3];
            let mut y = x[0] * gc[0];
            y += x[1] * gc[1];
            y += x[2] * gc[2];
            let mut w = if n > 0 { z[0] * J_Amu[c] } else { 0.0 };
            for j in 1..n {
                w += z[j] * J_Amu[j * k + c];
            }
            out[c * k + i] = y + w;
        }
    }
}

/// Check (22)–(28) for `mode` with grasp matrices `g`; rank tests use
/// relative tolerance `tol` on singular values. `a` is scratch for `A` (21).
pub fn check_conditions(
    model: &Model,
    mode: &Mode,
    g: &GraspMatrices,
    Ma_inv: &DMatrix<f64>,
    tol: f64,
    a: &mut DMatrix<f64>,
) -> Result<ConditionMargins, ConditionFailure> {
    if !crate::contact_mode::counts_allowed(mode, model.n_joints) {
        return Err(ConditionFailure::Counts);
    }
    let k = mode.k();
    // With no sliding contact `J_Aμ = J_A` and `G_Aμ = G_A` bit for bit:
    // their tests are the same computation, done once.
    let sigma_J_A = relative_singular_value_fast(&g.J_A, k);
    let sigma_J_Amu = if same_bits(&g.J_Amu, &g.J_A) {
        sigma_J_A
    } else {
        relative_singular_value_fast(&g.J_Amu, k)
    };
    let sigma_G_A = relative_singular_value_fast(&g.G_A, 3);
    let sigma_G_Amu = if same_bits(&g.G_Amu, &g.G_A) {
        sigma_G_A
    } else {
        relative_singular_value_fast(&g.G_Amu, 3)
    };
    for (name, s) in [
        ("J_A", sigma_J_A),
        ("J_Amu", sigma_J_Amu),
        ("G_A", sigma_G_A),
        ("G_Amu", sigma_G_Amu),
    ] {
        // NaN fails too.
        if s.is_nan() || s <= tol {
            return Err(ConditionFailure::Rank(name, s));
        }
    }
    a_matrix_into(model, g, Ma_inv, a);
    let pmatrix = pmatrix_test(a);
    if !pmatrix.is_p {
        return Err(ConditionFailure::NotPMatrix(pmatrix.min_minor));
    }
    Ok(ConditionMargins {
        sigma_J_A,
        sigma_J_Amu,
        sigma_G_A,
        sigma_G_Amu,
        pmatrix,
    })
}
