//! Planning over the declared uncertainty set (issue 13): which of the
//! planner's conditions are made to hold for every world in the scenario's
//! `uncertainty` block, and how.
//!
//! - **Friction cones of rolling contacts**: planned against the smallest
//!   friction coefficient of the set, `μ_min = μ (1 − friction_rel)`, times
//!   `planner.rolling_friction_margin` `m` ([`planned_rolling_cones`]).
//!   In a mode without sliding contacts the forces that balance the object
//!   do not depend on μ, so a force inside the cone of `μ_min` is one inside
//!   the cone of every μ of the set.
//! - **Modes with sliding contacts**: there the forces do depend on μ — a
//!   sliding contact's force is `f_T = −μ σ f_N` with the world's μ, the one
//!   coefficient every contact shares. The planned force keeps the nominal
//!   `μ` for the sliding contacts (the best estimate of the force that will
//!   act) and the cone `m μ_min` for the rolling ones when that holds, else
//!   the nominal world's own cone `m μ`; and in every such mode the
//!   conditions are checked in the worlds at both ends of the friction set
//!   ([`friction_set`]): at `μ' = μ_min` and at `μ' = μ_max`, with the
//!   sliding forces at `μ'`, the forces that give the object its planned
//!   acceleration must keep the rolling contacts inside `m μ'` (the world's
//!   cone with the margin) and inside the widest cone the controller
//!   commands ([`correction_rolling_cone`]; without that bound a plan could
//!   need, in a high-friction world, rolling forces the controller never
//!   asks for), and the grasp matrices built with `μ'` must pass the rank
//!   and P-matrix tests (24)–(28)
//!   ([`crate::inverse::InverseInstant::dynamics`]). Sliding at the nominal
//!   μ while rolling inside the cone of `μ_min` (what was planned before) is
//!   a combination no world of the set has, and it made the upright turns
//!   unplannable under the default uncertainty.
//!
//! Without an `uncertainty` block every function here returns the nominal
//! value, so plans of such scenarios are unchanged.

use wholearm_formats::scenario::Scenario;

use crate::contact_mode::Mode;
use crate::model::Model;

/// The friction coefficient the planner's rolling cones are built on:
/// the smallest μ of the declared set, or μ itself without a set.
pub fn planning_friction(scenario: &Scenario) -> f64 {
    friction_set(scenario)[0]
}

/// The smallest and the largest friction coefficient of the declared set,
/// `[μ (1 − friction_rel), μ (1 + friction_rel)]`; `[μ, μ]` without an
/// `uncertainty` block.
pub fn friction_set(scenario: &Scenario) -> [f64; 2] {
    match &scenario.uncertainty {
        Some(u) => [u.min_friction(scenario.friction), u.max_friction(scenario.friction)],
        None => [scenario.friction, scenario.friction],
    }
}

/// Whether the forces of `mode` must be checked in the worlds at the ends
/// of the friction set: it has a sliding contact and the set is not a point.
pub fn checks_friction_worlds(model: &Model, mode: &Mode) -> bool {
    mode.n_sliding() > 0 && model.mu_set[0] < model.mu_set[1]
}

/// The friction coefficients `μ_r` of the rolling cones `|f_T| ≤ μ_r f_N`
/// in which the planned forces of `mode` are solved, tried in order (the
/// first that holds gives the planned forces; `margin` is
/// `planner.rolling_friction_margin`): `m μ_min`, then, in a mode with
/// sliding contacts and a declared friction set, the nominal world's `m μ`
/// (module docs). The planner and the controller take the same list, so
/// that at the planned states the controller returns the planned forces.
pub fn planned_rolling_cones(model: &Model, mode: &Mode, margin: f64) -> ([f64; 2], usize) {
    let cones = [margin * model.mu_set[0], margin * model.mu];
    (cones, if checks_friction_worlds(model, mode) { 2 } else { 1 })
}

/// The friction coefficient of the rolling cones a controller's correction
/// may use when the planned cones cannot hold it: half way from the last
/// planned cone to the friction it was built on, `½ (1 + m) μ_min`
/// (0.95 μ_min by default), in a mode with sliding contacts and a declared
/// set `½ (1 + m) μ`. The planner keeps the room between the two for the
/// controller.
pub fn correction_rolling_cone(model: &Model, mode: &Mode, margin: f64) -> f64 {
    let mu = if checks_friction_worlds(model, mode) {
        model.mu
    } else {
        model.mu_set[0]
    };
    0.5 * (1.0 + margin) * mu
}
