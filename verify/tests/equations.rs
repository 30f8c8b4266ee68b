//! Each paper equation's readable function against the fast path the
//! verifier's step runs: (12), (13) [`Model::equations_of_motion`] against
//! stage 1 of [`Forward`], the contact LCP [`contact_lcp`] against stage 4,
//! and (21) [`a_matrix`] against [`a_matrix_from_delassus`] and the
//! stack-storage P-matrix test (28) of stage 7; and the step's result
//! against (12), (13) and (20) themselves. States: the two-finger disk
//! grasp with random velocities and torques (the contacts stay at the same
//! points; their modes vary), with random modes imposed for (21).

#![allow(non_snake_case)]

mod common;

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use wholearm_formats::plan::State;
use wholearm_formats::scenario::Scenario;
use wholearm_verify::contact::relative_acceleration;
use wholearm_verify::forward::{
    ContactMode, Forward, ForwardOptions, InstantResult, LcpKind, StateRef, a_matrix, a_matrix_from_delassus,
    contact_lcp, mode_matrices,
};
use wholearm_verify::pmatrix::pmatrix_certified;
use wholearm_verify::world::Model;

/// `|a − b| ≤ 1e-12 · max(1, max|b|)` entrywise.
fn assert_close(a: &DMatrix<f64>, b: &DMatrix<f64>, what: &str) {
    assert_eq!(a.shape(), b.shape(), "{what}: shapes");
    let scale = b.amax().max(1.0);
    let err = (a - b).amax();
    assert!(
        err <= 1e-12 * scale,
        "{what}: differs by {err:e} (scale {scale:e})\n{a}\n{b}"
    );
}

/// The disk grasp with velocities `qd`, `thd` and torques scaled by `k`.
fn perturbed(qd: [f64; 3], thd: [f64; 4], k: f64) -> (Scenario, State, Vec<f64>) {
    let (sc, mut state, tau, _) = common::disk_hold();
    state.object_velocity = qd;
    state.joint_velocities_rad_s = thd.to_vec();
    (sc, state, tau.iter().map(|t| k * t).collect())
}

/// One forward instant of the perturbed grasp: the scenario, the workspace
/// after it, its result, and `M`, `F₀` of (12), (13) at its state.
struct Instant {
    sc: Scenario,
    fw: Forward,
    r: InstantResult,
    M: DMatrix<f64>,
    F0: DVector<f64>,
}

fn instant(qd: [f64; 3], thd: [f64; 4], k: f64, opts: &ForwardOptions) -> Instant {
    let (sc, state, tau) = perturbed(qd, thd, k);
    let model = Model::new(&sc);
    let (M, F0) = model.equations_of_motion(&state.joint_angles_rad, &state.joint_velocities_rad_s, &tau);
    let mut fw = Forward::new(model);
    let r = fw.instant(StateRef::of(&state), &tau, opts, &[], None);
    Instant { sc, fw, r, M, F0 }
}

fn options(stabilised: bool) -> ForwardOptions {
    if stabilised {
        ForwardOptions {
            gap_omega_rad_s: 50.0,
            slip_gain_per_s: 500.0,
            ..ForwardOptions::default()
        }
    } else {
        ForwardOptions::default()
    }
}

fn mode_of(i: u8) -> ContactMode {
    [
        ContactMode::Rolling,
        ContactMode::SlidingPositive,
        ContactMode::SlidingNegative,
        ContactMode::Separated,
    ][i as usize % 4]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn free_acceleration_matches_equations_of_motion(
        qd in prop::array::uniform3(-0.3f64..0.3),
        thd in prop::array::uniform4(-2.0f64..2.0),
        k in 0.0f64..2.0,
    ) {
        let Instant { fw, M, F0, .. } = instant(qd, thd, k, &ForwardOptions::default());
        prop_assert_eq!(fw.mass_matrix(), &M);
        let x0 = M.clone().cholesky().unwrap().solve(&F0);
        let fast = DMatrix::from_column_slice(x0.len(), 1, fw.free_acceleration());
        assert_close(&fast, &DMatrix::from_column_slice(x0.len(), 1, x0.as_slice()), "ẍ₀");
    }

    #[test]
    fn contact_lcp_matches_the_step(
        qd in prop::array::uniform3(-0.3f64..0.3),
        thd in prop::array::uniform4(-2.0f64..2.0),
        k in 0.0f64..2.0,
        stabilised in any::<bool>(),
    ) {
        let opts = options(stabilised);
        let Instant { sc, fw, r, .. } = instant(qd, thd, k, &opts);
        prop_assert_eq!(r.contacts.len(), 2);
        // a₀ = Wᵀ ẍ₀ + b + s per contact, from the frames.
        let x0 = fw.free_acceleration().to_vec();
        let mut a0 = Vec::new();
        let mut kinds: Vec<LcpKind> = Vec::new();
        for (fr, kind) in fw.contacts() {
            let w = |G: &[f64; 3], J: &[f64]| {
                G.iter().zip(&x0[..3]).map(|(g, x)| g * x).sum::<f64>()
                    - J.iter().zip(&x0[3..]).map(|(j, x)| j * x).sum::<f64>()
            };
            let sN = opts.gap_omega_rad_s * (2.0 * fr.v_N + opts.gap_omega_rad_s * fr.gap);
            let sT = opts.slip_gain_per_s * fr.v_T;
            a0.push(w(&fr.G_N, &fr.J_N) + fr.b_N + sN);
            a0.push(w(&fr.G_T, &fr.J_T) + fr.b_T + sT);
            kinds.push(kind);
        }
        let (M, q) = contact_lcp(&r.delassus, &a0, &kinds, sc.friction);
        let (fast_M, fast_q) = fw.lcp();
        assert_close(fast_M, &M, "𝕄");
        assert_close(
            &DMatrix::from_column_slice(q.len(), 1, fast_q.as_slice()),
            &DMatrix::from_column_slice(q.len(), 1, q.as_slice()),
            "𝕢",
        );
    }

    #[test]
    fn a_matrix_from_delassus_matches_equation_21(
        qd in prop::array::uniform3(-0.3f64..0.3),
        thd in prop::array::uniform4(-2.0f64..2.0),
        k in 0.0f64..2.0,
        modes in prop::array::uniform2(0u8..4),
    ) {
        let Instant { sc, fw, r, M, .. } = instant(qd, thd, k, &ForwardOptions::default());
        let mut contacts = r.contacts.clone();
        for (c, m) in contacts.iter_mut().zip(modes) {
            c.mode = mode_of(m);
        }
        let modes: Vec<ContactMode> = contacts.iter().map(|c| c.mode).collect();
        let fast = a_matrix_from_delassus(&contacts, &r.delassus, sc.friction);
        let mm = mode_matrices(fw.contacts().map(|(fr, _)| fr), &modes, sc.friction);
        prop_assert_eq!(fast.is_some(), mm.is_some());
        if let (Some(fast), Some(mm)) = (fast, mm) {
            let A = a_matrix(&M, &mm).unwrap();
            assert_close(&fast, &A, "A (21)");
        }
    }

    #[test]
    fn small_pmatrix_path_matches_certified(
        qd in prop::array::uniform3(-0.3f64..0.3),
        thd in prop::array::uniform4(-2.0f64..2.0),
        k in 0.0f64..2.0,
    ) {
        // Stage 7 tests A of the realised mode on stack storage; the same
        // report as the DMatrix path on the same entries.
        let Instant { sc, r, .. } = instant(qd, thd, k, &ForwardOptions::default());
        let expect = a_matrix_from_delassus(&r.contacts, &r.delassus, sc.friction).map(|A| pmatrix_certified(&A));
        prop_assert_eq!(r.pmatrix, expect);
    }

    #[test]
    fn accelerations_satisfy_equations_of_motion_and_20(
        qd in prop::array::uniform3(-0.3f64..0.3),
        thd in prop::array::uniform4(-2.0f64..2.0),
        k in 0.0f64..2.0,
    ) {
        // M ẍ = F₀ + Σ_c (W_N f_N + W_T f_T) (12), (13), W = [G; −Jᵀ], and
        // each contact's reported a_N, a_T is (20)'s Gᵀq̈ − Jθ̈ + b.
        let Instant { fw, r, M, F0, .. } = instant(qd, thd, k, &ForwardOptions::default());
        let xdd: Vec<f64> = r.object_acceleration.iter().chain(&r.joint_accelerations).copied().collect();
        let mut residual = &M * DVector::from_column_slice(&xdd) - &F0;
        let mut scale = F0.amax();
        for ((fr, _), c) in fw.contacts().zip(&r.contacts) {
            for (G, J, f) in [(&fr.G_N, &fr.J_N, c.f_n), (&fr.G_T, &fr.J_T, c.f_t)] {
                for i in 0..3 {
                    residual[i] -= G[i] * f;
                }
                for (j, Jj) in J.iter().enumerate() {
                    residual[3 + j] += Jj * f;
                }
                scale = scale.max(f.abs());
            }
            let qdd = &r.object_acceleration;
            let a_n = relative_acceleration(&fr.G_N, &fr.J_N, qdd, &r.joint_accelerations, fr.b_N);
            let a_t = relative_acceleration(&fr.G_T, &fr.J_T, qdd, &r.joint_accelerations, fr.b_T);
            let a_scale = 1.0 + a_n.abs().max(a_t.abs());
            prop_assert!((a_n - c.a_n).abs() <= 1e-11 * a_scale, "a_N {} vs {}", a_n, c.a_n);
            prop_assert!((a_t - c.a_t).abs() <= 1e-11 * a_scale, "a_T {} vs {}", a_t, c.a_t);
        }
        prop_assert!(residual.amax() <= 1e-11 * (1.0 + scale), "residual {:e}", residual.amax());
    }
}
