//! The scenario file: hand, object, friction, task and planner settings.
//!
//! A scenario is parsed, then validated once ([`Scenario::from_json`]); every
//! later stage may assume it is sane. Errors name the offending field with
//! its JSON path (`fingers[1].links[0].mass_kg: must be > 0`).
//!
//! Conventions (see DESIGN.md): SI units, the field name carries the unit;
//! the plane is `(x, z)` with `x` along the palm and `z` pointing from the
//! palm toward the object; angles are measured from `+x` toward `+z`.
//! Joint angles are *relative*: joint `k` of a finger is the angle of link
//! `k` measured from link `k − 1` (the first from `+x`). Indices in the file
//! (fingers, links) are 0-based; the paper's mode labels (`R1R2`) number
//! fingers from 1.

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use crate::uncertainty::Uncertainty;

/// The version of the scenario format this crate reads and writes.
pub const SCENARIO_FORMAT: u32 = 1;

/// An error in a scenario (or plan) file: the JSON path of the field and why.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field}: {reason}")]
pub struct FieldError {
    /// JSON path of the offending field, e.g. `fingers[1].links[0].mass_kg`.
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

impl FieldError {
    /// A new error for `field`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// A whole scenario: the world, the hand, the object, the task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Format version; must equal [`SCENARIO_FORMAT`].
    pub format: u32,
    /// Short name, used in reports.
    #[serde(default)]
    pub name: String,
    /// One line saying what the scenario exercises.
    #[serde(default)]
    pub description: String,
    /// Gravity vector `(g_x, g_z)` in m/s².
    pub gravity_m_s2: [f64; 2],
    /// Coulomb friction coefficient μ between object and every link (≥ 0).
    pub friction: f64,
    /// The fixed palm, a straight segment.
    pub palm: Palm,
    /// The fingers: each a serial chain of revolute links based on the palm.
    pub fingers: Vec<Finger>,
    /// The manipulated object.
    pub object: Object,
    /// Start, goal, duration and initial contacts.
    pub task: Task,
    /// Planner settings; every field has a default.
    #[serde(default)]
    pub planner: PlannerSettings,
    /// The declared uncertainty of the true world ([`Uncertainty`]); absent:
    /// the exact model, as before the block existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<Uncertainty>,
}

/// The palm: a fixed segment from `from_m` to `to_m`. The object must lie on
/// the `+z` side of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Palm {
    /// One end of the palm segment `(x, z)` in m.
    pub from_m: [f64; 2],
    /// The other end `(x, z)` in m.
    pub to_m: [f64; 2],
}

/// One finger: a base point and its links from base to tip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Finger {
    /// Position of the first joint `(x, z)` in m.
    pub base_m: [f64; 2],
    /// Links from the base outward; at least one.
    pub links: Vec<Link>,
}

/// One rigid link, a straight bar with its centre of mass at its midpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Link {
    /// Length from its joint to the next joint (or tip), m (> 0).
    pub length_m: f64,
    /// Mass, kg (> 0).
    pub mass_kg: f64,
    /// Moment of inertia about its centre of mass, kg·m² (> 0).
    pub inertia_kg_m2: f64,
    /// Half-thickness of the link, m (≥ 0; default 0: a line).
    #[serde(default)]
    pub radius_m: f64,
    /// Optional joint limits `[min, max]` of this link's joint, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_limits_deg: Option<[f64; 2]>,
    /// Optional actuator limit of this link's joint: the torque must stay in
    /// `[-max, max]`, N·m (> 0). Absent means unlimited. The planner treats it
    /// as a constraint of the inverse problem; the verifier and the rapier
    /// replay saturate the applied torque at it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_torque_n_m: Option<f64>,
}

/// The object: a convex shape with mass and inertia, centre of mass at the
/// shape's centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    /// Its shape.
    pub shape: Shape,
    /// Mass, kg (> 0).
    pub mass_kg: f64,
    /// Moment of inertia about its centre, kg·m² (> 0).
    pub inertia_kg_m2: f64,
}

/// A convex object shape, in the object's own frame (centre at the origin,
/// first axis along the object's angle `φ`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// An ellipse with semi-axes `[a, b]` (a along the body's first axis).
    Ellipse {
        /// Semi-axes `[a, b]` in m (> 0).
        semi_axes_m: [f64; 2],
    },
    /// A disk.
    Disk {
        /// Radius in m (> 0).
        radius_m: f64,
    },
}

impl Shape {
    /// Semi-axes `(a, b)` of the shape viewed as an ellipse.
    pub fn semi_axes(&self) -> (f64, f64) {
        match *self {
            Shape::Ellipse { semi_axes_m } => (semi_axes_m[0], semi_axes_m[1]),
            Shape::Disk { radius_m } => (radius_m, radius_m),
        }
    }

    /// Support value `max_x dᵀx` over the shape at angle `phi` centred at
    /// the origin, for a unit direction `d`. Used only for validation.
    fn support(&self, phi: f64, d: [f64; 2]) -> f64 {
        let (a, b) = self.semi_axes();
        let (s, c) = phi.sin_cos();
        let du = d[0] * c + d[1] * s;
        let dv = -d[0] * s + d[1] * c;
        (a * a * du * du + b * b * dv * dv).sqrt()
    }
}

/// A planar object pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Centre x, m.
    pub x_m: f64,
    /// Centre z, m.
    pub z_m: f64,
    /// Angle φ of the body's first axis from `+x` toward `+z`, degrees.
    pub angle_deg: f64,
}

impl Pose {
    /// `(x, z, φ)` with φ in radians.
    pub fn to_q(&self) -> [f64; 3] {
        [self.x_m, self.z_m, self.angle_deg.to_radians()]
    }
}

/// A link of a finger, by 0-based indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkRef {
    /// Finger index, 0-based.
    pub finger: usize,
    /// Link index within the finger, 0-based (0 is the link at the palm).
    pub link: usize,
}

/// The manipulation task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// Object pose at t = 0 (at rest).
    pub start: Pose,
    /// Object pose to reach at `t = duration_s` (at rest).
    pub goal: Pose,
    /// Duration of the task, s (> 0).
    pub duration_s: f64,
    /// The links that touch the object at t = 0 (at most one contact per link).
    pub initial_contacts: Vec<LinkRef>,
    /// Fixed initial joint angles in degrees, all joints of all fingers in
    /// finger order; when absent the planner searches an initial grasp.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_joint_angles_deg: Option<Vec<f64>>,
    /// Optional via-poses of the object's nominal path `q̃(t)`, strictly
    /// inside `(0, duration_s)` and in increasing time: the nominal path runs
    /// from the start through each via-pose to the goal (one minimum-jerk
    /// piece between consecutive poses). Empty (the default): the straight
    /// path. A plan made along a path the planner generated carries that
    /// path here, in its embedded scenario.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub via_poses: Vec<ViaPose>,
}

/// A pose the object's nominal path passes through at a given time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViaPose {
    /// Time at which the nominal path passes the pose, s (in `(0, duration_s)`).
    pub t_s: f64,
    /// Centre x, m.
    pub x_m: f64,
    /// Centre z, m.
    pub z_m: f64,
    /// Angle φ, degrees.
    pub angle_deg: f64,
}

impl ViaPose {
    /// The via-pose at time `t_s` with `q = (x, z, φ)`, φ in radians.
    pub fn from_q(t_s: f64, q: [f64; 3]) -> Self {
        Self {
            t_s,
            x_m: q[0],
            z_m: q[1],
            angle_deg: q[2].to_degrees(),
        }
    }

    /// The pose part.
    pub fn pose(&self) -> Pose {
        Pose {
            x_m: self.x_m,
            z_m: self.z_m,
            angle_deg: self.angle_deg,
        }
    }
}

/// Shape of the nominal object trajectory `q̃(t)` from start to goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Nominal {
    /// Straight interpolation at constant speed.
    Linear,
    /// Minimum-jerk (quintic) interpolation, at rest at both ends.
    #[default]
    MinJerk,
}

/// Planner settings. Every field has a default (shown in brackets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerSettings {
    /// Integration and torque step, s [0.001].
    pub dt_s: f64,
    /// Seed of the planner's random switching times [1].
    pub seed: u64,
    /// Complete sequences each transition graph collects (31) [2].
    pub itmax: usize,
    /// Transition graphs (initial grasps whose search reaches the goal) to
    /// build before selecting the minimum-cost sequence (31) over all of
    /// them [3]; the paper builds three for itmax = 2.
    pub graphs: usize,
    /// Rolling contacts are planned against `rolling_friction_margin · μ`, so
    /// that a forward simulation does not sit on the cone's edge [0.9].
    pub rolling_friction_margin: f64,
    /// Least normal force of every planned link contact, N [0.2]: the QP
    /// (32) holds `f_N ≥ min_normal_force_n` (the paper's `f_N ≥ 0` is 0),
    /// so that a contact the plan keeps also presses and a forward
    /// simulation does not open it at the first round-off. A contact
    /// planned at `f_N = 0` carries nothing: the rollout may open it, and
    /// the mode verdict then counts it lost (README, "Which contacts the
    /// planner plans"). Written only when it differs from the default (as
    /// `refine_evaluations`).
    #[serde(skip_serializing_if = "is_default_min_normal_force")]
    pub min_normal_force_n: f64,
    /// Nominal trajectory shape [min_jerk].
    pub nominal: Nominal,
    /// Shortest segment the planner draws, s [0.2].
    pub segment_min_s: f64,
    /// Longest segment the planner draws, s [1.0].
    pub segment_max_s: f64,
    /// Probability that a draw picks `t_goal` directly [0.2].
    pub goal_bias: f64,
    /// Draws of `t_{j+1}` from one subgoal before giving up on it [20].
    pub max_draws: usize,
    /// Relative tolerance on singular values in the rank tests (24)–(27) [1e-6].
    pub rank_tolerance: f64,
    /// Natural frequency of the gap/velocity stabilisation, rad/s [120]. Its
    /// lag leaves residual contact velocities of order `1/ω²` at the
    /// switching times; at 30 rad/s they exceed a stick speed after a
    /// whole-arm touch. `ω·dt_s` may not exceed 0.5.
    pub stabilisation_omega: f64,
    /// Damping of null-space joint motion in redundant modes, 1/s [20].
    pub nullspace_damping: f64,
    /// Contact points must stay this far inside their link's ends, m [0.005].
    pub link_end_margin_m: f64,
    /// Planned states are written every this many steps [10].
    pub sample_every: usize,
    /// Subgoal expansions per initial grasp before the search gives up on it [400].
    pub max_expansions: usize,
    /// Members of the initial-grasp family the search tries, best first [24].
    pub grasp_candidates: usize,
    /// Integrand `P` of the cost (31) [tau_squared].
    pub cost: CostKind,
    /// A link that comes this close to the object at the end of a shortened
    /// segment becomes a new (whole-arm) contact there, m [1e-4].
    pub touch_tolerance_m: f64,
    /// Candidate sequences the refinement after the search may run in its
    /// merge, grasp and switching-time moves (merging same-mode segments,
    /// other initial grasps, a pattern search on the switching times, each
    /// judged like the search); its structure moves, the via-pose search
    /// (as many again) and the continuous grasp move (a quarter) add budgets
    /// of their own (`planner::refine`); 0 turns refinement off [48]. Written only when it differs from the default,
    /// so that plans made before the field existed keep their
    /// `scenario_digest` (the digest is taken over the written scenario).
    #[serde(skip_serializing_if = "is_default_refine_evaluations")]
    pub refine_evaluations: usize,
    /// Nominal paths through random via-poses the search tries, one after
    /// the other, when it finds no complete sequence along the scenario's
    /// own path (straight, or through `task.via_poses`); 0: only the
    /// scenario's path [8]. Written only when it differs from the default
    /// (as `refine_evaluations`).
    #[serde(skip_serializing_if = "is_default_generated_paths")]
    pub generated_paths: usize,
}

/// Default of [`PlannerSettings::min_normal_force_n`], N.
pub const DEFAULT_MIN_NORMAL_FORCE_N: f64 = 0.2;

fn is_default_min_normal_force(f: &f64) -> bool {
    *f == DEFAULT_MIN_NORMAL_FORCE_N
}

/// Default of [`PlannerSettings::generated_paths`].
pub const DEFAULT_GENERATED_PATHS: usize = 8;

fn is_default_generated_paths(n: &usize) -> bool {
    *n == DEFAULT_GENERATED_PATHS
}

/// Default of [`PlannerSettings::refine_evaluations`].
pub const DEFAULT_REFINE_EVALUATIONS: usize = 48;

fn is_default_refine_evaluations(n: &usize) -> bool {
    *n == DEFAULT_REFINE_EVALUATIONS
}

/// The integrand `P` of the cost (31).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CostKind {
    /// `P = τᵀτ`.
    #[default]
    TauSquared,
    /// `P = |τᵀθ̇|` (mechanical power).
    AbsPower,
}

impl CostKind {
    /// The name used in files.
    pub fn name(self) -> &'static str {
        match self {
            CostKind::TauSquared => "tau_squared",
            CostKind::AbsPower => "abs_power",
        }
    }
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            dt_s: 0.001,
            seed: 1,
            itmax: 2,
            graphs: 3,
            rolling_friction_margin: 0.9,
            min_normal_force_n: DEFAULT_MIN_NORMAL_FORCE_N,
            nominal: Nominal::MinJerk,
            segment_min_s: 0.2,
            segment_max_s: 1.0,
            goal_bias: 0.2,
            max_draws: 20,
            rank_tolerance: 1e-6,
            stabilisation_omega: 120.0,
            nullspace_damping: 20.0,
            link_end_margin_m: 0.005,
            sample_every: 10,
            max_expansions: 400,
            grasp_candidates: 24,
            cost: CostKind::TauSquared,
            touch_tolerance_m: 1e-4,
            refine_evaluations: DEFAULT_REFINE_EVALUATIONS,
            generated_paths: DEFAULT_GENERATED_PATHS,
        }
    }
}

/// Relative tolerance of "a whole number of steps": a time `t` lies on the
/// step grid when `|t/dt − round(t/dt)| ≤ STEP_GRID_TOLERANCE · max(t/dt, 1)`
/// (times are written as `k·dt`, exact to round-off).
pub const STEP_GRID_TOLERANCE: f64 = 1e-6;

/// How far the object may reach past the palm's line and still count as touching, m.
pub const PALM_TOUCH_TOLERANCE_M: f64 = 1e-9;

/// The verifier's default contact activation gap, m: a body this close to
/// the object is in contact. A whole-arm touch (`planner.touch_tolerance_m`)
/// may not be looser, or the plan would load a contact the verifier sees open.
pub const CONTACT_ACTIVATION_GAP_M: f64 = 1e-4;

/// Largest `planner.stabilisation_omega · planner.dt_s`: the critically
/// damped stabilisation integrated with semi-implicit Euler stays accurate
/// (and far from its stability limit near 1) below it.
pub const MAX_OMEGA_DT: f64 = 0.5;

/// The built-in paper scenario (Yashima & Yamaguchi, section 5).
pub const PAPER_SCENARIO_JSON: &str = include_str!("../../data/paper_2002.json");

impl Scenario {
    /// Parse and validate a scenario from JSON text.
    ///
    /// Errors name the field by its JSON path; unknown fields are rejected.
    pub fn from_json(text: &str) -> Result<Self, FieldError> {
        let scenario: Scenario = parse_json(text)?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// The built-in paper scenario.
    pub fn paper() -> Self {
        Self::from_json(PAPER_SCENARIO_JSON).expect("the built-in paper scenario is valid")
    }

    /// Total number of joints `nθ` over all fingers.
    pub fn n_joints(&self) -> usize {
        self.fingers.iter().map(|f| f.links.len()).sum()
    }

    /// Index of the first joint of `finger` in the full joint vector.
    pub fn joint_offset(&self, finger: usize) -> usize {
        self.fingers[..finger].iter().map(|f| f.links.len()).sum()
    }

    /// Number of torque steps of the task: `round(duration / dt)`.
    pub fn n_steps(&self) -> usize {
        (self.task.duration_s / self.planner.dt_s).round() as usize
    }

    /// Check every field; the first problem found is returned.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.format != SCENARIO_FORMAT {
            return Err(FieldError::new(
                "format",
                format!(
                    "unsupported format {} (this build reads {SCENARIO_FORMAT})",
                    self.format
                ),
            ));
        }
        finite_vec("gravity_m_s2", &self.gravity_m_s2)?;
        nonneg("friction", self.friction)?;
        finite_vec("palm.from_m", &self.palm.from_m)?;
        finite_vec("palm.to_m", &self.palm.to_m)?;
        let palm_len = dist(self.palm.from_m, self.palm.to_m);
        if palm_len <= 0.0 {
            return Err(FieldError::new("palm", "the palm's ends coincide"));
        }
        if self.fingers.is_empty() {
            return Err(FieldError::new("fingers", "at least one finger is needed"));
        }
        for (i, finger) in self.fingers.iter().enumerate() {
            let f = format!("fingers[{i}]");
            finite_vec(&format!("{f}.base_m"), &finger.base_m)?;
            if finger.links.is_empty() {
                return Err(FieldError::new(
                    format!("{f}.links"),
                    "a finger needs at least one link",
                ));
            }
            for (k, link) in finger.links.iter().enumerate() {
                let l = format!("{f}.links[{k}]");
                positive(&format!("{l}.length_m"), link.length_m)?;
                positive(&format!("{l}.mass_kg"), link.mass_kg)?;
                positive(&format!("{l}.inertia_kg_m2"), link.inertia_kg_m2)?;
                nonneg(&format!("{l}.radius_m"), link.radius_m)?;
                if link.radius_m >= 0.5 * link.length_m {
                    return Err(FieldError::new(
                        format!("{l}.radius_m"),
                        "must be less than half the link's length",
                    ));
                }
                if let Some([lo, hi]) = link.joint_limits_deg {
                    finite_vec(&format!("{l}.joint_limits_deg"), &[lo, hi])?;
                    if lo >= hi {
                        return Err(FieldError::new(
                            format!("{l}.joint_limits_deg"),
                            "min must be less than max",
                        ));
                    }
                }
                if let Some(max) = link.max_torque_n_m {
                    positive(&format!("{l}.max_torque_n_m"), max)?;
                }
            }
        }
        match self.object.shape {
            Shape::Ellipse { semi_axes_m } => {
                positive("object.shape.semi_axes_m[0]", semi_axes_m[0])?;
                positive("object.shape.semi_axes_m[1]", semi_axes_m[1])?;
            }
            Shape::Disk { radius_m } => positive("object.shape.radius_m", radius_m)?,
        }
        positive("object.mass_kg", self.object.mass_kg)?;
        positive("object.inertia_kg_m2", self.object.inertia_kg_m2)?;
        self.validate_task()?;
        self.planner.validate(self.task.duration_s)?;
        match &self.uncertainty {
            Some(u) => u.validate("uncertainty", self.task.duration_s),
            None => Ok(()),
        }
    }

    fn validate_task(&self) -> Result<(), FieldError> {
        let t = &self.task;
        for (name, pose) in [("task.start", &t.start), ("task.goal", &t.goal)] {
            finite(&format!("{name}.x_m"), pose.x_m)?;
            finite(&format!("{name}.z_m"), pose.z_m)?;
            finite(&format!("{name}.angle_deg"), pose.angle_deg)?;
            self.check_clear_of_palm(name, pose)?;
        }
        positive("task.duration_s", t.duration_s)?;
        if t.initial_contacts.is_empty() {
            return Err(FieldError::new(
                "task.initial_contacts",
                "at least one contact is needed",
            ));
        }
        for (c, link_ref) in t.initial_contacts.iter().enumerate() {
            let name = format!("task.initial_contacts[{c}]");
            let Some(finger) = self.fingers.get(link_ref.finger) else {
                return Err(FieldError::new(
                    format!("{name}.finger"),
                    format!(
                        "no finger {} (the scenario has {})",
                        link_ref.finger,
                        self.fingers.len()
                    ),
                ));
            };
            if link_ref.link >= finger.links.len() {
                return Err(FieldError::new(
                    format!("{name}.link"),
                    format!("finger {} has no link {}", link_ref.finger, link_ref.link),
                ));
            }
            if t.initial_contacts[..c].contains(link_ref) {
                return Err(FieldError::new(name, "the same link is listed twice"));
            }
            self.check_reach(&name, link_ref)?;
        }
        if let Some(angles) = &t.initial_joint_angles_deg {
            if angles.len() != self.n_joints() {
                return Err(FieldError::new(
                    "task.initial_joint_angles_deg",
                    format!("has {} angles, the hand has {} joints", angles.len(), self.n_joints()),
                ));
            }
            for (j, a) in angles.iter().enumerate() {
                finite(&format!("task.initial_joint_angles_deg[{j}]"), *a)?;
            }
        }
        self.validate_via_poses()
    }

    /// Via-poses: finite, strictly inside the task's time, increasing in
    /// time, and clear of the palm.
    fn validate_via_poses(&self) -> Result<(), FieldError> {
        let t = &self.task;
        let mut previous = 0.0;
        for (i, v) in t.via_poses.iter().enumerate() {
            let name = format!("task.via_poses[{i}]");
            finite(&format!("{name}.t_s"), v.t_s)?;
            if v.t_s <= previous || v.t_s >= t.duration_s {
                return Err(FieldError::new(
                    format!("{name}.t_s"),
                    format!(
                        "{} s must lie after {} s (the start or the previous via-pose) and before \
                         task.duration_s = {} s",
                        v.t_s, previous, t.duration_s
                    ),
                ));
            }
            previous = v.t_s;
            finite(&format!("{name}.x_m"), v.x_m)?;
            finite(&format!("{name}.z_m"), v.z_m)?;
            finite(&format!("{name}.angle_deg"), v.angle_deg)?;
            self.check_clear_of_palm(&name, &v.pose())?;
        }
        Ok(())
    }

    /// The object at `pose` must lie strictly on the `+z` side of the palm's
    /// line (the palm's normal is its direction turned by +90°, oriented so
    /// that it points toward the object's side of the palm's midpoint).
    fn check_clear_of_palm(&self, name: &str, pose: &Pose) -> Result<(), FieldError> {
        let (p0, p1) = (self.palm.from_m, self.palm.to_m);
        let len = dist(p0, p1);
        let mut n = [-(p1[1] - p0[1]) / len, (p1[0] - p0[0]) / len];
        if n[1] < 0.0 {
            n = [-n[0], -n[1]];
        }
        let lowest = n[0] * (pose.x_m - p0[0]) + n[1] * (pose.z_m - p0[1])
            - self.object.shape.support(pose.angle_deg.to_radians(), [-n[0], -n[1]]);
        // Touching the palm is allowed (the paper's goal pose does), entering it is not.
        if lowest < -PALM_TOUCH_TOLERANCE_M {
            return Err(FieldError::new(
                name,
                format!("the object penetrates the palm by {:.6} m at this pose", -lowest),
            ));
        }
        Ok(())
    }

    /// A contact link must be able to reach the object at the start pose: the
    /// object's nearest point may be no farther from the finger's base than
    /// the finger's length up to and including that link.
    fn check_reach(&self, name: &str, link_ref: &LinkRef) -> Result<(), FieldError> {
        let finger = &self.fingers[link_ref.finger];
        let reach: f64 = finger.links[..=link_ref.link]
            .iter()
            .map(|l| l.length_m + l.radius_m)
            .sum();
        let start = &self.task.start;
        let (a, b) = self.object.shape.semi_axes();
        let nearest = dist(finger.base_m, [start.x_m, start.z_m]) - a.max(b);
        if nearest > reach {
            return Err(FieldError::new(
                name,
                format!(
                    "finger {} link {} cannot reach the object: it is at least {:.4} m from the base, the finger reaches {:.4} m",
                    link_ref.finger, link_ref.link, nearest, reach
                ),
            ));
        }
        Ok(())
    }
}

impl PlannerSettings {
    /// Check the settings against the task duration.
    pub fn validate(&self, duration_s: f64) -> Result<(), FieldError> {
        positive("planner.dt_s", self.dt_s)?;
        if self.dt_s > duration_s {
            return Err(FieldError::new(
                "planner.dt_s",
                "the step is longer than task.duration_s",
            ));
        }
        let steps = duration_s / self.dt_s;
        if (steps - steps.round()).abs() > STEP_GRID_TOLERANCE * steps.max(1.0) {
            return Err(FieldError::new(
                "planner.dt_s",
                format!("task.duration_s must be a whole number of steps (it is {steps} steps)"),
            ));
        }
        if self.itmax == 0 {
            return Err(FieldError::new("planner.itmax", "must be at least 1"));
        }
        if self.graphs == 0 {
            return Err(FieldError::new("planner.graphs", "must be at least 1"));
        }
        positive("planner.rolling_friction_margin", self.rolling_friction_margin)?;
        if self.rolling_friction_margin > 1.0 {
            return Err(FieldError::new("planner.rolling_friction_margin", "must be at most 1"));
        }
        finite("planner.min_normal_force_n", self.min_normal_force_n)?;
        if self.min_normal_force_n < 0.0 {
            return Err(FieldError::new("planner.min_normal_force_n", "must not be negative"));
        }
        positive("planner.segment_min_s", self.segment_min_s)?;
        positive("planner.segment_max_s", self.segment_max_s)?;
        if self.segment_min_s > self.segment_max_s {
            return Err(FieldError::new(
                "planner.segment_min_s",
                "must not exceed planner.segment_max_s",
            ));
        }
        if self.segment_min_s < self.dt_s {
            return Err(FieldError::new(
                "planner.segment_min_s",
                "must be at least one step (planner.dt_s)",
            ));
        }
        finite("planner.goal_bias", self.goal_bias)?;
        if !(0.0..=1.0).contains(&self.goal_bias) {
            return Err(FieldError::new("planner.goal_bias", "must lie in [0, 1]"));
        }
        if self.max_draws == 0 {
            return Err(FieldError::new("planner.max_draws", "must be at least 1"));
        }
        positive("planner.rank_tolerance", self.rank_tolerance)?;
        nonneg("planner.stabilisation_omega", self.stabilisation_omega)?;
        if self.stabilisation_omega * self.dt_s > MAX_OMEGA_DT {
            return Err(FieldError::new(
                "planner.stabilisation_omega",
                format!(
                    "{} rad/s times the step planner.dt_s = {} s is {:.3}, more than {MAX_OMEGA_DT}: the \
                     stabilisation would be inaccurate or unstable (lower it, or the step)",
                    self.stabilisation_omega,
                    self.dt_s,
                    self.stabilisation_omega * self.dt_s
                ),
            ));
        }
        nonneg("planner.nullspace_damping", self.nullspace_damping)?;
        nonneg("planner.link_end_margin_m", self.link_end_margin_m)?;
        if self.max_expansions == 0 {
            return Err(FieldError::new("planner.max_expansions", "must be at least 1"));
        }
        if self.grasp_candidates == 0 {
            return Err(FieldError::new("planner.grasp_candidates", "must be at least 1"));
        }
        positive("planner.touch_tolerance_m", self.touch_tolerance_m)?;
        if self.touch_tolerance_m > CONTACT_ACTIVATION_GAP_M {
            return Err(FieldError::new(
                "planner.touch_tolerance_m",
                format!(
                    "{} m exceeds the verifier's contact activation gap {CONTACT_ACTIVATION_GAP_M} m: the plan \
                     would put force on a contact the verifier sees open",
                    self.touch_tolerance_m
                ),
            ));
        }
        if self.sample_every == 0 {
            return Err(FieldError::new("planner.sample_every", "must be at least 1"));
        }
        Ok(())
    }
}

/// Parse JSON into `T`, naming the failing field by its path.
///
/// The document is parsed without path tracking first; only when that fails
/// is it parsed again with it, for the path (the same deserialisation, so the
/// same outcome: a valid file costs one untracked parse).
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, FieldError> {
    if let Ok(v) = T::deserialize(&mut serde_json::Deserializer::from_str(text)) {
        return Ok(v);
    }
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." { "(document)".to_string() } else { path };
        FieldError::new(field, e.into_inner().to_string())
    })
}

pub(crate) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

pub(crate) fn finite(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("must be a finite number, got {v}")))
    }
}

fn finite_vec(field: &str, v: &[f64]) -> Result<(), FieldError> {
    for (i, x) in v.iter().enumerate() {
        finite(&format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}

pub(crate) fn positive(field: &str, v: f64) -> Result<(), FieldError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("must be > 0, got {v}")))
    }
}

fn nonneg(field: &str, v: f64) -> Result<(), FieldError> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("must be >= 0, got {v}")))
    }
}
