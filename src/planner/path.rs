//! Nominal object paths off the straight line (issue 15; the paper's
//! future work, "generating a nominal object trajectory by a randomized
//! approach", section 6).
//!
//! The search of section 4.2 samples switching times along one nominal
//! trajectory `q̃(t)`; the scenario's is straight from start to goal, or
//! runs through the via-poses it gives (`task.via_poses`). When no complete
//! sequence is found along it, the planner tries paths through random
//! via-poses ([`generated_path`]): one or two via-poses at random times in
//! the middle of the task, each the scenario's own path's pose at that time
//! plus a random offset (position uniform in `±POSITION_SPREAD · b`, `b` the
//! object's smaller semi-axis; angle uniform in `±ANGLE_SPREAD_DEG`). The
//! path between the knots is [`crate::trajectory::NominalTrajectory`]'s
//! (minimum-jerk pieces) and each segment follows it
//! ([`crate::trajectory::RestToRest`]).
//!
//! Every draw is seeded: path `i` uses the seed's ChaCha8 stream
//! [`PATH_STREAM`]` + i`, apart from the streams of the transition graphs
//! (one per initial grasp rank), so the paths and everything planned along
//! them are the same for a seed at any thread count.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wholearm_formats::scenario::{Scenario, ViaPose};

use crate::trajectory::NominalTrajectory;

/// First ChaCha8 stream of the generated paths (the graphs use streams
/// `0..grasp_candidates`).
pub const PATH_STREAM: u64 = 1 << 32;

/// Half-width of a via-pose's position offset, in units of the object's
/// smaller semi-axis.
pub const POSITION_SPREAD: f64 = 0.5;

/// Half-width of a via-pose's angle offset, degrees.
pub const ANGLE_SPREAD_DEG: f64 = 20.0;

/// Via-pose times are drawn in `[TIME_MARGIN, 1 − TIME_MARGIN] · t_goal`.
pub const TIME_MARGIN: f64 = 0.15;

/// Draws of a path before giving up on it (a draw is rejected when a
/// via-pose would put the object into the palm).
pub const DRAWS: usize = 32;

/// The scenario with its nominal path through `via` instead of its own
/// via-poses (everything else unchanged).
pub fn with_via_poses(scenario: &Scenario, via: &[ViaPose]) -> Scenario {
    let mut s = scenario.clone();
    s.task.via_poses = via.to_vec();
    s
}

/// The `index`-th generated path (`index ≥ 1`) of `scenario`: one or two
/// via-poses around the scenario's own path (module doc), their times on
/// the step grid. Empty when no draw of [`DRAWS`] keeps the object clear
/// of the palm.
pub fn generated_path(scenario: &Scenario, index: usize) -> Vec<ViaPose> {
    let own = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let mut rng = ChaCha8Rng::seed_from_u64(scenario.planner.seed);
    rng.set_stream(PATH_STREAM + index as u64);
    let dt = scenario.planner.dt_s;
    let n_steps = scenario.n_steps();
    let (a, b) = scenario.object.shape.semi_axes();
    let spread = POSITION_SPREAD * a.min(b);
    let k_lo = ((TIME_MARGIN * n_steps as f64).round() as usize).max(1);
    let k_hi = (((1.0 - TIME_MARGIN) * n_steps as f64).round() as usize).clamp(k_lo, n_steps - 1);
    for _ in 0..DRAWS {
        let count = rng.random_range(1..=2usize);
        let mut steps: Vec<usize> = (0..count).map(|_| rng.random_range(k_lo..=k_hi)).collect();
        steps.sort_unstable();
        steps.dedup();
        let via: Vec<ViaPose> = steps
            .iter()
            .map(|&k| {
                let t = k as f64 * dt;
                let q = own.at(t);
                let dx = rng.random_range(-spread..=spread);
                let dz = rng.random_range(-spread..=spread);
                let dphi = rng.random_range(-ANGLE_SPREAD_DEG..=ANGLE_SPREAD_DEG).to_radians();
                ViaPose::from_q(t, [q[0] + dx, q[1] + dz, q[2] + dphi])
            })
            .collect();
        if with_via_poses(scenario, &via).validate().is_ok() {
            return via;
        }
    }
    Vec::new()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_paths_are_seeded_valid_and_distinct() {
        let scenario = Scenario::paper();
        let paths: Vec<Vec<ViaPose>> = (1..=6).map(|i| generated_path(&scenario, i)).collect();
        for (i, p) in paths.iter().enumerate() {
            assert!(!p.is_empty() && p.len() <= 2, "path {}: {p:?}", i + 1);
            assert_eq!(
                *p,
                generated_path(&scenario, i + 1),
                "the same seed gives the same path"
            );
            with_via_poses(&scenario, p)
                .validate()
                .expect("a generated path is a valid scenario");
            for v in p {
                let k = v.t_s / scenario.planner.dt_s;
                assert!((k - k.round()).abs() < 1e-9, "via time {} off the step grid", v.t_s);
            }
        }
        assert!(paths.windows(2).all(|w| w[0] != w[1]), "paths differ");
        let mut other = scenario.clone();
        other.planner.seed = 2;
        assert_ne!(generated_path(&other, 1), paths[0], "another seed, another path");
    }
}
