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
    let counts = agreement(32, |_, _| 0.0);
    counts.assert_both_kinds();
    assert!(
        counts.active > 300,
        "only {} instances with active friction constraints",
        counts.active
    );
}

/// With a floor `f_N ≥ f_min` (`planner.min_normal_force_n`) up to the
/// wrench's size over the contacts: the same agreement, every normal force
/// at least the floor, and floors that bind.
#[test]
fn dense_qp_agrees_with_clarabel_with_a_normal_force_floor() {
    let counts = agreement(33, |rng, w| rng.random_range(0.0..1.0) * w.norm() / 3.0);
    counts.assert_both_kinds();
    assert!(
        counts.floor_active > 300,
        "only {} instances with a binding floor",
        counts.floor_active
    );
}

#[derive(Default)]
struct Counts {
    feasible: usize,
    infeasible: usize,
    undecided: usize,
    /// Feasible instances whose optimum differs from the least-norm force.
    active: usize,
    /// Feasible instances with a normal force at the floor.
    floor_active: usize,
}

impl Counts {
    /// Many feasible and infeasible instances, and few undecided ones.
    fn assert_both_kinds(&self) {
        assert!(
            self.feasible > 1000 && self.infeasible > 500,
            "{} feasible, {} infeasible",
            self.feasible,
            self.infeasible
        );
        assert!(
            self.undecided * 100 <= self.feasible + self.infeasible,
            "{} undecided",
            self.undecided
        );
    }
}

/// 5000 random instances (seed `seed`) with the floor `floor(rng, wrench)`:
/// the dense QP and the fast path agree with clarabel to 1e-8, infeasible
/// ones included, and every solution meets the floor.
fn agreement(seed: u64, floor: impl Fn(&mut ChaCha8Rng, &Vector3<f64>) -> f64) -> Counts {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut counts = Counts::default();
    for case in 0..5000 {
        let (mode, g, w, mu_r) = instance(&mut rng);
        let f_min = floor(&mut rng, &w);
        // The planner's domain: k ≥ 3 (23) and rank G_Aμ = 3 (27).
        if mode.k() < 3 || g.clone().svd(false, false).singular_values.min() < 1e-6 {
            continue;
        }
        let reference = contact_forces(&mode, &g, &w, mu_r, f_min);
        let qp = force_qp(&mode, &g, &w, mu_r, f_min).expect("fits");
        match (qp.solve(), &reference) {
            (QpOutcome::Solved(f), Ok(r)) => {
                counts.feasible += 1;
                let scale = 1.0 + r.amax();
                let diff = (0..mode.k()).map(|i| (f[i] - r[i]).abs()).fold(0.0, f64::max);
                assert!(
                    diff <= 1e-8 * scale,
                    "case {case}: dense QP {:?} vs clarabel {r:?}: |diff| {diff:.3e}",
                    &f[..mode.k()]
                );
                let f0 = g.clone().pseudo_inverse(1e-12).unwrap() * w;
                if (0..mode.k()).any(|i| (f0[i] - r[i]).abs() > 1e-6 * scale) {
                    counts.active += 1;
                }
                let normals = normal_rows(&mode);
                for &i in &normals {
                    assert!(
                        f[i] >= f_min - 1e-10 * scale,
                        "case {case}: f_N {} below the floor {f_min}",
                        f[i]
                    );
                }
                if f_min > 0.0 && normals.iter().any(|&i| (f[i] - f_min).abs() <= 1e-9 * scale) {
                    counts.floor_active += 1;
                }
            }
            (QpOutcome::Infeasible, Err(Failure::FrictionCone { .. })) => counts.infeasible += 1,
            (QpOutcome::Undecided, _) => counts.undecided += 1,
            (mine, theirs) => panic!("case {case}: dense QP {mine:?}, clarabel {theirs:?}"),
        }
        // The fast path (dense solver with clarabel fallback) agrees too.
        match (contact_forces_fast(&mode, &g, &w, mu_r, f_min), reference) {
            (Ok(a), Ok(b)) => assert!((a - &b).amax() <= 1e-8 * (1.0 + b.amax()), "case {case}"),
            (Err(a), Err(b)) => assert_eq!(a, b, "case {case}"),
            (a, b) => panic!("case {case}: contact_forces_fast {a:?}, clarabel {b:?}"),
        }
    }
    counts
}

/// The row of each contact's normal force in `f_A`.
fn normal_rows(mode: &Mode) -> Vec<usize> {
    let mut rows = Vec::new();
    let mut at = 0;
    for c in &mode.contacts {
        rows.push(at);
        at += if c.kind == ContactKind::Rolling { 2 } else { 1 };
    }
    rows
}
