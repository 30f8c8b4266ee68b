//! Lemke's method: small analytic cases, degenerate and unsolvable problems,
//! property tests over P-matrix and copositive-plus problems, the
//! frictional-contact-structured set checked against the enumeration oracle,
//! and the peer benchmark sets.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use wholearm_verify::lemke::{
    LcpSolution, LcpStatus, Lemke, SolvePath, check_solution, solve_by_enumeration, solve_lcp,
};

/// Tiny deterministic generator (xorshift64*), so the structured set is the
/// same on every run.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn below(&mut self, k: usize) -> usize {
        (self.next_u64() % k as u64) as usize
    }
}

fn mat(n: usize, rows: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(n, n, rows)
}

fn vecd(v: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(v)
}

/// Assert that `sol` is `Solved` and re-check it independently.
fn assert_solved(M: &DMatrix<f64>, q: &DVector<f64>, sol: &LcpSolution) {
    assert_eq!(sol.status, LcpStatus::Solved, "not solved: {sol:?}\nM = {M}\nq = {q}");
    let (w, res, ok) = check_solution(M, q, &sol.z);
    assert!(ok, "solution fails the check: {res:?}\nz = {}", sol.z);
    assert!(sol.z.iter().all(|&x| x >= 0.0), "solutions are returned with z ≥ 0");
    assert!((&w - &sol.w).amax() <= 1e-12 * (1.0 + w.amax()));
}

// ---------------------------------------------------------------- small cases

#[test]
fn one_by_one_positive_m_solved_exactly() {
    let sol = solve_lcp(&mat(1, &[2.0]), &vecd(&[-4.0]));
    assert_solved(&mat(1, &[2.0]), &vecd(&[-4.0]), &sol);
    assert_eq!(sol.path, SolvePath::Lemke);
    assert!((sol.z[0] - 2.0).abs() < 1e-14);
    assert!(sol.w[0].abs() < 1e-14);
}

#[test]
fn one_by_one_negative_m_with_negative_q_is_a_ray() {
    // w = −z − 1 ≥ 0 needs z ≤ −1 < 0: no solution.
    let (M, q) = (mat(1, &[-1.0]), vecd(&[-1.0]));
    assert_eq!(Lemke::new(1).solve_plain(&M, &q).status, LcpStatus::RayTermination);
    let sol = solve_lcp(&M, &q);
    assert_eq!(sol.status, LcpStatus::RayTermination);
    assert_eq!(sol.path, SolvePath::None);
    assert!(solve_by_enumeration(&M, &q).is_none());
}

#[test]
fn one_by_one_negative_m_with_positive_q_is_trivial() {
    let (M, q) = (mat(1, &[-1.0]), vecd(&[1.0]));
    let sol = solve_lcp(&M, &q);
    assert_solved(&M, &q, &sol);
    assert_eq!(sol.path, SolvePath::Trivial);
    assert_eq!(sol.z[0], 0.0);
}

#[test]
fn one_by_one_zero_m() {
    // q < 0: w = q < 0 whatever z is.
    let (M, q) = (mat(1, &[0.0]), vecd(&[-1.0]));
    let sol = solve_lcp(&M, &q);
    assert_eq!(sol.status, LcpStatus::RayTermination);
    assert!(solve_by_enumeration(&M, &q).is_none());
    // q = 0: z = 0 (and every z ≥ 0) solves it.
    let sol = solve_lcp(&M, &vecd(&[0.0]));
    assert_solved(&M, &vecd(&[0.0]), &sol);
    assert_eq!(sol.path, SolvePath::Trivial);
}

#[test]
fn nonnegative_q_gives_trivial_solution() {
    let M = mat(3, &[1.0, -2.0, 0.0, 3.0, -1.0, 4.0, 0.0, 0.0, -5.0]);
    let q = vecd(&[0.0, 1.0, 2.5]);
    let sol = solve_lcp(&M, &q);
    assert_solved(&M, &q, &sol);
    assert_eq!(sol.path, SolvePath::Trivial);
    assert_eq!(sol.pivots, 0);
    assert!(sol.z.iter().all(|&x| x == 0.0));
    assert_eq!(sol.w, q);
}

#[test]
fn two_by_two_positive_definite_solved_by_hand() {
    // M = [[2, 1], [1, 2]], q = [−5, −6]. Both z > 0: w = 0 gives
    // 2z₁ + z₂ = 5, z₁ + 2z₂ = 6 ⇒ z = (4/3, 7/3).
    let (M, q) = (mat(2, &[2.0, 1.0, 1.0, 2.0]), vecd(&[-5.0, -6.0]));
    let sol = solve_lcp(&M, &q);
    assert_solved(&M, &q, &sol);
    assert_eq!(sol.path, SolvePath::Lemke);
    assert!((sol.z[0] - 4.0 / 3.0).abs() < 1e-14);
    assert!((sol.z[1] - 7.0 / 3.0).abs() < 1e-14);
    // q = [−1, 3]: z₂ = 0, z₁ = 1/2, w₂ = 1/2 + 3 = 3.5.
    let q = vecd(&[-1.0, 3.0]);
    let sol = solve_lcp(&M, &q);
    assert_solved(&M, &q, &sol);
    assert!((sol.z[0] - 0.5).abs() < 1e-14 && sol.z[1] == 0.0);
    assert!((sol.w[1] - 3.5).abs() < 1e-14);
}

#[test]
fn degenerate_equal_q_entries_do_not_cycle() {
    // All q equal: every row ties in the first ratio test.
    let M = mat(3, &[1.0, 2.0, 0.0, 0.0, 1.0, 2.0, 2.0, 0.0, 1.0]);
    let q = vecd(&[-1.0, -1.0, -1.0]);
    let sol = Lemke::new(3).solve_plain(&M, &q);
    assert_solved(&M, &q, &sol);
    // z = (1/3, 1/3, 1/3) by symmetry of the cyclic structure.
    for i in 0..3 {
        assert!((sol.z[i] - 1.0 / 3.0).abs() < 1e-14);
    }
}

#[test]
fn degenerate_repeated_rows_do_not_cycle() {
    // Rows 1 and 2 of M equal and q₁ = q₂: a degenerate vertex on the path.
    let M = mat(3, &[1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let q = vecd(&[-1.0, -1.0, -1.0]);
    let sol = Lemke::new(3).solve_plain(&M, &q);
    assert_solved(&M, &q, &sol);
    assert!((sol.z[0] + sol.z[1] - 1.0).abs() < 1e-14);
    assert!((sol.z[2] - 1.0).abs() < 1e-14);
}

#[test]
fn degenerate_zero_rows_of_q() {
    // Some q entries exactly zero next to negative ones (contact at rest).
    let M = mat(
        4,
        &[
            2.0, -1.0, 0.0, 0.0, //
            -1.0, 2.0, -1.0, 0.0, //
            0.0, -1.0, 2.0, -1.0, //
            0.0, 0.0, -1.0, 2.0,
        ],
    );
    let q = vecd(&[0.0, -1.0, 0.0, -1.0]);
    let sol = Lemke::new(4).solve_plain(&M, &q);
    assert_solved(&M, &q, &sol);
}

#[test]
fn classic_cycling_example_terminates() {
    // Kostreva's degenerate 3×3 example (every q entry −1, M with a
    // repeated structure) on which Lemke without a lexicographic rule can
    // cycle; M is P here, so the solution is unique.
    let M = mat(3, &[1.0, 2.0, 0.0, 0.0, 1.0, 2.0, 2.0, 0.0, 1.0]);
    let q = vecd(&[-1.0, -1.0, -1.0]);
    let sol = Lemke::new(3).with_pivot_limit(30).solve_plain(&M, &q);
    assert_solved(&M, &q, &sol);
    assert!(sol.pivots <= 30);
}

#[test]
fn unsolvable_two_by_two_is_ray_termination() {
    // w₁ = z₂ − 1, w₂ = −z₁ − 1: w₂ < 0 for every z ≥ 0.
    let (M, q) = (mat(2, &[0.0, 1.0, -1.0, 0.0]), vecd(&[-1.0, -1.0]));
    assert!(solve_by_enumeration(&M, &q).is_none());
    let sol = solve_lcp(&M, &q);
    assert_eq!(sol.status, LcpStatus::RayTermination);
    assert_eq!(sol.path, SolvePath::None);
}

#[test]
fn non_finite_input_reports_non_finite() {
    let M = mat(2, &[1.0, f64::NAN, 0.0, 1.0]);
    let q = vecd(&[-1.0, -1.0]);
    assert_eq!(solve_lcp(&M, &q).status, LcpStatus::NonFinite);
    assert_eq!(Lemke::new(2).solve_plain(&M, &q).status, LcpStatus::NonFinite);
    let M = mat(2, &[1.0, 0.0, 0.0, 1.0]);
    let q = vecd(&[f64::INFINITY, -1.0]);
    assert_eq!(solve_lcp(&M, &q).status, LcpStatus::NonFinite);
    assert!(solve_by_enumeration(&M, &q).is_none());
}

#[test]
fn empty_problem_is_trivially_solved() {
    let sol = solve_lcp(&DMatrix::zeros(0, 0), &DVector::zeros(0));
    assert_eq!(sol.status, LcpStatus::Solved);
    assert_eq!(sol.path, SolvePath::Trivial);
}

#[test]
fn pivot_limit_is_reported() {
    let M = DMatrix::<f64>::identity(4, 4) * 2.0 + DMatrix::from_element(4, 4, 0.5);
    let q = vecd(&[-1.0, -2.0, -3.0, -4.0]);
    let sol = Lemke::new(4).with_pivot_limit(1).solve_plain(&M, &q);
    assert_eq!(sol.status, LcpStatus::PivotLimit);
    assert_eq!(sol.pivots, 1);
    // Without the limit it solves.
    assert_solved(&M, &q, &Lemke::new(4).solve_plain(&M, &q));
}

#[test]
fn check_solution_rejects_wrong_candidates() {
    let (M, q) = (mat(2, &[2.0, 1.0, 1.0, 2.0]), vecd(&[-5.0, -6.0]));
    let exact = vecd(&[4.0 / 3.0, 7.0 / 3.0]);
    assert!(check_solution(&M, &q, &exact).2);
    // Perturbed by 1e-6 relative: w no longer ≈ 0 in both components.
    assert!(!check_solution(&M, &q, &(&exact * (1.0 + 1e-6))).2);
    // z = 0: w = q < 0.
    assert!(!check_solution(&M, &q, &DVector::zeros(2)).2);
    // Negative z.
    let (w, res, ok) = check_solution(&M, &vecd(&[1.0, 1.0]), &vecd(&[-1.0, 0.0]));
    assert!(!ok && res.min_z == -1.0);
    assert_eq!(w, vecd(&[-1.0, 0.0]));
    // Non-finite z.
    assert!(!check_solution(&M, &q, &vecd(&[f64::NAN, 0.0])).2);
}

#[test]
fn check_rejects_huge_z_hiding_a_negative_w() {
    // Regression: with one global scale for w, z = (0, 1e10) made w₂ = −1
    // look like rounding next to w₁ ≈ 1e10 and this unsolvable problem was
    // reported solved by a regularised retry.
    let (M, q) = (mat(2, &[0.0, 1.0, -1.0, 0.0]), vecd(&[-1.0, -1.0]));
    let (w, res, ok) = check_solution(&M, &q, &vecd(&[0.0, 1e10]));
    assert!(!ok, "{res:?}");
    assert_eq!(w[1], -1.0);
}

#[test]
fn check_rejects_solutions_at_infinity() {
    // Regression: M skew-symmetric (PSD, hence copositive-plus) and singular;
    // Lemke ends on a ray, which proves the LCP infeasible, but the LU
    // solve of the full basis gave z ~ 1e16 with a residual small relative
    // to |M||z|, and the enumeration oracle called it solvable.
    let K = mat(
        3,
        &[
            0.0,
            -0.9646727899244327,
            0.19210209913070558, //
            -0.4387623558308582,
            0.0,
            -0.8602680431683384, //
            0.0,
            -0.7656721038751277,
            0.0,
        ],
    );
    let M = &K - K.transpose();
    let q = vecd(&[0.0, 0.0, -0.28958272234407306]);
    assert_eq!(Lemke::new(3).solve_plain(&M, &q).status, LcpStatus::RayTermination);
    assert!(solve_by_enumeration(&M, &q).is_none());
    assert_ne!(solve_lcp(&M, &q).status, LcpStatus::Solved);
    let huge = vecd(&[7506597087739041.0, 1.5244132767828112e16, 4.173326849413444e16]);
    assert!(!check_solution(&M, &q, &huge).2);
}

#[test]
fn check_accepts_rounding_level_negatives() {
    // z = (0, 0, 0, λ) with a −1e−17 that a basis solve can leave behind.
    let M = mat(2, &[1.0, 1.0, -1.0, 0.0]);
    let q = vecd(&[-1.0, 0.0]);
    assert!(check_solution(&M, &q, &vecd(&[-1e-17, 1.0])).2);
    assert!(check_solution(&M, &q, &vecd(&[1e-17, 1.0])).2);
    assert!(!check_solution(&M, &q, &vecd(&[-1e-6, 1.0])).2);
    assert!(!check_solution(&M, &q, &vecd(&[1e-6, 1.0])).2);
}

#[test]
fn solution_is_scale_invariant() {
    // Scaling M by 1e6 and q by 1e−6 scales z by 1e−12; still solved.
    let M = mat(2, &[2.0, 1.0, 1.0, 2.0]) * 1e6;
    let q = vecd(&[-5.0, -6.0]) * 1e-6;
    let sol = solve_lcp(&M, &q);
    assert_solved(&M, &q, &sol);
    assert!((sol.z[0] - 4.0 / 3.0 * 1e-12).abs() < 1e-26);
}

#[test]
fn workspace_is_reusable_across_sizes() {
    let mut lemke = Lemke::new(2);
    for n in [2usize, 5, 1, 3] {
        let M = DMatrix::<f64>::identity(n, n) * 3.0 + DMatrix::from_element(n, n, 1.0);
        let q = DVector::from_fn(n, |i, _| -(i as f64) - 1.0);
        let sol = lemke.solve(&M, &q);
        assert_solved(&M, &q, &sol);
    }
}

// ----------------------------------------------------------- property tests

fn matrix_strategy(n: usize) -> impl Strategy<Value = DMatrix<f64>> {
    prop::collection::vec(-1.0f64..1.0, n * n).prop_map(move |v| DMatrix::from_row_slice(n, n, &v))
}

fn problem_strategy() -> impl Strategy<Value = (DMatrix<f64>, DMatrix<f64>, DVector<f64>)> {
    (1usize..=10).prop_flat_map(|n| {
        (
            matrix_strategy(n),
            matrix_strategy(n),
            prop::collection::vec(-1.0f64..1.0, n).prop_map(DVector::from_vec),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// M = BᵀB + I is positive definite, hence P: a unique solution exists
    /// and plain Lemke finds it.
    #[test]
    fn p_matrix_problems_solved_by_plain_lemke((B, _K, q) in problem_strategy()) {
        let n = q.len();
        let M = B.transpose() * &B + DMatrix::identity(n, n);
        let sol = Lemke::new(n).solve_plain(&M, &q);
        assert_solved(&M, &q, &sol);
    }

    /// Strictly diagonally dominant with positive diagonal (non-symmetric): P.
    #[test]
    fn diagonally_dominant_problems_solved_by_plain_lemke((B, _K, q) in problem_strategy()) {
        let n = q.len();
        let mut M = B.clone();
        for i in 0..n {
            let off: f64 = (0..n).filter(|&j| j != i).map(|j| M[(i, j)].abs()).sum();
            M[(i, i)] = off + 0.1 + M[(i, i)].abs();
        }
        let sol = Lemke::new(n).solve_plain(&M, &q);
        assert_solved(&M, &q, &sol);
    }

    /// M = BᵀB + K (K skew, B possibly rank deficient) is positive
    /// semidefinite, hence copositive-plus: Lemke solves it iff it is
    /// feasible, and a ray proves infeasibility. Checked against enumeration.
    #[test]
    fn copositive_plus_problems_solved_iff_solvable((B, K, q) in problem_strategy(), rank in 0usize..=10) {
        let n = q.len();
        let r = rank.min(n);
        let Br = B.rows(0, r).into_owned();
        let M = Br.transpose() * &Br + (&K - K.transpose());
        let plain = Lemke::new(n).solve_plain(&M, &q);
        let oracle = solve_by_enumeration(&M, &q);
        prop_assert!(matches!(plain.status, LcpStatus::Solved | LcpStatus::RayTermination), "{:?}", plain.status);
        prop_assert_eq!(plain.status == LcpStatus::Solved, oracle.is_some(), "plain {:?}", plain.status);
        if plain.status == LcpStatus::Solved {
            assert_solved(&M, &q, &plain);
        }
        let robust = solve_lcp(&M, &q);
        prop_assert_eq!(robust.status == LcpStatus::Solved, oracle.is_some());
    }

    /// Copositive-plus problems made solvable by construction:
    /// q = w* − M z* with complementary z*, w* ≥ 0.
    #[test]
    fn constructed_solvable_copositive_plus_problems_solved(
        (B, K, q) in problem_strategy(), rank in 0usize..=10,
    ) {
        let n = q.len();
        let r = rank.min(n);
        let Br = B.rows(0, r).into_owned();
        let M = Br.transpose() * &Br + (&K - K.transpose());
        let zs = q.map(|x| x.max(0.0));
        let ws = q.map(|x| (-x).max(0.0));
        let qq = &ws - &M * &zs;
        let sol = Lemke::new(n).solve_plain(&M, &qq);
        assert_solved(&M, &qq, &sol);
    }
}

// ------------------------------------------------ frictional-contact set

/// A random frictional-contact LCP (DESIGN.md, "Verifier"; the blocks of
/// the paper's (21)) in 2D with `nr` rolling and `ns` sliding contacts,
/// n = 4 nr + ns. Unknowns `z = [f_N (nr), f_T⁺ (nr), f_T⁻ (nr), λ (nr),
/// f_N (ns)]`; for the rolling block
/// `M = [[D_NN, D_NT, −D_NT, 0], [D_TN, D_TT, −D_TT, E], [−D_TN, −D_TT, D_TT, E], [μ, −E, −E, 0]]`,
/// `q = [b_N, b_T, −b_T, 0]`; a sliding contact has only `f_N`, its force
/// direction `nᵢ − μᵢ sᵢ tᵢ` folded into its column (`sᵢ = ±1`) and only
/// its normal row. `D = J W⁻¹ Jᵀ` with `W` SPD of a random size between 1
/// and 2 (nr + ns) + 1, so `D` is often singular; `J = [J_N; J_T]` random;
/// `b` random with some exact zeros (contacts at rest), `μᵢ ∈ [0.1, 1]`.
fn contact_lcp(rng: &mut Rng, nr: usize, ns: usize) -> (DMatrix<f64>, DVector<f64>) {
    let nc = nr + ns;
    let dofs = 1 + rng.below(2 * nc + 1);
    let L = DMatrix::from_fn(dofs, dofs, |_, _| rng.range(-1.0, 1.0));
    let W = &L * L.transpose() + DMatrix::identity(dofs, dofs) * 0.1;
    let W_inv = W.cholesky().expect("W is SPD").inverse();
    let J = DMatrix::from_fn(2 * nc, dofs, |_, _| rng.range(-1.0, 1.0));
    // Rows/columns 0..nc: normal directions, nc..2nc: tangential.
    let D = &J * W_inv * J.transpose();
    let mu: Vec<f64> = (0..nc).map(|_| rng.range(0.1, 1.0)).collect();
    let sign: Vec<f64> = (0..nc).map(|_| if rng.below(2) == 0 { 1.0 } else { -1.0 }).collect();
    let zero_or = |rng: &mut Rng, lo: f64, hi: f64| {
        if rng.below(5) == 0 { 0.0 } else { rng.range(lo, hi) }
    };
    let b_N: Vec<f64> = (0..nc).map(|_| zero_or(rng, -1.0, 0.5)).collect();
    let b_T: Vec<f64> = (0..nc).map(|_| zero_or(rng, -1.0, 1.0)).collect();
    let n = 4 * nr + ns;
    let (N, Tp, Tm, La, S) = (0, nr, 2 * nr, 3 * nr, 4 * nr);
    // Force direction of unknown `col` on contact-space row `k` of D.
    let mut M = DMatrix::zeros(n, n);
    let mut q = DVector::zeros(n);
    // Rows: (LCP row, contact-space row of D, sign) for the velocity rows.
    let mut rows: Vec<(usize, usize, f64)> = Vec::new();
    for i in 0..nr {
        rows.push((N + i, i, 1.0));
        rows.push((Tp + i, nc + i, 1.0));
        rows.push((Tm + i, nc + i, -1.0));
    }
    for i in 0..ns {
        rows.push((S + i, nr + i, 1.0));
    }
    for &(r, k, sr) in &rows {
        for i in 0..nr {
            M[(r, N + i)] = sr * D[(k, i)];
            M[(r, Tp + i)] = sr * D[(k, nc + i)];
            M[(r, Tm + i)] = -sr * D[(k, nc + i)];
        }
        for i in 0..ns {
            let c = nr + i;
            M[(r, S + i)] = sr * (D[(k, c)] - mu[c] * sign[c] * D[(k, nc + c)]);
        }
        q[r] = sr * if k < nc { b_N[k] } else { b_T[k - nc] };
    }
    for i in 0..nr {
        M[(Tp + i, La + i)] = 1.0;
        M[(Tm + i, La + i)] = 1.0;
        M[(La + i, N + i)] = mu[i];
        M[(La + i, Tp + i)] = -1.0;
        M[(La + i, Tm + i)] = -1.0;
    }
    (M, q)
}

#[test]
fn contact_structured_lcps_solved_iff_solvable() {
    let mut rng = Rng(0x5EED_0001_D00D_F00D);
    let mut lemke = Lemke::new(12);
    // (n, [(rolling, sliding) mixes]).
    let sets: [(usize, &[(usize, usize)]); 3] = [
        (4, &[(1, 0), (0, 4)]),
        (8, &[(2, 0), (1, 4), (0, 8)]),
        (12, &[(3, 0), (2, 4), (1, 8)]),
    ];
    for (n, mixes) in sets {
        let count = 600;
        let (mut solvable, mut plain_failed, mut trivial) = (0, 0, 0);
        let mut paths = [0usize; 5];
        let mut plain_fail_status = Vec::new();
        for p in 0..count {
            let (nr, ns) = mixes[p % mixes.len()];
            let (M, q) = contact_lcp(&mut rng, nr, ns);
            assert_eq!(q.len(), n);
            let oracle = solve_by_enumeration(&M, &q);
            let plain = lemke.solve_plain(&M, &q);
            let sol = lemke.solve(&M, &q);
            if plain.path == SolvePath::Trivial {
                trivial += 1;
            }
            if oracle.is_some() {
                solvable += 1;
                assert_solved(&M, &q, &sol);
                if plain.status != LcpStatus::Solved {
                    plain_failed += 1;
                    plain_fail_status.push(plain.status);
                }
            } else {
                assert_ne!(
                    sol.status,
                    LcpStatus::Solved,
                    "solved although the oracle found no basis: {sol:?}\nM = {M}\nq = {q}"
                );
                assert_ne!(plain.status, LcpStatus::Solved);
            }
            paths[sol.path as usize] += 1;
        }
        eprintln!(
            "contact LCPs n = {n}: {count} problems, {solvable} solvable ({trivial} trivial); plain Lemke failed on {plain_failed} ({:.1} % of solvable; {plain_fail_status:?}); paths Trivial/Lemke/Regularised/Enumeration/None = {paths:?}",
            100.0 * plain_failed as f64 / solvable.max(1) as f64
        );
        assert!(solvable > count / 2, "generator should give mostly solvable problems");
    }
}

// ------------------------------------- size-specialised kernels

/// Bit-level equality of two results (NaN equal to NaN of the same bits).
fn same_bits(a: &LcpSolution, b: &LcpSolution) -> bool {
    let eq = |x: f64, y: f64| x.to_bits() == y.to_bits();
    let (ra, rb) = (&a.residual, &b.residual);
    a.status == b.status
        && a.path == b.path
        && a.pivots == b.pivots
        && a.z.len() == b.z.len()
        && a.z.iter().zip(b.z.iter()).all(|(&x, &y)| eq(x, y))
        && a.w.iter().zip(b.w.iter()).all(|(&x, &y)| eq(x, y))
        && eq(ra.min_z, rb.min_z)
        && eq(ra.min_w, rb.min_w)
        && eq(ra.complementarity, rb.complementarity)
        && eq(ra.z_scale, rb.z_scale)
        && eq(ra.w_scale, rb.w_scale)
}

/// The kernels compiled for one size (n ≤ `SIZED_MAX_N`) and those for any
/// size return bit-identical results — statuses, paths, pivot counts, `z`,
/// `w`, residuals — for the plain and the robust solve, on frictional-contact
/// LCPs and on small-integer problems full of ties, rays and degenerate
/// bases (which exercise the lexicographic rule, the retries and the
/// enumeration); `solve_in_place` leaves the same `z`, `w` as `solve`; and
/// every `Solved` result passes the check.
#[test]
fn sized_kernels_match_generic() {
    let mut rng = Rng(0x51ED_0002_BEEF_CAFE);
    let mut sized = Lemke::new(4);
    let mut generic = Lemke::new(4).with_generic_kernels();
    let mut solved = [0usize; 2];
    let mut paths = [0usize; 5];
    for p in 0..6000 {
        let (M, q) = if p % 2 == 0 {
            let (nr, ns) = (rng.below(4), rng.below(5));
            if nr + ns == 0 {
                continue;
            }
            contact_lcp(&mut rng, nr, ns)
        } else {
            let n = 1 + rng.below(14);
            let M = DMatrix::from_fn(n, n, |_, _| rng.below(5) as f64 - 2.0);
            let q = DVector::from_fn(n, |_, _| rng.below(3) as f64 - 1.0);
            (M, q)
        };
        let a = sized.solve_plain(&M, &q);
        let b = generic.solve_plain(&M, &q);
        assert!(same_bits(&a, &b), "plain: sized {a:?}\ngeneric {b:?}\nM = {M}\nq = {q}");
        let a = sized.solve(&M, &q);
        let b = generic.solve(&M, &q);
        assert!(
            same_bits(&a, &b),
            "robust: sized {a:?}\ngeneric {b:?}\nM = {M}\nq = {q}"
        );
        let out = sized.solve_in_place(&M, &q);
        assert_eq!((out.status, out.path, out.pivots), (a.status, a.path, a.pivots));
        assert!(
            sized
                .z()
                .iter()
                .zip(a.z.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        assert!(
            sized
                .w()
                .iter()
                .zip(a.w.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        if a.status == LcpStatus::Solved {
            assert_solved(&M, &q, &a);
            solved[p % 2] += 1;
        }
        paths[a.path as usize] += 1;
    }
    eprintln!(
        "sized vs generic: solved contact/integer {solved:?}; paths Trivial/Lemke/Regularised/Enumeration/None = {paths:?}"
    );
    assert!(paths[SolvePath::Regularised as usize] > 0 && paths[SolvePath::Enumeration as usize] > 0);
}

// ------------------------------------------------------------ warm start

/// The support `{i : zᵢ > 0}` of a solution.
fn support(z: &DVector<f64>) -> Vec<bool> {
    z.iter().map(|&x| x > 0.0).collect()
}

/// Relative distance `‖a − b‖∞ / max(1, ‖b‖∞)`.
fn rel_diff(a: &[f64], b: &DVector<f64>) -> f64 {
    let d = a.iter().zip(b.iter()).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    d / b.amax().max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// P-matrix LCPs (M = BᵀB + I, unique solution): warm-started from the
    /// support of Lemke's solution the direct solve is taken (no pivots) and
    /// equals Lemke's answer to 1e-12; from any other guess the answer is
    /// still Lemke's (to 1e-12), and when the guess is clearly wrong (it
    /// disagrees with the solution on an index where zᵢ or wᵢ is far from
    /// zero) the fallback runs and gives Lemke's answer bit for bit.
    #[test]
    fn warm_start_on_p_matrix_problems_equals_lemke(
        (B, _K, q) in problem_strategy(),
        bits in prop::collection::vec(any::<bool>(), 10),
    ) {
        let n = q.len();
        let M = B.transpose() * &B + DMatrix::identity(n, n);
        let cold = Lemke::new(n).solve(&M, &q);
        assert_solved(&M, &q, &cold);
        let mut lemke = Lemke::new(n);
        let right = support(&cold.z);
        let out = lemke.solve_warm_in_place(&M, &q, &right);
        prop_assert_eq!(out.status, LcpStatus::Solved);
        if cold.path != SolvePath::Trivial {
            prop_assert_eq!(out.path, SolvePath::WarmStart);
            prop_assert_eq!(out.pivots, 0);
        }
        prop_assert!(rel_diff(lemke.z(), &cold.z) <= 1e-12, "warm {:?} vs cold {}", lemke.z(), cold.z);
        let (_, _, ok) = check_solution(&M, &q, &DVector::from_column_slice(lemke.z()));
        prop_assert!(ok);

        let guess = &bits[..n];
        let out = lemke.solve_warm_in_place(&M, &q, guess);
        prop_assert_eq!(out.status, LcpStatus::Solved);
        prop_assert!(rel_diff(lemke.z(), &cold.z) <= 1e-12, "warm {:?} vs cold {}", lemke.z(), cold.z);
        let scale = cold.z.amax().max(cold.w.amax());
        let clearly_wrong = (0..n).any(|i| {
            guess[i] != right[i] && (cold.z[i] > 1e-6 * scale || cold.w[i] > 1e-6 * scale)
        });
        if clearly_wrong {
            prop_assert_ne!(out.path, SolvePath::WarmStart);
            prop_assert_eq!((out.status, out.path, out.pivots), (cold.status, cold.path, cold.pivots));
            prop_assert!(lemke.z().iter().zip(cold.z.iter()).all(|(x, y)| x.to_bits() == y.to_bits()));
            prop_assert!(lemke.w().iter().zip(cold.w.iter()).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }
}

/// Frictional-contact LCPs (degenerate, often several solutions): a warm
/// start from any guess returns `Solved` exactly when the problem is
/// solvable, every answer passes the check, the support of Lemke's own
/// solution is taken directly, a failed guess gives Lemke's answer bit for
/// bit, and the answer is deterministic.
#[test]
fn warm_start_on_contact_lcps_is_checked_and_falls_back() {
    let mut rng = Rng(0x5EED_0003_0A11_CE55);
    let mut lemke = Lemke::new(4);
    let mut again = Lemke::new(12);
    let (mut taken, mut fell_back, mut unsolvable) = (0, 0, 0);
    let mut own = [0usize; 2];
    for p in 0..3000 {
        // n = 4 nr + ns ≤ 12, where the enumeration oracle runs.
        let (nr, ns) = (rng.below(3), rng.below(5));
        if nr + ns == 0 {
            continue;
        }
        let (M, q) = contact_lcp(&mut rng, nr, ns);
        let n = q.len();
        let cold = Lemke::new(n).solve(&M, &q);
        let solvable = solve_by_enumeration(&M, &q).is_some();
        let guesses: [Vec<bool>; 2] = [support(&cold.z), (0..n).map(|_| rng.below(2) == 0).collect()];
        for (g, guess) in guesses.iter().enumerate() {
            let out = lemke.solve_warm_in_place(&M, &q, guess);
            let z = DVector::from_column_slice(lemke.z());
            assert_eq!(
                out.status == LcpStatus::Solved,
                solvable,
                "p = {p}: {out:?}\nM = {M}\nq = {q}"
            );
            if out.status == LcpStatus::Solved {
                let (w, res, ok) = check_solution(&M, &q, &z);
                assert!(ok, "p = {p}: warm answer fails the check: {res:?}\nz = {z}");
                assert!(z.iter().all(|&x| x >= 0.0));
                assert!((&w - &DVector::from_column_slice(lemke.w())).amax() <= 1e-12 * (1.0 + w.amax()));
            }
            if g == 0 && cold.status == LcpStatus::Solved && cold.path != SolvePath::Trivial {
                // Lemke's own support α: not taken when M_αα is (nearly)
                // singular, frequent here since D is often rank deficient
                // (Lemke's basis then also holds variables at zero).
                own[usize::from(out.path == SolvePath::WarmStart)] += 1;
            }
            if out.path == SolvePath::WarmStart {
                taken += 1;
            } else {
                fell_back += 1;
                assert_eq!(
                    (out.status, out.path, out.pivots),
                    (cold.status, cold.path, cold.pivots)
                );
                assert!(
                    lemke
                        .z()
                        .iter()
                        .zip(cold.z.iter())
                        .all(|(x, y)| x.to_bits() == y.to_bits())
                );
                assert!(
                    lemke
                        .w()
                        .iter()
                        .zip(cold.w.iter())
                        .all(|(x, y)| x.to_bits() == y.to_bits())
                );
            }
            let z1 = lemke.z().to_vec();
            let out2 = again.solve_warm_in_place(&M, &q, guess);
            assert_eq!(
                (out.status, out.path, out.pivots),
                (out2.status, out2.path, out2.pivots)
            );
            assert!(again.z().iter().zip(&z1).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
        if !solvable {
            unsolvable += 1;
        }
    }
    eprintln!(
        "warm start on contact LCPs: taken {taken}, fell back {fell_back}; {unsolvable} unsolvable problems; support of Lemke's solution not taken / taken {own:?}"
    );
    assert!(taken > 1000 && fell_back > 100 && own[1] > own[0]);
}

// ------------------------------------------------------ peer benchmark sets

/// Read a benchmark set (first line `n count`, then per problem a line with
/// `M` row by row and a line with `q`); `None` if the file is missing.
fn read_bench_set(path: &str) -> Option<Vec<(DMatrix<f64>, DVector<f64>)>> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let numbers = |line: &str| -> Vec<f64> { line.split_whitespace().map(|x| x.parse().expect("number")).collect() };
    let head = numbers(lines.next().expect("header"));
    let (n, count) = (head[0] as usize, head[1] as usize);
    let set: Vec<_> = (0..count)
        .map(|_| {
            let m = numbers(lines.next().expect("M line"));
            let q = numbers(lines.next().expect("q line"));
            assert_eq!((m.len(), q.len()), (n * n, n));
            (DMatrix::from_row_slice(n, n, &m), DVector::from_vec(q))
        })
        .collect();
    Some(set)
}

#[test]
fn peer_benchmark_sets_n8_all_solved_and_checked() {
    for name in ["lcp_neg_n8.txt", "lcp_mixed_n8.txt"] {
        let path = format!("{}/../data/bench/{name}", env!("CARGO_MANIFEST_DIR"));
        let set = read_bench_set(&path).unwrap_or_else(|| panic!("{path}: the benchmark set ships in data/bench"));
        assert_eq!(set.len(), 200);
        let mut lemke = Lemke::new(8);
        let mut paths = [0usize; 5];
        for (M, q) in &set {
            let sol = lemke.solve(M, q);
            assert_solved(M, q, &sol);
            paths[sol.path as usize] += 1;
        }
        eprintln!("{name}: paths Trivial/Lemke/Regularised/Enumeration/None = {paths:?}");
    }
}
