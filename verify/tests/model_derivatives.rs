//! Every Jacobian and derivative of the verifier's own model against central
//! finite differences.

mod common;

use nalgebra::{DMatrix, DVector};
use wholearm_formats::scenario::{Scenario, Shape};
use wholearm_verify::contact::{ContactBody, ContactFrame, ContactScratch, Feature, contact_frame, gap};
use wholearm_verify::world::{ChainPose, Model};

fn paper_like(radius: f64) -> Scenario {
    let mut sc = common::scenario(
        Shape::Ellipse {
            semi_axes_m: [0.185, 0.15],
        },
        3.0,
        4.25e-2,
        [0.0, 9.81],
        0.2,
    );
    for f in &mut sc.fingers {
        for l in &mut f.links {
            l.radius_m = radius;
        }
    }
    sc
}

struct Case {
    q: [f64; 3],
    qd: [f64; 3],
    th: Vec<f64>,
    thd: Vec<f64>,
}

/// States near contact: link 1 of finger 0 beside the ellipse (face), and
/// one where the tip of link 1 of finger 1 is nearest (end).
fn cases() -> Vec<(Case, ContactBody, Feature)> {
    vec![
        (
            Case {
                q: [0.075, 0.31, 0.3],
                qd: [0.2, -0.1, 0.7],
                th: vec![1.75, -0.9, 1.3, 0.8],
                thd: vec![0.5, -1.2, 0.3, 0.9],
            },
            ContactBody::Link { finger: 0, link: 1 },
            Feature::Face,
        ),
        (
            Case {
                q: [-0.40, 0.32, 0.3],
                qd: [-0.1, 0.3, -0.4],
                th: vec![1.75, -0.9, 1.55, 1.6],
                thd: vec![0.2, 0.4, -0.7, 1.1],
            },
            ContactBody::Link { finger: 1, link: 1 },
            Feature::End,
        ),
        (
            Case {
                q: [0.02, 0.16, 0.1],
                qd: [0.3, -0.2, 0.5],
                th: vec![1.75, -0.9, 1.3, 0.8],
                thd: vec![0.0; 4],
            },
            ContactBody::Palm,
            Feature::Face,
        ),
    ]
}

fn frame(model: &Model, body: ContactBody, c: &Case) -> ContactFrame {
    let poses: Vec<ChainPose> = (0..model.fingers.len())
        .map(|f| model.chain_pose(f, &c.th, &c.thd))
        .collect();
    let mut out = ContactFrame::empty(model.n_joints);
    contact_frame(
        model,
        body,
        &c.q,
        &c.qd,
        &c.th,
        &c.thd,
        &poses,
        &mut ContactScratch::default(),
        &mut out,
    );
    out
}

#[test]
fn gap_gradient_is_wrench_and_minus_hand_jacobian() {
    for radius in [0.0, 0.01] {
        let model = Model::new(&paper_like(radius));
        for (c, body, feature) in cases() {
            let fr = frame(&model, body, &c);
            assert_eq!(fr.feature, feature, "{body:?}: feature");
            assert!(fr.gap.abs() < 0.05, "{body:?}: case near contact: gap {}", fr.gap);
            let h = 1e-6;
            for i in 0..3 {
                let (mut qp, mut qm) = (c.q, c.q);
                qp[i] += h;
                qm[i] -= h;
                let fd = (gap(&model, body, &qp, &c.th) - gap(&model, body, &qm, &c.th)) / (2.0 * h);
                assert!(
                    (fd - fr.G_N[i]).abs() < 1e-8,
                    "{body:?} ∂d/∂q{i}: fd {fd} vs G_N {}",
                    fr.G_N[i]
                );
            }
            for j in 0..model.n_joints {
                let (mut tp, mut tm) = (c.th.clone(), c.th.clone());
                tp[j] += h;
                tm[j] -= h;
                let fd = (gap(&model, body, &c.q, &tp) - gap(&model, body, &c.q, &tm)) / (2.0 * h);
                assert!(
                    (fd + fr.J_N[j]).abs() < 1e-8,
                    "{body:?} ∂d/∂θ{j}: fd {fd} vs −J_N {}",
                    -fr.J_N[j]
                );
            }
        }
    }
}

#[test]
fn gap_rate_and_curvature_term_match_finite_differences() {
    let model = Model::new(&paper_like(0.01));
    for (c, body, _) in cases() {
        let fr = frame(&model, body, &c);
        let at = |t: f64| {
            let q = [c.q[0] + t * c.qd[0], c.q[1] + t * c.qd[1], c.q[2] + t * c.qd[2]];
            let th: Vec<f64> = c.th.iter().zip(&c.thd).map(|(a, b)| a + t * b).collect();
            gap(&model, body, &q, &th)
        };
        let h = 1e-4;
        let d1 = (at(h) - at(-h)) / (2.0 * h);
        let d2 = (at(h) - 2.0 * at(0.0) + at(-h)) / (h * h);
        assert!((d1 - fr.v_N).abs() < 1e-8, "{body:?}: ḋ fd {d1} vs v_N {}", fr.v_N);
        assert!(
            (d2 - fr.b_N).abs() < 1e-5 * (1.0 + d2.abs()),
            "{body:?}: d̈ fd {d2} vs b_N {}",
            fr.b_N
        );
    }
}

/// World position of the material point that is at `p` at the reference
/// configuration, carried to another configuration.
fn carry_object(q0: &[f64; 3], q: &[f64; 3], p: [f64; 2]) -> [f64; 2] {
    let r = [p[0] - q0[0], p[1] - q0[1]];
    let (s, c) = (q[2] - q0[2]).sin_cos();
    [q[0] + c * r[0] - s * r[1], q[1] + s * r[0] + c * r[1]]
}

fn carry_link(model: &Model, f: usize, k: usize, th0: &[f64], th: &[f64], p: [f64; 2]) -> [f64; 2] {
    let (p0, u0) = model.link_frame::<f64>(f, k, th0);
    let r = [p[0] - p0[0], p[1] - p0[1]];
    let (s_, w_) = (r[0] * u0[0] + r[1] * u0[1], -r[0] * u0[1] + r[1] * u0[0]);
    let (p1, u1) = model.link_frame::<f64>(f, k, th);
    [p1[0] + s_ * u1[0] - w_ * u1[1], p1[1] + s_ * u1[1] + w_ * u1[0]]
}

#[test]
fn material_point_velocities_and_tangential_acceleration_match_finite_differences() {
    let model = Model::new(&paper_like(0.01));
    let qdd = [0.3, -0.7, 1.1];
    let thdd = [0.4, -0.2, 0.9, -1.3];
    for (c, body, _) in cases() {
        let ContactBody::Link { finger, link } = body else {
            continue;
        };
        let fr = frame(&model, body, &c);
        let cfg = |t: f64| {
            let q = [0, 1, 2].map(|i| c.q[i] + t * c.qd[i] + 0.5 * t * t * qdd[i]);
            let th: Vec<f64> = (0..4).map(|j| c.th[j] + t * c.thd[j] + 0.5 * t * t * thdd[j]).collect();
            (q, th)
        };
        let rel = |t: f64| {
            let (q, th) = cfg(t);
            let po = carry_object(&c.q, &q, fr.point_object);
            let pl = carry_link(&model, finger, link, &c.th, &th, fr.point_link);
            [po, pl]
        };
        let h = 1e-4;
        let (p, z, m) = (rel(h), rel(0.0), rel(-h));
        let vel = |i: usize| [(p[i][0] - m[i][0]) / (2.0 * h), (p[i][1] - m[i][1]) / (2.0 * h)];
        let acc = |i: usize| {
            [
                (p[i][0] - 2.0 * z[i][0] + m[i][0]) / (h * h),
                (p[i][1] - 2.0 * z[i][1] + m[i][1]) / (h * h),
            ]
        };
        let dot = |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1];
        let dv = [vel(0)[0] - vel(1)[0], vel(0)[1] - vel(1)[1]];
        let da = [acc(0)[0] - acc(1)[0], acc(0)[1] - acc(1)[1]];
        assert!((dot(fr.normal, dv) - fr.v_N).abs() < 1e-7, "{body:?} v_N");
        assert!((dot(fr.tangent, dv) - fr.v_T).abs() < 1e-7, "{body:?} v_T");
        let a_t = fr.G_T.iter().zip(&qdd).map(|(a, b)| a * b).sum::<f64>()
            - fr.J_T.iter().zip(&thdd).map(|(a, b)| a * b).sum::<f64>()
            + fr.b_T;
        assert!(
            (dot(fr.tangent, da) - a_t).abs() < 1e-5,
            "{body:?}: T·Δa fd {} vs {a_t}",
            dot(fr.tangent, da)
        );
    }
}

fn mass_and_bias(model: &Model, th: &[f64], thd: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
    let n = model.n_joints;
    let (mut m, mut g) = (DMatrix::zeros(n, n), DVector::zeros(n));
    model.hand_dynamics(th, thd, &mut m, &mut g, 0);
    (m, g)
}

#[test]
fn hand_mass_matrix_is_spd_and_gives_kinetic_energy() {
    let model = Model::new(&paper_like(0.0));
    for th in [[1.75, -0.9, 1.3, 0.8], [0.0, 0.0, 0.0, 0.0], [3.0, 2.5, -1.0, -2.9]] {
        let thd = [0.7, -1.1, 0.4, 2.0];
        let (m, _) = mass_and_bias(&model, &th, &thd);
        assert!((&m - m.transpose()).amax() < 1e-15);
        let eig = m.clone().symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "Ma not positive definite: {eig}");
        let v = DVector::from_row_slice(&thd);
        let ke = 0.5 * (v.transpose() * &m * &v)[0];
        let e = model.hand_energy(&th, &thd) - model.hand_energy(&th, &[0.0; 4]);
        assert!((ke - e).abs() < 1e-13, "½θ̇ᵀMaθ̇ = {ke}, energy difference {e}");
    }
}

#[test]
fn coriolis_and_gravity_terms_match_the_lagrangian() {
    // ga = Ṁa θ̇ − ½ ∂(θ̇ᵀ Ma θ̇)/∂θ + ∂V/∂θ, by finite differences of Ma and V.
    let model = Model::new(&paper_like(0.0));
    let th = [1.75, -0.9, 1.3, 0.8];
    let thd = [0.7, -1.1, 0.4, 2.0];
    let (_, ga) = mass_and_bias(&model, &th, &thd);
    let v = DVector::from_row_slice(&thd);
    let h = 1e-6;
    let mut expect = DVector::zeros(4);
    for k in 0..4 {
        let (mut tp, mut tm) = (th, th);
        tp[k] += h;
        tm[k] -= h;
        let dm = (mass_and_bias(&model, &tp, &thd).0 - mass_and_bias(&model, &tm, &thd).0) / (2.0 * h);
        expect += &dm * &v * thd[k];
        expect[k] -= 0.5 * (v.transpose() * &dm * &v)[0];
        expect[k] += (model.hand_energy(&tp, &[0.0; 4]) - model.hand_energy(&tm, &[0.0; 4])) / (2.0 * h);
    }
    assert!((&ga - &expect).amax() < 1e-7, "ga {ga} vs Lagrangian {expect}");
}
