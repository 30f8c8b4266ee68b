//! Exact small cases of the grasp and the force QP (32): a disk held from
//! below by two symmetric fingers, and a grasp outside the friction cone.
//! Also the mode enumeration of (22), (23) for the paper's hand.

use nalgebra::Vector3;
use wholearm_formats::scenario::{LinkRef, Scenario};
use wholearm_planner::contact_mode::{Mode, allowed_modes};
use wholearm_planner::force_qp::contact_forces_fast;
use wholearm_planner::geometry::{contact_kinematics, contact_side};
use wholearm_planner::grasp::grasp_matrices;
use wholearm_planner::inverse::Failure;
use wholearm_planner::model::Model;

const R: f64 = 0.1;
const M: f64 = 2.0;
const G: f64 = 9.81;
const MU: f64 = 0.2;

/// A disk of radius R at (0, 0.3) and two 2-link fingers whose second links
/// touch it at `c + R(∓sin β, cos β)` (the side away from the palm, where
/// gravity pulls), tangent there, the contact 0.15 m along the link.
fn disk_grasp(beta: f64) -> (Scenario, Model, Vec<f64>) {
    let c = [0.0, 0.3];
    let mut theta = Vec::new();
    let mut fingers = Vec::new();
    for s in [-1.0f64, 1.0] {
        let p = [c[0] + R * s * beta.sin(), c[1] + R * beta.cos()];
        // Inward normal N = −(s sin β, cos β); the link runs along T = N^⊥ or −T,
        // pointing from its joint toward the middle.
        let n = [-s * beta.sin(), -beta.cos()];
        let mut e = [-n[1], n[0]];
        if e[0] * s > 0.0 {
            e = [-e[0], -e[1]];
        }
        let pk = [p[0] - 0.15 * e[0], p[1] - 0.15 * e[1]];
        let base = [0.1 * s, 0.0];
        let l1 = ((pk[0] - base[0]).powi(2) + (pk[1] - base[1]).powi(2)).sqrt();
        let a1 = (pk[1] - base[1]).atan2(pk[0] - base[0]);
        let a2 = e[1].atan2(e[0]);
        theta.push(a1);
        theta.push(a2 - a1);
        fingers.push(format!(
            r#"{{"base_m": [{}, 0.0], "links": [
                {{"length_m": {l1}, "mass_kg": 0.5, "inertia_kg_m2": 1e-3}},
                {{"length_m": 0.3, "mass_kg": 0.5, "inertia_kg_m2": 1e-3}}]}}"#,
            base[0]
        ));
    }
    let json = format!(
        r#"{{"format": 1, "gravity_m_s2": [0.0, {G}], "friction": {MU},
            "palm": {{"from_m": [-0.1, 0.0], "to_m": [0.1, 0.0]}},
            "fingers": [{}],
            "object": {{"shape": {{"type": "disk", "radius_m": {R}}}, "mass_kg": {M}, "inertia_kg_m2": 0.01}},
            "task": {{"start": {{"x_m": 0.0, "z_m": 0.3, "angle_deg": 0.0}}, "goal": {{"x_m": 0.0, "z_m": 0.25, "angle_deg": 0.0}},
                     "duration_s": 1.0, "initial_contacts": [{{"finger": 0, "link": 1}}, {{"finger": 1, "link": 1}}]}}}}"#,
        fingers.join(",")
    );
    let scenario = Scenario::from_json(&json).expect("valid disk scenario");
    let model = Model::new(&scenario);
    (scenario, model, theta)
}

/// The static QP (32) at rest for the disk grasp, all contacts rolling with
/// cone coefficient `mu_r`.
fn static_qp(beta: f64, mu_r: f64) -> Result<nalgebra::DVector<f64>, Failure> {
    let (scenario, model, theta) = disk_grasp(beta);
    let q = scenario.task.start.to_q();
    let mode = Mode::parse("R1R2", &model).unwrap();
    let kin: Vec<_> = mode
        .links()
        .iter()
        .map(|&l| {
            let side = contact_side(&model, l, q, &theta);
            contact_kinematics(&model, l, side, q, [0.0; 3], &theta, &[0.0; 4])
        })
        .collect();
    for k in &kin {
        assert!(k.gap.abs() < 1e-12, "the construction touches: gap {}", k.gap);
        assert!((k.s - 0.15).abs() < 1e-12);
    }
    let g = grasp_matrices(&mode, &kin, &[0.0, 0.0], MU);
    let wrench = -model.object_gravity(); // Mo·0 − go
    contact_forces_fast(&mode, &g.G_Amu, &Vector3::from(wrench), mu_r, 0.0)
}

#[test]
fn disk_least_norm_forces_match_hand_derivation() {
    // Min ½|f|² s.t. balance: f_N = (mg/2) cos β, f_T = ∓(mg/2) sin β, inside the cone when tan β < μ_r.
    let beta = 0.1f64;
    let f = static_qp(beta, 0.9 * MU).expect("feasible");
    let fn_expect = 0.5 * M * G * beta.cos();
    let ft_expect = 0.5 * M * G * beta.sin();
    assert!(
        (f[0] - fn_expect).abs() < 1e-9 && (f[2] - fn_expect).abs() < 1e-9,
        "{f}"
    );
    assert!(
        (f[1].abs() - ft_expect).abs() < 1e-9 && (f[1] + f[3]).abs() < 1e-9,
        "{f}"
    );
}

#[test]
fn disk_forces_on_the_cone_edge_when_friction_binds() {
    // tan β > μ_r: the QP's optimum has |f_T| = μ_r f_N, f_N = mg / (2 (cos β + μ_r sin β)).
    let beta = 0.5f64;
    let mu_r = 0.9 * MU;
    let f = static_qp(beta, mu_r).expect("feasible");
    let fn_expect = M * G / (2.0 * (beta.cos() + mu_r * beta.sin()));
    assert!(
        (f[0] - fn_expect).abs() < 1e-6 && (f[2] - fn_expect).abs() < 1e-6,
        "{f} vs {fn_expect}"
    );
    assert!((f[1].abs() - mu_r * f[0]).abs() < 1e-6, "{f}");
}

#[test]
fn grasp_outside_friction_cone_is_infeasible() {
    // Contacts on the palm side of the disk: normals push along gravity; cos β + μ sin β < 0.
    let beta = 2.6f64;
    match static_qp(beta, 0.9 * MU) {
        Err(Failure::FrictionCone { link }) => assert!(link.link == 1),
        other => panic!("expected a friction-cone failure, got {other:?}"),
    }
}

#[test]
fn paper_hand_two_contacts_allow_exactly_rr_rs_sr() {
    let s = Scenario::paper();
    let m = Model::new(&s);
    let two = [LinkRef { finger: 0, link: 1 }, LinkRef { finger: 1, link: 1 }];
    let labels: Vec<String> = allowed_modes(&m, &two)
        .iter()
        .map(|x| x.label(&m).to_string())
        .collect();
    assert_eq!(labels, ["R1R2", "R1S2", "S1R2"]);
    let three = [
        LinkRef { finger: 0, link: 0 },
        LinkRef { finger: 0, link: 1 },
        LinkRef { finger: 1, link: 1 },
    ];
    let labels: Vec<String> = allowed_modes(&m, &three)
        .iter()
        .map(|x| x.label(&m).to_string())
        .collect();
    // One rolling + two sliding (2SR) three ways, or three sliding (3S).
    assert_eq!(labels, ["R1.1S1S2", "S1.1R1S2", "S1.1S1R2", "S1.1S1S2"]);
    let four: Vec<LinkRef> = m.links().collect();
    let labels: Vec<String> = allowed_modes(&m, &four)
        .iter()
        .map(|x| x.label(&m).to_string())
        .collect();
    assert_eq!(labels, ["S1.1S1S2.1S2"]);
}

#[test]
fn mode_labels_round_trip_and_reject_nonsense() {
    let s = Scenario::paper();
    let m = Model::new(&s);
    for label in ["R1R2", "S1R2", "S1.1S1R2", "S1.1S1S2.1S2"] {
        assert_eq!(Mode::parse(label, &m).unwrap().label(&m), label);
    }
    for bad in ["", "X1", "R3", "R1R1", "R1.3", "R", "R1.0"] {
        assert!(Mode::parse(bad, &m).is_err(), "{bad} accepted");
    }
}
