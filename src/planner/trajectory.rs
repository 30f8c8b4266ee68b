//! The nominal object trajectory `q̃(t)` and the rest-to-rest segments
//! between its samples (29), (30).

use wholearm_formats::scenario::{Nominal, Task, ViaPose};

/// Minimum-jerk blend `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` on `τ ∈ [0, 1]`, clamped.
pub fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// The blend and its first two derivatives in `τ`: `(s, s′, s″)` of
/// [`min_jerk`], zero derivatives outside `[0, 1]`.
pub fn min_jerk_derivatives(tau: f64) -> (f64, f64, f64) {
    if tau <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    if tau >= 1.0 {
        return (1.0, 0.0, 0.0);
    }
    let t = tau;
    (
        min_jerk(t),
        30.0 * t * t * (1.0 + t * (-2.0 + t)),
        60.0 * t * (1.0 + t * (-3.0 + 2.0 * t)),
    )
}

/// The nominal trajectory from the task's start to its goal, through the
/// task's via-poses (if any).
///
/// Without via-poses it is the straight path, timed by `shape`. With
/// via-poses `(t_i, q_i)` it is one minimum-jerk piece between consecutive
/// knots `(0, start), (t_1, q_1), …, (t_goal, goal)` whatever `shape` says
/// (a constant-speed piece would turn at the knots with a jump in velocity).
#[derive(Debug, Clone, PartialEq)]
pub struct NominalTrajectory {
    /// Start pose `(x, z, φ)`, φ in rad.
    pub start: [f64; 3],
    /// Goal pose.
    pub goal: [f64; 3],
    /// Duration `t_goal`, s.
    pub duration: f64,
    /// Shape of the straight path.
    pub shape: Nominal,
    /// Interior knots `(t, q)`, increasing in `t` inside `(0, duration)`;
    /// empty for the straight path.
    pub via: Vec<(f64, [f64; 3])>,
}

impl NominalTrajectory {
    /// The nominal trajectory of a task (through its `via_poses`).
    pub fn new(task: &Task, shape: Nominal) -> Self {
        Self::through(task, shape, &task.via_poses)
    }

    /// The nominal trajectory from the task's start to its goal through
    /// `via` instead of the task's own via-poses.
    pub fn through(task: &Task, shape: Nominal, via: &[ViaPose]) -> Self {
        Self {
            start: task.start.to_q(),
            goal: task.goal.to_q(),
            duration: task.duration_s,
            shape,
            via: via.iter().map(|v| (v.t_s, v.pose().to_q())).collect(),
        }
    }

    /// Whether the path is the straight line from start to goal.
    pub fn is_straight(&self) -> bool {
        self.via.is_empty()
    }

    /// `q̃(t)`.
    pub fn at(&self, t: f64) -> [f64; 3] {
        if self.via.is_empty() {
            let tau = (t / self.duration).clamp(0.0, 1.0);
            let s = match self.shape {
                Nominal::Linear => tau,
                Nominal::MinJerk => min_jerk(tau),
            };
            return std::array::from_fn(|i| self.start[i] + (self.goal[i] - self.start[i]) * s);
        }
        // The piece [ta, tb] holding t (the last one past the end).
        let i = self.via.partition_point(|&(tv, _)| tv <= t);
        let (ta, qa) = if i == 0 { (0.0, self.start) } else { self.via[i - 1] };
        let (tb, qb) = self.via.get(i).copied().unwrap_or((self.duration, self.goal));
        let s = min_jerk((t - ta) / (tb - ta));
        std::array::from_fn(|k| qa[k] + (qb[k] - qa[k]) * s)
    }
}

/// A rest-to-rest segment from `q̃(t0)` to `q̃(t1)`: boundary values (29)
/// and zero velocity at both ends (30), with the minimum-jerk time law
/// `s(τ)`. On the straight path the pose is blended straight from `q0` to
/// `q1`; on a path through via-poses (`along`) the object follows the path
/// itself, `q(t) = q̃(t0 + (t1 − t0)·s(τ))`, so the segment passes the
/// via-poses it spans instead of cutting their corner.
#[derive(Debug, Clone, Copy)]
pub struct RestToRest<'a> {
    /// Start time, s.
    pub t0: f64,
    /// End time, s.
    pub t1: f64,
    /// Pose at `t0`.
    pub q0: [f64; 3],
    /// Pose at `t1`.
    pub q1: [f64; 3],
    /// The path through via-poses the segment follows; `None`: straight.
    pub along: Option<&'a NominalTrajectory>,
    /// The path times of the end poses, s: `q0 = q̃(u0)`, `q1 = q̃(u1)`
    /// (used on a path through via-poses). They equal `t0`, `t1` except at
    /// a whole-arm touch, whose pose lies a fraction of a step along the
    /// path ([`crate::sequence::SegmentSpec::pose_shift_s`]).
    pub u: [f64; 2],
}

impl<'a> RestToRest<'a> {
    /// The segment of `nominal` over `[t0, t1]`.
    pub fn new(nominal: &'a NominalTrajectory, t0: f64, t1: f64) -> Self {
        Self::between_poses(nominal, t0, t1, [t0, t1])
    }

    /// The segment over `[t0, t1]` from the path's pose at time `u[0]` to
    /// its pose at time `u[1]` (a touch's pose off the step grid).
    pub fn between_poses(nominal: &'a NominalTrajectory, t0: f64, t1: f64, u: [f64; 2]) -> Self {
        Self {
            t0,
            t1,
            q0: nominal.at(u[0]),
            q1: nominal.at(u[1]),
            along: (!nominal.is_straight()).then_some(nominal),
            u,
        }
    }

    /// Pose at `t` (clamped to the segment).
    pub fn at(&self, t: f64) -> [f64; 3] {
        self.blend(min_jerk((t - self.t0) / (self.t1 - self.t0)))
    }

    /// Pose at step `j` of a segment of `n` steps, timed so that the
    /// semi-implicit Euler velocities `(q_j − q_{j−1})/dt` vanish at both
    /// ends: the blend reaches the end pose at step `n − 1` and holds it, so
    /// the object is exactly at rest at the switching times (30).
    pub fn at_step(&self, j: usize, n: usize) -> [f64; 3] {
        if n <= 1 {
            return self.blend(if j == 0 { 0.0 } else { 1.0 });
        }
        self.blend(min_jerk(j.min(n - 1) as f64 / (n - 1) as f64))
    }

    fn blend(&self, s: f64) -> [f64; 3] {
        match self.along {
            None => std::array::from_fn(|i| self.q0[i] + (self.q1[i] - self.q0[i]) * s),
            Some(_) if s <= 0.0 => self.q0,
            Some(_) if s >= 1.0 => self.q1,
            Some(path) => path.at(self.u[0] + (self.u[1] - self.u[0]) * s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discrete_segments_end_exactly_at_rest() {
        let seg = RestToRest {
            t0: 0.0,
            t1: 0.3,
            q0: [0.0, 0.3, 0.2],
            q1: [0.1, 0.2, 0.0],
            along: None,
            u: [0.0, 0.3],
        };
        let n = 300;
        assert_eq!(seg.at_step(0, n), seg.q0);
        assert_eq!(seg.at_step(n, n), seg.q1);
        // Zero discrete velocity on the last step: the pose holds.
        assert_eq!(seg.at_step(n - 1, n), seg.at_step(n, n));
        // Zero velocity after the first step up to the blend's flatness.
        let first = seg.at_step(1, n);
        assert!((first[0] - seg.q0[0]).abs() < 1e-7);
    }

    #[test]
    fn min_jerk_derivatives_match_finite_differences() {
        let h = 1e-6;
        for i in 1..20 {
            let tau = i as f64 / 20.0;
            let (s, d1, d2) = min_jerk_derivatives(tau);
            assert_eq!(s, min_jerk(tau));
            let fd1 = (min_jerk(tau + h) - min_jerk(tau - h)) / (2.0 * h);
            let fd2 = (min_jerk_derivatives(tau + h).1 - min_jerk_derivatives(tau - h).1) / (2.0 * h);
            assert!((d1 - fd1).abs() < 1e-8, "s' at {tau}: {d1} vs {fd1}");
            assert!((d2 - fd2).abs() < 1e-7, "s'' at {tau}: {d2} vs {fd2}");
        }
        assert_eq!(min_jerk_derivatives(0.0), (0.0, 0.0, 0.0));
        assert_eq!(min_jerk_derivatives(1.0), (1.0, 0.0, 0.0));
    }

    #[test]
    fn min_jerk_is_rest_to_rest() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert_eq!(min_jerk(1.0), 1.0);
        // Flat to third order at both ends (zero velocity and acceleration):
        // s(h) = 10h³ − 15h⁴ + 6h⁵ and 1 − s(1 − h) equal it by symmetry.
        for h in [1e-2, 1e-3] {
            let expect = h * h * h * (10.0 - 15.0 * h + 6.0 * h * h);
            assert!((min_jerk(h) - expect).abs() < 1e-15);
            assert!((1.0 - min_jerk(1.0 - h) - expect).abs() < 1e-13);
        }
    }
}
