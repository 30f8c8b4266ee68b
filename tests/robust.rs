//! Plans against a declared uncertainty (issue 13): the sampler, the Monte
//! Carlo verdict, the closed-loop controller and given worlds.

use std::sync::OnceLock;

use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{Scenario, Shape, Uncertainty};
use wholearm_planner::controller::{ControllerGains, PlanController, planned_joint_motion, planned_object_motion};
use wholearm_planner::initial_grasp::initial_grasps;
use wholearm_planner::model::Model;
use wholearm_planner::planner;
use wholearm_verify::monte_carlo::{execute, judge_world, monte_carlo, sample_worlds, wilson_interval};
use wholearm_verify::world_sampling::{close_initial_contacts, given_world, nominal_world, sample_world};
use wholearm_verify::{VerifySettings, rollout, verify_plan};

fn plan_of(scenario: &Scenario) -> Plan {
    let model = Model::new(scenario);
    let grasps = initial_grasps(&model, scenario, scenario.planner.grasp_candidates).expect("a grasp");
    let (report, chosen) = planner::plan(&model, scenario, &grasps, |_| {});
    let chosen = chosen.expect("the scenario is feasible");
    planner::chosen_plan(&model, scenario, &grasps, &report, &chosen).expect("the chosen plan reruns")
}

/// The paper plan (with its uncertainty block), planned once, as the
/// search chose it (refinement off: these tests pin the controller's
/// behaviour on the search's plan they were measured on).
fn paper_plan() -> &'static Plan {
    static PLAN: OnceLock<Plan> = OnceLock::new();
    PLAN.get_or_init(|| {
        let mut scenario = Scenario::paper();
        scenario.planner.refine_evaluations = 0;
        plan_of(&scenario)
    })
}

#[test]
fn sampler_is_deterministic_for_a_seed() {
    let plan = paper_plan();
    let u = Uncertainty::default();
    let a = sample_worlds(plan, &u, 12, 7);
    let b = sample_worlds(plan, &u, 12, 7);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.parameters, y.parameters);
        assert_eq!(x.noise_seed, y.noise_seed);
        assert_eq!(x.initial, y.initial);
    }
    // World i does not depend on how many are drawn.
    assert_eq!(sample_world(plan, &u, 7, 5).parameters, a[5].parameters);
    // Another seed, other worlds; every factor inside its bounds.
    let c = sample_worlds(plan, &u, 12, 8);
    assert_ne!(a[0].parameters, c[0].parameters);
    for w in a.iter().chain(&c) {
        let p = &w.parameters;
        assert!((p.object_mass_factor - 1.0).abs() <= u.object_mass_rel);
        assert!((p.friction_factor - 1.0).abs() <= u.friction_rel);
        assert!(p.link_mass_factors.iter().all(|f| (f - 1.0).abs() <= u.link_mass_rel));
        assert!((0.0..=u.actuation_delay_s).contains(&p.actuation_delay_s));
        assert!(p.initial_offset[0].hypot(p.initial_offset[1]) <= u.initial_position_error_m);
        assert!(p.initial_offset[2].abs() <= u.initial_angle_error_deg.to_radians() + 1e-15);
    }
}

#[test]
fn displaced_object_is_grasped_where_it_is() {
    let plan = paper_plan();
    let offset = [7e-4, -5e-4, 0.4f64.to_radians()];
    let s = close_initial_contacts(plan, &plan.scenario, offset);
    let model = wholearm_verify::world::Model::new(&plan.scenario);
    for body in wholearm_verify::contact::all_bodies(&model) {
        let before = wholearm_verify::contact::gap(
            &model,
            body,
            &plan.initial_state.object,
            &plan.initial_state.joint_angles_rad,
        );
        if before.abs() <= 1e-4 && matches!(body, wholearm_verify::contact::ContactBody::Link { .. }) {
            let after = wholearm_verify::contact::gap(&model, body, &s.object, &s.joint_angles_rad);
            assert!((after - before).abs() <= 1e-12, "{body:?}: gap {before} became {after}");
        }
    }
    for ((a, b), o) in s.object.iter().zip(&plan.initial_state.object).zip(offset) {
        assert!((a - b - o).abs() < 1e-15);
    }
}

#[test]
fn zero_uncertainty_gives_todays_verdict() {
    let plan = paper_plan();
    let settings = VerifySettings::default();
    let today = serde_json::to_value(verify_plan(plan, &settings)).unwrap();
    // The plan's own world, open loop: exactly `rollout`.
    let world = nominal_world(plan);
    let traj = execute(plan, &world, None, &settings);
    let reference = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, &settings);
    assert_eq!(traj.states, reference.states);
    let outcome = judge_world(plan, &world, &traj, &settings);
    assert_eq!(serde_json::to_value(&outcome.report).unwrap(), today);
    // Sampled worlds of a zero set are that world, and the verdict is today's.
    let (report, worlds) = monte_carlo(plan, &Uncertainty::zero(), 3, 11, None, &settings);
    for w in &worlds {
        let t = execute(plan, w, None, &settings);
        assert_eq!(
            serde_json::to_value(judge_world(plan, w, &t, &settings).report).unwrap(),
            today
        );
    }
    // Success in a world is every check but the mode verdict (monte_carlo::WorldOutcome).
    let mode_kinds = ["unplanned_contact", "lost_contact", "mode_disagreement"];
    let checks_passed = today["failures"]
        .as_array()
        .unwrap()
        .iter()
        .all(|f| mode_kinds.contains(&f["kind"].as_str().unwrap()));
    assert_eq!(report.open_loop.success_rate, if checks_passed { 1.0 } else { 0.0 });
    assert_eq!(report.open_loop.drops, 0);
    assert_eq!(
        report.open_loop.worst_final_position_error_m,
        today["final_position_error_m"].as_f64().unwrap()
    );
}

#[test]
fn wilson_interval_matches_hand_values() {
    // p̂ = 1/2, n = 10: centre 0.5, half-width z√(0.025 + z²/400)/(1 + z²/10).
    let [lo, hi] = wilson_interval(5, 10);
    assert!(
        (lo - 0.236_593).abs() < 1e-5 && (hi - 0.763_407).abs() < 1e-5,
        "{lo} {hi}"
    );
    let [lo, hi] = wilson_interval(10, 10);
    assert!((lo - 0.722_467).abs() < 1e-5 && (hi - 1.0).abs() < 1e-12, "{lo} {hi}");
    assert_eq!(wilson_interval(0, 10)[0], 0.0);
}

#[test]
fn planned_object_motion_is_the_planners() {
    let plan = paper_plan();
    let motion = planned_object_motion(plan);
    assert_eq!(motion.len(), plan.tau.len());
    for s in &plan.states {
        let k = (s.t_s / plan.dt_s).round() as usize;
        if let Some(m) = motion.get(k) {
            assert_eq!(m.q, s.state.object, "pose at t = {}", s.t_s);
            assert_eq!(m.q_dot, s.state.object_velocity, "velocity at t = {}", s.t_s);
            assert_eq!(m.q_ddot, s.object_acceleration, "acceleration at t = {}", s.t_s);
        }
    }
}

/// At the planned states, with no tracking error, the controller's inverse
/// problem gives the planned torques to round-off: it is the planner's model.
/// Checked on the first segment's samples: in later segments the planner
/// steers gaps left open (≤ 1e-4 m) at the segment's start along the blend,
/// from the gap at the switching time, which the plan's samples (every 10
/// steps) do not include.
#[test]
fn controller_with_perfect_model_reproduces_planned_torques() {
    let plan = paper_plan();
    let mut c = PlanController::new(plan, ControllerGains::default()).unwrap();
    let first_switch = plan.segments[0].t1_s;
    let mut checked = 0;
    for s in plan.states.iter().filter(|s| s.t_s < first_switch - 1e-9) {
        let k = (s.t_s / plan.dt_s).round() as usize;
        if k >= plan.tau.len() {
            continue;
        }
        let st = &s.state;
        let mut tau = vec![0.0; plan.tau[k].len()];
        c.control(
            k,
            (st.object, st.object_velocity),
            (&st.joint_angles_rad, &st.joint_velocities_rad_s),
            &[f64::NAN; 4],
            &mut tau,
        );
        let scale = plan.tau[k].iter().fold(1.0f64, |m, x| m.max(x.abs()));
        for (a, b) in tau.iter().zip(&plan.tau[k]) {
            assert!((a - b).abs() <= 1e-9 * scale, "t = {}: {a} vs {b}", s.t_s);
        }
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} samples checked");
    assert_eq!(c.stats.feedforward, 0);
}

/// In the plan's own world the closed loop follows the open-loop rollout
/// closely. Not to round-off: the feedback acts on the open loop's own
/// discretisation deviation from the plan and the pose filter lags, so the
/// two differ by tens of µm (measured: 64 µm apart, 48 µm and 25 µm from the
/// plan); bounded here at 0.1 mm, a fiftieth of the trajectory tolerance.
#[test]
fn closed_loop_in_the_nominal_world_stays_on_the_open_loop() {
    let plan = paper_plan();
    let settings = VerifySettings::default();
    let world = nominal_world(plan);
    let open = execute(plan, &world, None, &settings);
    let mut c = PlanController::new(plan, ControllerGains::default()).unwrap();
    let closed = execute(plan, &world, Some(&mut c), &settings);
    let outcome = judge_world(plan, &world, &closed, &settings);
    assert!(outcome.success, "{:?}", outcome.report.failures);
    assert_eq!((c.stats.feedforward, c.stats.early_touches), (0, 0), "{:?}", c.stats);
    let open_dev = verify_plan(plan, &settings).max_object_deviation_m;
    let diff = open
        .states
        .iter()
        .zip(&closed.states)
        .map(|(a, b)| (a.object[0] - b.object[0]).hypot(a.object[1] - b.object[1]))
        .fold(0.0f64, f64::max);
    let closed_dev = outcome.report.max_object_deviation_m;
    assert!(
        diff <= 1e-4 && closed_dev <= 1e-4,
        "closed loop {diff} m from the open loop ({closed_dev} m from the plan; the open loop deviates {open_dev} m from the plan)"
    );
}

/// A plan made with no margin at all (rolling forces allowed on the nominal
/// cone's edge, no uncertainty block, so nothing robust) fails the Monte
/// Carlo verdict under the default uncertainty.
#[test]
fn fragile_plan_fails_the_monte_carlo_verdict() {
    let mut scenario = Scenario::paper();
    scenario.uncertainty = None;
    scenario.planner.rolling_friction_margin = 1.0;
    // The search's own choice (refinement picks another sequence, measured
    // 0.975 closed-loop success with N = 40 on 2026-12-15).
    scenario.planner.refine_evaluations = 0;
    let plan = plan_of(&scenario);
    let settings = VerifySettings::default();
    let factory = wholearm::robust::planner_controller(&plan, ControllerGains::default()).unwrap();
    let (report, _) = monte_carlo(&plan, &Uncertainty::default(), 40, 1, Some(&factory), &settings);
    let closed = report.closed_loop.unwrap();
    assert!(
        closed.success_interval_95[1] < 0.95,
        "closed-loop success {} (interval {:?})",
        closed.success_rate,
        closed.success_interval_95
    );
}

#[test]
fn given_world_keeps_the_topology() {
    let plan = paper_plan();
    let mut w = plan.scenario.clone();
    w.friction *= 1.1;
    w.object.mass_kg *= 1.02;
    let world = given_world(plan, &w).unwrap();
    assert!((world.parameters.friction_factor - 1.1).abs() < 1e-12);
    assert_eq!(world.scenario.object.mass_kg, w.object.mass_kg);
    let mut fewer = plan.scenario.clone();
    fewer.fingers.pop();
    assert_eq!(given_world(plan, &fewer).unwrap_err().field, "fingers");
    let mut links = plan.scenario.clone();
    links.fingers[1].links.pop();
    assert_eq!(given_world(plan, &links).unwrap_err().field, "fingers[1].links");
    let mut disk = plan.scenario.clone();
    disk.object.shape = Shape::Disk { radius_m: 0.15 };
    assert_eq!(given_world(plan, &disk).unwrap_err().field, "object.shape.type");
}

/// The rolling cones (crate::robust): planned inside `m μ_min`; a
/// correction may use the cone half way to `μ_min` (0.95 μ_min by
/// default), never beyond it. In a mode with a sliding contact the planned
/// forces may fall back to the nominal world's cone `m μ` (its worlds at the
/// ends of the set are checked instead), and a correction to `½ (1 + m) μ`.
#[test]
fn correction_cone_lies_between_the_planned_cone_and_the_friction_it_is_built_on() {
    use wholearm_planner::contact_mode::Mode;
    use wholearm_planner::robust::{correction_rolling_cone, planned_rolling_cones};
    let scenario = Scenario::paper();
    let u = scenario
        .uncertainty
        .clone()
        .expect("the paper scenario declares an uncertainty");
    let model = Model::new(&scenario);
    let (mu, mu_min) = (scenario.friction, u.min_friction(scenario.friction));
    let m = scenario.planner.rolling_friction_margin;
    let rolling = Mode::parse("R1R2", &model).unwrap();
    let (cones, n) = planned_rolling_cones(&model, &rolling, m);
    assert_eq!((cones[0], n), (m * mu_min, 1));
    let c = correction_rolling_cone(&model, &rolling, m);
    assert!(cones[0] < c && c < mu_min, "{} < {c} < {mu_min}", cones[0]);
    assert!((c - 0.95 * mu_min).abs() < 1e-15);
    let sliding = Mode::parse("S1.1S1R2", &model).unwrap();
    let (cones, n) = planned_rolling_cones(&model, &sliding, m);
    assert_eq!((cones, n), ([m * mu_min, m * mu], 2));
    let c = correction_rolling_cone(&model, &sliding, m);
    assert!(m * mu < c && c < mu);
    // Without an uncertainty block: the nominal cones, one of them.
    let mut exact = scenario.clone();
    exact.uncertainty = None;
    let model = Model::new(&exact);
    assert_eq!(planned_rolling_cones(&model, &sliding, m), ([m * mu, m * mu], 1));
    assert!((correction_rolling_cone(&model, &sliding, m) - 0.95 * mu).abs() < 1e-15);
}

/// In a mode with a sliding contact the forces depend on the world's μ,
/// the one coefficient every contact shares; robust planning checks such a
/// mode in the worlds at both ends of the friction set (sliding at `μ'`,
/// rolling inside `m μ'` and inside the widest cone the controller
/// commands), not the nominal slide against the cone of `μ_min`, a
/// combination no world has. So a sliding sequence that plans under the
/// declared uncertainty also plans in the exact worlds at `μ_min` and
/// `μ_max` (the upright turn's R1R2 → S1R2 → R1R2 through its generated
/// path), and one that fails in the world at `μ_max` fails under the
/// uncertainty, no later (the turn at μ = 0.3's R1R2 → S1R2 through the
/// path it has without the block: it plans at `μ_min` = 0.24 and fails at
/// `μ_max` = 0.36; under the uncertainty the controller's bound, ½ (1 + m) μ
/// = 0.285 below m μ_max = 0.324, stops it earlier).
#[test]
fn sliding_modes_are_planned_in_the_worlds_at_the_ends_of_the_friction_set() {
    use wholearm_formats::scenario::ViaPose;
    use wholearm_planner::sequence::{parse_sequence, run_sequence};
    let run = |scenario: &Scenario, sequence: &str, grasp: usize| {
        let model = Model::new(scenario);
        let grasps = initial_grasps(&model, scenario, scenario.planner.grasp_candidates).expect("a grasp");
        let segments = parse_sequence(sequence, scenario, &model).unwrap();
        run_sequence(&model, scenario, &grasps[grasp], &segments)
            .map(|_| ())
            .map_err(|f| f.failure)
    };
    let worlds = |file: &str, via: &[[f64; 4]]| {
        let path = format!("{}/data/{file}", env!("CARGO_MANIFEST_DIR"));
        let mut robust = Scenario::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
        robust.task.via_poses = via
            .iter()
            .map(|&[t_s, x_m, z_m, angle_deg]| ViaPose {
                t_s,
                x_m,
                z_m,
                angle_deg,
            })
            .collect();
        let u = robust
            .uncertainty
            .clone()
            .expect("the data file declares an uncertainty");
        assert_eq!(u.friction_rel, Uncertainty::default().friction_rel);
        let at = |mu: f64| {
            let mut s = robust.clone();
            s.friction = mu;
            s.uncertainty = None;
            s
        };
        let ends = [at(u.min_friction(robust.friction)), at(u.max_friction(robust.friction))];
        (robust, ends)
    };
    let (robust, [low, high]) = worlds(
        "upright_turn.json",
        &[[0.5, -0.012642274018433507, 0.19265409890442686, 95.28387175456788]],
    );
    let sequence = "0:0.994:R1R2,0.994:1.59:S1R2,1.59:2:R1R2";
    for s in [&robust, &low, &high] {
        run(s, sequence, 7).unwrap_or_else(|f| panic!("μ = {}: {f}", s.friction));
    }
    let (robust, [low, high]) = worlds(
        "upright_turn_mu03.json",
        &[
            [0.788, -0.014353752112060567, 0.19714393158118806, 93.22775016023245],
            [1.532, 0.011511415220041982, 0.24048369390285373, 102.13096879772374],
        ],
    );
    let sequence = "0:1.63:R1R2,1.63:2:S1R2";
    run(&low, sequence, 5).expect("the sequence plans at μ_min");
    let at_high = run(&high, sequence, 5).expect_err("the sequence fails at μ_max");
    let robust_failure = run(&robust, sequence, 5).expect_err("the sequence fails under the uncertainty");
    for f in [&at_high, &robust_failure] {
        assert!(
            matches!(f.failure, wholearm_planner::inverse::Failure::FrictionCone { .. }),
            "{f}"
        );
    }
    assert!(robust_failure.t <= at_high.t, "{robust_failure} / {at_high}");
}

/// `robust.svg` draws one dot per world and parameter and one line per world
/// and coordinate, and is absent for a plan that declares no uncertainty.
#[test]
fn robust_pictures_show_every_world() {
    use wholearm::render::robust::{ROBUST_SAMPLES, robust_svg_of};
    let plan = paper_plan();
    let svg = robust_svg_of(plan, "paper").expect("the paper plan declares an uncertainty");
    assert_eq!(svg.matches("class=\"robust-world\"").count(), 7 * ROBUST_SAMPLES);
    assert_eq!(svg.matches("class=\"robust-trajectory\"").count(), 3 * ROBUST_SAMPLES);
    assert_eq!(svg.matches("class=\"robust-plan\"").count(), 3);
    let mut exact = plan.clone();
    exact.scenario.uncertainty = None;
    assert!(robust_svg_of(&exact, "paper").is_none());
}

fn data_plan(file: &str) -> Plan {
    let path = format!("{}/data/{file}", env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
    plan_of(&scenario)
}

/// The planned joint motion passes through the plan's samples (angles and
/// velocities exactly) and its velocity is the derivative of its angles.
#[test]
fn planned_joint_motion_passes_through_the_plans_samples() {
    let plan = paper_plan();
    let joints = planned_joint_motion(plan);
    assert_eq!(joints.len(), plan.tau.len());
    let mut checked = 0;
    for s in &plan.states {
        let k = (s.t_s / plan.dt_s).round() as usize;
        let Some((theta, theta_dot)) = joints.get(k) else {
            continue;
        };
        for j in 0..theta.len() {
            assert!((theta[j] - s.state.joint_angles_rad[j]).abs() <= 1e-12, "t = {}", s.t_s);
            assert!(
                (theta_dot[j] - s.state.joint_velocities_rad_s[j]).abs() <= 1e-9,
                "t = {}",
                s.t_s
            );
        }
        checked += 1;
    }
    assert!(checked > 100);
    // The trapezoid rule on one step is exact to `dt³ θ⃛ / 12` (a cubic piece;
    // θ⃛ of the pieces reaches ~140 rad/s³: 1.2e-8 rad). A wrong derivative
    // formula would be off by ~dt·θ̇ (1e-4 rad).
    for k in 0..joints.len() - 1 {
        for j in 0..joints[k].0.len() {
            let step = joints[k + 1].0[j] - joints[k].0[j];
            let trapezoid = 0.5 * plan.dt_s * (joints[k].1[j] + joints[k + 1].1[j]);
            assert!(
                (step - trapezoid).abs() <= 1e-7,
                "step {k} joint {j}: {step} vs {trapezoid}"
            );
        }
    }
}

/// `spin_disk` (a whole-arm touch of link 2.1 at the last switch, then two
/// sliding contacts): the pose estimate's noise no longer makes the
/// controller drop held contacts (it fell back to the feed-forward rows in
/// 550–700 of 2000 steps), and where the touch comes early the controller
/// enters the touching mode at once, so the link lands without pushing into
/// the object (before: 0.38 mm of penetration in world 0, whose touch came
/// 50 ms early at about 0.1 m/s). Every one of the first 8 worlds passes.
/// (The plan with that touch, R1R2 → R1R2 → R1S2.1S2 switching at 0.974
/// and 1.471 s from grasp 10, was the search's until sliding modes were
/// checked in the worlds at the ends of the friction set; the search now
/// finds a cheaper one without a touch, so the sequence is given.)
#[test]
fn spin_disk_worlds_hold_their_contacts_and_land_early_touches() {
    let path = format!("{}/data/spin_disk.json", env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let request = wholearm::pipeline::PlanRequest {
        sequence: Some("0:0.974:R1R2,0.974:1.471:R1R2,1.471:2:R1S2.1S2".into()),
        grasp: 10,
        ..Default::default()
    };
    let plan = wholearm::pipeline::plan(&scenario, &request).expect("the sequence plans");
    assert!(
        plan.segments[2].mode.to_string().contains("S2.1"),
        "{}",
        plan.segments[2].mode
    );
    let settings = VerifySettings::default();
    let worlds = sample_worlds(&plan, plan.scenario.uncertainty.as_ref().unwrap(), 8, 1);
    let mut early = 0;
    for w in &worlds {
        let mut c = PlanController::new(&plan, ControllerGains::default()).unwrap();
        let traj = execute(&plan, w, Some(&mut c), &settings);
        let outcome = judge_world(&plan, w, &traj, &settings);
        assert!(outcome.success, "world {}: {:?}", w.index, outcome.report.failures);
        assert_eq!(c.stats.feedforward, 0, "world {}", w.index);
        assert!(
            outcome.report.max_penetration_m <= 1e-4,
            "world {}: {} m",
            w.index,
            outcome.report.max_penetration_m
        );
        early += c.stats.early_touches;
    }
    assert!(early >= 1, "no world touched early");
}

/// `three_links` (three joints per finger: the modes leave null-space
/// motion): with the posture term the fingers return to the planned
/// posture, and the first 10 worlds pass (half failed without it).
#[test]
fn three_links_worlds_keep_the_planned_posture() {
    let plan = data_plan("three_links.json");
    let settings = VerifySettings::default();
    let worlds = sample_worlds(&plan, plan.scenario.uncertainty.as_ref().unwrap(), 10, 1);
    for w in &worlds {
        let mut c = PlanController::new(&plan, ControllerGains::default()).unwrap();
        let traj = execute(&plan, w, Some(&mut c), &settings);
        let outcome = judge_world(&plan, w, &traj, &settings);
        assert!(outcome.success, "world {}: {:?}", w.index, outcome.report.failures);
    }
}

/// `three_links` in rapier: world 27 of seed 1 ended 1.96° off the goal
/// while infeasible corrections were halved (up to three times): in its
/// final R1R2 segment link 2.3's rolling force rides the planned cone's edge
/// with about 5 N of normal force, so most corrections do not fit the
/// controller's cone and half of one often fits neither. Using the largest
/// fraction that fits (bisection) it reaches the goal; its corrections are
/// still cut in some steps, which is what this world exercises.
#[test]
fn three_links_rapier_world_uses_the_largest_feasible_correction() {
    use wholearm_reference::ReferenceSettings;
    use wholearm_reference::closed_loop::{rapier_execute, rapier_judging};
    // The plan `wholearm plan` writes (search, refinement, grasp move).
    let path = format!("{}/data/three_links.json", env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let plan = wholearm::pipeline::plan(&scenario, &Default::default()).expect("three_links plans");
    let worlds = sample_worlds(&plan, plan.scenario.uncertainty.as_ref().unwrap(), 28, 1);
    let w = &worlds[27];
    let mut c = PlanController::new(&plan, ControllerGains::default()).unwrap();
    let traj = rapier_execute(&plan, w, Some(&mut c), &ReferenceSettings::default());
    let outcome = judge_world(&plan, w, &traj, &rapier_judging(&VerifySettings::default()));
    assert!(outcome.success, "world 27: {:?}", outcome.report.failures);
    assert!(
        c.stats.scaled > 0,
        "no correction was cut: the world no longer exercises it"
    );
}
