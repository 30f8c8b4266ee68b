//! P-matrix test (condition (28) on the paper's `A` (21)): exact small cases,
//! the tolerance convention, edge cases, and agreement of the exhaustive and
//! the recursive (Tsatsomeros & Li) methods on random matrices.
#![allow(non_snake_case)]

use nalgebra::DMatrix;
use proptest::prelude::*;
use wholearm_verify::pmatrix::{
    CERTIFY_MIN_SCALED_MINOR, PMATRIX_TOL, PMatrixMethod, pmatrix_certified, pmatrix_exhaustive, pmatrix_recursive,
    pmatrix_test, principal_minors, principal_minors_recursive,
};

fn mat(n: usize, rows: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(n, n, rows)
}

fn both(A: &DMatrix<f64>) -> [wholearm_verify::pmatrix::PMatrixReport; 2] {
    [pmatrix_exhaustive(A), pmatrix_recursive(A)]
}

#[test]
fn two_by_two_spd_minors_are_2_2_3() {
    let A = mat(2, &[2.0, 1.0, 1.0, 2.0]);
    let minors = principal_minors(&A).unwrap();
    assert_eq!(minors.len(), 4);
    // Masks: {0} → 2, {1} → 2, {0, 1} → 3.
    assert!((minors[1] - 2.0).abs() < 1e-15);
    assert!((minors[2] - 2.0).abs() < 1e-15);
    assert!((minors[3] - 3.0).abs() < 1e-14);
    let rec = principal_minors_recursive(&A).unwrap();
    for m in 1..4 {
        assert!((rec[m] - minors[m]).abs() < 1e-14);
    }
    for r in both(&A) {
        assert!(r.is_p);
        assert!((r.min_minor - 2.0).abs() < 1e-15);
        assert!((r.min_scaled_minor - 0.75).abs() < 1e-15); // det(A / 2)
    }
    assert_eq!(pmatrix_exhaustive(&A).method, PMatrixMethod::Exhaustive);
    assert_eq!(pmatrix_recursive(&A).method, PMatrixMethod::Recursive);
}

#[test]
fn nonsymmetric_p_matrix_that_is_not_positive_definite() {
    // Minors 1, 1, 1: P. Not PD: xᵀAx = x₁² − 3x₁x₂ + x₂² < 0 at x = (1, 1).
    let A = mat(2, &[1.0, -3.0, 0.0, 1.0]);
    for r in both(&A) {
        assert!(r.is_p);
        assert!((r.min_minor - 1.0).abs() < 1e-15);
    }
    let x = nalgebra::DVector::from_column_slice(&[1.0, 1.0]);
    assert!((x.transpose() * &A * &x)[0] < 0.0);
}

#[test]
fn zero_diagonal_is_not_p() {
    let A = mat(2, &[0.0, 1.0, -1.0, 0.0]);
    for r in both(&A) {
        assert!(!r.is_p);
        assert_eq!(r.min_minor, 0.0);
    }
}

#[test]
fn negative_determinant_is_not_p() {
    let A = mat(2, &[1.0, 2.0, 2.0, 1.0]);
    let ex = pmatrix_exhaustive(&A);
    assert!(!ex.is_p);
    assert!((ex.min_minor + 3.0).abs() < 1e-14);
    let rec = pmatrix_recursive(&A);
    assert!(!rec.is_p);
    // Recursion order: a₁₁ = 1, a₂₂ = 1, then a₁₁·(a₂₂ − a₂₁a₁₂/a₁₁) = −3.
    assert!((rec.min_minor + 3.0).abs() < 1e-14);
}

#[test]
fn negative_diagonal_entry_is_not_p() {
    let A = mat(3, &[4.0, 1.0, 0.0, 1.0, -0.5, 0.0, 0.0, 0.0, 3.0]);
    for r in both(&A) {
        assert!(!r.is_p);
        assert!(r.min_minor <= -0.5 + 1e-15);
    }
}

#[test]
fn tolerance_is_relative_to_the_entry_scale() {
    // det = ε·s² with ε around the threshold, at two very different scales:
    // the verdict depends on ε only.
    for s in [1e-6, 1.0, 1e6] {
        for (eps, expect) in [(1e-9, true), (1e-14, false)] {
            let A = mat(2, &[1.0, 1.0, 1.0 - eps, 1.0]) * s;
            for r in both(&A) {
                assert_eq!(r.is_p, expect, "s = {s}, eps = {eps}: {r:?}");
                assert!((r.min_scaled_minor - eps.min(1.0)).abs() <= 1e-15 + 1e-6 * eps);
            }
            assert!((pmatrix_exhaustive(&A).min_minor - eps * s * s).abs() <= (1e-15 + 1e-6 * eps) * s * s);
        }
    }
}

#[test]
fn empty_matrix_is_vacuously_p() {
    let A = DMatrix::<f64>::zeros(0, 0);
    for r in [pmatrix_exhaustive(&A), pmatrix_recursive(&A), pmatrix_test(&A)] {
        assert!(r.is_p);
        assert_eq!(r.min_minor, f64::INFINITY);
    }
}

#[test]
fn non_finite_input_is_not_p_and_nan() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let A = mat(2, &[1.0, 0.0, bad, 1.0]);
        for r in [pmatrix_exhaustive(&A), pmatrix_recursive(&A), pmatrix_test(&A)] {
            assert!(!r.is_p);
            assert!(r.min_minor.is_nan());
        }
        assert!(principal_minors(&A).is_none());
    }
}

/// The certified test on the edge cases: the exhaustive test's reports.
#[test]
fn certified_edge_cases_are_the_exhaustive_reports() {
    let cases = [
        DMatrix::<f64>::zeros(0, 0),
        DMatrix::<f64>::zeros(3, 3),
        mat(2, &[1.0, 0.0, f64::NAN, 1.0]),
        mat(2, &[0.0, 1.0, -1.0, 0.0]),
        mat(2, &[1.0, 2.0, 3.0, 1.0]),
    ];
    for A in &cases {
        let (ex, ce) = (pmatrix_exhaustive(A), pmatrix_certified(A));
        assert_eq!(ex.is_p, ce.is_p, "{A}");
        assert_eq!(ce.method, PMatrixMethod::Exhaustive, "{A}");
        assert_eq!(ex.min_minor.to_bits(), ce.min_minor.to_bits(), "{A}");
    }
    let A = mat(2, &[2.0, 1.0, 1.0, 2.0]);
    let ce = pmatrix_certified(&A);
    assert_eq!(ce.method, PMatrixMethod::Certified);
    assert!(ce.is_p && (ce.min_minor - 2.0).abs() < 1e-15 && (ce.min_scaled_minor - 0.75).abs() < 1e-15);
}

#[test]
fn zero_matrix_is_not_p() {
    let A = DMatrix::<f64>::zeros(3, 3);
    for r in both(&A) {
        assert!(!r.is_p);
        assert_eq!(r.min_minor, 0.0);
    }
}

#[test]
fn pmatrix_test_chooses_method_by_size() {
    assert_eq!(pmatrix_test(&DMatrix::identity(4, 4)).method, PMatrixMethod::Exhaustive);
    assert_eq!(pmatrix_test(&DMatrix::identity(6, 6)).method, PMatrixMethod::Exhaustive);
    let r = pmatrix_test(&DMatrix::identity(7, 7));
    assert_eq!(r.method, PMatrixMethod::Recursive);
    assert!(r.is_p && (r.min_minor - 1.0).abs() < 1e-15);
    // A large P-matrix: 2²⁰ − 1 minors by the recursion.
    let n = 20;
    let A = DMatrix::from_fn(n, n, |i, j| if i == j { 3.0 } else { 1.0 / (1.0 + (i + 2 * j) as f64) });
    let r = pmatrix_test(&A);
    assert!(r.is_p, "{r:?}");
}

#[test]
fn recursive_stops_early_on_a_non_p_matrix() {
    // a₁₁ < 0: the very first minor decides.
    let n = 24;
    let mut A = DMatrix::<f64>::identity(n, n);
    A[(0, 0)] = -2.0;
    let r = pmatrix_recursive(&A);
    assert!(!r.is_p);
    assert_eq!(r.min_minor, -2.0);
}

/// Random n×n matrices, 1 ≤ n ≤ 8, of three kinds: `BᵀB + εI` (P),
/// the same with one diagonal entry made negative (not P), and plain random
/// matrices with a diagonal shift (either).
fn matrix_kinds() -> impl Strategy<Value = (DMatrix<f64>, u8)> {
    (1usize..=8, 0u8..3, 0.0f64..4.0).prop_flat_map(|(n, kind, shift)| {
        prop::collection::vec(-1.0f64..1.0, n * n).prop_map(move |v| {
            let B = DMatrix::from_row_slice(n, n, &v);
            let A = match kind {
                0 => B.transpose() * &B + DMatrix::identity(n, n) * 0.01,
                1 => {
                    let mut A = B.transpose() * &B + DMatrix::identity(n, n) * 0.01;
                    A[(n - 1, n - 1)] = -0.1 - A[(n - 1, n - 1)].abs();
                    A
                }
                _ => B + DMatrix::identity(n, n) * shift,
            };
            (A, kind)
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 400,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Both methods agree on `is_p`; when the matrix is P both saw every
    /// minor and agree on the smallest to 1e-9 relative; when it is not P
    /// the recursive method's stopping minor is one of the minors (so it is
    /// ≥ the exhaustive minimum) and is non-positive in the tolerance sense.
    #[test]
    fn exhaustive_and_recursive_agree((A, kind) in matrix_kinds()) {
        let ex = pmatrix_exhaustive(&A);
        let rec = pmatrix_recursive(&A);
        prop_assert_eq!(ex.is_p, rec.is_p, "{:?} vs {:?}", ex, rec);
        match kind {
            0 => prop_assert!(ex.is_p),
            1 => prop_assert!(!ex.is_p),
            _ => {}
        }
        let minors = principal_minors(&A).unwrap();
        if ex.is_p {
            let rel = (ex.min_minor - rec.min_minor).abs() / ex.min_minor.abs();
            prop_assert!(rel <= 1e-9, "{:?} vs {:?}", ex, rec);
        } else {
            prop_assert!(rec.min_scaled_minor <= PMATRIX_TOL);
            prop_assert!(rec.min_minor >= ex.min_minor - 1e-9 * ex.min_minor.abs());
            let scale = A.amax();
            let is_a_minor = minors.iter().enumerate().skip(1).any(|(mask, &m)| {
                let unit = scale.powi(mask.count_ones() as i32);
                (m - rec.min_minor).abs() <= 1e-9 * unit
            });
            prop_assert!(is_a_minor, "stopping minor {} is not a principal minor", rec.min_minor);
        }
        prop_assert_eq!(ex.min_minor, minors.iter().skip(1).cloned().fold(f64::INFINITY, f64::min));
    }

    /// The verifier's certified test makes the exhaustive test's decision:
    /// when it certifies (`Certified`) the matrix is P and its minima agree
    /// with the exhaustive ones to 1e-9 relative; otherwise its report is the
    /// exhaustive one, bit for bit.
    #[test]
    fn certified_decides_as_exhaustive((A, kind) in matrix_kinds(), tiny in 0u8..4) {
        let mut A = A;
        if tiny == 0 {
            // Push the smallest minors toward the certification threshold.
            A[(0, 0)] *= 1e-7;
        }
        let ex = pmatrix_exhaustive(&A);
        let ce = pmatrix_certified(&A);
        prop_assert_eq!(ex.is_p, ce.is_p, "{:?} vs {:?}", ex, ce);
        if A.nrows() > 6 {
            prop_assert_eq!(ce.method, PMatrixMethod::Recursive);
        } else if ce.method == PMatrixMethod::Certified {
            prop_assert!(ce.is_p && ce.min_scaled_minor > CERTIFY_MIN_SCALED_MINOR);
            prop_assert!((ex.min_minor - ce.min_minor).abs() <= 1e-9 * ex.min_minor.abs(), "{:?} vs {:?}", ex, ce);
            prop_assert!(
                (ex.min_scaled_minor - ce.min_scaled_minor).abs() <= 1e-9 * ex.min_scaled_minor.abs()
            );
        } else {
            prop_assert_eq!(ce.method, PMatrixMethod::Exhaustive);
            prop_assert_eq!(ex.min_minor.to_bits(), ce.min_minor.to_bits());
            prop_assert_eq!(ex.min_scaled_minor.to_bits(), ce.min_scaled_minor.to_bits());
        }
        if kind == 0 && tiny != 0 && A.nrows() <= 6 && ex.min_scaled_minor > 1e-3 {
            prop_assert_eq!(ce.method, PMatrixMethod::Certified);
        }
    }

    /// Without early stop the recursion reproduces every principal minor,
    /// mask by mask, on P-matrices (all pivots positive).
    #[test]
    fn recursive_minors_match_exhaustive_minors_on_p_matrices((A, kind) in matrix_kinds()) {
        prop_assume!(kind == 0);
        let ex = principal_minors(&A).unwrap();
        let rec = principal_minors_recursive(&A).unwrap();
        for (mask, (&e, &r)) in ex.iter().zip(&rec).enumerate() {
            prop_assert!((e - r).abs() <= 1e-9 * e.abs(), "mask {mask:b}: {e} vs {r}");
        }
    }
}
