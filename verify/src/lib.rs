//! `wholearm-verify`: the independent physics referee of wholearm plans.
//!
//! It reads the file formats of `wholearm-formats` (the only crate it shares
//! with the planner) and computes its own geometry, dynamics, contact forces,
//! LCP and P-matrix test: it shares no kinematics, dynamics, contact or
//! condition code with the planner (DESIGN.md, "Independence rule").
//!
//! Where each equation of the paper is computed (the readable function; the
//! step's fast path beside it is checked against it in `tests/equations.rs`):
//!
//! | paper | function |
//! |---|---|
//! | (12), (13) motion equations | [`world::Model::equations_of_motion`] (`Mo`, `go`: [`world::Model::object_mass`], [`world::Model::object_gravity`]; `Ma`, `ga`: [`world::Model::hand_dynamics`]); fast: stage 1 of [`forward::Forward::instant`] |
//! | (9)–(11) sliding friction `f_T = −μσ f_N` | [`forward::LcpKind::Slide`] in [`forward::contact_lcp`] |
//! | (15) relative velocity, (19) sliding velocity | [`contact::relative_velocity`], filled into [`contact::ContactFrame`] by [`contact::contact_frame`] |
//! | (16)–(18) contact constraints of a mode | [`forward::mode_matrices`] (`G_A`, `J_A`, `G_Aμ`, `J_Aμ`) |
//! | (20) acceleration kinematics | [`contact::relative_acceleration`]; `Ġᵀq̇ − J̇θ̇` = [`contact::ContactFrame::b_N`] (jets) |
//! | (21) `A` | [`forward::a_matrix`]; fast: [`forward::a_matrix_from_delassus`] |
//! | contact LCP (the verifier's forward problem) | [`forward::contact_lcp`]; fast: stage 4 of [`forward::Forward::instant`]; solved by [`lemke::Lemke::solve`] |
//! | (28) `A` a P-matrix | [`pmatrix::pmatrix_exhaustive`]; fast: [`pmatrix::pmatrix_certified`] |
#![warn(missing_docs)]
#![allow(non_snake_case)]

pub mod contact;
pub mod forward;
pub mod jet;
pub mod lemke;
pub mod mode_verdict;
pub mod monte_carlo;
pub mod pmatrix;
pub mod saturation;
pub mod verifier;
pub mod world;
pub mod world_sampling;

pub use forward::{ForwardOptions, InstantResult, forward_instant};
pub use verifier::{
    ModeSpan, Trajectory, VerifyFailure, VerifyReport, VerifySettings, judge, rollout, rollout_with_feedback,
    rollout_with_state_feedback, verify_plan,
};
