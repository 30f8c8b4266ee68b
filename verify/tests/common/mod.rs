//! Hand-built scenarios and plans shared by the verifier's tests.
#![allow(dead_code)]

use wholearm_formats::plan::{Cost, Plan, PlannedSample, Segment, State};
use wholearm_formats::scenario::*;

pub fn link() -> Link {
    Link {
        length_m: 0.30,
        mass_kg: 0.5,
        inertia_kg_m2: 1.67e-3,
        radius_m: 0.0,
        joint_limits_deg: None,
        max_torque_n_m: None,
    }
}

/// The paper's hand (palm ±0.1, two 2-link fingers) with the given object.
pub fn scenario(shape: Shape, mass: f64, inertia: f64, gravity: [f64; 2], mu: f64) -> Scenario {
    Scenario {
        format: SCENARIO_FORMAT,
        name: "test".into(),
        description: String::new(),
        gravity_m_s2: gravity,
        friction: mu,
        palm: Palm {
            from_m: [-0.1, 0.0],
            to_m: [0.1, 0.0],
        },
        fingers: vec![
            Finger {
                base_m: [-0.1, 0.0],
                links: vec![link(), link()],
            },
            Finger {
                base_m: [0.1, 0.0],
                links: vec![link(), link()],
            },
        ],
        object: Object {
            shape,
            mass_kg: mass,
            inertia_kg_m2: inertia,
        },
        task: Task {
            start: Pose {
                x_m: 0.0,
                z_m: 0.3,
                angle_deg: 0.0,
            },
            goal: Pose {
                x_m: 0.0,
                z_m: 0.3,
                angle_deg: 0.0,
            },
            duration_s: 0.5,
            initial_contacts: vec![LinkRef { finger: 0, link: 1 }, LinkRef { finger: 1, link: 1 }],
            initial_joint_angles_deg: None,
            via_poses: Vec::new(),
        },
        planner: PlannerSettings::default(),
        uncertainty: None,
    }
}

pub fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// A disk (radius 0.1 m, 1 kg, I = ½mR²) at (0, 0.3) under gravity +z,
/// held from above by the second links of both fingers, touching at 135°
/// and 45° on the disk with purely normal forces. Returns the scenario, the
/// state at rest, the static torques (derived here by hand: τ_j =
/// (p − p_j) × f − Σ_{k ≥ j} (c_k − p_j) × m_k g) and the contact forces
/// (f_N per finger).
pub fn disk_hold() -> (Scenario, State, Vec<f64>, f64) {
    let (r, zc, m) = (0.1, 0.3, 1.0);
    let g = [0.0, 9.81];
    let sc = scenario(Shape::Disk { radius_m: r }, m, 0.5 * m * r * r, g, 0.2);
    let f_n = m * 9.81 / 2f64.sqrt();
    let mut angles = Vec::new();
    let mut tau = Vec::new();
    for (base, beta, turn) in [
        ([-0.1, 0.0], 135f64.to_radians(), 1.0),
        ([0.1, 0.0], 45f64.to_radians(), -1.0),
    ] {
        let p = [r * beta.cos(), zc + r * beta.sin()];
        let n = [-beta.cos(), -beta.sin()];
        let u = [-turn * n[1], turn * n[0]]; // link 1 direction along ±T
        let w = [p[0] - base[0], p[1] - base[1]];
        let uw = u[0] * w[0] + u[1] * w[1];
        let s = uw - (uw * uw - (w[0] * w[0] + w[1] * w[1]) + 0.09).sqrt();
        assert!(s > 0.0 && s < 0.3, "contact on the link: s = {s}");
        let j1 = [p[0] - s * u[0], p[1] - s * u[1]];
        let a0 = (j1[1] - base[1]).atan2(j1[0] - base[0]);
        let a1 = u[1].atan2(u[0]);
        angles.push(a0);
        angles.push(a1 - a0);
        let tip = [j1[0] + 0.3 * u[0], j1[1] + 0.3 * u[1]];
        let c0 = [(base[0] + j1[0]) / 2.0, (base[1] + j1[1]) / 2.0];
        let c1 = [(j1[0] + tip[0]) / 2.0, (j1[1] + tip[1]) / 2.0];
        let f = [f_n * n[0], f_n * n[1]];
        let mg = [0.5 * g[0], 0.5 * g[1]];
        let rel = |a: [f64; 2], b: [f64; 2]| [a[0] - b[0], a[1] - b[1]];
        tau.push(cross(rel(p, base), f) - cross(rel(c0, base), mg) - cross(rel(c1, base), mg));
        tau.push(cross(rel(p, j1), f) - cross(rel(c1, j1), mg));
    }
    let state = State {
        object: [0.0, zc, 0.0],
        object_velocity: [0.0; 3],
        joint_angles_rad: angles,
        joint_velocities_rad_s: vec![0.0; 4],
    };
    (sc, state, tau, f_n)
}

/// A plan holding `tau` constant for the scenario's whole duration, with the
/// planned state equal to the initial one and one `R1R2` segment.
pub fn constant_plan(sc: &Scenario, state: &State, tau: &[f64]) -> Plan {
    let dt = sc.planner.dt_s;
    let steps = (sc.task.duration_s / dt).round() as usize;
    let sample = |t_s: f64| PlannedSample {
        t_s,
        state: state.clone(),
        object_acceleration: [0.0; 3],
        joint_accelerations_rad_s2: vec![0.0; state.joint_angles_rad.len()],
        contacts: vec![],
    };
    Plan {
        format: wholearm_formats::plan::PLAN_FORMAT,
        scenario: sc.clone(),
        scenario_digest: wholearm_formats::plan::scenario_digest(sc),
        dt_s: dt,
        initial_state: state.clone(),
        tau: vec![tau.to_vec(); steps],
        segments: vec![Segment {
            t0_s: 0.0,
            t1_s: sc.task.duration_s,
            mode: "R1R2".parse().expect("a valid label"),
            pose_shift_s: [0.0; 2],
            timing_law: [0.0; 2],
        }],
        states: vec![sample(0.0), sample(sc.task.duration_s)],
        cost: Cost {
            kind: wholearm_formats::scenario::CostKind::TauSquared,
            value: 0.0,
        },
        seed: 0,
        generator: "test".into(),
        initial_grasp: None,
        search: None,
    }
}
