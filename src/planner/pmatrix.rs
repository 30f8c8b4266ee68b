//! The planner's own P-matrix test for condition (28): `A` of (21) is a
//! P-matrix iff every principal minor `det A[α, α]` (α a nonempty index set)
//! is positive; then the contact LCP of the mode has a unique solution.
//!
//! This is the planner's code, written apart from the verifier's test (which
//! judges the plans): a slip in either shows up as a disagreement in
//! `tests/pmatrix_independent.rs`, which runs both on thousands of random and
//! adversarial matrices.
//!
//! Method: the matrix is scaled by `s = max|aᵢⱼ|`; for `n ≤`
//! [`EXHAUSTIVE_MAX_N`] every one of the `2ⁿ − 1` principal minors of `A / s`
//! gets its own Gaussian elimination with partial pivoting (each backward
//! stable), on the stack; above that, the Tsatsomeros–Li recursion (BIT 40,
//! 2000) over Schur complements, which stops at the first non-positive pivot.
//!
//! Positivity: a minor of order `k` counts as positive when the same minor
//! of `A / s` exceeds [`PMATRIX_TOL`] (scale-invariant). Edge cases: an empty
//! `A` is P with `min_minor = +∞`; a NaN or ±∞ entry gives `is_p = false` and
//! `min_minor = NaN`; `A = 0` (n ≥ 1) is not P, `min_minor = 0`.

use nalgebra::DMatrix;

/// Positivity threshold of a principal minor of `A / max|aᵢⱼ|`.
pub const PMATRIX_TOL: f64 = 1e-12;

/// Largest size whose minors are each computed by elimination (1023 minors).
pub const EXHAUSTIVE_MAX_N: usize = 10;

/// Outcome of the planner's P-matrix test of an n×n matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PMatrixReport {
    /// Every principal minor positive in the sense of [`PMATRIX_TOL`].
    pub is_p: bool,
    /// Smallest raw principal minor computed (`+∞` for n = 0, NaN for
    /// non-finite input). Above [`EXHAUSTIVE_MAX_N`] the recursion stops at
    /// the first non-positive minor, and then this is that minor.
    pub min_minor: f64,
    /// The same minimum for `A / max|aᵢⱼ|`: the scale-free margin compared
    /// with [`PMATRIX_TOL`].
    pub min_scaled_minor: f64,
}

/// P-matrix test of the paper's `A` (21), condition (28). `A` is n×n.
///
/// # Panics
/// If `A` is not square (a caller's bug: `A` is built k×k).
pub fn pmatrix_test(A: &DMatrix<f64>) -> PMatrixReport {
    let n = A.nrows();
    assert_eq!(n, A.ncols(), "pmatrix_test: A is {n}×{}, not square", A.ncols());
    if A.as_slice().iter().any(|x| !x.is_finite()) {
        return PMatrixReport {
            is_p: false,
            min_minor: f64::NAN,
            min_scaled_minor: f64::NAN,
        };
    }
    if n == 0 {
        return PMatrixReport {
            is_p: true,
            min_minor: f64::INFINITY,
            min_scaled_minor: f64::INFINITY,
        };
    }
    let s = A.as_slice().iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if s == 0.0 {
        return PMatrixReport {
            is_p: false,
            min_minor: 0.0,
            min_scaled_minor: 0.0,
        };
    }
    let minima = if n <= EXHAUSTIVE_MAX_N {
        minima_exhaustive(&scaled_on_stack(A, s), n, s)
    } else {
        minima_recursive(A / s, s)
    };
    PMatrixReport {
        is_p: minima.scaled > PMATRIX_TOL,
        min_minor: minima.raw,
        min_scaled_minor: minima.scaled,
    }
}

/// The smallest principal minor of `A / s` and, separately, the smallest of
/// `A` (a minor of order `k` of `A` is `sᵏ` times that of `A / s`, so the two
/// minima may be different minors).
#[derive(Debug, Clone, Copy)]
struct Minima {
    scaled: f64,
    raw: f64,
}

impl Minima {
    const NONE: Minima = Minima {
        scaled: f64::INFINITY,
        raw: f64::INFINITY,
    };

    fn min(self, other: Minima) -> Minima {
        Minima {
            scaled: self.scaled.min(other.scaled),
            raw: self.raw.min(other.raw),
        }
    }
}

/// `A / s` (n×n, n ≤ [`EXHAUSTIVE_MAX_N`]) on the stack, row by row:
/// entry `(i, j)` is `A[(i, j)] / s`, as nalgebra's `A / s` computes it.
type Scaled = [[f64; EXHAUSTIVE_MAX_N]; EXHAUSTIVE_MAX_N];

/// `A / s` into a [`Scaled`] (`A` n×n, n ≤ [`EXHAUSTIVE_MAX_N`]).
fn scaled_on_stack(A: &DMatrix<f64>, s: f64) -> Scaled {
    let mut a = [[0.0; EXHAUSTIVE_MAX_N]; EXHAUSTIVE_MAX_N];
    for (i, row) in a[..A.nrows()].iter_mut().enumerate() {
        for (j, x) in row[..A.ncols()].iter_mut().enumerate() {
            *x = A[(i, j)] / s;
        }
    }
    a
}

/// Determinant of the principal submatrix of `a` (n×n) on the indices of
/// the bit mask `alpha`, by Gaussian elimination with partial pivoting
/// ([`det_by_elimination`]). Returns the determinant and the order `|α|`.
/// The orders of the paper's modes (k ≤ 4) are compiled for their size, so
/// their loops unroll; the arithmetic is the same at every size (test
/// `sized_minors_match_the_general_elimination`).
fn principal_minor(a: &Scaled, alpha: usize) -> (f64, usize) {
    // The set bits of α, lowest first.
    let (mut idx, mut k, mut rest) = ([0usize; EXHAUSTIVE_MAX_N], 0, alpha);
    while rest != 0 {
        idx[k] = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        k += 1;
    }
    let idx = &idx[..k];
    let det = match k {
        1 => det_by_elimination(principal_submatrix::<1>(a, idx), 1),
        2 => det_by_elimination(principal_submatrix::<2>(a, idx), 2),
        3 => det_by_elimination(principal_submatrix::<3>(a, idx), 3),
        4 => det_by_elimination(principal_submatrix::<4>(a, idx), 4),
        _ => det_by_elimination(principal_submatrix::<EXHAUSTIVE_MAX_N>(a, idx), k),
    };
    (det, k)
}

/// The rows and columns `idx` of `a` (`idx.len() ≤ N`) in the top-left of
/// an `N × N` array.
fn principal_submatrix<const N: usize>(a: &Scaled, idx: &[usize]) -> [[f64; N]; N] {
    let mut m = [[0.0_f64; N]; N];
    for (row, &r) in m.iter_mut().zip(idx) {
        for (x, &c) in row.iter_mut().zip(idx) {
            *x = a[r][c];
        }
    }
    m
}

/// Determinant of the `k × k` top-left block of `m` (`k ≤ N`) by Gaussian
/// elimination with partial pivoting (backward stable); 0 at the first
/// zero pivot. `N` sizes the array; the arithmetic does not depend on it.
fn det_by_elimination<const N: usize>(mut m: [[f64; N]; N], k: usize) -> f64 {
    let mut det = 1.0;
    for col in 0..k {
        let mut pivot_row = col;
        for r in col + 1..k {
            if m[r][col].abs() > m[pivot_row][col].abs() {
                pivot_row = r;
            }
        }
        if m[pivot_row][col] == 0.0 {
            return 0.0;
        }
        if pivot_row != col {
            m.swap(pivot_row, col);
            det = -det;
        }
        let pivot = m[col][col];
        det *= pivot;
        let (above, below) = m.split_at_mut(col + 1);
        let pivot_row = &above[col];
        for row in &mut below[..k - col - 1] {
            let factor = row[col] / pivot;
            for (x, &p) in row[col + 1..k].iter_mut().zip(&pivot_row[col + 1..k]) {
                *x -= factor * p;
            }
        }
    }
    det
}

/// The minima over all `2ⁿ − 1` principal minors of `a = A / s` (n×n).
fn minima_exhaustive(a: &Scaled, n: usize, s: f64) -> Minima {
    // sᵏ for each order k, as `s.powi(k)` gives it.
    let mut s_pow = [0.0; EXHAUSTIVE_MAX_N + 1];
    for (k, p) in s_pow.iter_mut().enumerate().take(n + 1) {
        *p = s.powi(k as i32);
    }
    (1..1usize << n)
        .map(|alpha| {
            let (minor, order) = principal_minor(a, alpha);
            Minima {
                scaled: minor,
                raw: minor * s_pow[order],
            }
        })
        .fold(Minima::NONE, Minima::min)
}

/// Tsatsomeros–Li on `a = A / s`: with `B = a[1.., 1..]` and
/// `C = B − a[1.., 0] a[0, 1..] / a₀₀`, `a` is P iff `a₀₀ > 0` and `B`, `C`
/// are P; the minors containing index 0 are `a₀₀ ·` those of `C`. Stops at
/// the first non-positive minor (then the minima are those met so far).
fn minima_recursive(a: DMatrix<f64>, s: f64) -> Minima {
    let n = a.nrows();
    let a00 = a[(0, 0)];
    let pivot = Minima {
        scaled: a00,
        raw: a00 * s,
    };
    if a00 <= PMATRIX_TOL || n == 1 {
        return pivot;
    }
    let b = a.view((1, 1), (n - 1, n - 1)).into_owned();
    let c = &b - a.view((1, 0), (n - 1, 1)) * a.view((0, 1), (1, n - 1)) / a00;
    let of_b = minima_recursive(b, s);
    if of_b.scaled <= PMATRIX_TOL {
        return pivot.min(of_b);
    }
    let of_c = minima_recursive(c, s);
    let with_pivot = Minima {
        scaled: a00 * of_c.scaled,
        raw: pivot.raw * of_c.raw,
    };
    pivot.min(of_b).min(with_pivot)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_by_two_minors_by_hand() {
        // minors 2, 3 and 2·3 − 1·4 = 2: P.
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 4.0, 3.0]);
        let r = pmatrix_test(&a);
        assert!(r.is_p);
        assert_eq!(r.min_minor, 2.0);
        // det = 2 − 6 < 0: not P although the diagonal is positive.
        let b = DMatrix::from_row_slice(2, 2, &[1.0, 3.0, 2.0, 2.0]);
        let r = pmatrix_test(&b);
        assert!(!r.is_p);
        assert!((r.min_minor + 4.0).abs() < 1e-12);
    }

    #[test]
    fn edge_cases() {
        assert!(pmatrix_test(&DMatrix::zeros(0, 0)).is_p);
        assert!(!pmatrix_test(&DMatrix::zeros(3, 3)).is_p);
        let mut a = DMatrix::identity(3, 3);
        a[(1, 2)] = f64::NAN;
        let r = pmatrix_test(&a);
        assert!(!r.is_p && r.min_minor.is_nan());
    }

    /// The minors compiled for their order give the same bits as the
    /// elimination sized for the largest order, on random matrices with
    /// ties, zeros and sign changes.
    #[test]
    fn sized_minors_match_the_general_elimination() {
        let mut next = crate::test_rng::centred_uniform(0x9e37_79b9_7f4a_7c15);
        for case in 0..400 {
            let n = 1 + case % 6;
            let A = DMatrix::from_fn(n, n, |i, j| match (case / 6 % 4, i, j) {
                (1, _, 0) => 0.0,
                (2, 0, _) => 0.25,
                _ => next(),
            });
            let a = scaled_on_stack(&A, 1.0);
            for alpha in 1..1usize << n {
                let idx: Vec<usize> = (0..n).filter(|i| alpha >> i & 1 == 1).collect();
                let general = det_by_elimination(principal_submatrix::<EXHAUSTIVE_MAX_N>(&a, &idx), idx.len());
                let (sized, order) = principal_minor(&a, alpha);
                assert_eq!(order, idx.len());
                assert_eq!(sized.to_bits(), general.to_bits(), "case {case}, alpha {alpha:b}");
            }
        }
    }

    #[test]
    fn recursion_agrees_with_elimination_on_a_large_p_matrix() {
        // Diagonally dominant with positive diagonal: P. Size above the
        // exhaustive limit goes through the recursion.
        let n = EXHAUSTIVE_MAX_N + 2;
        let a = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                n as f64
            } else {
                ((i * 7 + j * 3) % 5) as f64 / 5.0
            }
        });
        assert!(pmatrix_test(&a).is_p);
        let mut not_p = a.clone();
        not_p[(n - 1, n - 1)] = -1.0;
        assert!(!pmatrix_test(&not_p).is_p);
    }
}
