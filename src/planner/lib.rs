//! `wholearm-planner`: the planner for whole-arm grasps with switching
//! contact modes (Yashima & Yamaguchi).
//!
//! Modules follow the paper: [`model`] the hand and object, (12), (13);
//! [`geometry`] contact kinematics (15)–(20); [`contact_mode`] modes and
//! (22), (23); [`grasp`] `G_A, J_A`, `A` of (21) and (24)–(28); [`pmatrix`]
//! the planner's own P-matrix test for (28); [`inverse`] the inverse problem
//! of one instant and of one segment, (33); [`force_qp`] and [`dense_qp`]
//! the force QP (32); [`geometry_check`] a state's admissibility;
//! [`trajectory`] (29), (30); [`initial_grasp`]; [`sequence`] running a
//! given segment sequence into a plan file; [`planner`] the randomized
//! subgoal search (section 4.2) and the selection (31); [`pipeline`]
//! scenario to plan file, the one path of `plan`, `bench`, `sweep` and the tests;
//! [`refine`] the local refinement of the selected sequence after the search;
//! [`actuator`] the joints' torque limits as constraints of (32)/(13);
//! [`palm`] the palm as a contact body and the support at a goal on it.
//!
//! Where each equation is computed (the readable function; its fast path,
//! if any, sits beside it with a property test that the two agree):
//!
//! | eq. | what | function |
//! |---|---|---|
//! | (12) | object dynamics, `Mo q̈ = G_Aμ f_A + go` | [`model::Model::required_contact_wrench`] |
//! | (13) | hand dynamics, `τ = Ma θ̈ + J_Aμᵀ f_A + ga` | [`model::joint_torques`], [`model::Model::mass_matrix`], [`model::Model::bias_torques`] |
//! | (14) | friction constraints | the rows of [`force_qp::contact_forces`] |
//! | (15) | relative contact velocity | [`geometry::contact_velocity`] |
//! | (16), (17) | constrained directions of sliding / rolling contacts | [`grasp::grasp_matrices`] |
//! | (18) | `G_A`, `J_A` | [`grasp::grasp_matrices`] |
//! | (19) | sliding velocity `v_T` | [`geometry::ContactKinematics::v_t`], [`inverse`]'s sliding directions |
//! | (20) | acceleration constraint | [`grasp::acceleration_constraint_residual`]; velocity products in [`geometry::contact_kinematics`] |
//! | (21) | the LCP matrix `A` | [`grasp::a_matrix`] |
//! | (22), (23) | contact counts | [`contact_mode::counts_allowed`], [`contact_mode::allowed_modes`] |
//! | (24)–(27) | rank conditions | [`grasp::relative_singular_value`], in [`grasp::check_conditions`] |
//! | (28) | `A` a P-matrix | [`pmatrix::pmatrix_test`] |
//! | (29), (30) | rest-to-rest segments | [`trajectory::RestToRest`], [`inverse::SegmentProblem::object_acceleration`] |
//! | (31) | cost | [`inverse::cost_integrand`], summed in [`planner::plan`] |
//! | (32) | force QP | [`force_qp::contact_forces`] |
//! | (33) | joint accelerations by pseudo-inverse | [`inverse::joint_accelerations`] |
//!
//! Naming: the plain name is the equation as written; `_fast` is the
//! planner's hot path for the same numbers (to round-off, or bit for bit
//! where its doc says so); `_into` writes the same numbers into reused
//! buffers; `_at` takes the instant's [`model::Frames`] (or the object's
//! centre and axis) instead of the pose, with bit-identical results.
//!
//! It reads and writes the file formats of `wholearm-formats` and depends on
//! nothing of the verifier: the verifier judges its plans with its own
//! kinematics, dynamics, contact and P-matrix code (DESIGN.md,
//! "Independence rule").
#![warn(missing_docs)]
#![allow(non_snake_case)]

pub mod actuator;
pub mod contact_mode;
pub mod controller;
pub mod dense_qp;
pub mod dual;
pub mod force_qp;
pub mod geometry;
pub mod geometry_check;
pub mod grasp;
pub mod initial_grasp;
pub mod inverse;
pub mod model;
pub mod palm;
pub mod path;
pub mod pipeline;
pub mod planner;
pub mod pmatrix;
pub mod refine;
pub mod robust;
pub mod sequence;
pub mod trajectory;

#[cfg(test)]
mod fast_paths;
#[cfg(test)]
mod test_rng;
