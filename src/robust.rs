//! Plans against a declared uncertainty (issue 13): the glue between the
//! planner's closed-loop controller and the verifier's Monte Carlo verdict.
//! No I/O here; `src/main.rs` prints and chooses exit codes.

use wholearm_formats::scenario::Scenario;

/// One line saying which world a scenario's plan is made for: the exact
/// model (no `uncertainty` block) or the declared set.
pub fn uncertainty_line(scenario: &Scenario) -> String {
    match &scenario.uncertainty {
        None => "uncertainty: none declared (no `uncertainty` block): planned for the exact model only".into(),
        Some(u) => format!(
            "uncertainty: object mass ±{:.0} %, inertia ±{:.0} %, friction ±{:.0} % (smallest μ {:.4}), link masses ±{:.0} %, \
             torque noise {:.1} % RMS, delay ≤ {} ms, initial pose ≤ {} mm / {}°, measurement noise {} mm / {}°",
            100.0 * u.object_mass_rel,
            100.0 * u.object_inertia_rel,
            100.0 * u.friction_rel,
            u.min_friction(scenario.friction),
            100.0 * u.link_mass_rel,
            100.0 * u.torque_noise_rel,
            1e3 * u.actuation_delay_s,
            1e3 * u.initial_position_error_m,
            u.initial_angle_error_deg,
            1e3 * u.measurement_position_noise_m,
            u.measurement_angle_noise_deg
        ),
    }
}

use wholearm_formats::control::Controller;
use wholearm_formats::plan::Plan;
use wholearm_planner::controller::{ControllerGains, PlanController};

/// The planner's closed-loop controller of `plan` as a factory of fresh
/// controllers for the verifier ([`wholearm_verify::monte_carlo::ControllerFactory`]):
/// this is where the CLI plugs the planner's implementation into the
/// verifier's interface. Errors: a segment's mode does not parse (bad input).
pub fn planner_controller(
    plan: &Plan,
    gains: ControllerGains,
) -> Result<impl Fn() -> Box<dyn Controller> + Sync + use<>, String> {
    let prototype = PlanController::new(plan, gains).map_err(|e| e.to_string())?;
    Ok(move || -> Box<dyn Controller> { Box::new(prototype.clone()) })
}
