//! The nominal object trajectory `q̃(t)` and the rest-to-rest segments
//! between its samples (29), (30).

use wholearm_formats::plan::timing_law_admissible;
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

/// The time law `s(τ)` of a rest-to-rest segment (issue 15: refinement
/// moves it): the minimum-jerk blend plus an eighth-degree term that keeps
/// its boundary values and its first three derivatives at both ends,
///
/// `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ + τ⁴(1 − τ)⁴ (a + b(2τ − 1))`,
///
/// so the segment still starts and ends at rest with zero acceleration
/// (29), (30), and with minimum jerk's jerk: near its ends a segment moves
/// as the minimum-jerk blend does to third order (a whole-arm touch at
/// rest, the start and end of a slide and the arrival at the goal keep
/// their timing; laws with a free boundary jerk, `τ³(1 − τ)³(a + b(2τ −
/// 1))`, were cheaper but made touches come early and slides stick, and
/// failed the verifier). `a` makes the motion more (a > 0) or less peaked
/// in the middle, `b` moves it later (b > 0) or earlier; `a = b = 0` is
/// [`min_jerk`], bit for bit. With `u = 2τ − 1` and `w = τ(1 − τ)` the
/// speed is `s′(τ) = τ²(1 − τ)² h(u)`, `h(u) = 30 − 4wu(a + bu) + 2bw²`; a
/// law is admissible ([`TimingLaw::admissible`]) when `h` stays at least
/// [`MIN_RELATIVE_SPEED`](wholearm_formats::plan::MIN_RELATIVE_SPEED)` · 30` on `[−1, 1]` (min-jerk's `h` is 30
/// throughout): the object never stops inside a segment. A plan writes it
/// as its segments' `timing_law`, `[a, b]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimingLaw {
    /// Shape coefficient `a` (peakedness).
    pub a: f64,
    /// Shape coefficient `b` (skew).
    pub b: f64,
}

impl TimingLaw {
    /// The minimum-jerk blend, `a = b = 0`.
    pub const MIN_JERK: TimingLaw = TimingLaw { a: 0.0, b: 0.0 };

    /// The law of a plan's segment (`timing_law`).
    pub fn from_pair([a, b]: [f64; 2]) -> Self {
        TimingLaw { a, b }
    }

    /// `[a, b]`, as a plan writes it.
    pub fn pair(&self) -> [f64; 2] {
        [self.a, self.b]
    }

    /// Whether this is [`TimingLaw::MIN_JERK`].
    pub fn is_min_jerk(&self) -> bool {
        self.a == 0.0 && self.b == 0.0
    }

    /// Finite, and the object never stops inside the segment: the smallest
    /// `h(u)/30` on `[−1, 1]` ([`timing_law_speed_floor`](wholearm_formats::plan::timing_law_speed_floor)) is at least
    /// [`MIN_RELATIVE_SPEED`](wholearm_formats::plan::MIN_RELATIVE_SPEED).
    pub fn admissible(&self) -> bool {
        timing_law_admissible(self.pair())
    }

    /// `s(τ)`, clamped to `[0, 1]` outside.
    pub fn value(&self, tau: f64) -> f64 {
        self.derivatives(tau.clamp(0.0, 1.0)).0
    }

    /// `(s, s′, s″)` at `τ`; zero derivatives outside `[0, 1]`.
    pub fn derivatives(&self, tau: f64) -> (f64, f64, f64) {
        let (m, m1, m2) = min_jerk_derivatives(tau);
        if self.is_min_jerk() || tau <= 0.0 || tau >= 1.0 {
            return (m, m1, m2);
        }
        let (t, r) = (tau, 1.0 - tau);
        let (t2, r2) = (t * t, r * r);
        let p = t2 * t2 * r2 * r2;
        let p1 = 4.0 * t2 * t * r2 * r * (1.0 - 2.0 * t);
        let p2 = 4.0 * t2 * r2 * (3.0 - 14.0 * t * r);
        let g = self.a + self.b * (2.0 * t - 1.0);
        let g1 = 2.0 * self.b;
        (m + p * g, m1 + p1 * g + p * g1, m2 + p2 * g + 2.0 * p1 * g1)
    }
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
/// and zero velocity at both ends (30), with the time law `s(τ)` of
/// [`TimingLaw`] (minimum jerk unless refinement moved it). On the straight path the pose is blended straight from `q0` to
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
    /// The time law.
    pub law: TimingLaw,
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
            law: TimingLaw::MIN_JERK,
        }
    }

    /// This segment with time law `law`.
    pub fn with_law(self, law: TimingLaw) -> Self {
        Self { law, ..self }
    }

    /// Pose at `t` (clamped to the segment).
    pub fn at(&self, t: f64) -> [f64; 3] {
        self.blend(self.law.value((t - self.t0) / (self.t1 - self.t0)))
    }

    /// Velocity at `t`, `dq/dt` of [`RestToRest::at`] (zero at and beyond
    /// both ends (30)).
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        let duration = self.t1 - self.t0;
        let (s, ds, _) = self.law.derivatives((t - self.t0) / duration);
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
    use wholearm_formats::plan::{MIN_RELATIVE_SPEED, timing_law_speed_floor};

    /// A straight segment over `[0.2, 0.5]` s with time law `law`.
    fn straight_segment(law: TimingLaw) -> RestToRest<'static> {
        RestToRest {
            t0: 0.2,
            t1: 0.5,
            q0: [0.0, 0.3, 0.2],
            q1: [0.1, 0.2, 0.0],
            along: None,
            u: [0.2, 0.5],
            law,
        }
    }

    /// `seg`'s `n` steps of `dt` with the held accelerations of
    /// [`RestToRest::acceleration_at_step`], integrated exactly: the end
    /// pose and velocity, and the largest distance from the blend's pose
    /// on the way.
    fn land(seg: &RestToRest, n: usize, dt: f64) -> ([f64; 3], [f64; 3], f64) {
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
        (q, v, worst)
    }

    /// The held accelerations of [`RestToRest::acceleration_at_step`],
    /// integrated exactly (`q += dt q̇ + dt²/2 q̈`, `q̇ += dt q̈`), bring the
    /// object to rest exactly at the segment's end and onto its end pose to
    /// round-off, and follow the blend on the way to `O(dt²)`.
    #[test]
    fn held_accelerations_land_at_rest_on_the_end_pose() {
        let seg = straight_segment(TimingLaw::MIN_JERK);
        let (n, dt) = (300, 1e-3);
        let (q, v, worst) = land(&seg, n, dt);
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

    /// A [`TimingLaw`] is rest-to-rest: `s(0) = 0`, `s(1) = 1`, and its
    /// speed and acceleration vanish at both ends (at `τ` and `1 − τ` for
    /// small `τ` the speed is `O(τ²)`, the acceleration `O(τ)`); its
    /// derivatives are those of its value (central differences); the law
    /// `[0, 0]` is [`min_jerk`] bit for bit; and an admissible law's speed
    /// never falls below its floor's share of the shape `30τ²(1 − τ)²`
    /// (near the ends `s′ ≈ 3(10 ± a − b)τ²`),
    /// while an inadmissible one dips below [`MIN_RELATIVE_SPEED`] somewhere.
    #[test]
    fn timing_laws_are_rest_to_rest_and_their_derivatives_match() {
        use proptest::prelude::*;
        let mut runner = proptest::test_runner::TestRunner::deterministic();
        runner
            .run(&(-30.0f64..30.0, -30.0f64..30.0, 0.001f64..0.999), |(a, b, tau)| {
                let law = TimingLaw { a, b };
                prop_assert_eq!(law.value(0.0), 0.0);
                prop_assert_eq!(law.value(1.0), 1.0);
                prop_assert_eq!(law.derivatives(0.0), (0.0, 0.0, 0.0));
                prop_assert_eq!(law.derivatives(1.0), (1.0, 0.0, 0.0));
                for e in [1e-3, 1e-4] {
                    for t in [e, 1.0 - e] {
                        let (_, d1, d2) = law.derivatives(t);
                        prop_assert!(
                            d1.abs() <= 300.0 * e * e && d2.abs() <= 600.0 * e,
                            "{a} {b} at {t}: {d1} {d2}"
                        );
                    }
                }
                let h = 1e-6;
                let (s, d1, d2) = law.derivatives(tau);
                prop_assert_eq!(s, law.value(tau));
                let fd1 = (law.value(tau + h) - law.value(tau - h)) / (2.0 * h);
                let fd2 = (law.derivatives(tau + h).1 - law.derivatives(tau - h).1) / (2.0 * h);
                prop_assert!((d1 - fd1).abs() < 1e-6 * (1.0 + d1.abs()), "s' {d1} vs {fd1}");
                prop_assert!((d2 - fd2).abs() < 1e-5 * (1.0 + d2.abs()), "s'' {d2} vs {fd2}");
                let floor = timing_law_speed_floor([a, b]);
                let shape = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau);
                prop_assert!(
                    d1 >= floor * shape - 1e-9,
                    "speed {d1} under the floor {floor} x {shape}"
                );
                if !law.admissible() {
                    let dips = (1..2000).map(|i| i as f64 / 2000.0).any(|t| {
                        let shape = 30.0 * t * t * (1.0 - t) * (1.0 - t);
                        law.derivatives(t).1 < (MIN_RELATIVE_SPEED + 1e-3) * shape
                    });
                    prop_assert!(dips, "{a} {b}: floor {floor} but no dip found");
                }
                let mj = TimingLaw::MIN_JERK;
                prop_assert_eq!(mj.derivatives(tau), min_jerk_derivatives(tau));
                prop_assert_eq!(mj.value(tau).to_bits(), min_jerk(tau).to_bits());
                Ok(())
            })
            .unwrap();
    }

    /// With a time law other than minimum jerk the held accelerations still
    /// bring the object to rest exactly at the segment's end, onto its end
    /// pose to round-off and the trapezoidal rule's small error.
    #[test]
    fn held_accelerations_land_at_rest_under_any_admissible_law() {
        for law in [TimingLaw { a: 12.0, b: -12.0 }, TimingLaw { a: -8.0, b: 3.0 }] {
            assert!(law.admissible());
            let seg = straight_segment(law);
            let (q, v, _) = land(&seg, 300, 1e-3);
            assert_eq!(v, [0.0; 3]);
            for i in 0..3 {
                assert!((q[i] - seg.q1[i]).abs() < 1e-9, "{law:?}: end {q:?} vs {:?}", seg.q1);
            }
        }
    }
}
