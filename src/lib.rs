//! wholearm: planner for whole-arm grasps with switching contact modes.
#![warn(missing_docs)]
#![allow(non_snake_case)]
//!
//! Modules follow the paper (Yashima & Yamaguchi): [`model`] (12), (13);
//! [`geometry`] contact kinematics (15)–(20); [`contact_mode`] modes and
//! (22), (23); [`grasp`] `G_A, J_A` and (24)–(28); [`inverse`] the inverse
//! problem (32), (33); [`trajectory`] (29), (30); [`initial_grasp`];
//! [`sequence`] running a given segment sequence into a plan file;
//! [`planner`] the randomized subgoal search (section 4.2).

pub mod bench;
pub mod contact_mode;
pub mod dense_qp;
pub mod dual;
pub mod geometry;
pub mod grasp;
pub mod initial_grasp;
pub mod inverse;
pub mod model;
pub mod planner;
pub mod render;
pub mod sequence;
pub mod trajectory;
