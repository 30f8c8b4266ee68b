//! Fuzzing Lemke's method with random and adversarial data: degenerate,
//! huge, tiny and non-finite entries. It must never panic or hang (the pivot
//! limit bounds every run), and every `Solved` answer must pass the check
//! against the original problem.

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use wholearm_verify::lemke::{LcpStatus, Lemke, check_solution};

/// One entry: mostly ordinary numbers, sometimes zero, huge, tiny, repeated
/// or non-finite.
fn entry() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -10.0f64..10.0,
        2 => Just(0.0),
        1 => Just(1.0),
        1 => Just(-1.0),
        1 => prop::sample::select(vec![1e150, -1e150, 1e-150, -1e-150, 1e-300, f64::MAX, f64::MIN_POSITIVE]),
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]),
    ]
}

fn problem() -> impl Strategy<Value = (DMatrix<f64>, DVector<f64>)> {
    (1usize..=10).prop_flat_map(|n| {
        (prop::collection::vec(entry(), n * n), prop::collection::vec(entry(), n))
            .prop_map(move |(m, q)| (DMatrix::from_row_slice(n, n, &m), DVector::from_vec(q)))
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn lemke_never_panics_and_solved_means_checked((m, q) in problem()) {
        let mut lemke = Lemke::new(q.len());
        let sol = lemke.solve(&m, &q);
        let finite = m.iter().chain(q.iter()).all(|x| x.is_finite());
        if !finite {
            prop_assert_eq!(sol.status, LcpStatus::NonFinite);
        }
        if sol.status == LcpStatus::Solved {
            let (_, _, ok) = check_solution(&m, &q, &sol.z);
            prop_assert!(ok, "a Solved answer fails its check: z = {}", sol.z);
            prop_assert!(sol.z.iter().all(|&x| x >= 0.0));
        }
    }

    /// Degenerate structure: repeated rows/columns and equal q entries.
    #[test]
    fn degenerate_problems_terminate_with_checked_answers(base in prop::collection::vec(-3.0f64..3.0, 9), qv in -2.0f64..0.0, n in 2usize..=6) {
        let m = DMatrix::from_fn(n, n, |i, j| base[(i % 3) * 3 + (j % 3)]);
        let q = DVector::from_element(n, qv);
        let sol = Lemke::new(n).solve(&m, &q);
        if sol.status == LcpStatus::Solved {
            prop_assert!(check_solution(&m, &q, &sol.z).2);
        }
    }
}
