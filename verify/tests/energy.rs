//! The verifier's hand conserves energy without contacts or torques.

mod common;

use wholearm_formats::plan::State;
use wholearm_formats::scenario::Shape;
use wholearm_verify::verifier::{VerifySettings, rollout};
use wholearm_verify::world::Model;

fn drift(dt: f64, duration: f64) -> f64 {
    // Object far away (no contact); gravity makes the hand a double pendulum pair.
    let sc = common::scenario(Shape::Disk { radius_m: 0.05 }, 1.0, 1e-3, [0.0, 9.81], 0.2);
    let model = Model::new(&sc);
    let s0 = State {
        object: [0.0, 10.0, 0.0],
        object_velocity: [0.0; 3],
        joint_angles_rad: vec![1.2, 0.5, 2.0, -0.7],
        joint_velocities_rad_s: vec![1.0, -2.0, 0.5, 1.5],
    };
    let steps = (duration / dt).round() as usize;
    let tau = vec![vec![0.0; 4]; steps];
    let traj = rollout(
        &sc,
        &s0,
        &tau,
        dt,
        &VerifySettings {
            check_pmatrix: false,
            ..VerifySettings::default()
        },
    );
    let e0 = model.hand_energy(&s0.joint_angles_rad, &s0.joint_velocities_rad_s);
    let scale = 0.5 * 4.0 * 0.5 * 9.81 * 0.6; // ≈ the swing of potential energy
    traj.states
        .iter()
        .map(|s| (model.hand_energy(&s.joint_angles_rad, &s.joint_velocities_rad_s) - e0).abs() / scale)
        .fold(0.0, f64::max)
}

#[test]
fn energy_conserved_without_contact() {
    let d1 = drift(2e-4, 1.0);
    let d2 = drift(1e-4, 1.0);
    eprintln!(
        "free hand, 1 s: max relative energy drift {d1:.3e} at h = 2e-4 s, {d2:.3e} at h = 1e-4 s (ratio {:.2})",
        d1 / d2
    );
    assert!(d2 < 2e-3, "energy drift {d2}");
    // First-order integrator: halving the step roughly halves the drift.
    assert!(d1 / d2 > 1.5 && d1 / d2 < 3.0, "drift ratio {}", d1 / d2);
}
