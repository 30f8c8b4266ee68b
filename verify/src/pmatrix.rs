//! P-matrix test for the paper's `A` (21), condition (28): `A` is a P-matrix
//! iff every principal minor `det A[α, α]` (α a nonempty index set) is
//! positive. Then the contact LCP of the realised mode has a unique solution
//! for every right-hand side.
//!
//! Two independent methods:
//! * [`pmatrix_exhaustive`]: every one of the 2ⁿ − 1 principal minors by its
//!   own LU factorisation with partial pivoting (each minor backward stable);
//!   `O(2ⁿ n³)`, for `n ≤` [`EXHAUSTIVE_MAX_N`].
//! * [`pmatrix_certified`]: the verifier's per-step test for `n ≤`
//!   [`AUTO_EXHAUSTIVE_MAX_N`]. Every principal minor by the Schur-complement
//!   recursion below (no early stop, stack storage, `O(2ⁿ n²)` flops), then
//!   *certified*: the result is accepted only if every scaled minor exceeds
//!   [`CERTIFY_MIN_SCALED_MINOR`], far above [`PMATRIX_TOL`], where the
//!   rounding of the unpivoted recursion cannot change the decision; in any
//!   other case (a minor below it, a zero pivot, non-finite data) the answer
//!   is [`pmatrix_exhaustive`]'s. The decision is that of the exhaustive
//!   test; the reported minima can differ from its in the last digits.
//! * [`pmatrix_recursive`]: Tsatsomeros & Li, "A recursive test for
//!   P-matrices" (BIT 40, 2000). With `B = A[2:n, 2:n]` and the Schur
//!   complement `C = B − A[2:n, 1] A[1, 2:n] / a₁₁`, the minors of `A` not
//!   containing index 1 are those of `B` and the ones containing it are
//!   `a₁₁ ·` those of `C`; so `A` is P iff `a₁₁ > 0` and `B`, `C` are P. The
//!   recursion visits every principal minor once in `O(2ⁿ)` work.
//!
//! # Tolerance convention
//! With `s = max|aᵢⱼ|`, a minor of order `k` counts as positive when
//! `det A[α, α] > PMATRIX_TOL · sᵏ`, i.e. when the same minor of the
//! normalised matrix `A / s` exceeds [`PMATRIX_TOL`]. The test is invariant
//! under scaling `A`; `min_scaled_minor` reports the normalised margin and
//! `min_minor` the smallest raw minor. The computations run on `A / s`, so
//! large or small entries do not overflow.
//!
//! Edge cases: empty `A` is P (vacuously), `min_minor = +∞`; any NaN/±∞ entry
//! gives `is_p = false`, `min_minor = NaN`; `A = 0` (n ≥ 1) is not P with
//! `min_minor = 0`.

use nalgebra::DMatrix;

/// Relative positivity threshold of a principal minor (see the module doc).
pub const PMATRIX_TOL: f64 = 1e-12;

/// Largest size [`pmatrix_exhaustive`] computes itself (65 535 minors);
/// above it delegates to [`pmatrix_recursive`].
pub const EXHAUSTIVE_MAX_N: usize = 16;

/// Largest size for which [`pmatrix_test`] uses the exhaustive method.
pub const AUTO_EXHAUSTIVE_MAX_N: usize = 6;

/// [`pmatrix_certified`] accepts its Schur-complement minors only when
/// every scaled minor exceeds this (else the exhaustive LU test decides).
/// Why it is safe: with `A / s` P and every minor ≥ `10⁻⁶`, each pivot of
/// the recursion is a ratio of two minors, so the entries of the Schur
/// complements grow by at most ~`10⁶ · 6!`; the relative error of a computed
/// minor stays below ~`10⁻⁷`, and a minor computed above `10⁻⁶` is truly
/// above [`PMATRIX_TOL`] = `10⁻¹²`.
pub const CERTIFY_MIN_SCALED_MINOR: f64 = 1e-6;

/// Largest size [`pmatrix_recursive`] accepts (index sets are 64-bit masks).
pub const RECURSIVE_MAX_N: usize = 64;

/// Which method produced a [`PMatrixReport`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PMatrixMethod {
    /// Each principal minor by its own LU factorisation.
    Exhaustive,
    /// Tsatsomeros & Li recursive Schur-complement test.
    Recursive,
    /// Every principal minor by Schur complements, certified (see
    /// [`pmatrix_certified`]).
    Certified,
}

/// Outcome of a P-matrix test of an n×n matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PMatrixReport {
    /// Every principal minor positive in the sense of [`PMATRIX_TOL`].
    pub is_p: bool,
    /// Smallest raw principal minor computed (`+∞` for n = 0, NaN for
    /// non-finite input). The recursive method stops at the first
    /// non-positive minor, and then this is that minor's value.
    pub min_minor: f64,
    /// Which method ran.
    pub method: PMatrixMethod,
    /// Smallest principal minor of `A / max|aᵢⱼ|` computed — the scale-free
    /// margin compared with [`PMATRIX_TOL`] (same edge cases and early stop
    /// as `min_minor`).
    pub min_scaled_minor: f64,
}

/// Normalise: `(A / s, s)` with `s = max|aᵢⱼ|`, or `None` if `A` has a
/// non-finite entry.
fn normalised(A: &DMatrix<f64>) -> Option<(Vec<f64>, f64)> {
    if A.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let n = A.nrows();
    let s = A.amax();
    let inv = if s > 0.0 { 1.0 / s } else { 1.0 };
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            a[i * n + j] = A[(i, j)] * inv;
        }
    }
    Some((a, s))
}

fn report_edge(A: &DMatrix<f64>, method: PMatrixMethod) -> Option<PMatrixReport> {
    assert_eq!(
        A.nrows(),
        A.ncols(),
        "P-matrix test: A is {}×{}, not square",
        A.nrows(),
        A.ncols()
    );
    if A.iter().any(|x| !x.is_finite()) {
        return Some(PMatrixReport {
            is_p: false,
            min_minor: f64::NAN,
            method,
            min_scaled_minor: f64::NAN,
        });
    }
    if A.nrows() == 0 {
        return Some(PMatrixReport {
            is_p: true,
            min_minor: f64::INFINITY,
            method,
            min_scaled_minor: f64::INFINITY,
        });
    }
    None
}

/// Determinant of a k×k row-major matrix by Gaussian elimination with
/// partial pivoting (overwrites `a`).
#[inline(always)]
fn det_in_place(a: &mut [f64], k: usize) -> f64 {
    let mut det = 1.0;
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
        if pmax == 0.0 {
            return 0.0;
        }
        if p != col {
            for j in 0..k {
                a.swap(p * k + j, col * k + j);
            }
            det = -det;
        }
        let piv = a[col * k + col];
        det *= piv;
        let inv = 1.0 / piv;
        for i in col + 1..k {
            let f = a[i * k + col] * inv;
            if f != 0.0 {
                for j in col + 1..k {
                    a[i * k + j] -= f * a[col * k + j];
                }
            }
        }
    }
    det
}

/// All principal minors of `A / s` (`s = max|aᵢⱼ|`), indexed by the bit mask
/// of α (entry 0, the empty set, is 1), each by its own LU.
fn scaled_minors_exhaustive(a: &[f64], n: usize) -> Vec<f64> {
    let mut out = vec![1.0; 1 << n];
    scaled_minors_into(a, n, &mut out);
    out
}

/// [`det_in_place`] with the size known at compile time for the small
/// sizes (same operations, unrolled).
#[inline(always)]
fn det_sized(a: &mut [f64], k: usize) -> f64 {
    match k {
        1 => det_in_place(&mut a[..1], 1),
        2 => det_in_place(&mut a[..4], 2),
        3 => det_in_place(&mut a[..9], 3),
        4 => det_in_place(&mut a[..16], 4),
        5 => det_in_place(&mut a[..25], 5),
        6 => det_in_place(&mut a[..36], 6),
        _ => det_in_place(&mut a[..k * k], k),
    }
}

/// [`scaled_minors_exhaustive`] into `out` (length `2ⁿ`; entry 0 set to 1).
fn scaled_minors_into(a: &[f64], n: usize, out: &mut [f64]) {
    let mut sub = [0.0; EXHAUSTIVE_MAX_N * EXHAUSTIVE_MAX_N];
    let mut idx = [0usize; EXHAUSTIVE_MAX_N];
    out[0] = 1.0;
    for (mask, minor) in out.iter_mut().enumerate().take(1 << n).skip(1) {
        let mut k = 0;
        let mut bits = mask;
        while bits != 0 {
            idx[k] = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            k += 1;
        }
        for r in 0..k {
            let row = idx[r] * n;
            for c in 0..k {
                sub[r * k + c] = a[row + idx[c]];
            }
        }
        *minor = det_sized(&mut sub, k);
    }
}

/// Every principal minor of the n×n matrix `A` (n ≤ [`EXHAUSTIVE_MAX_N`]),
/// raw, indexed by the bit mask of the index set (bit j ⇔ index j ∈ α; entry
/// 0, the empty set, is 1), each by its own LU with partial pivoting.
/// `None` for non-finite input or n > `EXHAUSTIVE_MAX_N`.
///
/// # Panics
/// If `A` is not square.
pub fn principal_minors(A: &DMatrix<f64>) -> Option<Vec<f64>> {
    assert_eq!(A.nrows(), A.ncols(), "principal_minors: A is not square");
    let n = A.nrows();
    if n > EXHAUSTIVE_MAX_N {
        return None;
    }
    let (a, s) = normalised(A)?;
    let mut m = scaled_minors_exhaustive(&a, n);
    for (mask, v) in m.iter_mut().enumerate() {
        *v *= s.powi(mask.count_ones() as i32);
    }
    Some(m)
}

/// P-matrix test of the paper's `A` (21) for condition (28) by every
/// principal minor's own LU factorisation (`A` n×n; 2ⁿ − 1 minors,
/// `O(2ⁿ n³)`). Positivity as in the module doc; `min_minor` is the smallest
/// of all minors. For n > [`EXHAUSTIVE_MAX_N`] it returns
/// [`pmatrix_recursive`]'s report (method `Recursive`).
///
/// # Panics
/// If `A` is not square.
pub fn pmatrix_exhaustive(A: &DMatrix<f64>) -> PMatrixReport {
    if let Some(r) = report_edge(A, PMatrixMethod::Exhaustive) {
        return r;
    }
    let n = A.nrows();
    if n > EXHAUSTIVE_MAX_N {
        return pmatrix_recursive(A);
    }
    if n <= AUTO_EXHAUSTIVE_MAX_N {
        // Small sizes (the verifier's hot path): on stack storage.
        let mut a = [0.0; AUTO_EXHAUSTIVE_MAX_N * AUTO_EXHAUSTIVE_MAX_N];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = A[(i, j)];
            }
        }
        return pmatrix_small(&a[..n * n], n);
    }
    let (a, s) = normalised(A).expect("finite: checked above");
    let scaled = scaled_minors_exhaustive(&a, n);
    exhaustive_report(&scaled, s)
}

/// [`pmatrix_test`] of the n×n matrix `a` (row-major, n ≤
/// [`AUTO_EXHAUSTIVE_MAX_N`]) on stack storage: the exhaustive test, with
/// the same edge cases and results as [`pmatrix_exhaustive`].
pub(crate) fn pmatrix_small(a: &[f64], n: usize) -> PMatrixReport {
    const N: usize = AUTO_EXHAUSTIVE_MAX_N;
    assert!(n <= N && a.len() == n * n, "pmatrix_small: size");
    if a.iter().any(|x| !x.is_finite()) {
        return PMatrixReport {
            is_p: false,
            min_minor: f64::NAN,
            method: PMatrixMethod::Exhaustive,
            min_scaled_minor: f64::NAN,
        };
    }
    if n == 0 {
        return PMatrixReport {
            is_p: true,
            min_minor: f64::INFINITY,
            method: PMatrixMethod::Exhaustive,
            min_scaled_minor: f64::INFINITY,
        };
    }
    let s = a.iter().fold(0.0_f64, |m, &x| m.max(x.abs()));
    let inv = if s > 0.0 { 1.0 / s } else { 1.0 };
    let mut scaled_a = [0.0; N * N];
    for (x, &y) in scaled_a.iter_mut().zip(a) {
        *x = y * inv;
    }
    let mut scaled = [1.0; 1 << N];
    scaled_minors_into(&scaled_a[..n * n], n, &mut scaled);
    exhaustive_report(&scaled[..1 << n], s)
}

/// P-matrix test of the paper's `A` (21) for condition (28) for `n ≤`
/// [`AUTO_EXHAUSTIVE_MAX_N`], as the verifier runs it at every step: all
/// `2ⁿ − 1` principal minors by Schur complements, accepted when every
/// scaled minor exceeds [`CERTIFY_MIN_SCALED_MINOR`] (method `Certified`;
/// `is_p = true`, `min_minor` / `min_scaled_minor` the smallest minors);
/// otherwise [`pmatrix_exhaustive`]'s report (method `Exhaustive`). The
/// decision `is_p` is always the exhaustive test's (module doc). For
/// `n >` [`AUTO_EXHAUSTIVE_MAX_N`] it is [`pmatrix_test`].
///
/// # Panics
/// If `A` is not square.
pub fn pmatrix_certified(A: &DMatrix<f64>) -> PMatrixReport {
    let n = A.nrows();
    assert_eq!(n, A.ncols(), "P-matrix test: A is {}×{}, not square", n, A.ncols());
    if n > AUTO_EXHAUSTIVE_MAX_N {
        return pmatrix_test(A);
    }
    let mut a = [0.0; AUTO_EXHAUSTIVE_MAX_N * AUTO_EXHAUSTIVE_MAX_N];
    for i in 0..n {
        for j in 0..n {
            a[i * n + j] = A[(i, j)];
        }
    }
    pmatrix_small_certified(&a[..n * n], n)
}

/// [`pmatrix_certified`] of the n×n row-major `a` (n ≤
/// [`AUTO_EXHAUSTIVE_MAX_N`]), on stack storage.
pub(crate) fn pmatrix_small_certified(a: &[f64], n: usize) -> PMatrixReport {
    const N: usize = AUTO_EXHAUSTIVE_MAX_N;
    assert!(n <= N && a.len() == n * n, "pmatrix_small_certified: size");
    if n == 0 || a.iter().any(|x| !x.is_finite()) {
        return pmatrix_small(a, n);
    }
    let s = a.iter().fold(0.0_f64, |m, &x| m.max(x.abs()));
    if s == 0.0 {
        return pmatrix_small(a, n);
    }
    let inv = 1.0 / s;
    let mut scaled_a = [0.0; N * N];
    for (x, &y) in scaled_a.iter_mut().zip(a) {
        *x = y * inv;
    }
    let mut scaled: MinorTable = [1.0; 1 << N];
    if !schur_minors_small(&scaled_a[..n * n], n, &mut scaled) {
        return pmatrix_small(a, n);
    }
    let report = exhaustive_report(&scaled[..1 << n], s);
    if report.min_scaled_minor > CERTIFY_MIN_SCALED_MINOR {
        PMatrixReport {
            method: PMatrixMethod::Certified,
            ..report
        }
    } else {
        pmatrix_small(a, n)
    }
}

/// One node of the Schur-complement recursion (as [`pmatrix_recursive`],
/// without early stop) for a matrix of fixed size: `x` is the matrix of the
/// original indices `d..n` (`m × m`, `m = n − d`), `mask` the indices `< d`
/// in α and `factor` the product of their pivots. Writes every scaled minor
/// `det (A/s)[α ∪ β, α ∪ β]` (β ⊆ d..n nonempty) into `out[mask]`. False if
/// a pivot is zero (a Schur complement is undefined). `$next` is the node
/// of size `m − 1`.
macro_rules! schur_node {
    ($name:ident, $m:expr, $next:ident) => {
        fn $name(x: &[[f64; $m]; $m], d: usize, mask: usize, factor: f64, out: &mut MinorTable) -> bool {
            const C: usize = $m - 1;
            let a11 = x[0][0];
            let minor = factor * a11;
            out[mask | (1 << d)] = minor;
            // Minors without index d: those of the trailing block B.
            let mut b = [[0.0; C]; C];
            for i in 0..C {
                b[i].copy_from_slice(&x[i + 1][1..]);
            }
            if !$next(&b, d + 1, mask, factor, out) || a11 == 0.0 {
                return false;
            }
            // Minors with index d: a₁₁ · those of C = B − b c / a₁₁.
            let inv = 1.0 / a11;
            for i in 0..C {
                let f = x[i + 1][0] * inv;
                for j in 0..C {
                    b[i][j] = x[i + 1][j + 1] - f * x[0][j + 1];
                }
            }
            $next(&b, d + 1, mask | (1 << d), minor, out)
        }
    };
}

/// Scaled minors by index mask, for `n ≤ AUTO_EXHAUSTIVE_MAX_N`.
type MinorTable = [f64; 1 << AUTO_EXHAUSTIVE_MAX_N];

fn schur_node1(x: &[[f64; 1]; 1], d: usize, mask: usize, factor: f64, out: &mut MinorTable) -> bool {
    out[mask | (1 << d)] = factor * x[0][0];
    true
}
schur_node!(schur_node2, 2, schur_node1);
schur_node!(schur_node3, 3, schur_node2);
schur_node!(schur_node4, 4, schur_node3);
schur_node!(schur_node5, 5, schur_node4);
schur_node!(schur_node6, 6, schur_node5);

/// Every scaled minor of the n×n row-major `a` (finite, 1 ≤ n ≤
/// [`AUTO_EXHAUSTIVE_MAX_N`]) by the fixed-size Schur recursion; false on
/// a zero pivot.
fn schur_minors_small(a: &[f64], n: usize, out: &mut MinorTable) -> bool {
    fn square<const M: usize>(a: &[f64]) -> [[f64; M]; M] {
        let mut x = [[0.0; M]; M];
        for (row, src) in x.iter_mut().zip(a.chunks_exact(M)) {
            row.copy_from_slice(src);
        }
        x
    }
    match n {
        1 => schur_node1(&square::<1>(a), 0, 0, 1.0, out),
        2 => schur_node2(&square::<2>(a), 0, 0, 1.0, out),
        3 => schur_node3(&square::<3>(a), 0, 0, 1.0, out),
        4 => schur_node4(&square::<4>(a), 0, 0, 1.0, out),
        5 => schur_node5(&square::<5>(a), 0, 0, 1.0, out),
        6 => schur_node6(&square::<6>(a), 0, 0, 1.0, out),
        _ => unreachable!("schur_minors_small: n = {n}"),
    }
}

/// The report of the exhaustive test from every scaled minor and the scale.
fn exhaustive_report(scaled: &[f64], s: f64) -> PMatrixReport {
    let mut min_minor = f64::INFINITY;
    let mut min_scaled_minor = f64::INFINITY;
    // s^|α| for every order (n ≤ EXHAUSTIVE_MAX_N), by `powi`.
    let mut power = [1.0; EXHAUSTIVE_MAX_N + 1];
    let n = scaled.len().trailing_zeros() as usize;
    for (k, p) in power.iter_mut().enumerate().take(n + 1) {
        *p = s.powi(k as i32);
    }
    for (mask, &m) in scaled.iter().enumerate().skip(1) {
        min_scaled_minor = min_scaled_minor.min(m);
        min_minor = min_minor.min(m * power[mask.count_ones() as usize]);
    }
    PMatrixReport {
        is_p: min_scaled_minor > PMATRIX_TOL,
        min_minor,
        method: PMatrixMethod::Exhaustive,
        min_scaled_minor,
    }
}

/// Workspace of the recursive test: one buffer per matrix size `m`
/// (`m × m`, row-major, stride `m`) at `base[m]`; size n holds `A / s`.
struct Recursion<'a, F: FnMut(u64, usize, f64) -> bool> {
    data: Vec<f64>,
    base: Vec<usize>,
    n: usize,
    /// Called with (mask of α, |α|, scaled minor); returns false to stop.
    visit: &'a mut F,
}

impl<F: FnMut(u64, usize, f64) -> bool> Recursion<'_, F> {
    /// Node at depth `d` (the matrix of the original indices d..n, of size
    /// `m = n − d`, stored in buffer `buf` at offset `off`), with `mask` the
    /// indices < d already in α and `factor` the product of their pivots.
    /// Returns false once stopped.
    fn node(&mut self, buf: usize, off: usize, d: usize, mask: u64, order: usize, factor: f64) -> bool {
        let m = self.n - d;
        if m == 0 {
            return true;
        }
        let b0 = self.base[buf];
        let at = move |off: usize, i: usize, j: usize| b0 + (off + i) * buf + off + j;
        let a11 = self.data[at(off, 0, 0)];
        let minor = factor * a11;
        if !(self.visit)(mask | (1 << d), order + 1, minor) {
            return false;
        }
        // Minors without index d: those of B = trailing block, same buffer.
        if !self.node(buf, off + 1, d + 1, mask, order, factor) {
            return false;
        }
        if m == 1 {
            return true;
        }
        if a11 == 0.0 {
            // Schur complement undefined; only reachable without early stop.
            return (self.visit)(u64::MAX, 0, f64::NAN);
        }
        // Minors with index d: a₁₁ · those of C = B − b c / a₁₁, into
        // buffer m − 1 (free: only nodes of size m write it, see `run`).
        let cb = m - 1;
        let c0 = self.base[cb];
        let inv = 1.0 / a11;
        for i in 0..cb {
            let f = self.data[at(off, i + 1, 0)] * inv;
            for j in 0..cb {
                let v = self.data[at(off, i + 1, j + 1)] - f * self.data[at(off, 0, j + 1)];
                self.data[c0 + i * cb + j] = v;
            }
        }
        self.node(cb, 0, d + 1, mask | (1 << d), order + 1, minor)
    }
}

/// Run the recursion on `A / s` (finite, n ≥ 1, n ≤ RECURSIVE_MAX_N).
///
/// Buffer reuse is safe: a node of size m reads its own matrix (in a buffer
/// of size ≥ m) and writes only buffer m − 1; every active ancestor has size
/// > m and lives in a buffer of size > m − 1.
fn recurse<F: FnMut(u64, usize, f64) -> bool>(a: &[f64], n: usize, visit: &mut F) {
    let mut base = vec![0; n + 1];
    let mut total = 0;
    for (m, b) in base.iter_mut().enumerate() {
        *b = total;
        total += m * m;
    }
    let mut data = vec![0.0; total];
    data[base[n]..base[n] + n * n].copy_from_slice(a);
    let mut rec = Recursion { data, base, n, visit };
    rec.node(n, 0, 0, 0, 0, 1.0);
}

/// Every principal minor of `A` (n ≤ [`EXHAUSTIVE_MAX_N`]) by the recursive
/// Schur-complement scheme without early stop, indexed like
/// [`principal_minors`]. `None` for non-finite input, n too large, or a zero
/// pivot (Schur complement undefined).
///
/// # Panics
/// If `A` is not square.
pub fn principal_minors_recursive(A: &DMatrix<f64>) -> Option<Vec<f64>> {
    assert_eq!(A.nrows(), A.ncols(), "principal_minors_recursive: A is not square");
    let n = A.nrows();
    if n > EXHAUSTIVE_MAX_N {
        return None;
    }
    let (a, s) = normalised(A)?;
    let mut out = vec![1.0; 1 << n];
    if n == 0 {
        return Some(out);
    }
    let mut ok = true;
    recurse(&a, n, &mut |mask, order, minor| {
        if mask == u64::MAX {
            ok = false;
            return false;
        }
        out[mask as usize] = minor * s.powi(order as i32);
        true
    });
    ok.then_some(out)
}

/// P-matrix test of the paper's `A` (21) for condition (28) by the
/// Tsatsomeros & Li recursive Schur-complement test (`A` n×n,
/// n ≤ [`RECURSIVE_MAX_N`]; `O(2ⁿ)` work, `O(n³)` memory). Positivity as in
/// the module doc. It stops at the first non-positive minor: then
/// `is_p = false` and `min_minor` / `min_scaled_minor` are that minor's
/// values (not necessarily the smallest); otherwise they are the smallest
/// of all 2ⁿ − 1 minors. For n > `RECURSIVE_MAX_N` the test is not run and
/// the report says `is_p = false`, `min_minor = NaN`.
///
/// # Panics
/// If `A` is not square.
pub fn pmatrix_recursive(A: &DMatrix<f64>) -> PMatrixReport {
    if let Some(r) = report_edge(A, PMatrixMethod::Recursive) {
        return r;
    }
    let n = A.nrows();
    if n > RECURSIVE_MAX_N {
        return PMatrixReport {
            is_p: false,
            min_minor: f64::NAN,
            method: PMatrixMethod::Recursive,
            min_scaled_minor: f64::NAN,
        };
    }
    let (a, s) = normalised(A).expect("finite: checked above");
    let mut min_minor = f64::INFINITY;
    let mut min_scaled_minor = f64::INFINITY;
    let mut is_p = true;
    recurse(&a, n, &mut |_mask, order, minor| {
        let raw = minor * s.powi(order as i32);
        if minor <= PMATRIX_TOL || minor.is_nan() {
            is_p = false;
            min_minor = raw;
            min_scaled_minor = minor;
            return false;
        }
        min_minor = min_minor.min(raw);
        min_scaled_minor = min_scaled_minor.min(minor);
        true
    });
    PMatrixReport {
        is_p,
        min_minor,
        method: PMatrixMethod::Recursive,
        min_scaled_minor,
    }
}

/// P-matrix test of the paper's `A` (21), condition (28), choosing the
/// method by size: [`pmatrix_exhaustive`] for n ≤ [`AUTO_EXHAUSTIVE_MAX_N`]
/// (at most 63 minors, each backward stable by its own pivoted LU, and the
/// full minimum as margin even when `A` is not P), [`pmatrix_recursive`]
/// above (`O(2ⁿ)` instead of `O(2ⁿ n³)`; no pivoting, but every pivot is a
/// ratio of positive minors while `A` is P). The paper hand's `A` has
/// `k = 2 nR + nS ≤ nθ = 4` rows, so the verifier normally takes the
/// exhaustive path.
///
/// # Panics
/// If `A` is not square.
pub fn pmatrix_test(A: &DMatrix<f64>) -> PMatrixReport {
    if A.nrows() <= AUTO_EXHAUSTIVE_MAX_N {
        pmatrix_exhaustive(A)
    } else {
        pmatrix_recursive(A)
    }
}
