//! `wholearm-formats`: the contract between the planner and the verifier.
//!
//! The scenario ([`scenario`]) and plan ([`plan`]) file formats with the
//! plan's search block ([`search`]), parsed then validated once (errors name
//! the JSON path), and the vocabulary both sides share: contact-mode labels
//! ([`mode`]). No kinematics, dynamics, contact or condition code lives
//! here: the planner (`wholearm-planner`) and the verifier
//! (`wholearm-verify`) each depend on this crate and on nothing of the other
//! (DESIGN.md, "Independence rule").
#![warn(missing_docs)]

pub mod control;
pub mod mode;
pub mod plan;
pub mod scenario;
pub mod search;
pub mod uncertainty;
