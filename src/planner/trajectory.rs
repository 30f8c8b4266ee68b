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

    /// The path time at which the path passes the pose that a rest-to-rest
    /// segment between the path's poses at `u[0]` and `u[1]` reaches at
    /// blend fraction `s` ([`RestToRest`]): on a path through via-poses the
    /// segment follows the path, `u0 + (u1 − u0)·s`; on the straight path
    /// the segment blends straight between the two poses, which the path
    /// passes where its own timing law has come the same fraction of the
    /// way from start to goal (inverted by bisection, to round-off).
    pub fn blend_path_time(&self, u: [f64; 2], s: f64) -> f64 {
        if !self.via.is_empty() {
            return u[0] + (u[1] - u[0]) * s;
        }
        let fraction = |t: f64| {
            let tau = (t / self.duration).clamp(0.0, 1.0);
            match self.shape {
                Nominal::Linear => tau,
                Nominal::MinJerk => min_jerk(tau),
            }
        };
        let target = fraction(u[0]) + (fraction(u[1]) - fraction(u[0])) * s;
        let (mut a, mut b) = (u[0].min(u[1]), u[0].max(u[1]));
        for _ in 0..64 {
            let m = 0.5 * (a + b);
            if fraction(m) < target {
                a = m;
            } else {
                b = m;
            }
        }
        0.5 * (a + b)
    }

    /// `dq̃/dt` at `t` (zero outside `[0, duration]`, one-sided at a knot
    /// of a via-pose path, where both sides are zero).
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        let (ta, qa, tb, qb) = if self.via.is_empty() {
            (0.0, self.start, self.duration, self.goal)
        } else {
            let i = self.via.partition_point(|&(tv, _)| tv <= t);
            let (ta, qa) = if i == 0 { (0.0, self.start) } else { self.via[i - 1] };
            let (tb, qb) = self.via.get(i).copied().unwrap_or((self.duration, self.goal));
            (ta, qa, tb, qb)
        };
        let tau = (t - ta) / (tb - ta);
        let ds = match self.shape {
            Nominal::Linear if self.via.is_empty() => {
                if (0.0..=1.0).contains(&tau) {
                    1.0
                } else {
                    0.0
                }
            }
            _ => min_jerk_derivatives(tau).1,
        } / (tb - ta);
        std::array::from_fn(|k| (qb[k] - qa[k]) * ds)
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

    /// Velocity at `t`, `dq/dt` of [`RestToRest::at`] (zero at and beyond
    /// both ends (30)).
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        let duration = self.t1 - self.t0;
        let (s, ds, _) = min_jerk_derivatives((t - self.t0) / duration);
        let ds = ds / duration;
        match self.along {
            None => std::array::from_fn(|i| (self.q1[i] - self.q0[i]) * ds),
            Some(path) => {
                let du = self.u[1] - self.u[0];
                let v = path.velocity(self.u[0] + du * s);
                std::array::from_fn(|i| v[i] * du * ds)
            }
        }
    }

    /// The object's acceleration, held over step `j` of a segment of `n`
    /// steps of `dt` from the velocity `q_dot`, that lands the velocity on
    /// the blend's at step `j + 1`: `q̈_j = (q̇(t_{j+1}) − q̇_j)/dt`. With the
    /// exact integration of held accelerations ([`crate::inverse::integrate`])
    /// the pose follows the trapezoidal rule on the blend's velocity, which
    /// lands on the end pose to `O(dt⁴)` (the blend's acceleration vanishes
    /// at both ends) and the object is exactly at rest at the switching
    /// times (30).
    pub fn acceleration_at_step(&self, j: usize, n: usize, dt: f64, q_dot: [f64; 3]) -> [f64; 3] {
        let t = if j + 1 >= n {
            self.t1
        } else {
            self.t0 + (self.t1 - self.t0) * (j + 1) as f64 / n as f64
        };
        let v = self.velocity(t);
        std::array::from_fn(|i| (v[i] - q_dot[i]) / dt)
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

    /// The held accelerations of [`RestToRest::acceleration_at_step`],
    /// integrated exactly (`q += dt q̇ + dt²/2 q̈`, `q̇ += dt q̈`), bring the
    /// object to rest exactly at the segment's end and onto its end pose to
    /// round-off, and follow the blend on the way to `O(dt²)`.
    #[test]
    fn held_accelerations_land_at_rest_on_the_end_pose() {
        let seg = RestToRest {
            t0: 0.2,
            t1: 0.5,
            q0: [0.0, 0.3, 0.2],
            q1: [0.1, 0.2, 0.0],
            along: None,
            u: [0.2, 0.5],
        };
        let (n, dt) = (300, 1e-3);
        let (mut q, mut v) = (seg.q0, [0.0; 3]);
        let mut worst = 0.0f64;
        for j in 0..n {
            let a = seg.acceleration_at_step(j, n, dt, v);
            for i in 0..3 {
                q[i] += dt * v[i] + 0.5 * dt * dt * a[i];
                v[i] += dt * a[i];
            }
            let on = seg.at(seg.t0 + (j + 1) as f64 * dt);
            worst = worst.max((0..3).map(|i| (q[i] - on[i]).abs()).fold(0.0, f64::max));
        }
        assert_eq!(v, [0.0; 3]);
        // The trapezoidal rule's dt² term vanishes with the blend's end
        // accelerations; what is left is its dt⁴ term, (dt⁴/720)·Δq·(s⁗(1) −
        // s⁗(0))/T⁴ with s⁗ = ∓360 at the ends: dt⁴ Δq / T⁴ short of the end.
        for i in 0..3 {
            let delta = seg.q1[i] - seg.q0[i];
            let short = dt.powi(4) * delta / 0.3f64.powi(4);
            let e = seg.q1[i] - q[i];
            assert!(
                (e - short).abs() <= 0.01 * short.abs() + 1e-16,
                "end pose {q:?} vs {:?}: short by {e:e}, the dt⁴ term {short:e}",
                seg.q1
            );
        }
        // On the way, the trapezoidal rule's error (dt²/12)·(q̈(t) − q̈(t0)),
        // at most (dt²/12)·|Δq|·max s″/T² with max s″ = 10/√3.
        let bound = dt * dt / 12.0 * 0.2 * (10.0 / 3f64.sqrt()) / (0.3 * 0.3);
        assert!(worst <= 1.001 * bound, "{worst} vs {bound}");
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
    fn the_blend_path_time_is_where_the_path_passes_the_blended_pose() {
        let scenario = wholearm_formats::scenario::Scenario::paper();
        for shape in [Nominal::Linear, Nominal::MinJerk] {
            let nominal = NominalTrajectory::new(&scenario.task, shape);
            let (t0, t1) = (0.3, 1.1);
            let u = [0.3002, 1.0993];
            let seg = RestToRest::between_poses(&nominal, t0, t1, u);
            for tau in [0.0, 0.1, 0.37, 0.5, 0.9, 1.0] {
                let t = t0 + (t1 - t0) * tau;
                let at = nominal.at(nominal.blend_path_time(u, min_jerk(tau)));
                let want = seg.at(t);
                for i in 0..3 {
                    assert!(
                        (at[i] - want[i]).abs() < 1e-12,
                        "{shape:?} tau {tau}: {at:?} vs {want:?}"
                    );
                }
            }
        }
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
