//! `wholearm`: the command line's library half — the renderer (SVG
//! snapshots, transition graph, plotters plots, the self-contained viewer)
//! the speed figures of `wholearm bench`, the sweeps of `wholearm sweep`,
//! the MuJoCo export ([`mjcf`]) and the CLI's stages as library calls
//! ([`pipeline`], for the Python package). It joins the planner
//! (`wholearm-planner`), the verifier (`wholearm-verify`) and the rapier
//! reference (`wholearm-reference`); the binary `src/main.rs` adds the CLI
//! (reading files, printing, exit codes). The libraries do no I/O.
#![warn(missing_docs)]
#![allow(non_snake_case)]

pub mod bench;
pub mod explain;
pub mod mjcf;
pub mod pipeline;
pub mod render;
pub mod robust;
pub mod series;
pub mod sweep;
