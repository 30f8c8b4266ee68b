//! The interface of a closed-loop controller that executes a plan (issue 13).
//!
//! The verifier rolls a plan out in a "true" world and, at every step, asks a
//! [`Controller`] for the joint torques from what a robot would measure. The
//! planner implements it (the controller is the planner's model:
//! `wholearm_planner::controller`); the CLI plugs that implementation into
//! the verifier, so the verifier depends on nothing of the planner
//! (DESIGN.md, "Independence rule"). This module holds only the contract.

/// What the controller measures at the start of a step.
///
/// The object's pose comes from a pose sensor (a camera, say) and carries its
/// measurement noise; its velocity is not measured (a controller estimates
/// it). The joints are measured by encoders, taken as exact.
#[derive(Debug, Clone, Copy)]
pub struct Measurement<'a> {
    /// Step index `k` of the plan (`t = k·dt`).
    pub step: usize,
    /// Time, s.
    pub t_s: f64,
    /// Measured object pose `(x m, z m, φ rad)`.
    pub object_pose: [f64; 3],
    /// Joint angles (relative), rad; length `nθ`.
    pub joint_angles_rad: &'a [f64],
    /// Joint velocities, rad/s; length `nθ`.
    pub joint_velocities_rad_s: &'a [f64],
}

/// A closed-loop controller executing a plan, one call per step.
pub trait Controller {
    /// The torque command (N·m, length `nθ`) into `tau` at the step of
    /// `measured`, given the plan's feed-forward row `feedforward` (length
    /// `nθ`) for that step. Called once per step, in time order, from the
    /// plan's first step.
    fn torque(&mut self, measured: &Measurement<'_>, feedforward: &[f64], tau: &mut [f64]);
}
