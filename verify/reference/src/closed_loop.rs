//! The plan executed in rapier in a true world, open or closed loop (issue
//! 13): the same worlds ([`wholearm_verify::world_sampling`]), the same
//! actuation (delay, noise, the controller's measured state:
//! [`wholearm_verify::monte_carlo::Actuator`]) and the same verdict
//! ([`wholearm_verify::monte_carlo::judge_world`]) as the verifier's Monte
//! Carlo, with rapier's contact model in place of the verifier's LCP.
//!
//! Per plan step `k`: the state read back from rapier (object pose, joint
//! angles and velocities from the link bodies) goes to the actuator, whose
//! torques are applied for one rapier step of `dt`. rapier has no LCP and
//! no `A` (21), so the rollout's LCP and P-matrix counts are zero; its
//! penetration is that of rapier's soft contacts. Its realised modes are
//! rapier's, per plan step ([`crate::rapier_modes`]), so the verdict
//! reports the mode agreement of the execution (not required for success,
//! as in the verifier's worlds).

use rayon::prelude::*;
use wholearm_formats::control::Controller;
use wholearm_formats::plan::{Plan, State};
use wholearm_verify::monte_carlo::{
    Actuator, ControllerFactory, ExecutionSummary, WorldOutcome, judge_world, summarise,
};
use wholearm_verify::saturation::TorqueLimits;
use wholearm_verify::verifier::{Trajectory, VerifySettings};
use wholearm_verify::world_sampling::World;

use crate::scene::Scene;
use crate::{ReferenceContact, ReferenceSettings, modes_of_steps};

/// Roll `plan` out in rapier in `world`, open loop (`controller: None`) or
/// closed loop; the result in the verifier's [`Trajectory`] form (states and
/// realised modes at every recorded step, at the plan step's resolution:
/// judge it with [`rapier_judging`]; `modes` are the unmerged `raw_modes`,
/// every change of rapier's label however short; no LCP or P-matrix
/// figures), the applied torques saturated at the world's `max_torque_n_m`.
/// Its `substeps` count plan steps (rapier's own solver substeps are
/// [`ReferenceSettings::substeps`]).
pub fn rapier_execute(
    plan: &Plan,
    world: &World,
    mut controller: Option<&mut dyn Controller>,
    settings: &ReferenceSettings,
) -> Trajectory {
    let dt = plan.dt_s;
    let mut scene = Scene::new(&world.scenario, &world.initial, settings, dt);
    let mut actuator = Actuator::new(world, dt);
    let init = &world.initial;
    let mut traj = Trajectory::start(dt, init, plan.tau.len());
    let mut limits = TorqueLimits::new(&world.scenario);
    let mut applied = vec![0.0; plan.scenario.n_joints()];
    let mut step_contacts: Vec<Vec<ReferenceContact>> = Vec::with_capacity(plan.tau.len());
    let (mut q, mut th, mut thd) = (
        init.object,
        init.joint_angles_rad.clone(),
        init.joint_velocities_rad_s.clone(),
    );
    for (k, row) in plan.tau.iter().enumerate() {
        let c = controller.as_deref_mut().map(|c| c as &mut dyn Controller);
        applied.copy_from_slice(actuator.step(k, (&q, &th, &thd), row, c));
        limits.apply(&mut applied);
        scene.set_torques(&applied);
        scene.world.step();
        let prev = th.clone();
        scene.joint_state(&prev, &mut th, &mut thd);
        let (qn, qd) = scene.object_state(q[2]);
        q = qn;
        let contacts = scene.contacts(dt, settings.slip_velocity_m_s);
        for contact in &contacts {
            traj.max_penetration_m = traj.max_penetration_m.max(-contact.gap_m);
        }
        traj.substeps += 1;
        if !q.iter().chain(&qd).chain(&th).chain(&thd).all(|v| v.is_finite()) {
            traj.non_finite_at_s = Some(k as f64 * dt);
            break;
        }
        step_contacts.push(contacts);
        traj.states.push(State {
            object: q,
            object_velocity: qd,
            joint_angles_rad: th.clone(),
            joint_velocities_rad_s: thd.clone(),
        });
    }
    traj.saturation = limits.report();
    let steps = step_contacts.iter().map(Vec::as_slice);
    traj.raw_modes = modes_of_steps(steps, dt, &plan.links_per_finger());
    traj.modes = traj.raw_modes.clone();
    traj
}

/// The settings to judge a rapier execution of [`rapier_execute`] with:
/// `verify`'s at one substep (its modes have the plan step's resolution).
pub fn rapier_judging(verify: &VerifySettings) -> VerifySettings {
    VerifySettings {
        substeps: 1,
        ..verify.clone()
    }
}

/// One closed-loop execution of `plan` in rapier in `world` with
/// `controller`, judged as the verifier judges its own executions
/// ([`judge_world`] with [`rapier_judging`]).
pub fn rapier_closed_loop_in(
    plan: &Plan,
    world: &World,
    controller: &mut dyn Controller,
    verify: &VerifySettings,
    settings: &ReferenceSettings,
) -> WorldOutcome {
    let traj = rapier_execute(plan, world, Some(controller), settings);
    judge_world(plan, world, &traj, &rapier_judging(verify))
}

/// The closed loop (a fresh controller per world) in rapier over `worlds`,
/// judged as the verifier judges its own executions; in parallel, in the
/// order of `worlds`.
pub fn rapier_closed_loop(
    plan: &Plan,
    worlds: &[World],
    controller: &ControllerFactory<'_>,
    verify: &VerifySettings,
    settings: &ReferenceSettings,
) -> ExecutionSummary {
    let outcomes: Vec<_> = worlds
        .par_iter()
        .map(|w| {
            let mut c = controller();
            rapier_closed_loop_in(plan, w, c.as_mut(), verify, settings)
        })
        .collect();
    summarise(worlds, &outcomes)
}
