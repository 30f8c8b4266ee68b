//! wholearm: planner for whole-arm grasps with switching contact modes.
#![warn(missing_docs)]
#![allow(non_snake_case)]
