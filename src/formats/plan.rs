//! The plan file written by `wholearm plan` and read by `wholearm verify`.
//!
//! The verifier reads only [`Plan::scenario`], [`Plan::dt_s`],
//! [`Plan::initial_state`] and [`Plan::tau`]; the planner's states and modes
//! are used only to compare afterwards.

use serde::{Deserialize, Serialize};

use crate::mode::{ContactKind, ModeLabel};
use crate::scenario::{CostKind, FieldError, STEP_GRID_TOLERANCE, Scenario, finite, parse_json, positive};
use crate::search::SearchReport;

/// The version of the plan format this crate reads and writes.
pub const PLAN_FORMAT: u32 = 1;

/// A planned manipulation: the torque trajectory and what the planner expects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Format version; must equal [`PLAN_FORMAT`].
    pub format: u32,
    /// The scenario the plan was made for, embedded whole.
    pub scenario: Scenario,
    /// [`scenario_digest`] of `scenario` when the plan was made: a plan whose
    /// embedded scenario was edited afterwards is rejected.
    pub scenario_digest: String,
    /// Torque step, s: `tau[k]` is held over `[k·dt, (k+1)·dt)`.
    pub dt_s: f64,
    /// State at t = 0 (object and hand at rest in the initial grasp).
    pub initial_state: State,
    /// Joint torques, one row of `nθ` values (N·m) per step, all joints of all
    /// fingers in finger order.
    pub tau: Vec<Vec<f64>>,
    /// The contact-mode segments, in time order, covering `[0, duration]`.
    pub segments: Vec<Segment>,
    /// Planned states, sampled every few steps (always including t = 0 and
    /// the end).
    pub states: Vec<PlannedSample>,
    /// Value of the cost (31) for this plan.
    pub cost: Cost,
    /// Seed of the planner's random choices.
    pub seed: u64,
    /// What produced the plan (`wholearm <version> plan --sequence …`).
    pub generator: String,
    /// The initial grasp and its margins, when the planner searched for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_grasp: Option<InitialGraspReport>,
    /// What the planner's search produced (the transition graph, the other
    /// sequences, the failure table); absent for `plan --sequence`. The
    /// verifier ignores it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search: Option<SearchReport>,
}

/// A full state of object and hand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct State {
    /// Object pose `(x m, z m, φ rad)`.
    pub object: [f64; 3],
    /// Object velocity `(ẋ, ż, φ̇)` in m/s, m/s, rad/s.
    pub object_velocity: [f64; 3],
    /// Joint angles (relative), rad.
    pub joint_angles_rad: Vec<f64>,
    /// Joint velocities, rad/s.
    pub joint_velocities_rad_s: Vec<f64>,
}

/// One contact-mode segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Start, s.
    pub t0_s: f64,
    /// End, s.
    pub t1_s: f64,
    /// The mode, e.g. `R1R2` or `S1R2` (syntax: [`crate::mode`]).
    pub mode: ModeLabel,
    /// How far along the nominal path, in s of path time, the segment's
    /// start and end poses lie past `t0_s` and `t1_s`; written only when not
    /// both zero: the planner moves the pose of a whole-arm touch by a
    /// fraction of a step so that the link meets the object exactly. Read by
    /// the controller (the planned motion); the verifier ignores it.
    #[serde(default, skip_serializing_if = "is_zero_pair")]
    pub pose_shift_s: [f64; 2],
    /// The object's time law over the segment, `[a, b]` of
    /// `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ + τ⁴(1 − τ)⁴ (a + b(2τ − 1))`, `τ` the
    /// segment's normalised time; written only when not `[0, 0]` (minimum
    /// jerk). Admissible when the object never stops inside the segment
    /// ([`timing_law_admissible`]). Read by the controller (the planned
    /// motion); the verifier ignores it.
    #[serde(default, skip_serializing_if = "is_zero_pair")]
    pub timing_law: [f64; 2],
}

/// Whether both values are zero (then not written).
fn is_zero_pair(pair: &[f64; 2]) -> bool {
    pair == &[0.0, 0.0]
}

/// Smallest [`timing_law_speed_floor`] of an admissible time law.
pub const MIN_RELATIVE_SPEED: f64 = 0.1;

/// The time law `[a, b]`'s smallest speed relative to minimum jerk's shape:
/// its speed is `s′(τ) = τ²(1 − τ)² h(u)` with `u = 2τ − 1`, `w = τ(1 − τ)
/// = (1 − u²)/4` and `h(u) = 30 − 4wu(a + bu) + 2bw²` (minimum jerk: `h ≡
/// 30`); this is the minimum of `h/30` on `[−1, 1]`, over
/// [`SPEED_FLOOR_SAMPLES`] evenly spaced `u` (the quartic `h` moves by at
/// most `1.5(|a| + |b|)·10⁻⁶` between samples), NaN for a non-finite law.
pub fn timing_law_speed_floor([a, b]: [f64; 2]) -> f64 {
    if !a.is_finite() || !b.is_finite() {
        return f64::NAN;
    }
    let h = |u: f64| {
        let w = 0.25 * (1.0 - u * u);
        30.0 - 4.0 * w * u * (a + b * u) + 2.0 * b * w * w
    };
    let n = SPEED_FLOOR_SAMPLES - 1;
    (0..=n)
        .map(|i| h(-1.0 + 2.0 * i as f64 / n as f64))
        .fold(f64::INFINITY, f64::min)
        / 30.0
}

/// Samples of [`timing_law_speed_floor`].
pub const SPEED_FLOOR_SAMPLES: usize = 2001;

/// Whether the time law `[a, b]` is admissible: finite, and the object never
/// stops inside the segment ([`timing_law_speed_floor`] at least
/// [`MIN_RELATIVE_SPEED`]).
pub fn timing_law_admissible(law: [f64; 2]) -> bool {
    timing_law_speed_floor(law) >= MIN_RELATIVE_SPEED
}

/// A planned state at a time, with the planned contact forces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedSample {
    /// Time, s.
    pub t_s: f64,
    /// The state at `t_s`.
    pub state: State,
    /// Planned object acceleration `(ẍ, z̈, φ̈)` during the step from `t_s`.
    pub object_acceleration: [f64; 3],
    /// Planned joint accelerations during the step from `t_s`, rad/s².
    pub joint_accelerations_rad_s2: Vec<f64>,
    /// Contact forces applied to the object during the step starting at `t_s`.
    pub contacts: Vec<PlannedContact>,
}

/// A planned contact and its force on the object, in its `N, T` frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedContact {
    /// Finger index, 0-based (0 and meaningless for a palm contact).
    pub finger: usize,
    /// Link index, 0-based (0 and meaningless for a palm contact).
    pub link: usize,
    /// The body the object touches when it is not a link: `"palm"`.
    /// Absent (the only case in plans written before issue 14): the link
    /// `finger`.`link`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body: Option<PlannedBody>,
    /// `"R"` rolling or `"S"` sliding.
    pub mode: ContactKind,
    /// Normal force on the object, N.
    pub f_n: f64,
    /// Tangential force on the object along `T`, N.
    pub f_t: f64,
    /// Contact point on the object, world frame `(x, z)`, m.
    pub point_m: [f64; 2],
}

/// A body other than a link that a [`PlannedContact`] may be on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannedBody {
    /// The fixed palm.
    Palm,
}

impl PlannedContact {
    /// Whether this is a contact of the object with the palm.
    pub fn is_palm(&self) -> bool {
        self.body == Some(PlannedBody::Palm)
    }
}

/// The plan's cost (31).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cost {
    /// Integrand `P`: `tau_squared` (τᵀτ) or `abs_power` (|τᵀθ̇|).
    pub kind: CostKind,
    /// `Σ P·dt` over the plan.
    pub value: f64,
}

/// How the initial grasp was chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialGraspReport {
    /// The criterion used to pick among the candidates.
    pub criterion: String,
    /// Number of candidate grasps that passed every check.
    pub candidates: usize,
    /// Joint angles chosen, degrees.
    pub joint_angles_deg: Vec<f64>,
    /// Contact position along each contact link from its joint, m.
    pub contact_positions_m: Vec<f64>,
    /// Friction margin of the static grasp: `1 − max_i |f_T|/(μ f_N)`.
    pub friction_margin: f64,
}

/// A digest of a scenario: FNV-1a (64 bit) of its JSON serialisation, as 16
/// hex digits. Not cryptographic: it detects edits and mix-ups, not forgery.
pub fn scenario_digest(scenario: &Scenario) -> String {
    let text = serde_json::to_string(scenario).expect("scenarios serialise");
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

impl Plan {
    /// Parse a plan and check it against its embedded scenario ([`Plan::validate`]).
    pub fn from_json(text: &str) -> Result<Self, FieldError> {
        let plan: Plan = parse_json(text)?;
        plan.validate()?;
        Ok(plan)
    }

    /// Check the plan's consistency with its scenario: the format, the
    /// scenario and its digest, `dt_s` (equal to the scenario's), the initial
    /// state, a torque row per step, the segments (contiguous on the dt grid
    /// from 0 to the duration, modes that fit the hand), the planned states
    /// (sizes, times in order on the grid from 0 to the duration, contacts on
    /// existing links), the cost's kind, the initial grasp and the search
    /// report. Errors name the JSON path of the first problem found.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.validate_header()?;
        let n = self.scenario.n_joints();
        validate_state(&|| "initial_state".into(), &self.initial_state, n)?;
        self.validate_tau(n)?;
        self.validate_segments()?;
        self.validate_states(n)?;
        self.validate_extras(n)
    }

    /// The steps of the task: `round(duration / dt_s)`.
    pub fn n_steps(&self) -> usize {
        (self.scenario.task.duration_s / self.dt_s).round() as usize
    }

    /// Links per finger of the plan's hand.
    pub fn links_per_finger(&self) -> Vec<usize> {
        self.scenario.fingers.iter().map(|f| f.links.len()).collect()
    }

    fn validate_header(&self) -> Result<(), FieldError> {
        if self.format != PLAN_FORMAT {
            return Err(FieldError::new(
                "format",
                format!(
                    "unsupported plan format {} (this build reads {PLAN_FORMAT})",
                    self.format
                ),
            ));
        }
        self.scenario
            .validate()
            .map_err(|e| FieldError::new(format!("scenario.{}", e.field), e.reason))?;
        if self.scenario_digest != scenario_digest(&self.scenario) {
            return Err(FieldError::new(
                "scenario_digest",
                "does not match the embedded scenario: it was edited after planning, or the plan belongs to another scenario",
            ));
        }
        positive("dt_s", self.dt_s)?;
        if self.dt_s != self.scenario.planner.dt_s {
            return Err(FieldError::new(
                "dt_s",
                format!(
                    "{} s differs from scenario.planner.dt_s = {} s (the step is stored twice and must agree)",
                    self.dt_s, self.scenario.planner.dt_s
                ),
            ));
        }
        Ok(())
    }

    fn validate_tau(&self, n: usize) -> Result<(), FieldError> {
        let steps = self.n_steps();
        if self.tau.len() != steps {
            return Err(FieldError::new(
                "tau",
                format!("has {} rows, the task needs {steps} (duration / dt_s)", self.tau.len()),
            ));
        }
        for (k, row) in self.tau.iter().enumerate() {
            finite_values(&|| format!("tau[{k}]"), row, n, "torques")?;
        }
        Ok(())
    }

    /// Step index of time `t` (field `field`), which must lie on the dt grid
    /// inside `[0, duration]`.
    fn grid_step(&self, field: Path<'_>, t: f64) -> Result<usize, FieldError> {
        finite_at(field, t)?;
        let k = t / self.dt_s;
        if (k - k.round()).abs() > STEP_GRID_TOLERANCE * k.abs().max(1.0) {
            return Err(FieldError::new(
                field(),
                format!("{t} s is not a whole number of steps of dt_s = {} s", self.dt_s),
            ));
        }
        if k.round() < 0.0 || k.round() as usize > self.n_steps() {
            return Err(FieldError::new(
                field(),
                format!("{t} s lies outside the task [0, {} s]", self.scenario.task.duration_s),
            ));
        }
        Ok(k.round() as usize)
    }

    fn validate_segments(&self) -> Result<(), FieldError> {
        if self.segments.is_empty() {
            return Err(FieldError::new("segments", "at least one segment is needed"));
        }
        let lpf = self.links_per_finger();
        let mut expected = 0;
        for (i, s) in self.segments.iter().enumerate() {
            let f = format!("segments[{i}]");
            let k0 = self.grid_step(&|| format!("{f}.t0_s"), s.t0_s)?;
            let k1 = self.grid_step(&|| format!("{f}.t1_s"), s.t1_s)?;
            if k0 != expected {
                return Err(FieldError::new(
                    format!("{f}.t0_s"),
                    format!(
                        "starts at {} s, expected {} s (segments are contiguous from 0)",
                        s.t0_s,
                        expected as f64 * self.dt_s
                    ),
                ));
            }
            if k1 <= k0 {
                return Err(FieldError::new(format!("{f}.t1_s"), "must be after t0_s"));
            }
            if s.pose_shift_s
                .iter()
                .any(|x| !x.is_finite() || x.abs() > s.t1_s - s.t0_s)
            {
                return Err(FieldError::new(
                    format!("{f}.pose_shift_s"),
                    "must be finite and no longer than the segment",
                ));
            }
            if !timing_law_admissible(s.timing_law) {
                let floor = timing_law_speed_floor(s.timing_law);
                return Err(FieldError::new(
                    format!("{f}.timing_law"),
                    format!(
                        "{:?} is not an admissible time law [a, b]: it must be finite and keep the object moving \
                         inside the segment (smallest relative speed {floor:.3}, at least {MIN_RELATIVE_SPEED} needed)",
                        s.timing_law
                    ),
                ));
            }
            s.mode
                .check(&lpf)
                .map_err(|e| FieldError::new(format!("{f}.mode"), e.to_string()))?;
            expected = k1;
        }
        if expected != self.n_steps() {
            return Err(FieldError::new(
                format!("segments[{}].t1_s", self.segments.len() - 1),
                format!(
                    "the segments end at {} s, the task lasts {} s",
                    expected as f64 * self.dt_s,
                    self.scenario.task.duration_s
                ),
            ));
        }
        Ok(())
    }

    fn validate_states(&self, n: usize) -> Result<(), FieldError> {
        let (Some(first), Some(last)) = (self.states.first(), self.states.last()) else {
            return Err(FieldError::new(
                "states",
                "at least the states at t = 0 and at the end are needed",
            ));
        };
        let mut previous: Option<usize> = None;
        for (i, s) in self.states.iter().enumerate() {
            let f = || format!("states[{i}]");
            let k = self.grid_step(&|| format!("{}.t_s", f()), s.t_s)?;
            if previous.is_some_and(|p| k <= p) {
                return Err(FieldError::new(
                    format!("{}.t_s", f()),
                    "must be later than the previous state's",
                ));
            }
            previous = Some(k);
            self.validate_sample(&f, s, n)?;
        }
        if self.grid_step(&|| "states[0].t_s".into(), first.t_s)? != 0 {
            return Err(FieldError::new(
                "states[0].t_s",
                "the first planned state must be at t = 0",
            ));
        }
        if previous != Some(self.n_steps()) {
            return Err(FieldError::new(
                format!("states[{}].t_s", self.states.len() - 1),
                format!(
                    "the last planned state is at {} s, the task ends at {} s",
                    last.t_s, self.scenario.task.duration_s
                ),
            ));
        }
        Ok(())
    }

    fn validate_sample(&self, f: Path<'_>, s: &PlannedSample, n: usize) -> Result<(), FieldError> {
        validate_state(&|| format!("{}.state", f()), &s.state, n)?;
        finite_values(
            &|| format!("{}.object_acceleration", f()),
            &s.object_acceleration,
            3,
            "values",
        )?;
        finite_values(
            &|| format!("{}.joint_accelerations_rad_s2", f()),
            &s.joint_accelerations_rad_s2,
            n,
            "values",
        )?;
        for (c, contact) in s.contacts.iter().enumerate() {
            let cf = || format!("{}.contacts[{c}]", f());
            let Some(finger) = self.scenario.fingers.get(contact.finger) else {
                return Err(FieldError::new(
                    format!("{}.finger", cf()),
                    format!(
                        "no finger {} (the hand has {})",
                        contact.finger,
                        self.scenario.fingers.len()
                    ),
                ));
            };
            if contact.link >= finger.links.len() {
                return Err(FieldError::new(
                    format!("{}.link", cf()),
                    format!("finger {} has no link {}", contact.finger, contact.link),
                ));
            }
            finite_at(&|| format!("{}.f_n", cf()), contact.f_n)?;
            finite_at(&|| format!("{}.f_t", cf()), contact.f_t)?;
            finite_values(&|| format!("{}.point_m", cf()), &contact.point_m, 2, "values")?;
        }
        Ok(())
    }

    fn validate_extras(&self, n: usize) -> Result<(), FieldError> {
        if self.cost.kind != self.scenario.planner.cost {
            return Err(FieldError::new(
                "cost.kind",
                format!(
                    "is {}, the scenario's planner.cost is {}",
                    self.cost.kind.name(),
                    self.scenario.planner.cost.name()
                ),
            ));
        }
        finite("cost.value", self.cost.value)?;
        if let Some(g) = &self.initial_grasp {
            finite_values(
                &|| "initial_grasp.joint_angles_deg".into(),
                &g.joint_angles_deg,
                n,
                "angles",
            )?;
            let contacts = self.scenario.task.initial_contacts.len();
            finite_values(
                &|| "initial_grasp.contact_positions_m".into(),
                &g.contact_positions_m,
                contacts,
                "positions",
            )?;
        }
        if let Some(search) = &self.search {
            search.validate(&self.links_per_finger())?;
        }
        Ok(())
    }
}

/// A JSON path, built only when an error names it (validation of a large
/// plan formats no path on the way).
type Path<'a> = &'a dyn Fn() -> String;

/// `v` is finite (the error names `field`).
fn finite_at(field: Path<'_>, v: f64) -> Result<(), FieldError> {
    if v.is_finite() { Ok(()) } else { finite(&field(), v) }
}

/// `v` has `n` finite entries (`what` names them in the message).
fn finite_values(field: Path<'_>, v: &[f64], n: usize, what: &str) -> Result<(), FieldError> {
    if v.len() != n {
        return Err(FieldError::new(
            field(),
            format!("has {} {what}, expected {n}", v.len()),
        ));
    }
    match v.iter().position(|x| !x.is_finite()) {
        Some(j) => finite(&format!("{}[{j}]", field()), v[j]),
        None => Ok(()),
    }
}

/// A state for a hand of `n` joints: finite pose and velocity, `n` finite
/// joint angles and velocities.
fn validate_state(field: Path<'_>, s: &State, n: usize) -> Result<(), FieldError> {
    finite_values(&|| format!("{}.object", field()), &s.object, 3, "values")?;
    finite_values(
        &|| format!("{}.object_velocity", field()),
        &s.object_velocity,
        3,
        "values",
    )?;
    for (name, v) in [
        ("joint_angles_rad", &s.joint_angles_rad),
        ("joint_velocities_rad_s", &s.joint_velocities_rad_s),
    ] {
        let path = || format!("{}.{name}", field());
        if v.len() != n {
            return Err(FieldError::new(
                path(),
                format!("has {} values, the hand has {n} joints", v.len()),
            ));
        }
        finite_values(&path, v, n, "values")?;
    }
    Ok(())
}
