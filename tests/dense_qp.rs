//! The small dense QP solver of the hot loop agrees with clarabel, the solver
//! of record of (32), on thousands of random contact-force problems,
//! feasible and infeasible ones.

use nalgebra::{DMatrix, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wholearm_formats::scenario::LinkRef;
use wholearm_planner::contact_mode::{ContactKind, Mode, ModeContact};
use wholearm_planner::dense_qp::QpOutcome;
use wholearm_planner::force_qp::{contact_forces, contact_forces_fast, force_qp};
use wholearm_planner::inverse::Failure;

/// A random mode of 2–4 contacts on an ellipse-like object, its `G_Aμ`, a
/// random wrench and `μ_r`.
fn instance(rng: &mut ChaCha8Rng) -> (Mode, DMatrix<f64>, Vector3<f64>, f64) {
    let nc = rng.random_range(2..=4usize);
    let mu = rng.random_range(0.1..0.6);
    let mut contacts = Vec::new();
    let mut cols: Vec<[f64; 3]> = Vec::new();
    for i in 0..nc {
        let kind = if rng.random_bool(0.6) {
            ContactKind::Rolling
        } else {
            ContactKind::Sliding
        };
        contacts.push(ModeContact {
            link: LinkRef { finger: i, link: 1 },
            kind,
        });
        let psi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let p = [0.185 * psi.cos(), 0.15 * psi.sin()];
        // Inward normal, roughly toward the centre.
        let tilt: f64 = rng.random_range(-0.3..0.3);
        let n = [-(psi + tilt).cos(), -(psi + tilt).sin()];
        let t = [-n[1], n[0]];
        let cross = |d: [f64; 2]| p[0] * d[1] - p[1] * d[0];
        let g_n = [n[0], n[1], cross(n)];
        let g_t = [t[0], t[1], cross(t)];
        match kind {
            ContactKind::Rolling => {
                cols.push(g_n);
                cols.push(g_t);
            }
            ContactKind::Sliding => {
                let u = if rng.random_bool(0.5) { -mu } else { mu };
                cols.push(std::array::from_fn(|r| g_n[r] + u * g_t[r]));
            }
        }
    }
    let k = cols.len();
    let g = DMatrix::from_fn(3, k, |r, c| cols[c][r]);
    let scale = rng.random_range(1.0..60.0);
    let wrench = Vector3::new(
        rng.random_range(-1.0..1.0) * scale,
        rng.random_range(-1.0..1.0) * scale,
        rng.random_range(-1.0..1.0) * scale * 0.1,
    );
    (Mode { contacts }, g, wrench, 0.9 * mu)
}

#[test]
fn dense_qp_agrees_with_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    let (mut feasible, mut infeasible, mut undecided, mut active) = (0, 0, 0, 0);
    for case in 0..5000 {
        let (mode, g, w, mu_r) = instance(&mut rng);
        // The planner's domain: k ≥ 3 (23) and rank G_Aμ = 3 (27).
        if mode.k() < 3 || g.clone().svd(false, false).singular_values.min() < 1e-6 {
            continue;
        }
        let reference = contact_forces(&mode, &g, &w, mu_r);
        let qp = force_qp(&mode, &g, &w, mu_r).expect("fits");
        match (qp.solve(), &reference) {
            (QpOutcome::Solved(f), Ok(r)) => {
                feasible += 1;
                let scale = 1.0 + r.amax();
                let diff = (0..mode.k()).map(|i| (f[i] - r[i]).abs()).fold(0.0, f64::max);
                assert!(
                    diff <= 1e-8 * scale,
                    "case {case}: dense QP {:?} vs clarabel {r:?}: |diff| {diff:.3e}",
                    &f[..mode.k()]
                );
                let f0 = g.clone().pseudo_inverse(1e-12).unwrap() * w;
                if (0..mode.k()).any(|i| (f0[i] - r[i]).abs() > 1e-6 * scale) {
                    active += 1;
                }
            }
            (QpOutcome::Infeasible, Err(Failure::FrictionCone { .. })) => infeasible += 1,
            (QpOutcome::Undecided, _) => undecided += 1,
            (mine, theirs) => panic!("case {case}: dense QP {mine:?}, clarabel {theirs:?}"),
        }
        // The fast path (dense solver with clarabel fallback) agrees too.
        match (contact_forces_fast(&mode, &g, &w, mu_r), reference) {
            (Ok(a), Ok(b)) => assert!((a - &b).amax() <= 1e-8 * (1.0 + b.amax()), "case {case}"),
            (Err(a), Err(b)) => assert_eq!(a, b, "case {case}"),
            (a, b) => panic!("case {case}: contact_forces_fast {a:?}, clarabel {b:?}"),
        }
    }
    assert!(
        feasible > 1000 && infeasible > 500,
        "{feasible} feasible, {infeasible} infeasible"
    );
    assert!(active > 300, "only {active} instances with active friction constraints");
    assert!(undecided * 100 <= feasible + infeasible, "{undecided} undecided");
}
