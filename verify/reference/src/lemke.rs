//! The verifier's forward dynamics with optional joint PD tracking.
//!
//! [`lemke_rollout`] is the verifier's own rollout
//! ([`wholearm_verify::verifier::rollout_with_feedback`]) with the PD torque of
//! [`Tracking`], evaluated at the start of every substep, added to the plan's
//! feed-forward row. Without tracking it is `rollout` itself.

use wholearm_formats::plan::Plan;
use wholearm_verify::verifier::{Trajectory, VerifySettings, rollout_with_feedback};

use super::tracking::{JointReference, Tracking};

/// Roll out `plan`'s torques through the verifier's forward dynamics, open
/// loop (`tracking: None`, identical to [`wholearm_verify::verifier::rollout`]) or with
/// PD tracking of the planned joint trajectory. Precondition: `plan` validated.
pub fn lemke_rollout(plan: &Plan, settings: &VerifySettings, tracking: Option<&Tracking>) -> Trajectory {
    let reference = tracking.map(|_| JointReference::new(plan));
    let mut feedback = |t: f64, th: &[f64], thd: &[f64], tau: &mut [f64]| {
        if let (Some(gains), Some(r)) = (tracking, &reference) {
            gains.add_pd(r, t, th, thd, tau);
        }
    };
    rollout_with_feedback(
        &plan.scenario,
        &plan.initial_state,
        &plan.tau,
        plan.dt_s,
        settings,
        &mut feedback,
    )
}
