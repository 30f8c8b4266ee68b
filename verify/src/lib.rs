//! `wholearm-verify`: the independent physics referee of wholearm plans.
//!
//! It reads the file formats of `wholearm-formats` (the only crate it shares
//! with the planner) and computes its own geometry, dynamics, contact forces,
//! LCP and P-matrix test: it shares no kinematics, dynamics, contact or
//! condition code with the planner (DESIGN.md, "Independence rule").
#![warn(missing_docs)]
#![allow(non_snake_case)]

pub mod contact;
pub mod forward;
pub mod jet;
pub mod lemke;
pub mod monte_carlo;
pub mod pmatrix;
pub mod verifier;
pub mod world;
pub mod world_sampling;

pub use forward::{ForwardOptions, InstantResult, forward_instant};
pub use verifier::{
    ModeSpan, Trajectory, VerifyReport, VerifySettings, judge, rollout, rollout_with_feedback,
    rollout_with_state_feedback, verify_plan,
};
