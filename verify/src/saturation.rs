//! Actuator limits: the applied joint torque saturates at the scenario's
//! optional per-joint `max_torque_n_m` (`τ_applied = clamp(τ_commanded, −max,
//! max)`), and what the saturation did is recorded per joint. Used by the
//! verifier's rollouts (open loop, with feedback, in sampled worlds) and by
//! the rapier replay alike.

use serde::Serialize;

use wholearm_formats::scenario::Scenario;

/// What the torque limit of one joint did over a rollout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointSaturation {
    /// The joint of link F.L, 1-based: `joint F.L`.
    pub joint: String,
    /// The limit, N·m.
    pub max_torque_n_m: f64,
    /// Largest `|τ_commanded| / max` over the rollout (above 1: saturated).
    pub peak_ratio: f64,
    /// Fraction of the (sub)steps at which `|τ_commanded| > max`.
    pub saturated_fraction: f64,
}

/// The torque limits of a hand and the running record of a rollout.
#[derive(Debug, Clone)]
pub struct TorqueLimits {
    /// `(joint index, name, max)` of every limited joint, N·m.
    limited: Vec<(usize, String, f64)>,
    /// Largest `|τ_commanded| / max` so far, per limited joint.
    peak: Vec<f64>,
    /// Saturated (sub)steps so far, per limited joint.
    saturated: Vec<usize>,
    /// (Sub)steps applied so far.
    steps: usize,
}

impl TorqueLimits {
    /// The limits of `scenario`'s joints (flat over fingers, then links).
    pub fn new(scenario: &Scenario) -> Self {
        let limited: Vec<(usize, String, f64)> = scenario
            .fingers
            .iter()
            .enumerate()
            .flat_map(|(f, finger)| {
                finger
                    .links
                    .iter()
                    .enumerate()
                    .map(move |(l, link)| (format!("joint {}.{}", f + 1, l + 1), link.max_torque_n_m))
            })
            .enumerate()
            .filter_map(|(j, (name, max))| max.map(|m| (j, name, m)))
            .collect();
        TorqueLimits {
            peak: vec![0.0; limited.len()],
            saturated: vec![0; limited.len()],
            limited,
            steps: 0,
        }
    }

    /// Whether any joint is limited.
    pub fn any(&self) -> bool {
        !self.limited.is_empty()
    }

    /// Clamp the commanded torques `tau` (`nθ`, N·m) in place to the limits
    /// and record the (sub)step. Without limits nothing changes.
    pub fn apply(&mut self, tau: &mut [f64]) {
        if self.limited.is_empty() {
            return;
        }
        self.steps += 1;
        for (i, &(j, _, max)) in self.limited.iter().enumerate() {
            let Some(t) = tau.get_mut(j) else { continue };
            let ratio = t.abs() / max;
            self.peak[i] = self.peak[i].max(ratio);
            if ratio > 1.0 {
                self.saturated[i] += 1;
                *t = t.clamp(-max, max);
            }
        }
    }

    /// The record per limited joint (empty without limits).
    pub fn report(&self) -> Vec<JointSaturation> {
        let steps = self.steps.max(1) as f64;
        self.limited
            .iter()
            .zip(self.peak.iter().zip(&self.saturated))
            .map(|((_, name, max), (&peak, &sat))| JointSaturation {
                joint: name.clone(),
                max_torque_n_m: *max,
                peak_ratio: peak,
                saturated_fraction: sat as f64 / steps,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torques_clamp_at_the_limit_and_the_record_counts_saturated_steps() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/paper_2002.json")).unwrap();
        let mut scenario: Scenario = serde_json::from_str(&text).unwrap();
        scenario.fingers[1].links[0].max_torque_n_m = Some(2.0);
        let mut lim = TorqueLimits::new(&scenario);
        assert!(lim.any());
        let mut tau = [5.0, 5.0, -3.0, 1.0];
        lim.apply(&mut tau);
        assert_eq!(tau, [5.0, 5.0, -2.0, 1.0], "only joint 2.1 (index 2) is limited");
        let mut tau = [0.0, 0.0, 1.0, 0.0];
        lim.apply(&mut tau);
        assert_eq!(tau[2], 1.0);
        let r = lim.report();
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].joint, "joint 2.1");
        assert_eq!(r[0].peak_ratio, 1.5);
        assert_eq!(r[0].saturated_fraction, 0.5);
    }

    #[test]
    fn without_limits_nothing_changes_and_nothing_is_reported() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/paper_2002.json")).unwrap();
        let scenario: Scenario = serde_json::from_str(&text).unwrap();
        let mut lim = TorqueLimits::new(&scenario);
        let mut tau = [1e9, -1e9, 0.5, 0.0];
        lim.apply(&mut tau);
        assert_eq!(tau, [1e9, -1e9, 0.5, 0.0]);
        assert!(lim.report().is_empty());
    }
}
