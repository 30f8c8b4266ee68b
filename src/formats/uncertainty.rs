//! The declared uncertainty of a scenario: how far the true world may differ
//! from the model the plan was made for (issue 13).
//!
//! The optional `uncertainty` block of a scenario. Without it a scenario
//! means the exact model: a plan is made and verified for that model alone.
//! With it, the planner makes its conditions hold over the set
//! (`wholearm plan`) and `wholearm verify --monte-carlo N` samples true
//! worlds from it.
//!
//! Two kinds of field:
//! - **bounds of a set** (relative parameter errors, the actuation delay, the
//!   initial pose error): a true world lies anywhere inside; the Monte Carlo
//!   sampler draws uniformly from the set (each relative factor uniform in
//!   `[1 − r, 1 + r]`, the delay uniform in `[0, d]`, the initial position
//!   error uniform in the disk of that radius, the angle error uniform in
//!   `±` the bound);
//! - **noise levels** (torque noise, measurement noise): standard deviations
//!   of zero-mean Gaussian noise drawn afresh at every step.

use serde::{Deserialize, Serialize};

use crate::scenario::{FieldError, finite};

/// The declared uncertainty. Every field has a documented default (in
/// brackets); [`Uncertainty::zero`] is the exact model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Uncertainty {
    /// Relative error of the object's mass: the true mass lies in
    /// `m·[1 − r, 1 + r]` [0.05]. In `[0, 1)`.
    pub object_mass_rel: f64,
    /// Relative error of the object's moment of inertia [0.10]. In `[0, 1)`.
    pub object_inertia_rel: f64,
    /// Relative error of the friction coefficient μ: the true μ lies in
    /// `μ·[1 − r, 1 + r]` [0.20]. In `[0, 1)`.
    pub friction_rel: f64,
    /// Relative error of every link's mass (each link its own factor; the
    /// link's inertia scales with it: the same shape, another density) [0.05].
    /// In `[0, 1)`.
    pub link_mass_rel: f64,
    /// Torque noise: standard deviation of the noise added to joint `j`'s
    /// torque at every step, relative to that joint's RMS planned torque
    /// [0.01]. `≥ 0`.
    pub torque_noise_rel: f64,
    /// Largest actuation delay: a command reaches the joints up to this late,
    /// s [0.001]. `≥ 0`, shorter than the task.
    pub actuation_delay_s: f64,
    /// Largest error of the object's initial position (distance from the
    /// planned start; the fingers close on the object where it really is),
    /// m [0.001]. `≥ 0`.
    pub initial_position_error_m: f64,
    /// Largest error of the object's initial angle, degrees [0.5]. `≥ 0`.
    pub initial_angle_error_deg: f64,
    /// Measurement noise of the object's position: standard deviation per
    /// coordinate and per step, m [0.0002]. `≥ 0`.
    pub measurement_position_noise_m: f64,
    /// Measurement noise of the object's angle: standard deviation per step,
    /// degrees [0.1]. `≥ 0`.
    pub measurement_angle_noise_deg: f64,
}

impl Default for Uncertainty {
    fn default() -> Self {
        Self {
            object_mass_rel: 0.05,
            object_inertia_rel: 0.10,
            friction_rel: 0.20,
            link_mass_rel: 0.05,
            torque_noise_rel: 0.01,
            actuation_delay_s: 0.001,
            initial_position_error_m: 0.001,
            initial_angle_error_deg: 0.5,
            measurement_position_noise_m: 0.0002,
            measurement_angle_noise_deg: 0.1,
        }
    }
}

impl Uncertainty {
    /// No uncertainty at all: the exact model (every field 0).
    pub fn zero() -> Self {
        Self {
            object_mass_rel: 0.0,
            object_inertia_rel: 0.0,
            friction_rel: 0.0,
            link_mass_rel: 0.0,
            torque_noise_rel: 0.0,
            actuation_delay_s: 0.0,
            initial_position_error_m: 0.0,
            initial_angle_error_deg: 0.0,
            measurement_position_noise_m: 0.0,
            measurement_angle_noise_deg: 0.0,
        }
    }

    /// Whether every field is 0 (the set is the nominal point).
    pub fn is_zero(&self) -> bool {
        *self == Self::zero()
    }

    /// The smallest friction coefficient in the set, `μ (1 − friction_rel)`.
    pub fn min_friction(&self, mu: f64) -> f64 {
        mu * (1.0 - self.friction_rel)
    }

    /// The largest friction coefficient in the set, `μ (1 + friction_rel)`.
    pub fn max_friction(&self, mu: f64) -> f64 {
        mu * (1.0 + self.friction_rel)
    }

    /// Check every field (`prefix` is the block's JSON path, `uncertainty`);
    /// `duration_s` is the task's.
    pub fn validate(&self, prefix: &str, duration_s: f64) -> Result<(), FieldError> {
        for (name, v) in [
            ("object_mass_rel", self.object_mass_rel),
            ("object_inertia_rel", self.object_inertia_rel),
            ("friction_rel", self.friction_rel),
            ("link_mass_rel", self.link_mass_rel),
        ] {
            let field = format!("{prefix}.{name}");
            finite(&field, v)?;
            if !(0.0..1.0).contains(&v) {
                return Err(FieldError::new(
                    field,
                    format!(
                        "must lie in [0, 1) (a relative error; 1 or more allows a zero or negative value), got {v}"
                    ),
                ));
            }
        }
        for (name, v) in [
            ("torque_noise_rel", self.torque_noise_rel),
            ("actuation_delay_s", self.actuation_delay_s),
            ("initial_position_error_m", self.initial_position_error_m),
            ("initial_angle_error_deg", self.initial_angle_error_deg),
            ("measurement_position_noise_m", self.measurement_position_noise_m),
            ("measurement_angle_noise_deg", self.measurement_angle_noise_deg),
        ] {
            let field = format!("{prefix}.{name}");
            finite(&field, v)?;
            if v < 0.0 {
                return Err(FieldError::new(field, format!("must be >= 0, got {v}")));
            }
        }
        if self.actuation_delay_s >= duration_s {
            return Err(FieldError::new(
                format!("{prefix}.actuation_delay_s"),
                format!("must be shorter than task.duration_s ({duration_s} s)"),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_documented_values_and_valid() {
        let u = Uncertainty::default();
        assert_eq!(u.object_mass_rel, 0.05);
        assert_eq!(u.friction_rel, 0.20);
        assert_eq!(u.actuation_delay_s, 0.001);
        assert!(u.validate("uncertainty", 2.0).is_ok());
        assert!(Uncertainty::zero().is_zero());
        assert!(!u.is_zero());
    }

    #[test]
    fn bad_fields_are_named() {
        let check = |u: Uncertainty, field: &str| assert_eq!(u.validate("uncertainty", 2.0).unwrap_err().field, field);
        let d = Uncertainty::default;
        check(
            Uncertainty {
                friction_rel: 1.0,
                ..d()
            },
            "uncertainty.friction_rel",
        );
        check(
            Uncertainty {
                measurement_angle_noise_deg: -0.1,
                ..d()
            },
            "uncertainty.measurement_angle_noise_deg",
        );
        check(
            Uncertainty {
                object_mass_rel: f64::NAN,
                ..d()
            },
            "uncertainty.object_mass_rel",
        );
        check(
            Uncertainty {
                actuation_delay_s: 3.0,
                ..d()
            },
            "uncertainty.actuation_delay_s",
        );
    }
}
