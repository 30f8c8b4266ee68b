//! A small dense solver for the contact-force QP (32) of the inverse problem,
//! for the hot loop of the planner; clarabel ([`crate::force_qp::contact_forces`])
//! stays the solver of record and is called whenever this one cannot give a
//! certified answer.
//!
//! Problem: `min ½ fᵀf` s.t. `E f = w` (`me` rows) and `C f ≤ d` (`mi` rows),
//! `f ∈ R^k`, `k ≤` [`KMAX`], `me + mi ≤` [`RMAX`]. The Hessian is the
//! identity, so the optimum is the projection of the origin onto the
//! feasible polyhedron; it is unique when the polyhedron is nonempty.
//!
//! Method: the dual active-set method of Goldfarb and Idnani ("A numerically
//! stable dual method for solving strictly convex quadratic programs", Math.
//! Programming 27, 1983) with `H = I`: start from the least-norm solution of
//! the equalities, add the most violated inequality, take full or partial
//! steps (dropping a constraint whose multiplier would turn negative), and
//! stop when every inequality holds; a violated constraint that is linearly
//! dependent on the active set with no droppable multiplier proves the QP
//! infeasible. The answer is then recomputed exactly as the least-norm
//! solution on the final active set (the same polish the clarabel path uses)
//! and checked: equalities to `1e-10·(1 + |w|)`, inequalities to
//! `1e-12·(1 + |f|∞)`, multipliers nonnegative. Anything else is
//! [`QpOutcome::Undecided`]. Everything lives on the stack: no allocation.
//!
//! Agreement with clarabel to 1e-8 on thousands of random instances (feasible
//! and infeasible) is a property test (`tests/dense_qp.rs`).

// Index loops over several small arrays at once read better here; `!(x > y)`
// is meant: NaN fails.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

/// Largest number of unknowns `k`.
pub const KMAX: usize = 16;
/// Largest number of constraint rows `me + mi`.
pub const RMAX: usize = 40;
/// Steps allowed per constraint row (plus two) before the solve gives up.
const ITERATIONS_PER_ROW: usize = 8;
/// An inequality counts as violated below `−FEASIBILITY_TOL · (1 + |f|∞)`
/// (relative to its row's norm).
const FEASIBILITY_TOL: f64 = 1e-12;
/// Entries of the projected row at most this take no part in the partial
/// step (their multipliers do not move).
const MULTIPLIER_STEP_TOL: f64 = 1e-14;
/// A projected row of squared norm at most `NULL_STEP_TOL · |row|²` is
/// dependent on the active rows: no full step.
const NULL_STEP_TOL: f64 = 1e-20;
/// The Gram matrix's Cholesky pivot must exceed `GRAM_PIVOT_TOL · |row|²`.
const GRAM_PIVOT_TOL: f64 = 1e-24;
/// Certificate: multipliers at least `−CERT_MULTIPLIER_TOL · (1 + |u|∞)`.
const CERT_MULTIPLIER_TOL: f64 = 1e-9;
/// Certificate: equality residual at most `CERT_EQ_TOL · (1 + |w|)`.
const CERT_EQ_TOL: f64 = 1e-10;
/// Certificate: inequalities met to `CERT_INEQ_TOL · (1 + |f|∞)` (per unit row norm, at least 1).
const CERT_INEQ_TOL: f64 = 1e-12;
/// Certificate: the polished point within `CERT_MOVE_TOL · (1 + |f|∞)` of the iterate.
const CERT_MOVE_TOL: f64 = 1e-6;

/// What [`SmallQp::solve`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum QpOutcome {
    /// The optimum (first `k` entries), certified as in the module doc.
    Solved([f64; KMAX]),
    /// The constraints admit no solution (a dependent violated constraint
    /// with no droppable multiplier).
    Infeasible,
    /// Sizes out of range, a singular equality block, the iteration limit or
    /// a failed certificate: ask another solver.
    Undecided,
}

/// The data of one QP: rows `0..me` are equalities `a·f = b`, rows
/// `me..me+mi` inequalities `a·f ≤ d` (stored negated, `−a·f ≥ −d`).
///
/// The capacities are parameters so that small problems live in small stack
/// buffers: at most `K ≤ KMAX` unknowns, `R` rows, and `A` active rows,
/// where `A ≥ min(R, KMAX)`. The arithmetic does not depend on them: every
/// capacity that fits a problem gives the same bits. The defaults are the
/// documented limits [`KMAX`], [`RMAX`].
#[derive(Debug, Clone)]
pub struct SmallQp<const K: usize = KMAX, const R: usize = RMAX, const A: usize = KMAX> {
    k: usize,
    me: usize,
    m: usize,
    a: [[f64; K]; R],
    b: [f64; R],
}

impl<const K: usize, const R: usize, const A: usize> SmallQp<K, R, A> {
    /// An empty problem with `k` unknowns (`k ≤ K`, else every solve is
    /// `Undecided`).
    pub fn new(k: usize) -> Self {
        const { assert!(K <= KMAX && A <= KMAX && (A >= R || A == KMAX)) };
        SmallQp {
            k,
            me: 0,
            m: 0,
            a: [[0.0; K]; R],
            b: [0.0; R],
        }
    }

    /// Number of unknowns.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Add the equality `row·f = rhs` (all equalities before any inequality).
    /// Returns false (and adds nothing) if it does not fit.
    pub fn equality(&mut self, row: &[f64], rhs: f64) -> bool {
        if self.m != self.me || !self.fits(row) {
            return false;
        }
        self.a[self.m][..self.k].copy_from_slice(&row[..self.k]);
        self.b[self.m] = rhs;
        self.m += 1;
        self.me += 1;
        true
    }

    /// Add the inequality `row·f ≤ 0`. Returns false if it does not fit.
    pub fn inequality(&mut self, row: &[f64]) -> bool {
        self.inequality_at_most(row, 0.0)
    }

    /// Add the inequality `row·f ≤ rhs`. Returns false if it does not fit.
    pub fn inequality_at_most(&mut self, row: &[f64], rhs: f64) -> bool {
        if !self.fits(row) {
            return false;
        }
        // Stored as n·f ≥ b with n = −row, b = −rhs (Goldfarb–Idnani's convention).
        for (x, &r) in self.a[self.m][..self.k].iter_mut().zip(row) {
            *x = -r;
        }
        self.b[self.m] = -rhs;
        self.m += 1;
        true
    }

    fn fits(&self, row: &[f64]) -> bool {
        self.k <= K && row.len() >= self.k && self.m < R
    }

    fn dot(&self, i: usize, f: &[f64; K]) -> f64 {
        self.a[i][..self.k].iter().zip(&f[..self.k]).map(|(a, b)| a * b).sum()
    }

    /// For the active rows `act`: `y = (N Nᵀ)⁻¹ N v` (by Cholesky) and
    /// `z = v − Nᵀ y`. False if `N Nᵀ` is not numerically positive definite.
    fn project(&self, act: &[usize], chol: &mut Cholesky<A>, v: &[f64; K], y: &mut [f64; A], z: &mut [f64; K]) -> bool {
        let na = act.len();
        let mut rhs = [0.0; A];
        for (r, &i) in rhs.iter_mut().zip(act) {
            *r = self.dot(i, v);
        }
        if !self.gram_solve(act, chol, &mut rhs) {
            return false;
        }
        y[..na].copy_from_slice(&rhs[..na]);
        z[..self.k].copy_from_slice(&v[..self.k]);
        for (a, &i) in act.iter().enumerate() {
            for (zc, &n) in z[..self.k].iter_mut().zip(&self.a[i][..self.k]) {
                *zc -= y[a] * n;
            }
        }
        true
    }

    /// Solve `(N Nᵀ) x = rhs` in place, `N` the rows `act`, by the Cholesky
    /// factor `N Nᵀ = L Lᵀ`. Row `r` of `L` depends only on `act[..=r]`, so
    /// the rows `chol` holds for the current prefix of `act` are reused and
    /// only the missing ones computed (the same numbers as a fresh factor).
    fn gram_solve(&self, act: &[usize], chol: &mut Cholesky<A>, rhs: &mut [f64; A]) -> bool {
        let na = act.len();
        let l = &mut chol.l;
        for r in chol.rows.min(na)..na {
            for c in 0..=r {
                let mut s: f64 = self.a[act[r]][..self.k]
                    .iter()
                    .zip(&self.a[act[c]][..self.k])
                    .map(|(x, y)| x * y)
                    .sum();
                for p in 0..c {
                    s -= l[r][p] * l[c][p];
                }
                if r == c {
                    let norm2: f64 = self.a[act[r]][..self.k].iter().map(|x| x * x).sum();
                    if !(s > GRAM_PIVOT_TOL * norm2) {
                        chol.rows = r;
                        return false;
                    }
                    l[r][r] = s.sqrt();
                } else {
                    l[r][c] = s / l[c][c];
                }
            }
        }
        chol.rows = na;
        let l = &chol.l;
        for r in 0..na {
            let mut s = rhs[r];
            for p in 0..r {
                s -= l[r][p] * rhs[p];
            }
            rhs[r] = s / l[r][r];
        }
        for r in (0..na).rev() {
            let mut s = rhs[r];
            for p in r + 1..na {
                s -= l[p][r] * rhs[p];
            }
            rhs[r] = s / l[r][r];
        }
        rhs[..na].iter().all(|x| x.is_finite())
    }

    /// The least-norm point on the active rows: `f = Nᵀ (N Nᵀ)⁻¹ b_N`.
    fn least_norm(&self, act: &[usize], chol: &mut Cholesky<A>, f: &mut [f64; K]) -> bool {
        let mut y = [0.0; A];
        for (yy, &i) in y.iter_mut().zip(act) {
            *yy = self.b[i];
        }
        if !self.gram_solve(act, chol, &mut y) {
            return false;
        }
        f.fill(0.0);
        for (a, &i) in act.iter().enumerate() {
            for (fc, &n) in f[..self.k].iter_mut().zip(&self.a[i][..self.k]) {
                *fc += y[a] * n;
            }
        }
        true
    }

    /// The least-norm solution of the equalities alone, `E⁺ w` (`None` if
    /// `E Eᵀ` is singular).
    pub fn equality_least_norm(&self) -> Option<[f64; KMAX]> {
        let act: Vec<usize> = (0..self.me).collect();
        let mut f = [0.0; K];
        self.least_norm(&act, &mut Cholesky::new(), &mut f).then(|| widen(&f))
    }

    /// Solve the QP (see the module doc): start from the least-norm point of
    /// the equalities (`SmallQp::start`), add the most violated inequality
    /// (`SmallQp::most_violated`, `SmallQp::add_constraint`) until none
    /// is, then polish and certify (`SmallQp::certify`).
    pub fn solve(&self) -> QpOutcome {
        let k = self.k;
        if k > K || self.me > k || self.me > A {
            return QpOutcome::Undecided;
        }
        let Some(mut set) = self.start() else {
            return QpOutcome::Undecided;
        };
        let norms: [f64; R] = std::array::from_fn(|i| {
            if i < self.m {
                self.a[i][..k].iter().map(|x| x * x).sum::<f64>().sqrt()
            } else {
                0.0
            }
        });
        let limit = ITERATIONS_PER_ROW * (self.m + 2);
        while let Some(p) = self.most_violated(&set, &norms) {
            match self.add_constraint(&mut set, p, &norms, limit) {
                Ok(()) => {}
                Err(Blocked::Infeasible) => return QpOutcome::Infeasible,
                Err(Blocked::Undecided) => return QpOutcome::Undecided,
            }
        }
        self.certify(&mut set, &norms)
    }

    /// The active set of the equalities alone and their least-norm point
    /// (`None` if `E Eᵀ` is singular).
    fn start(&self) -> Option<ActiveSet<K, R, A>> {
        let mut set = ActiveSet {
            act: [0; A],
            na: self.me,
            u: [0.0; R],
            f: [0.0; K],
            chol: Cholesky::new(),
            is_active: [false; R],
            iters: 0,
        };
        for (i, a) in set.act[..set.na].iter_mut().enumerate() {
            *a = i;
        }
        if !self.least_norm(&set.act[..set.na], &mut set.chol, &mut set.f) {
            return None;
        }
        set.is_active[..set.na].fill(true);
        Some(set)
    }

    /// The most violated inactive inequality at the current point, relative
    /// to its row's norm, if any is violated by more than
    /// [`FEASIBILITY_TOL`]` · (1 + |f|∞)`.
    fn most_violated(&self, set: &ActiveSet<K, R, A>, norms: &[f64; R]) -> Option<usize> {
        let f = &set.f;
        let scale = 1.0 + f[..self.k].iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let mut p = None;
        let mut worst = -FEASIBILITY_TOL * scale;
        for i in self.me..self.m {
            if set.is_active[i] || norms[i] == 0.0 {
                continue;
            }
            let s = (self.dot(i, f) - self.b[i]) / norms[i];
            if s < worst {
                worst = s;
                p = Some(i);
            }
        }
        p
    }

    /// Make inequality `p` active: full steps along the projection of its
    /// row onto the null space of the active rows, or partial steps that
    /// drop the first active inequality whose multiplier reaches zero, until
    /// `p` holds at equality. [`Blocked::Infeasible`] when no step exists,
    /// [`Blocked::Undecided`] on the iteration `limit`, a singular Gram
    /// matrix or a full active set.
    fn add_constraint(
        &self,
        set: &mut ActiveSet<K, R, A>,
        p: usize,
        norms: &[f64; R],
        limit: usize,
    ) -> Result<(), Blocked> {
        let k = self.k;
        let mut u_p = 0.0;
        loop {
            set.iters += 1;
            if set.iters > limit {
                return Err(Blocked::Undecided);
            }
            let (mut r, mut z) = ([0.0; A], [0.0; K]);
            let ap: [f64; K] = self.a[p];
            if !self.project(&set.act[..set.na], &mut set.chol, &ap, &mut r, &mut z) {
                return Err(Blocked::Undecided);
            }
            // Partial step: the first active inequality whose multiplier reaches 0.
            let mut t1 = f64::INFINITY;
            let mut l = usize::MAX;
            for a in 0..set.na {
                let i = set.act[a];
                if i >= self.me && r[a] > MULTIPLIER_STEP_TOL {
                    let t = set.u[i] / r[a];
                    if t < t1 {
                        t1 = t;
                        l = a;
                    }
                }
            }
            // Full step: along z, to where p holds at equality.
            let zz: f64 = z[..k].iter().map(|x| x * x).sum();
            let s_p = self.dot(p, &set.f) - self.b[p];
            let t2 = if zz > NULL_STEP_TOL * norms[p] * norms[p] {
                -s_p / zz
            } else {
                f64::INFINITY
            };
            let t = t1.min(t2);
            if t == f64::INFINITY {
                return Err(Blocked::Infeasible);
            }
            if t2.is_finite() {
                for (fc, zc) in set.f[..k].iter_mut().zip(&z[..k]) {
                    *fc += t * zc;
                }
            }
            for a in 0..set.na {
                let i = set.act[a];
                if i >= self.me {
                    set.u[i] -= t * r[a];
                }
            }
            u_p += t;
            if t2 <= t1 {
                // (Active rows are distinct, so `na < m ≤ R` here.)
                if set.na == KMAX || set.na == A {
                    return Err(Blocked::Undecided);
                }
                set.act[set.na] = p;
                set.na += 1;
                set.is_active[p] = true;
                set.u[p] = u_p;
                return Ok(());
            }
            set.drop_row(l);
        }
    }

    /// Polish: the least-norm point on the final active set, kept if the
    /// multipliers are nonnegative (to [`CERT_MULTIPLIER_TOL`]), the
    /// equalities hold to [`CERT_EQ_TOL`], the inequalities to
    /// [`CERT_INEQ_TOL`] and it lies within [`CERT_MOVE_TOL`] of the
    /// iteration's point; else [`QpOutcome::Undecided`].
    fn certify(&self, set: &mut ActiveSet<K, R, A>, norms: &[f64; R]) -> QpOutcome {
        let k = self.k;
        let (act, na, u, f) = (&set.act, set.na, &set.u, &set.f);
        let mut g = [0.0; K];
        if !self.least_norm(&act[..na], &mut set.chol, &mut g) {
            return QpOutcome::Undecided;
        }
        let u_scale = u.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        if act[self.me..na]
            .iter()
            .any(|&i| u[i] < -CERT_MULTIPLIER_TOL * (1.0 + u_scale))
        {
            return QpOutcome::Undecided;
        }
        let scale = 1.0 + g[..k].iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let wn: f64 = self.b[..self.me].iter().map(|x| x * x).sum::<f64>().sqrt();
        let eq: f64 = (0..self.me)
            .map(|i| (self.dot(i, &g) - self.b[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let ineq_ok =
            (self.me..self.m).all(|i| self.dot(i, &g) - self.b[i] >= -CERT_INEQ_TOL * scale * norms[i].max(1.0));
        let close = f[..k]
            .iter()
            .zip(&g[..k])
            .all(|(a, b)| (a - b).abs() <= CERT_MOVE_TOL * scale);
        if eq <= CERT_EQ_TOL * (1.0 + wn) && ineq_ok && close && g[..k].iter().all(|x| x.is_finite()) {
            QpOutcome::Solved(widen(&g))
        } else {
            QpOutcome::Undecided
        }
    }
}

/// Why `SmallQp::add_constraint` could not make a constraint active.
enum Blocked {
    /// No step exists: the QP is infeasible.
    Infeasible,
    /// Give up: ask another solver.
    Undecided,
}

/// The iterate of [`SmallQp::solve`]: the active rows (equalities first),
/// their multipliers, the point and the Cholesky factor of the active rows'
/// Gram matrix, kept in step with `act` (rows past a dropped constraint are
/// recomputed).
struct ActiveSet<const K: usize, const R: usize, const A: usize> {
    /// Indices of the active rows, `act[..na]`.
    act: [usize; A],
    /// Number of active rows.
    na: usize,
    /// Multiplier of each row (0 when inactive).
    u: [f64; R],
    /// The current point (first `k` entries).
    f: [f64; K],
    /// Cholesky factor of the active rows' Gram matrix.
    chol: Cholesky<A>,
    /// Whether each row is active.
    is_active: [bool; R],
    /// Steps taken so far.
    iters: usize,
}

impl<const K: usize, const R: usize, const A: usize> ActiveSet<K, R, A> {
    /// Drop the `l`-th active row.
    fn drop_row(&mut self, l: usize) {
        let dropped = self.act[l];
        self.is_active[dropped] = false;
        self.u[dropped] = 0.0;
        for a in l..self.na - 1 {
            self.act[a] = self.act[a + 1];
        }
        self.na -= 1;
        self.chol.rows = self.chol.rows.min(l);
    }
}

/// The lower Cholesky factor `L` of the Gram matrix of the first `rows`
/// active rows (valid for the active set it was computed with).
struct Cholesky<const A: usize> {
    l: [[f64; A]; A],
    rows: usize,
}

impl<const A: usize> Cholesky<A> {
    fn new() -> Self {
        Cholesky {
            l: [[0.0; A]; A],
            rows: 0,
        }
    }
}

/// `f` padded with zeros to [`KMAX`] entries.
fn widen<const K: usize>(f: &[f64; K]) -> [f64; KMAX] {
    let mut out = [0.0; KMAX];
    out[..K].copy_from_slice(f);
    out
}
