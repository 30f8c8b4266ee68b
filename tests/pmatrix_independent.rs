//! The planner's P-matrix test (`wholearm_planner::pmatrix`) against the
//! verifier's (`wholearm_verify::pmatrix`): two separate implementations of
//! condition (28) must give the same decision, and the same smallest minor
//! where both compute all of them, on thousands of random and adversarial
//! matrices. A bug in either shows up here rather than passing both sides.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wholearm_planner::pmatrix as planner_pm;
use wholearm_verify::pmatrix as verify_pm;

/// Scaled minors within 1e-10 of the threshold may be decided either way by
/// two correct implementations (elimination in another order rounds
/// differently); such cases are counted, not compared.
fn near_threshold(scaled: f64) -> bool {
    (scaled - planner_pm::PMATRIX_TOL).abs() < 1e-10
}

/// The two reports' smallest minors agree: the scaled ones to 1e-6
/// relative (or both below 1e-12, where a minor that cancels to round-off
/// has no relative accuracy), and the raw ones to 1e-6 relative whenever the
/// smallest scaled minor is clear of zero (then every minor is accurate).
fn minima_agree(p: &planner_pm::PMatrixReport, v: &verify_pm::PMatrixReport) -> bool {
    let rel = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs());
    let scaled_ok = rel(p.min_scaled_minor, v.min_scaled_minor)
        || (p.min_scaled_minor.abs() < 1e-12 && v.min_scaled_minor.abs() < 1e-12);
    scaled_ok && (p.min_scaled_minor.abs() < 1e-9 || rel(p.min_minor, v.min_minor))
}

fn random_matrix(rng: &mut ChaCha8Rng, n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0))
}

/// A matrix of one of several families, P and not P, at a random scale.
fn adversarial(rng: &mut ChaCha8Rng, n: usize, family: usize) -> DMatrix<f64> {
    let r = random_matrix(rng, n);
    let m = match family {
        // plain random: mostly not P
        0 => r,
        // positive definite: P
        1 => &r * r.transpose() + DMatrix::identity(n, n) * 1e-3,
        // positive definite plus skew: P (a positive real part)
        2 => {
            let s = random_matrix(rng, n);
            &r * r.transpose() + DMatrix::identity(n, n) * 0.1 + (&s - s.transpose())
        }
        // strictly diagonally dominant with positive diagonal: P
        3 => {
            let mut m = r.clone();
            for i in 0..n {
                m[(i, i)] = r.row(i).abs().sum() + rng.random_range(0.01..1.0);
            }
            m
        }
        // upper triangular, positive diagonal: P whatever is above
        4 => DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                r[(i, j)].abs() + 0.05
            } else if i < j {
                10.0 * r[(i, j)]
            } else {
                0.0
            }
        }),
        // P matrix with one diagonal entry flipped: not P
        5 => {
            let mut m = &r * r.transpose() + DMatrix::identity(n, n) * 0.5;
            let k = rng.random_range(0..n);
            m[(k, k)] = -m[(k, k)];
            m
        }
        // nearly singular: a rank-one direction shrunk toward zero
        6 => {
            let mut m = &r * r.transpose() + DMatrix::identity(n, n) * 1e-3;
            let v = random_matrix(rng, n).column(0).into_owned();
            m -= &v * v.transpose() * rng.random_range(0.0..2.0);
            m
        }
        // positive diagonal, large off-diagonal pairs: P iff 2×2 minors hold
        _ => DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 } else { 3.0 * r[(i, j)] }),
    };
    let scale = 10f64.powf(rng.random_range(-8.0..8.0));
    m * scale
}

#[test]
fn planner_and_verifier_pmatrix_tests_agree() {
    let mut rng = ChaCha8Rng::seed_from_u64(28);
    let (mut compared, mut is_p, mut skipped) = (0, 0, 0);
    for trial in 0..6000 {
        let n = 1 + trial % 8;
        let family = rng.random_range(0..8);
        let a = adversarial(&mut rng, n, family);
        let p = planner_pm::pmatrix_test(&a);
        let v = verify_pm::pmatrix_exhaustive(&a);
        if near_threshold(p.min_scaled_minor) || near_threshold(v.min_scaled_minor) {
            skipped += 1;
            continue;
        }
        assert_eq!(
            p.is_p, v.is_p,
            "decision differs (n = {n}, family {family}): planner {p:?}, verifier {v:?}\n{a}"
        );
        assert!(
            minima_agree(&p, &v),
            "smallest minor differs (n = {n}, family {family}): planner {p:?}, verifier {v:?}"
        );
        // the verifier's per-step test decides the same
        assert_eq!(verify_pm::pmatrix_test(&a).is_p, p.is_p);
        compared += 1;
        is_p += p.is_p as usize;
    }
    eprintln!("compared {compared} matrices ({is_p} P), {skipped} within rounding of the threshold");
    assert!(
        compared > 5900 && is_p > 1500 && compared - is_p > 1500,
        "families too one-sided: {is_p} of {compared} P"
    );
}

#[test]
fn recursion_above_the_exhaustive_size_agrees_with_the_verifier() {
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    for trial in 0..300 {
        let n = planner_pm::EXHAUSTIVE_MAX_N + 1 + trial % 3;
        let family = 1 + rng.random_range(0..5);
        let a = adversarial(&mut rng, n, family);
        let p = planner_pm::pmatrix_test(&a);
        let v = verify_pm::pmatrix_exhaustive(&a);
        if near_threshold(p.min_scaled_minor) || near_threshold(v.min_scaled_minor) {
            continue;
        }
        assert_eq!(p.is_p, v.is_p, "decision differs (n = {n}, family {family})");
        if p.is_p {
            assert!(minima_agree(&p, &v), "smallest minor differs (n = {n}): {p:?} vs {v:?}");
        }
    }
}

#[test]
fn both_reject_non_finite_and_zero() {
    let mut a = DMatrix::<f64>::identity(4, 4);
    a[(2, 3)] = f64::INFINITY;
    assert!(!planner_pm::pmatrix_test(&a).is_p && !verify_pm::pmatrix_test(&a).is_p);
    let z = DMatrix::<f64>::zeros(3, 3);
    assert!(!planner_pm::pmatrix_test(&z).is_p && !verify_pm::pmatrix_test(&z).is_p);
}
