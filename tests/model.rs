//! Physics invariants of the planner's model: every Jacobian and derivative
//! against central finite differences, `Ma` SPD, `Ṁa − 2C` skew-symmetric,
//! energy conserved by the free hand, gaps against brute-force sampling.

use nalgebra::DVector;
use proptest::prelude::*;
use wholearm_formats::scenario::{LinkRef, Scenario};
use wholearm_planner::dual::V2;
use wholearm_planner::geometry::{contact_kinematics, contact_side, edge_contact, point_ellipse_signed_distance};
use wholearm_planner::model::Model;

fn paper() -> (Scenario, Model) {
    let s = Scenario::paper();
    let m = Model::new(&s);
    (s, m)
}

/// Relative error with an absolute floor for values near zero.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + a.abs().max(b.abs()))
}

const H: f64 = 1e-6;

fn arb_theta() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-3.0f64..3.0, 4)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn point_jacobian_matches_finite_differences(theta in arb_theta(), s in 0.0f64..0.3, w in -0.05f64..0.05, fi in 0usize..2, li in 0usize..2) {
        let (_, m) = paper();
        let l = LinkRef { finger: fi, link: li };
        // A material point fixed in link l's frame.
        let point = |th: &[f64]| {
            let (p, e) = m.link_frame(l, th);
            p + e.scale(s) + e.perp().scale(w)
        };
        let cols = m.point_jacobian(l, point(&theta), &theta);
        for j in 0..4 {
            let mut tp = theta.clone();
            let mut tm = theta.clone();
            tp[j] += H;
            tm[j] -= H;
            let fd = (point(&tp) - point(&tm)).scale(0.5 / H);
            prop_assert!(rel(cols[j].x, fd.x) < 1e-6 && rel(cols[j].z, fd.z) < 1e-6, "joint {j}: {:?} vs {:?}", cols[j], fd);
        }
    }

    #[test]
    fn contact_rows_are_the_gap_gradient(theta in arb_theta(), qd in prop::array::uniform3(-1.0f64..1.0), td in prop::collection::vec(-2.0f64..2.0, 4), fi in 0usize..2, li in 0usize..2) {
        let (s, m) = paper();
        let q = s.task.start.to_q();
        let l = LinkRef { finger: fi, link: li };
        let side = contact_side(&m, l, q, &theta);
        let k = contact_kinematics(&m, l, side, q, qd, &theta, &td);
        let gap = |q: [f64; 3], th: &[f64]| edge_contact(&m, l, side, q, th).0;
        // ∂d/∂q = g_n, ∂d/∂θ = −j_n.
        for i in 0..3 {
            let (mut qp, mut qm) = (q, q);
            qp[i] += H;
            qm[i] -= H;
            let fd = (gap(qp, &theta) - gap(qm, &theta)) / (2.0 * H);
            prop_assert!(rel(k.g_n[i], fd) < 1e-6, "q[{i}]: {} vs {}", k.g_n[i], fd);
        }
        for j in 0..4 {
            let (mut tp, mut tm) = (theta.clone(), theta.clone());
            tp[j] += H;
            tm[j] -= H;
            let fd = (gap(q, &tp) - gap(q, &tm)) / (2.0 * H);
            prop_assert!(rel(-k.j_n[j], fd) < 1e-6, "theta[{j}]: {} vs {}", -k.j_n[j], fd);
        }
        // v_N = ḋ along the motion.
        let along = |h: f64| -> ([f64; 3], Vec<f64>) {
            (std::array::from_fn(|i| q[i] + h * qd[i]), theta.iter().zip(&td).map(|(t, v)| t + h * v).collect())
        };
        let (qp, tp) = along(H);
        let (qm, tm) = along(-H);
        let fd = (gap(qp, &tp) - gap(qm, &tm)) / (2.0 * H);
        prop_assert!(rel(k.v_n, fd) < 1e-6, "v_n {} vs {}", k.v_n, fd);
        // Velocity-product term of (20) along N: d/dt of v_N at fixed velocities.
        let kp = contact_kinematics(&m, l, side, qp, qd, &tp, &td);
        let km = contact_kinematics(&m, l, side, qm, qd, &tm, &td);
        let fd_n = (kp.v_n - km.v_n) / (2.0 * H);
        prop_assert!(rel(k.bias_n, fd_n) < 1e-6, "bias_n {} vs {}", k.bias_n, fd_n);
        // Along T: the tangential relative acceleration of the material points
        // at fixed velocities — the object point fixed in the object frame, the
        // link point x_l = x_o − d N fixed in the link frame — dotted with T.
        let (x_o, nn) = (V2::cst(k.point), V2::cst(k.n));
        let x_l = x_o - nn.scale(k.gap);
        let c = V2::new(q[0], q[1]);
        let (p_k, e_k) = m.link_frame(l, &theta);
        let (la, lb) = (e_k.dot(x_l - p_k), e_k.perp().dot(x_l - p_k));
        let (oa, ob) = (V2::unit(q[2]).dot(x_o - c), V2::unit(q[2]).perp().dot(x_o - c));
        let rel_vel = |q: [f64; 3], th: &[f64]| {
            let (u, cc) = (V2::unit(q[2]), V2::new(q[0], q[1]));
            let xo = cc + u.scale(oa) + u.perp().scale(ob);
            let v_o = V2::new(qd[0], qd[1]) + (xo - cc).perp().scale(qd[2]);
            let (p, e) = m.link_frame(l, th);
            let xl = p + e.scale(la) + e.perp().scale(lb);
            v_o - m.point_velocity(l, xl, th, &td)
        };
        let fd_t = V2::cst(k.t).dot((rel_vel(qp, &tp) - rel_vel(qm, &tm)).scale(0.5 / H));
        prop_assert!(rel(k.bias_t, fd_t) < 1e-6, "bias_t {} vs {}", k.bias_t, fd_t);
        // The tangential row: v_T = g_tᵀq̇ − j_tᵀθ̇.
        let vt = k.g_t.dot(&nalgebra::Vector3::from(qd)) - k.j_t.dot(&DVector::from_column_slice(&td));
        prop_assert!(rel(k.v_t, vt) < 1e-12);
    }

    #[test]
    fn mass_matrix_is_spd_and_mdot_minus_2c_is_skew(theta in arb_theta(), td in prop::collection::vec(-2.0f64..2.0, 4)) {
        let (_, m) = paper();
        let ma = m.mass_matrix(&theta);
        prop_assert!((&ma - ma.transpose()).amax() < 1e-14);
        prop_assert!(ma.clone().cholesky().is_some(), "Ma not positive definite");
        let tp: Vec<f64> = theta.iter().zip(&td).map(|(t, v)| t + H * v).collect();
        let tm: Vec<f64> = theta.iter().zip(&td).map(|(t, v)| t - H * v).collect();
        let mdot = (m.mass_matrix(&tp) - m.mass_matrix(&tm)) / (2.0 * H);
        let c = m.coriolis_matrix(&theta, &td);
        let n = &mdot - &c * 2.0;
        prop_assert!((&n + n.transpose()).amax() < 1e-6 * (1.0 + mdot.amax()), "Ṁ − 2C not skew: {n}");
    }

    #[test]
    fn edge_gap_matches_boundary_sampling(theta in arb_theta(), fi in 0usize..2, li in 0usize..2) {
        let (s, m) = paper();
        let q = s.task.start.to_q();
        let l = LinkRef { finger: fi, link: li };
        let side = contact_side(&m, l, q, &theta);
        let (gap, n, x_o, _) = edge_contact(&m, l, side, q, &theta);
        let (p, _) = m.link_frame(l, &theta);
        let (a, b) = (m.object.a, m.object.b);
        let u = V2::unit(q[2]);
        let v = u.perp();
        let c = V2::new(q[0], q[1]);
        let mut best = f64::INFINITY;
        let samples = 200_000;
        for i in 0..samples {
            let psi = 2.0 * std::f64::consts::PI * i as f64 / samples as f64;
            let x = c + u.scale(a * psi.cos()) + v.scale(b * psi.sin());
            best = best.min(n.dot(x - p));
        }
        prop_assert!((gap - best).abs() < 1e-9, "gap {gap} vs sampled {best}");
        // The support point is on the boundary.
        let d = x_o - c;
        let (du, dv) = (d.dot(u), d.dot(v));
        prop_assert!(((du / a).powi(2) + (dv / b).powi(2) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn point_ellipse_distance_matches_boundary_sampling(x in -0.5f64..0.5, z in -0.5f64..0.5, a in 0.05f64..0.3, b in 0.05f64..0.3) {
        let d = point_ellipse_signed_distance(a, b, x, z);
        let samples = 100_000;
        let mut best = f64::INFINITY;
        for i in 0..samples {
            let psi = 2.0 * std::f64::consts::PI * i as f64 / samples as f64;
            best = best.min(((a * psi.cos() - x).powi(2) + (b * psi.sin() - z).powi(2)).sqrt());
        }
        let inside = (x / a).powi(2) + (z / b).powi(2) < 1.0;
        let expect = if inside { -best } else { best };
        prop_assert!((d - expect).abs() < 1e-6, "{d} vs {expect}");
    }
}

/// The free hand (no contacts, no torques) under gravity conserves
/// `T + V` when integrated with a small RK4 step: this checks `ga` (Coriolis
/// and gravity) against `Ma` — a wrong velocity-product term breaks it.
#[test]
fn energy_conserved_without_contact() {
    let (_, m) = paper();
    let accel = |th: &[f64], td: &[f64]| -> Vec<f64> {
        let ma = m.mass_matrix(th);
        let ga = m.bias_torques(th, td);
        ma.lu().solve(&(-ga)).expect("Ma invertible").iter().copied().collect()
    };
    let mut th = vec![0.3, 1.1, 2.5, -0.8];
    let mut td = vec![1.0, -2.0, 0.5, 3.0];
    let energy = |th: &[f64], td: &[f64]| m.kinetic_energy(th, td) + m.potential_energy(th);
    let e0 = energy(&th, &td);
    let dt = 1e-4;
    let add = |a: &[f64], b: &[f64], h: f64| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x + h * y).collect() };
    for _ in 0..10_000 {
        let k1v = accel(&th, &td);
        let k1x = td.clone();
        let k2x = add(&td, &k1v, dt / 2.0);
        let k2v = accel(&add(&th, &k1x, dt / 2.0), &k2x);
        let k3x = add(&td, &k2v, dt / 2.0);
        let k3v = accel(&add(&th, &k2x, dt / 2.0), &k3x);
        let k4x = add(&td, &k3v, dt);
        let k4v = accel(&add(&th, &k3x, dt), &k4x);
        for i in 0..4 {
            th[i] += dt / 6.0 * (k1x[i] + 2.0 * k2x[i] + 2.0 * k3x[i] + k4x[i]);
            td[i] += dt / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
        }
    }
    let drift = (energy(&th, &td) - e0).abs() / e0.abs().max(1.0);
    eprintln!("free-hand energy drift over 1 s (RK4, dt = 1e-4): {drift:.3e} relative");
    assert!(drift < 1e-8, "energy drift {drift:e}");
}
