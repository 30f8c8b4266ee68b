//! `wholearm-planner`: the planner for whole-arm grasps with switching
//! contact modes (Yashima & Yamaguchi).
//!
//! Modules follow the paper: [`model`] (12), (13); [`geometry`] contact
//! kinematics (15)–(20); [`contact_mode`] modes and (22), (23); [`grasp`]
//! `G_A, J_A`, `A` of (21) and (24)–(28); [`pmatrix`] the planner's own
//! P-matrix test for (28); [`inverse`] the inverse problem (32), (33);
//! [`trajectory`] (29), (30); [`initial_grasp`]; [`sequence`] running a given
//! segment sequence into a plan file; [`planner`] the randomized subgoal
//! search (section 4.2) and the selection (31).
//!
//! It reads and writes the file formats of `wholearm-formats` and depends on
//! nothing of the verifier: the verifier judges its plans with its own
//! kinematics, dynamics, contact and P-matrix code (DESIGN.md,
//! "Independence rule").
#![warn(missing_docs)]
#![allow(non_snake_case)]

pub mod contact_mode;
pub mod dense_qp;
pub mod dual;
pub mod force_qp;
pub mod geometry;
pub mod geometry_check;
pub mod grasp;
pub mod initial_grasp;
pub mod inverse;
pub mod model;
pub mod planner;
pub mod pmatrix;
pub mod sequence;
pub mod trajectory;

#[cfg(test)]
mod fast_paths;
