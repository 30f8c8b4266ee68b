//! The plan file written by `wholearm plan` and read by `wholearm verify`.
//!
//! The verifier reads only [`Plan::scenario`], [`Plan::dt_s`],
//! [`Plan::initial_state`] and [`Plan::tau`]; the planner's states and modes
//! are used only to compare afterwards.

use serde::{Deserialize, Serialize};

use crate::scenario::{FieldError, Scenario, finite, parse_json, positive};

/// The version of the plan format this crate reads and writes.
pub const PLAN_FORMAT: u32 = 1;

/// A planned manipulation: the torque trajectory and what the planner expects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Format version; must equal [`PLAN_FORMAT`].
    pub format: u32,
    /// The scenario the plan was made for, embedded whole.
    pub scenario: Scenario,
    /// [`scenario_digest`] of `scenario` when the plan was made: a plan whose
    /// embedded scenario was edited afterwards is rejected.
    pub scenario_digest: String,
    /// Torque step, s: `tau[k]` is held over `[k·dt, (k+1)·dt)`.
    pub dt_s: f64,
    /// State at t = 0 (object and hand at rest in the initial grasp).
    pub initial_state: State,
    /// Joint torques, one row of `nθ` values (N·m) per step, all joints of all
    /// fingers in finger order.
    pub tau: Vec<Vec<f64>>,
    /// The contact-mode segments, in time order, covering `[0, duration]`.
    pub segments: Vec<Segment>,
    /// Planned states, sampled every few steps (always including t = 0 and
    /// the end).
    pub states: Vec<PlannedSample>,
    /// Value of the cost (31) for this plan.
    pub cost: Cost,
    /// Seed of the planner's random choices.
    pub seed: u64,
    /// What produced the plan (`wholearm <version> plan --sequence …`).
    pub generator: String,
    /// The initial grasp and its margins, when the planner searched for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_grasp: Option<InitialGraspReport>,
    /// Extra, planner-specific outputs (the search graph, other sequences,
    /// failure counts); the verifier ignores them.
    #[serde(default, skip_serializing_if = "serde_json::Value::is_null")]
    pub search: serde_json::Value,
}

/// A full state of object and hand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct State {
    /// Object pose `(x m, z m, φ rad)`.
    pub object: [f64; 3],
    /// Object velocity `(ẋ, ż, φ̇)` in m/s, m/s, rad/s.
    pub object_velocity: [f64; 3],
    /// Joint angles (relative), rad.
    pub joint_angles_rad: Vec<f64>,
    /// Joint velocities, rad/s.
    pub joint_velocities_rad_s: Vec<f64>,
}

/// One contact-mode segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Start, s.
    pub t0_s: f64,
    /// End, s.
    pub t1_s: f64,
    /// The mode label, e.g. `R1R2` or `S1R2` (see the README for the syntax).
    pub mode: String,
}

/// A planned state at a time, with the planned contact forces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedSample {
    /// Time, s.
    pub t_s: f64,
    /// The state at `t_s`.
    pub state: State,
    /// Planned object acceleration `(ẍ, z̈, φ̈)` during the step from `t_s`.
    pub object_acceleration: [f64; 3],
    /// Planned joint accelerations during the step from `t_s`, rad/s².
    pub joint_accelerations_rad_s2: Vec<f64>,
    /// Contact forces applied to the object during the step starting at `t_s`.
    pub contacts: Vec<PlannedContact>,
}

/// A planned contact and its force on the object, in its `N, T` frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedContact {
    /// Finger index, 0-based.
    pub finger: usize,
    /// Link index, 0-based.
    pub link: usize,
    /// `"R"` rolling or `"S"` sliding.
    pub mode: String,
    /// Normal force on the object, N.
    pub f_n: f64,
    /// Tangential force on the object along `T`, N.
    pub f_t: f64,
    /// Contact point on the object, world frame `(x, z)`, m.
    pub point_m: [f64; 2],
}

/// The plan's cost (31).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cost {
    /// Integrand `P`: `tau_squared` (τᵀτ) or `abs_power` (|τᵀθ̇|).
    pub kind: String,
    /// `Σ P·dt` over the plan.
    pub value: f64,
}

/// How the initial grasp was chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialGraspReport {
    /// The criterion used to pick among the candidates.
    pub criterion: String,
    /// Number of candidate grasps that passed every check.
    pub candidates: usize,
    /// Joint angles chosen, degrees.
    pub joint_angles_deg: Vec<f64>,
    /// Contact position along each contact link from its joint, m.
    pub contact_positions_m: Vec<f64>,
    /// Friction margin of the static grasp: `1 − max_i |f_T|/(μ f_N)`.
    pub friction_margin: f64,
}

/// A digest of a scenario: FNV-1a (64 bit) of its JSON serialisation, as 16
/// hex digits. Not cryptographic: it detects edits and mix-ups, not forgery.
pub fn scenario_digest(scenario: &Scenario) -> String {
    let text = serde_json::to_string(scenario).expect("scenarios serialise");
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

impl Plan {
    /// Parse a plan and check it against its embedded scenario: shapes of
    /// every array, finite numbers, a torque row per step.
    pub fn from_json(text: &str) -> Result<Self, FieldError> {
        let plan: Plan = parse_json(text)?;
        plan.validate()?;
        Ok(plan)
    }

    /// Check the plan's consistency with its scenario.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.format != PLAN_FORMAT {
            return Err(FieldError::new(
                "format",
                format!(
                    "unsupported plan format {} (this build reads {PLAN_FORMAT})",
                    self.format
                ),
            ));
        }
        self.scenario
            .validate()
            .map_err(|e| FieldError::new(format!("scenario.{}", e.field), e.reason))?;
        if self.scenario_digest != scenario_digest(&self.scenario) {
            return Err(FieldError::new(
                "scenario_digest",
                "does not match the embedded scenario: it was edited after planning, or the plan belongs to another scenario",
            ));
        }
        positive("dt_s", self.dt_s)?;
        let n = self.scenario.n_joints();
        let s = &self.initial_state;
        for (i, v) in s.object.iter().chain(&s.object_velocity).enumerate() {
            finite(&format!("initial_state.object[{i}]"), *v)?;
        }
        for (name, v) in [
            ("initial_state.joint_angles_rad", &s.joint_angles_rad),
            ("initial_state.joint_velocities_rad_s", &s.joint_velocities_rad_s),
        ] {
            if v.len() != n {
                return Err(FieldError::new(
                    name,
                    format!("has {} values, the hand has {n} joints", v.len()),
                ));
            }
            for (j, x) in v.iter().enumerate() {
                finite(&format!("{name}[{j}]"), *x)?;
            }
        }
        let steps = (self.scenario.task.duration_s / self.dt_s).round() as usize;
        if self.tau.len() != steps {
            return Err(FieldError::new(
                "tau",
                format!("has {} rows, the task needs {steps} (duration / dt_s)", self.tau.len()),
            ));
        }
        for (k, row) in self.tau.iter().enumerate() {
            if row.len() != n {
                return Err(FieldError::new(
                    format!("tau[{k}]"),
                    format!("has {} torques, the hand has {n} joints", row.len()),
                ));
            }
            // The field's name is formatted only for a value that fails.
            if let Some(j) = row.iter().position(|x| !x.is_finite()) {
                finite(&format!("tau[{k}][{j}]"), row[j])?;
            }
        }
        Ok(())
    }
}
