//! Executing a plan in a true world, open loop or closed loop, and the Monte
//! Carlo verdict over sampled worlds (issue 13).
//!
//! [`execute`] rolls the plan out through the verifier's forward dynamics in
//! a [`World`]: the torque command of each step — the plan's row (open
//! loop), or what a [`Controller`] makes of the measured state (closed
//! loop) — reaches the joints late by the world's actuation delay and with
//! its torque noise. [`judge_world`] gives the verdict: the verifier's
//! checks ([`crate::verifier::judge`]: goal within tolerance, planned
//! trajectory followed, P-matrix, no LCP failure, penetration) and no drop.
//! [`monte_carlo`] does this for `N` sampled worlds in parallel (rayon; each
//! world's result depends only on its index, so the report is the same at
//! any thread count) and summarises each mode of execution.
//!
//! The controller comes from outside: the verifier only defines how it is
//! called ([`wholearm_formats::control::Controller`]); the CLI plugs the
//! planner's in.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use wholearm_formats::control::{Controller, Measurement};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Uncertainty;

use crate::contact::{ContactBody, all_bodies, gap};
use crate::forward::StateRef;
use crate::mode_verdict::ModeVerdict;
use crate::verifier::{Trajectory, VerifyFailure, VerifyReport, VerifySettings, judge, rollout_with_state_feedback};
use crate::world::Model;
use crate::world_sampling::{World, sample_world};

/// Integration substeps per plan step with which the Monte Carlo verdict
/// rolls out its worlds by default, 1 (the plain verdict's
/// [`crate::verifier::DEFAULT_SUBSTEPS`] is 32). A world's own deviations
/// (mass, friction, delay, noise) are millimetres, the first-order error of
/// one substep about 0.1 mm, and the closed loop corrects both; 200 worlds,
/// open and closed loop, then take about 2 s instead of a minute. Measured on the
/// paper plan, 40 worlds: closed-loop success 1.000 at 1 and at 4 substeps,
/// median final error 0.12 mm both.
pub const MONTE_CARLO_SUBSTEPS: usize = 1;

/// A standard normal draw (Box–Muller) from `rng`.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    use rand::RngExt;
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The actuation of a world: the command of each plan step (the plan's row,
/// or a controller's answer to the measured state), delayed and noisy as the
/// world says. Shared by the verifier's [`execute`] and the rapier
/// reference's closed-loop replay.
///
/// Per plan step `k`: the command `c_k` (the plan's row, or the
/// controller's answer to the measured state at `t = k·dt` — the object pose
/// with the world's measurement noise, the joints exact); the joints receive
/// the delayed command, for a delay `d = (n + α) dt` the average over the
/// step `(1 − α) c_{k−n} + α c_{k−n−1}` (commands before the first are
/// `c_0`), plus the torque noise.
pub struct Actuator<'w> {
    world: &'w World,
    dt: f64,
    n_delay: usize,
    alpha: f64,
    torque_rng: ChaCha8Rng,
    measure_rng: ChaCha8Rng,
    commands: Vec<Vec<f64>>,
    applied: Vec<f64>,
}

impl<'w> Actuator<'w> {
    /// The actuation of `world` for a plan of step `dt_s`.
    pub fn new(world: &'w World, dt_s: f64) -> Self {
        let delay_steps = world.parameters.actuation_delay_s / dt_s;
        let mut torque_rng = ChaCha8Rng::seed_from_u64(world.noise_seed);
        let mut measure_rng = ChaCha8Rng::seed_from_u64(world.noise_seed);
        torque_rng.set_stream(1);
        measure_rng.set_stream(2);
        Self {
            world,
            dt: dt_s,
            n_delay: delay_steps.floor() as usize,
            alpha: delay_steps.fract(),
            torque_rng,
            measure_rng,
            commands: Vec::new(),
            applied: vec![0.0; world.torque_noise_sd.len()],
        }
    }

    /// The torques the joints receive over step `k`, for the true state
    /// `(q, θ, θ̇)` at its start and the plan's row `feedforward`.
    pub fn step(
        &mut self,
        k: usize,
        state: (&[f64; 3], &[f64], &[f64]),
        feedforward: &[f64],
        controller: Option<&mut dyn Controller>,
    ) -> &[f64] {
        let (q, theta, theta_dot) = state;
        let mut command = feedforward.to_vec();
        if let Some(c) = controller {
            let sd = self.world.measurement_sd;
            let rng = &mut self.measure_rng;
            let pose: [f64; 3] = std::array::from_fn(|i| q[i] + if sd[i] > 0.0 { sd[i] * normal(rng) } else { 0.0 });
            let measured = Measurement {
                step: k,
                t_s: k as f64 * self.dt,
                object_pose: pose,
                joint_angles_rad: theta,
                joint_velocities_rad_s: theta_dot,
            };
            c.torque(&measured, feedforward, &mut command);
        }
        self.commands.push(command);
        let last = self.commands.len() - 1;
        let at = |back: usize| &self.commands[last.saturating_sub(back)];
        if self.n_delay == 0 && self.alpha == 0.0 {
            self.applied.copy_from_slice(at(0));
        } else {
            let (late, later) = (at(self.n_delay), at(self.n_delay + 1));
            for (j, a) in self.applied.iter_mut().enumerate() {
                *a = (1.0 - self.alpha) * late[j] + self.alpha * later[j];
            }
        }
        for (a, sd) in self.applied.iter_mut().zip(&self.world.torque_noise_sd) {
            if *sd > 0.0 {
                *a += sd * normal(&mut self.torque_rng);
            }
        }
        &self.applied
    }
}

/// Roll `plan` out in `world` through the verifier's forward dynamics: open
/// loop (`controller: None`, the plan's torques) or closed loop, actuated as
/// [`Actuator`] says (held over every substep of a plan step). In the
/// plan's own world with no controller this is exactly
/// [`crate::verifier::rollout`].
pub fn execute(
    plan: &Plan,
    world: &World,
    mut controller: Option<&mut dyn Controller>,
    settings: &VerifySettings,
) -> Trajectory {
    let dt = plan.dt_s;
    let mut actuator = Actuator::new(world, dt);
    let mut applied = vec![0.0; plan.scenario.n_joints()];
    let mut last_step = usize::MAX;
    let mut feedback = |t: f64, s: &StateRef<'_>, tau: &mut [f64]| {
        let k = ((t / dt) + 1e-9).floor() as usize;
        if k != last_step {
            last_step = k;
            let c = controller.as_deref_mut().map(|c| c as &mut dyn Controller);
            applied.copy_from_slice(actuator.step(k, (s.q, s.theta, s.theta_dot), tau, c));
        }
        tau.copy_from_slice(&applied);
    };
    rollout_with_state_feedback(&world.scenario, &world.initial, &plan.tau, dt, settings, &mut feedback)
}

/// The verdict on one execution.
#[derive(Debug, Clone, Serialize)]
pub struct WorldOutcome {
    /// Every check but the mode verdict passed and the object was not dropped.
    pub success: bool,
    /// The object was dropped: at the end no link is within
    /// [`DROP_GAP_M`] of it, or the rollout stopped early.
    pub dropped: bool,
    /// The verifier's report on the execution (the plan's goal and samples).
    pub report: VerifyReport,
}

/// A link farther than this from the object at the end no longer holds it, m.
pub const DROP_GAP_M: f64 = 1e-3;

/// Judge an execution `traj` of `plan` in `world` ([`crate::verifier::judge`]
/// and the drop test).
pub fn judge_world(plan: &Plan, world: &World, traj: &Trajectory, settings: &VerifySettings) -> WorldOutcome {
    let report = judge(plan, traj, settings);
    let last = traj.states.last().expect("the initial state is always recorded");
    let model = Model::new(&world.scenario);
    let held = all_bodies(&model)
        .into_iter()
        .filter(|b| matches!(b, ContactBody::Link { .. }))
        .any(|b| gap(&model, b, &last.object, &last.joint_angles_rad) <= DROP_GAP_M);
    let complete = traj.non_finite_at_s.is_none() && traj.states.len() == plan.tau.len() + 1;
    let dropped = !held || !complete;
    // The mode verdict is reported but not required here: a world with other
    // friction, masses or a controller's corrections sticks or slides where
    // the nominal plan does not, by design; success is the goal and the checks.
    let checks_passed = report.failures.iter().all(VerifyFailure::is_mode);
    WorldOutcome {
        success: checks_passed && !dropped,
        dropped,
        report,
    }
}

/// A 95 % Wilson score interval of a success rate: `successes` of `n`.
pub fn wilson_interval(successes: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, successes as f64 / n as f64);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// The correlation of failure with one parameter over the samples.
#[derive(Debug, Clone, Serialize)]
pub struct ParameterCorrelation {
    /// Parameter name (see [`crate::world_sampling::WorldParameters::named`]).
    pub parameter: String,
    /// Pearson correlation of the parameter with the failure indicator
    /// (1 failed, 0 succeeded); positive: larger values fail more. 0 when
    /// either does not vary.
    pub correlation: f64,
}

/// Summary of one mode of execution over the samples.
#[derive(Debug, Clone, Serialize)]
pub struct ExecutionSummary {
    /// Fraction of successful executions.
    pub success_rate: f64,
    /// 95 % Wilson interval of the success rate.
    pub success_interval_95: [f64; 2],
    /// Successful executions.
    pub successes: usize,
    /// Executions that dropped the object.
    pub drops: usize,
    /// Largest final position error, m.
    pub worst_final_position_error_m: f64,
    /// Median final position error, m.
    pub median_final_position_error_m: f64,
    /// Largest |final angle error|, degrees.
    pub worst_final_angle_error_deg: f64,
    /// Median |final angle error|, degrees.
    pub median_final_angle_error_deg: f64,
    /// Largest deviation from the planned trajectory, m.
    pub worst_trajectory_deviation_m: f64,
    /// The executions' mode verdicts (reported, not required for success):
    /// median and smallest `mode_agreement` and the executions with an
    /// unplanned or lost contact beyond the window; absent when no
    /// execution recorded its modes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modes: Option<ModesSummary>,
    /// Failure against each parameter, largest |correlation| first.
    pub failure_correlation: Vec<ParameterCorrelation>,
    /// Up to five failed samples: index and the first failure that decides
    /// (not the mode verdict, which success does not require; "the object
    /// was dropped" when only the drop does).
    pub example_failures: Vec<(usize, String)>,
}

/// The mode verdicts of a set of executions ([`ExecutionSummary::modes`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModesSummary {
    /// Median `mode_agreement` over the executions with a mode verdict.
    pub median_mode_agreement: f64,
    /// Smallest `mode_agreement`.
    pub worst_mode_agreement: f64,
    /// Executions with an unplanned or a lost contact beyond the window.
    pub beyond_window: usize,
    /// Executions with a mode verdict.
    pub judged: usize,
}

impl ModesSummary {
    /// Over the mode verdicts of `outcomes` (`None` if none has one).
    fn of(outcomes: &[WorldOutcome]) -> Option<Self> {
        let verdicts: Vec<&ModeVerdict> = outcomes.iter().filter_map(|o| o.report.modes.as_ref()).collect();
        if verdicts.is_empty() {
            return None;
        }
        let agreement: Vec<f64> = verdicts.iter().map(|m| m.mode_agreement).collect();
        Some(ModesSummary {
            median_mode_agreement: median(agreement.clone()),
            worst_mode_agreement: agreement.iter().fold(f64::INFINITY, |a, &b| a.min(b)),
            beyond_window: verdicts.iter().filter(|m| m.any_beyond_window()).count(),
            judged: verdicts.len(),
        })
    }
}

/// The Monte Carlo verdict (the `monte_carlo` object of `verify --json`).
#[derive(Debug, Clone, Serialize)]
pub struct MonteCarloReport {
    /// Worlds sampled.
    pub samples: usize,
    /// Seed of the sampler.
    pub seed: u64,
    /// The plan's torques alone.
    pub open_loop: ExecutionSummary,
    /// The closed-loop controller (absent when none was given).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closed_loop: Option<ExecutionSummary>,
    /// The closed-loop controller in the rapier reference (filled by the
    /// reference crate when asked).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rapier_closed_loop: Option<ExecutionSummary>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    if x.is_empty() {
        return 0.0;
    }
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx <= 0.0 || syy <= 0.0 {
        0.0
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

/// Summarise the outcomes of one mode of execution over `worlds`.
pub fn summarise(worlds: &[World], outcomes: &[WorldOutcome]) -> ExecutionSummary {
    let n = outcomes.len();
    let successes = outcomes.iter().filter(|o| o.success).count();
    let pos: Vec<f64> = outcomes.iter().map(|o| o.report.final_position_error_m).collect();
    let ang: Vec<f64> = outcomes.iter().map(|o| o.report.final_angle_error_deg.abs()).collect();
    let failed: Vec<f64> = outcomes.iter().map(|o| if o.success { 0.0 } else { 1.0 }).collect();
    let names = worlds.first().map(|w| w.parameters.named()).unwrap_or_default();
    let mut failure_correlation: Vec<ParameterCorrelation> = (0..names.len())
        .map(|i| {
            let x: Vec<f64> = worlds.iter().map(|w| w.parameters.named()[i].1).collect();
            ParameterCorrelation {
                parameter: names[i].0.to_string(),
                correlation: pearson(&x, &failed),
            }
        })
        .collect();
    failure_correlation.sort_by(|a, b| b.correlation.abs().total_cmp(&a.correlation.abs()));
    let worst = |v: &[f64]| v.iter().fold(0.0f64, |m, &x| m.max(x));
    ExecutionSummary {
        success_rate: if n == 0 { 0.0 } else { successes as f64 / n as f64 },
        success_interval_95: wilson_interval(successes, n),
        successes,
        drops: outcomes.iter().filter(|o| o.dropped).count(),
        worst_final_position_error_m: worst(&pos),
        median_final_position_error_m: median(pos.clone()),
        worst_final_angle_error_deg: worst(&ang),
        median_final_angle_error_deg: median(ang.clone()),
        worst_trajectory_deviation_m: outcomes
            .iter()
            .fold(0.0f64, |m, o| m.max(o.report.max_object_deviation_m)),
        modes: ModesSummary::of(outcomes),
        failure_correlation,
        example_failures: outcomes
            .iter()
            .zip(worlds)
            .filter(|(o, _)| !o.success)
            .take(5)
            .map(|(o, w)| {
                // Success does not require the mode verdict: the first
                // failure that decides it, else the drop.
                let why = o
                    .report
                    .failures
                    .iter()
                    .find(|f| !f.is_mode())
                    .map_or_else(|| "the object was dropped".to_string(), |f| f.to_string());
                (w.index, why)
            })
            .collect(),
    }
}

/// A source of fresh controllers, one per execution (each carries its own
/// estimator state).
pub type ControllerFactory<'a> = dyn Fn() -> Box<dyn Controller> + Sync + 'a;

/// The worlds `0..samples` of `seed` drawn from `uncertainty` around `plan`.
pub fn sample_worlds(plan: &Plan, uncertainty: &Uncertainty, samples: usize, seed: u64) -> Vec<World> {
    (0..samples)
        .into_par_iter()
        .map(|i| sample_world(plan, uncertainty, seed, i))
        .collect()
}

/// The outcomes of executing `plan` in each of `worlds`, open loop
/// (`controller: None`) or with a fresh controller per world; in parallel,
/// in the order of `worlds`.
pub fn execute_all(
    plan: &Plan,
    worlds: &[World],
    controller: Option<&ControllerFactory<'_>>,
    settings: &VerifySettings,
) -> Vec<WorldOutcome> {
    worlds
        .par_iter()
        .map(|w| {
            let mut c = controller.map(|make| make());
            let traj = execute(plan, w, c.as_deref_mut().map(|x| x as &mut dyn Controller), settings);
            judge_world(plan, w, &traj, settings)
        })
        .collect()
}

/// The Monte Carlo verdict: `samples` worlds of `seed` from `uncertainty`,
/// each executed open loop and (when `controller` is given) closed loop.
pub fn monte_carlo(
    plan: &Plan,
    uncertainty: &Uncertainty,
    samples: usize,
    seed: u64,
    controller: Option<&ControllerFactory<'_>>,
    settings: &VerifySettings,
) -> (MonteCarloReport, Vec<World>) {
    let worlds = sample_worlds(plan, uncertainty, samples, seed);
    let open = execute_all(plan, &worlds, None, settings);
    let closed = controller.map(|c| execute_all(plan, &worlds, Some(c), settings));
    let report = MonteCarloReport {
        samples,
        seed,
        open_loop: summarise(&worlds, &open),
        closed_loop: closed.as_ref().map(|c| summarise(&worlds, c)),
        rapier_closed_loop: None,
    };
    (report, worlds)
}
