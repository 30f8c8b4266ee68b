//! Planning over the declared uncertainty set (issue 13): which of the
//! planner's conditions are made to hold for every world in the scenario's
//! `uncertainty` block, and how.
//!
//! - **Friction cones of rolling contacts**: planned against the smallest
//!   friction coefficient of the set, `μ_min = μ (1 − friction_rel)`, times
//!   `planner.rolling_friction_margin` ([`segment_settings`]). A sliding
//!   contact's force keeps the nominal `μ` (it is the best estimate of the
//!   force that will act; the controller corrects the difference).
//!
//! Without an `uncertainty` block every function here returns the nominal
//! value, so plans of such scenarios are unchanged.

use wholearm_formats::scenario::{PlannerSettings, Scenario};

/// The friction coefficient the planner's rolling cones are built on:
/// the smallest μ of the declared set, or μ itself without a set.
pub fn planning_friction(scenario: &Scenario) -> f64 {
    match &scenario.uncertainty {
        Some(u) => u.min_friction(scenario.friction),
        None => scenario.friction,
    }
}

/// The planner settings a segment is run with: those of the scenario, with
/// the rolling friction margin scaled by `μ_min / μ` so that rolling contacts
/// are planned inside the cone of the smallest μ of the set
/// ([`planning_friction`]). The same settings without an `uncertainty` block.
pub fn segment_settings(scenario: &Scenario) -> PlannerSettings {
    let mut settings = scenario.planner.clone();
    if scenario.friction > 0.0 {
        settings.rolling_friction_margin *= planning_friction(scenario) / scenario.friction;
    }
    settings
}
