//! The forward LCP decides contact modes as the physics says: a static grasp
//! stays put rolling, weak torques separate, a disk that cannot roll slides.

#![allow(non_snake_case)]

mod common;

use common::*;
use wholearm_formats::plan::State;
use wholearm_formats::scenario::Shape;
use wholearm_verify::forward::{ContactMode, ForwardOptions, a_matrix_from_delassus, forward_instant};
use wholearm_verify::lemke::LcpStatus;
use wholearm_verify::pmatrix::pmatrix_test;
use wholearm_verify::verifier::{VerifyFailure, VerifySettings, rollout, verify_plan};

#[test]
fn static_grasp_forces_match_hand_derivation() {
    let (sc, state, tau, f_n) = disk_hold();
    let r = forward_instant(&sc, &state, &tau, &ForwardOptions::default());
    assert_eq!(r.status, LcpStatus::Solved);
    assert_eq!(r.mode, "R1R2");
    for a in r.object_acceleration.iter().chain(&r.joint_accelerations) {
        assert!(
            a.abs() < 1e-9,
            "acceleration {a} at a static grasp: {:?} {:?}",
            r.object_acceleration,
            r.joint_accelerations
        );
    }
    for c in &r.contacts {
        assert!((c.f_n - f_n).abs() < 1e-9 * f_n, "f_N {} vs hand-derived {f_n}", c.f_n);
        assert!(c.f_t.abs() < 1e-9, "f_T {}", c.f_t);
        assert!(c.gap_m.abs() < 1e-12);
    }
    let p = r.pmatrix.expect("A formed");
    assert!(p.is_p && p.min_minor > 0.0);
}

#[test]
fn static_grasp_held_at_rest_stays_put() {
    let (sc, state, tau, _) = disk_hold();
    let plan = constant_plan(&sc, &state, &tau);
    let traj = rollout(&sc, &state, &plan.tau, plan.dt_s, &VerifySettings::default());
    let last = traj.states.last().unwrap();
    let drift = ((last.object[0] - state.object[0]).powi(2) + (last.object[1] - state.object[1]).powi(2)).sqrt();
    let jd = last
        .joint_angles_rad
        .iter()
        .zip(&state.joint_angles_rad)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "static hold over {} steps: object drift {drift:.3e} m, joint drift {jd:.3e} rad, modes {:?}",
        plan.tau.len(),
        traj.modes
    );
    assert!(drift < 1e-9 && jd < 1e-9);
    assert_eq!(traj.lcp_failures, 0);
    assert_eq!(traj.pmatrix_failures, 0);
    assert_eq!(traj.modes.len(), 1);
    assert_eq!(traj.modes[0].mode, "R1R2");
    let report = verify_plan(&plan, &VerifySettings::default());
    assert!(report.passed, "{:?}", report.failures);
}

#[test]
fn reversed_torques_separate_the_fingers() {
    let (mut sc, state, tau, _) = disk_hold();
    // Without gravity the disk needs no force; the reversed holding torques
    // swing both links away from it, so both contacts must open.
    sc.gravity_m_s2 = [0.0, 0.0];
    let tau: Vec<f64> = tau.iter().map(|t| -t).collect();
    let r = forward_instant(&sc, &state, &tau, &ForwardOptions::default());
    assert_eq!(r.status, LcpStatus::Solved);
    assert_eq!(r.mode, "-");
    assert!(
        r.contacts.len() == 2
            && r.contacts
                .iter()
                .all(|c| c.mode == ContactMode::Separated && c.f_n == 0.0)
    );
    assert!(r.object_acceleration.iter().all(|a| a.abs() < 1e-12));
}

/// Both fingers pointing straight down, out of the way of anything on the palm.
const FINGERS_DOWN: [f64; 4] = [-std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2, 0.0];

/// A disk resting on the palm, fingers out of the way,
/// gravity tilted 30° along +x; μ = 0.3 < tan 30°.
fn disk_on_palm(inertia_factor: f64) -> (wholearm_formats::scenario::Scenario, State) {
    let (r, m) = (0.05, 1.0);
    let g = 9.81;
    let sc = scenario(
        Shape::Disk { radius_m: r },
        m,
        inertia_factor * m * r * r,
        [g * 30f64.to_radians().sin(), -g * 30f64.to_radians().cos()],
        0.3,
    );
    let state = State {
        object: [0.0, r, 0.0],
        object_velocity: [0.0; 3],
        joint_angles_rad: FINGERS_DOWN.to_vec(),
        joint_velocities_rad_s: vec![0.0; 4],
    };
    (sc, state)
}

#[test]
fn disk_on_tilted_palm_rolls_when_friction_suffices() {
    // Rolling needs f_T = m g_x I/(I + mR²) = m g_x / 3 = 1.635 N ≤ μ m g_z = 2.549 N.
    let (sc, state) = disk_on_palm(0.5);
    let r = forward_instant(&sc, &state, &[0.0; 4], &ForwardOptions::default());
    assert_eq!(r.status, LcpStatus::Solved);
    assert_eq!(r.mode, "RP");
    let gx = sc.gravity_m_s2[0];
    let ax = gx / 1.5;
    assert!(
        (r.object_acceleration[0] - ax).abs() < 1e-10,
        "{:?}",
        r.object_acceleration
    );
    assert!(r.object_acceleration[1].abs() < 1e-10);
    assert!((r.object_acceleration[2] + ax / 0.05).abs() < 1e-9);
    let c = &r.contacts[0];
    // T = (−1, 0): the friction on the disk points along −x = +T.
    assert!((c.f_t - gx / 3.0).abs() < 1e-10 && c.f_t.abs() < 0.3 * c.f_n);
}

#[test]
fn disk_on_tilted_palm_slides_when_it_cannot_roll() {
    // With I = 10 mR² rolling would need f_T = m g_x·10/11 = 4.46 N > μ f_N = 2.55 N.
    let (sc, state) = disk_on_palm(10.0);
    let r = forward_instant(&sc, &state, &[0.0; 4], &ForwardOptions::default());
    assert_eq!(r.status, LcpStatus::Solved);
    assert_eq!(r.mode, "SP");
    let c = &r.contacts[0];
    // T = perp(N) = (−1, 0): the disk slips along +x = −T.
    assert_eq!(c.mode, ContactMode::SlidingNegative);
    let [gx, gz] = sc.gravity_m_s2;
    assert!((c.f_n + gz).abs() < 1e-10);
    assert!(
        (c.f_t - 0.3 * c.f_n).abs() < 1e-10,
        "friction on the cone, opposing the slip: {}",
        c.f_t
    );
    assert!((r.object_acceleration[0] - (gx + 0.3 * gz)).abs() < 1e-10);
    let i = 10.0 * 0.05 * 0.05;
    assert!((r.object_acceleration[2] - (-0.05 * 0.3 * c.f_n / i)).abs() < 1e-9);
}

#[test]
fn pmatrix_test_on_known_cases() {
    // Rolling grasp: A = Wᵀ M⁻¹ W with W of full column rank is SPD, hence P.
    let (sc, state, tau, _) = disk_hold();
    let r = forward_instant(&sc, &state, &tau, &ForwardOptions::default());
    let A = a_matrix_from_delassus(&r.contacts, &r.delassus, sc.friction).unwrap();
    assert_eq!(A.nrows(), 4);
    assert!((&A - A.transpose()).amax() < 1e-12);
    assert!(A.clone().cholesky().is_some());
    assert!(pmatrix_test(&A).is_p);
    // Painlevé: a thin tilted rod-like ellipse sliding on the palm with μ = 2:
    // A = 1/m + r_x (r_x − μ σ r_z)/I < 0 for σ r_x r_z > 0 large enough.
    let (a, b, m) = (0.3, 0.01, 1.0);
    let inertia = m * (a * a + b * b) / 4.0;
    let mut sc = scenario(Shape::Ellipse { semi_axes_m: [a, b] }, m, inertia, [0.0, -9.81], 2.0);
    sc.palm = wholearm_formats::scenario::Palm {
        from_m: [-1.0, 0.0],
        to_m: [1.0, 0.0],
    };
    let phi = 45f64.to_radians();
    let h = ((a * phi.sin()).powi(2) + (b * phi.cos()).powi(2)).sqrt();
    let state = State {
        object: [0.0, h, phi],
        object_velocity: [-0.5, 0.0, 0.0], // the low end slides along −x, i.e. +T: σ = +1
        joint_angles_rad: FINGERS_DOWN.to_vec(),
        joint_velocities_rad_s: vec![0.0; 4],
    };
    let r = forward_instant(&sc, &state, &[0.0; 4], &ForwardOptions::default());
    let mut contacts = r.contacts.clone();
    assert_eq!(contacts.len(), 1);
    contacts[0].mode = ContactMode::SlidingPositive;
    let A = a_matrix_from_delassus(&contacts, &r.delassus, sc.friction).unwrap();
    let rx = contacts[0].point_m[0];
    let rz = contacts[0].point_m[1] - h;
    let expect = 1.0 / m + rx * (rx - 2.0 * rz) / inertia;
    assert!((A[(0, 0)] - expect).abs() < 1e-9, "{} vs {expect}", A[(0, 0)]);
    assert!(expect < 0.0);
    let rep = pmatrix_test(&A);
    assert!(!rep.is_p && rep.min_minor < 0.0);
    // Gravity presses it down (b < 0) and A < 0: the LCP has no solution.
    assert_ne!(
        r.status,
        LcpStatus::Solved,
        "Painlevé's inconsistent case must not be reported solved"
    );
}

#[test]
fn sabotaged_holding_torque_fails_verification() {
    let (sc, state, tau, _) = disk_hold();
    let mut bad = tau.clone();
    bad[0] *= 1.1;
    bad[1] *= 1.1;
    let plan = constant_plan(&sc, &state, &bad);
    let report = verify_plan(&plan, &VerifySettings::default());
    eprintln!(
        "sabotage: {:?} error {:.4} m, modes {:?}",
        report.failures, report.final_position_error_m, report.realised_modes
    );
    assert!(!report.passed);
    assert!(!report.reached);
    assert!(
        report
            .failures
            .iter()
            .any(|f| matches!(f, VerifyFailure::GoalNotReached { .. }))
    );
    assert!(
        report
            .failures
            .iter()
            .any(|f| f.to_string().starts_with("goal not reached")),
        "the failure's line: {:?}",
        report.failures
    );
    assert!(report.max_object_deviation_m > 0.002);
}

#[test]
fn sliding_disk_rollout_follows_coulomb_motion() {
    // The non-rolling disk on the tilted palm over 0.2 s: one SP span and
    // x = ½ (g_x − μ|g_z|) t², which semi-implicit Euler gives as
    // a h² N(N+1)/2 exactly (constant acceleration; N substeps of h).
    let (mut sc, state) = disk_on_palm(10.0);
    sc.task.duration_s = 0.2;
    let tau = vec![vec![0.0; 4]; 200];
    let settings = VerifySettings::default();
    let traj = rollout(&sc, &state, &tau, 1e-3, &settings);
    assert_eq!(traj.lcp_failures, 0);
    assert_eq!(traj.modes.len(), 1, "{:?}", traj.modes);
    assert_eq!(traj.modes[0].mode, "SP");
    let [gx, gz] = sc.gravity_m_s2;
    let ax = gx + 0.3 * gz;
    let last = traj.states.last().unwrap();
    let n = (200 * settings.substeps) as f64;
    let h = 1e-3 / settings.substeps as f64;
    let x = ax * h * h * n * (n + 1.0) / 2.0;
    assert!((last.object[0] - x).abs() < 1e-9 * x, "x {} vs {x}", last.object[0]);
    assert!(
        (last.object[1] - 0.05).abs() < 1e-6,
        "stays on the palm: z {}",
        last.object[1]
    );
    assert!(traj.max_penetration_m < 1e-6);
}

/// A free disk (no gravity, fingers down) `gap_m` above the palm, moving
/// toward it at `speed_m_s`: the palm contact's normal force in one forward
/// instant with the rollout's gap stabilisation (ω = 50 rad/s), with and
/// without the open-gap rule over `h` = 1 ms.
fn palm_force_of_approach(gap_m: f64, speed_m_s: f64, open_gap_rule: bool) -> f64 {
    let (mut sc, mut state) = disk_on_palm(0.5);
    sc.gravity_m_s2 = [0.0, 0.0];
    state.object[1] += gap_m;
    state.object_velocity[1] = -speed_m_s;
    let opts = ForwardOptions {
        gap_omega_rad_s: 50.0,
        open_gap_step_s: if open_gap_rule { 1e-3 } else { 0.0 },
        ..ForwardOptions::default()
    };
    let r = forward_instant(&sc, &state, &[0.0; 4], &opts);
    assert_eq!(r.status, LcpStatus::Solved);
    r.contacts.iter().map(|c| c.f_n).sum()
}

/// The open-gap rule (issue 14): 50 µm above the palm at 5 mm/s, the disk
/// does not reach the palm within the 1 ms step (50 µm − 5 µm > 0), so no
/// force may act. The Baumgarte law alone (`a_N ≥ −2ω v_N − ω² d` =
/// 0.5 − 0.125 m/s²) pushes it back across the gap with m·0.375 N; the
/// rule gives zero. 2 µm above it at the same speed, the disk reaches the
/// palm within the step and the contact pushes with either law (the softer,
/// Baumgarte's 2ω v − ω² d = 0.495 m/s² here: f_N = 0.495 N for m = 1 kg).
#[test]
fn no_force_acts_across_a_gap_that_the_step_does_not_close() {
    let baumgarte = palm_force_of_approach(5e-5, 5e-3, false);
    assert!((baumgarte - 0.375).abs() < 1e-9, "Baumgarte alone: f_N {baumgarte}");
    let rule = palm_force_of_approach(5e-5, 5e-3, true);
    assert_eq!(rule, 0.0, "open-gap rule: f_N {rule}");
    let landing = palm_force_of_approach(2e-6, 5e-3, true);
    assert!((landing - (0.5 - 2500.0 * 2e-6)).abs() < 1e-9, "landing: f_N {landing}");
    // Receding bodies are left alone by both laws.
    assert_eq!(palm_force_of_approach(5e-5, -5e-3, true), 0.0);
}
