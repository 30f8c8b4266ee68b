//! The contact forces of the inverse problem, QP (32): `min ½ f_Aᵀ f_A`
//! subject to the object's equation of motion (12), `G_Aμ f_A = Mo q̈ − go`,
//! and the friction constraints (14): `f_N ≥ f_min` per contact (`f_min` =
//! `planner.min_normal_force_n`, 0 in the paper, so that a planned contact
//! presses and a forward simulation keeps it closed) and, for rolling
//! contacts, `|f_T| ≤ μ_r f_N`.
//!
//! [`contact_forces`] states the QP as written and hands it to clarabel, the
//! solver of record; [`contact_forces_fast`] (what the planner runs) first
//! tries the small dense active-set method of [`crate::dense_qp`] and falls
//! back to [`contact_forces`] whenever that cannot certify its answer. The
//! two agree to 1e-8 on random instances, infeasible ones included
//! (`tests/dense_qp.rs`).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT, ZeroConeT,
};
use nalgebra::{DMatrix, DVector, Vector3};

use crate::contact_mode::{ContactKind, Mode};
use crate::dense_qp::{KMAX, QpOutcome, SmallQp};
use crate::inverse::Failure;

/// Relative singular-value cut-off of the pseudo-inverses used here.
const PINV_TOL: f64 = 1e-12;
/// The least-norm force of the equality is the QP's optimum when it meets
/// (12) to this relative residual and lies inside every cone.
const LEAST_NORM_RESIDUAL: f64 = 1e-9;
/// An inequality row is taken as active at clarabel's point when within
/// this much (relative to `1 + |x|∞`) of equality: clarabel's default
/// tolerances leave active rows only that close.
const ACTIVE_ROW_TOL: f64 = 1e-4;
/// A polished point's multiplier counts as negative below this (relative to
/// `1 + |μ|∞`).
const MULTIPLIER_TOL: f64 = 1e-9;
/// The polished point must meet (12) to this relative residual ...
const POLISH_EQ_TOL: f64 = 1e-10;
/// ... every inequality to this (relative to `1 + |x|∞`) ...
const POLISH_INEQ_TOL: f64 = 1e-12;
/// ... and stay this close (relative to `1 + |x|∞`) to clarabel's point.
const POLISH_MOVE_TOL: f64 = 1e-4;

/// Fast path of [`contact_forces`] (32), the one the planner runs: the
/// small dense active-set method of [`crate::dense_qp`] in stack buffers
/// sized for the problem; when that cannot certify its answer (sizes beyond
/// [`crate::dense_qp::KMAX`], a singular equality block, the iteration
/// limit), [`contact_forces`] itself. Same answers to 1e-8, infeasible
/// instances included (`tests/dense_qp.rs`, `dense_qp_agrees_with_clarabel`).
pub fn contact_forces_fast(
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
    f_min: f64,
) -> Result<DVector<f64>, Failure> {
    let k = mode.k();
    let rows: usize = 3 + mode
        .contacts
        .iter()
        .map(|c| if c.kind == ContactKind::Rolling { 3 } else { 1 })
        .sum::<usize>();
    // Small problems (the paper hand's) in small buffers: the same arithmetic.
    let dense = if k <= 4 && rows <= 9 {
        force_qp_in::<4, 9, 9>(mode, G_Amu, wrench, mu_r, f_min).map(|qp| dense_forces(mode, &qp, mu_r, f_min))
    } else if k <= 8 && rows <= 12 {
        force_qp_in::<8, 12, 12>(mode, G_Amu, wrench, mu_r, f_min).map(|qp| dense_forces(mode, &qp, mu_r, f_min))
    } else {
        force_qp(mode, G_Amu, wrench, mu_r, f_min).map(|qp| dense_forces(mode, &qp, mu_r, f_min))
    };
    match dense {
        Some(Some(outcome)) => outcome,
        _ => contact_forces(mode, G_Amu, wrench, mu_r, f_min),
    }
}

/// The dense solver's answer for [`contact_forces_fast`]: `None` when it is
/// undecided (then clarabel decides).
fn dense_forces<const K: usize, const R: usize, const A: usize>(
    mode: &Mode,
    qp: &SmallQp<K, R, A>,
    mu_r: f64,
    f_min: f64,
) -> Option<Result<DVector<f64>, Failure>> {
    let k = mode.k();
    match qp.solve() {
        QpOutcome::Solved(f) => Some(Ok(DVector::from_column_slice(&f[..k]))),
        QpOutcome::Infeasible => {
            let f0 = qp.equality_least_norm()?;
            let violation = cone_violations(mode, &DVector::from_column_slice(&f0[..k]), mu_r, f_min);
            Some(Err(Failure::FrictionCone {
                link: mode.contacts[worst_index(&violation)].link,
            }))
        }
        QpOutcome::Undecided => None,
    }
}

/// The QP (32) as a [`SmallQp`]: the three rows of (12) as equalities, then
/// per contact `−f_N ≤ −f_min` and, rolling, `±f_T − μ_r f_N ≤ 0`. `None`
/// if it does not fit.
pub fn force_qp(mode: &Mode, G_Amu: &DMatrix<f64>, wrench: &Vector3<f64>, mu_r: f64, f_min: f64) -> Option<SmallQp> {
    force_qp_in(mode, G_Amu, wrench, mu_r, f_min)
}

/// [`force_qp`] with the capacities of `SmallQp<K, R, A>`.
fn force_qp_in<const K: usize, const R: usize, const A: usize>(
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
    f_min: f64,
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
        let mut ok = qp.inequality_at_most(&row[..k], -f_min);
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

/// Contact forces by QP (32): `min ½ f_Aᵀ f_A` s.t. `G_Aμ f_A = Mo q̈ − go`
/// (12) and the friction constraints (14): `f_N ≥ f_min`, and for rolling
/// contacts `|f_T| ≤ μ_r f_N` (`μ_r` = `rolling_friction_margin · μ`,
/// `f_min` = `min_normal_force_n`).
/// `G_Aμ` is 3 × k, `wrench` the right-hand side `Mo q̈ − go` (N, N, N·m);
/// returns `f_A` (length k, ordered as in [`crate::grasp`]).
///
/// Solved by clarabel, the solver of record: the least-norm solution of the
/// equality is taken when it already satisfies the cones (then it is the
/// QP's optimum); otherwise clarabel's interior point, polished onto its
/// active set (`polish`). Infeasible: [`Failure::FrictionCone`] at the
/// contact whose cone the least-norm force violates most.
pub fn contact_forces(
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
    f_min: f64,
) -> Result<DVector<f64>, Failure> {
    let k = mode.k();
    let pinv = G_Amu.clone().pseudo_inverse(PINV_TOL).map_err(|_| Failure::NonFinite {
        stage: "force pseudo-inverse",
    })?;
    let f0 = pinv * wrench;
    let violation = cone_violations(mode, &f0, mu_r, f_min);
    let eq_residual = (G_Amu * &f0 - wrench).norm();
    if eq_residual <= LEAST_NORM_RESIDUAL * (1.0 + wrench.norm()) && violation.iter().all(|&v| v <= 0.0) {
        return Ok(f0);
    }
    let kinds: Vec<ContactKind> = mode.contacts.iter().map(|c| c.kind).collect();
    let rows = cone_rows(&kinds, k, mu_r);
    let rhs = cone_rhs(&kinds, f_min);
    match clarabel_qp(G_Amu, wrench, &rows, &rhs)? {
        Some(x) => Ok(polish(G_Amu, wrench, &rows, &rhs, x)),
        None => Err(Failure::FrictionCone {
            link: mode.contacts[worst_index(&violation)].link,
        }),
    }
}

/// The friction rows (14) as inequalities `r·f ≤ d` over `f_A` (length `k`),
/// for contacts of the kinds `kinds` in row order: `−f_N ≤ −f_min`, and for a
/// rolling contact `f_T − μ_r f_N ≤ 0`, `−f_T − μ_r f_N ≤ 0` (the right-hand
/// sides `d`: [`cone_rhs`]).
pub(crate) fn cone_rows(kinds: &[ContactKind], k: usize, mu_r: f64) -> Vec<Vec<f64>> {
    let mut rows = Vec::new();
    let mut at = 0;
    for &kind in kinds {
        let mut r = vec![0.0; k];
        r[at] = -1.0;
        rows.push(r);
        if kind == ContactKind::Rolling {
            for sign in [1.0, -1.0] {
                let mut r = vec![0.0; k];
                r[at] = -mu_r;
                r[at + 1] = sign;
                rows.push(r);
            }
            at += 2;
        } else {
            at += 1;
        }
    }
    rows
}

/// The right-hand sides of [`cone_rows`]: `−f_min` for each normal row, 0
/// for each rolling contact's two tangential rows.
pub(crate) fn cone_rhs(kinds: &[ContactKind], f_min: f64) -> Vec<f64> {
    let mut rhs = Vec::new();
    for &kind in kinds {
        rhs.push(-f_min);
        if kind == ContactKind::Rolling {
            rhs.extend([0.0, 0.0]);
        }
    }
    rhs
}

/// `min ½ fᵀf` s.t. `G_Amu f = wrench`, `rows[i]·f ≤ rhs[i]`, by clarabel.
/// `Some(f)` when solved, `None` when (almost) primal infeasible.
pub(crate) fn clarabel_qp(
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    rows: &[Vec<f64>],
    rhs: &[f64],
) -> Result<Option<DVector<f64>>, Failure> {
    let k = G_Amu.ncols();
    let mut all: Vec<Vec<f64>> = (0..3).map(|i| G_Amu.row(i).iter().copied().collect()).collect();
    all.extend(rows.iter().cloned());
    let a = CscMatrix::from(all.iter().map(|r| r.iter()));
    let mut b = vec![wrench[0], wrench[1], wrench[2]];
    b.extend_from_slice(rhs);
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
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(Some(DVector::from_vec(solver.solution.x.clone()))),
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Ok(None),
        s => Err(Failure::QpFailed {
            status: format!("{s:?}"),
        }),
    }
}

/// Polish an interior-point solution of (32): take the inequality rows
/// `rows` (`r·f ≤ d`, `d` from `rhs`) that are active at `x` (within [`ACTIVE_ROW_TOL`]), and solve the equality
/// problem `min ½|f|²` s.t. `G f = w`, `r·f = d` (active) exactly by the
/// least-norm solution. A row taken as active whose KKT multiplier comes out
/// negative (`f = −Gᵀλ − Σ μᵢ rᵢ` with `μᵢ < 0`: only nearly active at `x`, and
/// holding it at equality costs optimality) is released and the polish
/// repeated. The polished point is kept only if it satisfies every
/// constraint to round-off; otherwise `x` is returned as it is.
fn polish(G: &DMatrix<f64>, w: &Vector3<f64>, rows: &[Vec<f64>], rhs: &[f64], x: DVector<f64>) -> DVector<f64> {
    let k = x.len();
    let scale = 1.0 + x.amax();
    let mut active: Vec<(&Vec<f64>, f64)> = rows
        .iter()
        .zip(rhs.iter().copied())
        .filter(|(r, d)| r.iter().zip(x.iter()).map(|(a, b)| a * b).sum::<f64>() - d > -ACTIVE_ROW_TOL * scale)
        .collect();
    loop {
        let m = 3 + active.len();
        let mut a = DMatrix::zeros(m, k);
        let mut b = DVector::zeros(m);
        for i in 0..3 {
            a.set_row(i, &G.row(i));
            b[i] = w[i];
        }
        for (j, (r, d)) in active.iter().enumerate() {
            for c in 0..k {
                a[(3 + j, c)] = r[c];
            }
            b[3 + j] = *d;
        }
        let Ok(f) = a.clone().svd(true, true).solve(&b, PINV_TOL) else {
            return x;
        };
        // Multipliers: aᵀ [λ; μ] = −f in the least-squares sense.
        let Ok(mult) = a.transpose().svd(true, true).solve(&(-&f), PINV_TOL) else {
            return x;
        };
        let tol = MULTIPLIER_TOL * (1.0 + mult.amax());
        let negative = (0..active.len())
            .filter(|&j| mult[3 + j] < -tol)
            .min_by(|&i, &j| mult[3 + i].total_cmp(&mult[3 + j]));
        if let Some(j) = negative {
            active.remove(j);
            continue;
        }
        let eq_ok = (G * &f - w).norm() <= POLISH_EQ_TOL * (1.0 + w.norm());
        let ineq_ok = rows
            .iter()
            .zip(rhs)
            .all(|(r, d)| r.iter().zip(f.iter()).map(|(a, b)| a * b).sum::<f64>() - d <= POLISH_INEQ_TOL * scale);
        return if eq_ok && ineq_ok && (&f - &x).amax() <= POLISH_MOVE_TOL * scale {
            f
        } else {
            x
        };
    }
}

/// Per contact of `mode`: how far `f` is outside its friction constraints
/// (positive: violated), relative to `f_N`'s scale.
fn cone_violations(mode: &Mode, f: &DVector<f64>, mu_r: f64, f_min: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(mode.contacts.len());
    let mut row = 0;
    for c in &mode.contacts {
        let f_n = f[row];
        let mut v = f_min - f_n;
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
