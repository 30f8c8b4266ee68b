//! `wholearm-verify`: the independent physics referee of wholearm plans.
//!
//! It owns the file formats ([`scenario`], [`plan`]) so that the planner
//! crate depends on it and never the reverse, and it computes its own
//! geometry, dynamics and contact forces: it shares no kinematics, dynamics or
//! contact code with the planner (DESIGN.md, "Independence rule").
#![warn(missing_docs)]
#![allow(non_snake_case)]

pub mod contact;
pub mod forward;
pub mod jet;
pub mod lemke;
pub mod plan;
pub mod pmatrix;
pub mod reference;
pub mod scenario;
pub mod verifier;
pub mod world;

pub use forward::{ForwardOptions, InstantResult, forward_instant};
pub use verifier::{ModeSpan, Trajectory, VerifyReport, VerifySettings, rollout, rollout_with_feedback, verify_plan};
