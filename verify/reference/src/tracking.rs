//! Joint-level PD tracking of the planned joint trajectory: how a robot
//! would execute a plan. The torque applied over a step is the plan's
//! feed-forward row plus `kp (θ_ref(t) − θ) + kd (θ̇_ref(t) − θ̇)`, evaluated at
//! the start of the (sub)step; `θ_ref` interpolates the plan's sampled states.

use serde::Serialize;

use wholearm_formats::plan::Plan;

/// PD gains of the tracked execution, the same for every joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tracking {
    /// Proportional gain, N·m/rad [20].
    pub kp: f64,
    /// Derivative gain, N·m·s/rad [1].
    pub kd: f64,
}

impl Default for Tracking {
    /// `kp = 20 N·m/rad, kd = 1 N·m·s/rad`: about 40 rad/s on a distal link
    /// alone (inertia about its joint 0.013 kg·m²), `kd·dt / I ≈ 0.08` so the
    /// explicit PD is stable at dt = 1 ms, and a joint error of 0.01 rad costs
    /// 0.2 N·m, a few percent of the planned torques.
    fn default() -> Self {
        Tracking { kp: 20.0, kd: 1.0 }
    }
}

impl Tracking {
    /// Add the PD torque at time `t_s` for the joint state `(theta, theta_dot)`
    /// (`nθ` each) to `tau` (`nθ`).
    pub fn add_pd(&self, reference: &JointReference, t_s: f64, theta: &[f64], theta_dot: &[f64], tau: &mut [f64]) {
        let (seg, s, h) = reference.locate(t_s);
        for j in 0..tau.len() {
            let (r, rd) = reference.eval(seg, s, h, j);
            tau[j] += self.kp * (r - theta[j]) + self.kd * (rd - theta_dot[j]);
        }
    }
}

/// The planned joint trajectory as a piecewise cubic Hermite curve through
/// the plan's samples (angles and velocities at each sample time).
#[derive(Debug, Clone, PartialEq)]
pub struct JointReference {
    t: Vec<f64>,
    theta: Vec<Vec<f64>>,
    theta_dot: Vec<Vec<f64>>,
}

impl JointReference {
    /// From the plan's `states` (at least one; time-ordered), or its initial
    /// state when it has none.
    pub fn new(plan: &Plan) -> Self {
        let mut r = JointReference {
            t: Vec::new(),
            theta: Vec::new(),
            theta_dot: Vec::new(),
        };
        for s in &plan.states {
            if r.t.last().is_some_and(|&t| s.t_s <= t) {
                continue;
            }
            r.t.push(s.t_s);
            r.theta.push(s.state.joint_angles_rad.clone());
            r.theta_dot.push(s.state.joint_velocities_rad_s.clone());
        }
        if r.t.is_empty() {
            r.t.push(0.0);
            r.theta.push(plan.initial_state.joint_angles_rad.clone());
            r.theta_dot.push(plan.initial_state.joint_velocities_rad_s.clone());
        }
        r
    }

    /// Segment index, normalised position `s ∈ [0, 1]` and length of the
    /// segment containing `t` (clamped to the sampled span).
    fn locate(&self, t: f64) -> (usize, f64, f64) {
        let n = self.t.len();
        if n == 1 || t <= self.t[0] {
            return (0, 0.0, 0.0);
        }
        if t >= self.t[n - 1] {
            return (n - 2, 1.0, self.t[n - 1] - self.t[n - 2]);
        }
        let i = self.t.partition_point(|&ti| ti <= t) - 1;
        let h = self.t[i + 1] - self.t[i];
        (i, (t - self.t[i]) / h, h)
    }

    fn eval(&self, i: usize, s: f64, h: f64, j: usize) -> (f64, f64) {
        if h == 0.0 {
            return (self.theta[i][j], self.theta_dot[i][j]);
        }
        let (p0, p1) = (self.theta[i][j], self.theta[i + 1][j]);
        let (m0, m1) = (h * self.theta_dot[i][j], h * self.theta_dot[i + 1][j]);
        let (s2, s3) = (s * s, s * s * s);
        let p =
            (2.0 * s3 - 3.0 * s2 + 1.0) * p0 + (s3 - 2.0 * s2 + s) * m0 + (-2.0 * s3 + 3.0 * s2) * p1 + (s3 - s2) * m1;
        let dp = (6.0 * s2 - 6.0 * s) * p0
            + (3.0 * s2 - 4.0 * s + 1.0) * m0
            + (-6.0 * s2 + 6.0 * s) * p1
            + (3.0 * s2 - 2.0 * s) * m1;
        (p, dp / h)
    }

    /// Reference angles and velocities at `t_s` (`nθ` each).
    pub fn at(&self, t_s: f64) -> (Vec<f64>, Vec<f64>) {
        let (i, s, h) = self.locate(t_s);
        let n = self.theta[0].len();
        (0..n).map(|j| self.eval(i, s, h, j)).unzip()
    }
}
