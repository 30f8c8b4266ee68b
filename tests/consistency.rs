//! Forward/inverse consistency between the planner and the independent
//! verifier, and sabotaged plans that the verifier must reject.

use wholearm_formats::plan::{Plan, State};
use wholearm_formats::scenario::Scenario;
use wholearm_planner::initial_grasp::initial_grasps;
use wholearm_planner::model::Model;
use wholearm_planner::pipeline::{PlanRequest, Planned, plan_scenario};
use wholearm_planner::planner::chosen_plan;
use wholearm_verify::{ForwardOptions, VerifySettings, forward_instant, verify_plan};

/// A plan of the `lift_only` scenario for `sequence`, with the `rank`-th grasp.
fn plan(sequence: &str, rank: usize) -> Plan {
    planned(sequence, rank).plan
}

/// [`plan`] with the planner's run (every step, with its mid-step state).
fn planned(sequence: &str, rank: usize) -> Planned {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/lift_only.json")).unwrap();
    let mut scenario = Scenario::from_json(&text).unwrap();
    // The grasp ranks below are of a family of 64 candidates.
    scenario.planner.grasp_candidates = 64;
    // The exact model: these sequences were chosen feasible for it (the
    // file's uncertainty block would plan rolling inside the cone of its
    // smallest μ, where `R1S2` from t = 1 s is not).
    scenario.uncertainty = None;
    let request = PlanRequest::Sequence {
        spec: sequence,
        grasp: rank,
        grasp_psi: None,
    };
    plan_scenario(&scenario, request, |_| {}).expect("the test sequence is feasible")
}

fn rel(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / scale
}

/// At every sampled instant, the verifier's contact LCP at the state where
/// the planner solved the instant (mid-step, `t + dt/2`: the plan file keeps
/// the states at the steps, the planner's run the mid-step ones), fed the
/// planned torque, returns the planned accelerations and forces.
/// The planned accelerations include the planner's stabilisation
/// (`a* = −2ω v − ω² d` with ω = planner.stabilisation_omega), so the forward
/// problem is asked for the same law: gap ω equal, tangential gain 2ω.
fn assert_forward_matches_inverse(planned: &Planned) {
    let plan = &planned.plan;
    let omega = plan.scenario.planner.stabilisation_omega;
    let opts = ForwardOptions {
        gap_omega_rad_s: omega,
        slip_gain_per_s: 2.0 * omega,
        ..ForwardOptions::default()
    };
    let every = plan.scenario.planner.sample_every;
    let mut checked = 0;
    let mut worst: f64 = 0.0;
    // The last state (at rest at the goal, with the static support of a goal
    // on the palm) has no torque step after it.
    for sample in plan
        .states
        .iter()
        .filter(|s| !s.contacts.is_empty() && ((s.t_s / plan.dt_s).round() as usize) < plan.tau.len())
    {
        let k = (sample.t_s / plan.dt_s).round() as usize;
        assert_eq!(k % every, 0);
        let mid = &planned.run.steps[k].mid;
        let mid = State {
            object: mid.q,
            object_velocity: mid.q_dot,
            joint_angles_rad: mid.theta.clone(),
            joint_velocities_rad_s: mid.theta_dot.clone(),
        };
        let r = forward_instant(&plan.scenario, &mid, &plan.tau[k], &opts);
        let acc_scale = 1.0 + sample.object_acceleration.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        for i in 0..3 {
            let e = rel(r.object_acceleration[i], sample.object_acceleration[i], acc_scale);
            worst = worst.max(e);
            assert!(
                e < 1e-8,
                "t = {}: object acceleration {:?} vs planned {:?}",
                sample.t_s,
                r.object_acceleration,
                sample.object_acceleration
            );
        }
        let jscale = 1.0
            + sample
                .joint_accelerations_rad_s2
                .iter()
                .fold(0.0f64, |m, x| m.max(x.abs()));
        for (a, b) in r.joint_accelerations.iter().zip(&sample.joint_accelerations_rad_s2) {
            assert!(
                rel(*a, *b, jscale) < 1e-8,
                "t = {}: joint accelerations {:?} vs {:?}",
                sample.t_s,
                r.joint_accelerations,
                sample.joint_accelerations_rad_s2
            );
        }
        let fscale = 1.0 + sample.contacts.iter().fold(0.0f64, |m, c| m.max(c.f_n.abs()));
        for c in &sample.contacts {
            let f = r
                .contacts
                .iter()
                .find(|x| x.finger == Some(c.finger) && x.link == Some(c.link))
                .unwrap_or_else(|| {
                    panic!(
                        "t = {}: the forward problem lost contact {}.{}",
                        sample.t_s, c.finger, c.link
                    )
                });
            let e = rel(f.f_n, c.f_n, fscale).max(rel(f.f_t, c.f_t, fscale));
            worst = worst.max(e);
            assert!(
                e < 1e-8,
                "t = {}: contact {}.{} force ({}, {}) vs planned ({}, {})",
                sample.t_s,
                c.finger,
                c.link,
                f.f_n,
                f.f_t,
                c.f_n,
                c.f_t
            );
        }
        checked += 1;
    }
    eprintln!("forward/inverse consistency: {checked} instants, worst relative error {worst:.2e}");
    assert!(checked >= 100);
}

#[test]
fn forward_matches_inverse_rolling() {
    assert_forward_matches_inverse(&planned("0:2:R1R2", 0));
}

#[test]
fn forward_matches_inverse_with_sliding() {
    assert_forward_matches_inverse(&planned("0:1:R1R2,1:2:R1S2", 1));
}

#[test]
fn planned_rolling_plan_verifies() {
    let p = plan("0:2:R1R2", 0);
    let r = verify_plan(&p, &VerifySettings::default());
    assert!(
        r.passed && r.reached && r.pmatrix_held && r.lcp_failures == 0,
        "{:?}",
        r.failures
    );
    assert!(r.final_position_error_m < 1e-4, "{}", r.final_position_error_m);
    assert_eq!(r.realised_modes.len(), 1);
    assert_eq!(r.realised_modes[0].mode, "R1R2");
}

#[test]
fn sabotaged_torques_fail_verification() {
    let p = plan("0:2:R1R2", 0);
    // Finger 1's torques scaled by 1.1.
    let mut scaled = p.clone();
    for row in &mut scaled.tau {
        row[0] *= 1.1;
        row[1] *= 1.1;
    }
    let r = verify_plan(&scaled, &VerifySettings::default());
    assert!(
        !r.passed && !r.failures.is_empty(),
        "a scaled plan passed: {}",
        r.final_position_error_m
    );
    // A sign flipped on one joint.
    let mut flipped = p.clone();
    for row in &mut flipped.tau {
        row[3] = -row[3];
    }
    let r = verify_plan(&flipped, &VerifySettings::default());
    assert!(!r.passed && !r.failures.is_empty());
}

#[test]
fn truncated_plan_is_rejected_naming_tau() {
    let mut p = plan("0:2:R1R2", 0);
    p.tau.truncate(1900);
    let err = Plan::from_json(&serde_json::to_string(&p).unwrap()).unwrap_err();
    assert_eq!(err.field, "tau");
}

/// The verifier's open-loop rollout converges as its step shrinks: with
/// `n` substeps per plan step, the final object pose moves by `d(n) =
/// |x_n − x_2n|`, and `d(n)/d(2n)` ≈ 2 for a first-order integrator.
#[test]
fn rollout_converges_as_the_step_shrinks() {
    let p = plan("0:2:R1R2", 0);
    let final_pose = |substeps: usize| -> [f64; 3] {
        let settings = VerifySettings {
            substeps,
            ..VerifySettings::default()
        };
        let traj = wholearm_verify::rollout(&p.scenario, &p.initial_state, &p.tau, p.dt_s, &settings);
        assert_eq!(traj.lcp_failures, 0);
        traj.states.last().unwrap().object
    };
    let poses: Vec<[f64; 3]> = [1, 2, 4, 8, 16].iter().map(|&n| final_pose(n)).collect();
    let d: Vec<f64> = poses
        .windows(2)
        .map(|w| ((w[0][0] - w[1][0]).powi(2) + (w[0][1] - w[1][1]).powi(2)).sqrt())
        .collect();
    let orders: Vec<f64> = d.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("final-pose differences between substeps 1,2,4,8,16: {d:?}; observed orders {orders:?}");
    // Shrinks at every halving, at about first order.
    for o in &orders {
        assert!((0.7..1.3).contains(o), "observed order {o}");
    }
}

/// The paper plan from the planner (seed 1), and sabotaged copies of it:
/// each must fail verification, and the report must say why.
#[test]
fn sabotaged_paper_plans_fail_verification_with_reasons() {
    let scenario = Scenario::paper();
    let model = Model::new(&scenario);
    let grasps = initial_grasps(&model, &scenario, scenario.planner.grasp_candidates).unwrap();
    let (report, chosen) = wholearm_planner::planner::plan(&model, &scenario, &grasps, |_| {});
    let chosen = chosen.expect("the paper task is planned");
    let good = chosen_plan(&model, &scenario, &grasps, &report, &chosen).expect("the chosen sequence reruns");
    let settings = VerifySettings::default();
    let r = verify_plan(&good, &settings);
    // The unsabotaged plan passes in full (the mode verdict too, issue 14);
    // each sabotage below must add a failure that is not only a mode one.
    assert!(r.passed, "the unsabotaged plan fails: {:?}", r.failures);
    let n = good.tau.len();
    let mut rng_state = 0x2545_f491_4f6c_dd1du64;
    let mut noise = move || {
        // xorshift64*, then Box–Muller for a standard normal draw.
        let mut next = || {
            rng_state ^= rng_state >> 12;
            rng_state ^= rng_state << 25;
            rng_state ^= rng_state >> 27;
            (rng_state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        };
        let (u1, u2) = (next().max(1e-300), next());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    };
    #[allow(clippy::type_complexity)]
    let cases: Vec<(&str, Box<dyn FnMut(&mut Plan)>, &str)> = vec![
        (
            "finger 1 torques x1.1",
            Box::new(|p: &mut Plan| {
                p.tau.iter_mut().for_each(|r| {
                    r[0] *= 1.1;
                    r[1] *= 1.1;
                })
            }),
            "goal not reached",
        ),
        (
            "shifted by 50 steps",
            Box::new(move |p: &mut Plan| {
                let first = p.tau[0].clone();
                p.tau.truncate(n - 50);
                p.tau.splice(0..0, std::iter::repeat_n(first, 50));
            }),
            "planned trajectory",
        ),
        (
            "sign flipped on joint 4",
            Box::new(|p: &mut Plan| p.tau.iter_mut().for_each(|r| r[3] = -r[3])),
            "goal not reached",
        ),
        (
            "noise of 0.5 N·m",
            Box::new(move |p: &mut Plan| {
                p.tau
                    .iter_mut()
                    .for_each(|r| r.iter_mut().for_each(|x| *x += 0.5 * noise()))
            }),
            "goal not reached",
        ),
        (
            "last 100 steps zeroed",
            Box::new(move |p: &mut Plan| {
                p.tau[n - 100..]
                    .iter_mut()
                    .for_each(|r| r.iter_mut().for_each(|x| *x = 0.0))
            }),
            "goal not reached",
        ),
    ];
    for (what, mut sabotage, reason) in cases {
        let mut p = good.clone();
        sabotage(&mut p);
        assert_eq!(p.tau.len(), n, "{what}: the sabotage keeps the shape");
        let r = verify_plan(&p, &settings);
        assert!(r.failures.iter().any(|f| !f.is_mode()), "{what}: passed verification");
        assert!(
            r.failures.iter().any(|f| f.to_string().contains(reason)),
            "{what}: reasons {:?}",
            r.failures
        );
        eprintln!("{what}: {:?}", r.failures);
    }
    // Truncated, or made for another scenario: rejected when loaded.
    let mut short = good.clone();
    short.tau.truncate(n - 1);
    assert_eq!(
        Plan::from_json(&serde_json::to_string(&short).unwrap())
            .unwrap_err()
            .field,
        "tau"
    );
    let mut other = good.clone();
    other.scenario.object.mass_kg = 3.5;
    assert_eq!(
        Plan::from_json(&serde_json::to_string(&other).unwrap())
            .unwrap_err()
            .field,
        "scenario_digest"
    );
}
