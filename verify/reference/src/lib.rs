//! rapier2d as a second, independent reference simulator (DESIGN.md,
//! "rapier2d reference"): the scenario built in rapier2d-f64, the plan's
//! torques replayed step by step, open loop or with joint-level PD tracking,
//! and compared with the verifier's Lemke rollout and with the plan.
//!
//! Stages:
//! 1. [`scene`]: the scenario as a rapier world (palm fixed, links dynamic,
//!    the object as rapier's ball (a disk) or a fine convex polygon (an
//!    ellipse), μ on every collider with the `Min`
//!    combine rule, restitution 0, no collisions between jointed bodies,
//!    contact recycling off).
//! 2. [`rapier_rollout`]: the torques `tau[k]` held over `[k·dt, (k+1)·dt)`
//!    (one rapier step of `dt` per plan step, with
//!    [`ReferenceSettings::substeps`] solver substeps inside it), plus the PD
//!    term of [`Tracking`] when asked; records per step the object pose, the
//!    joint angles (relative, from the link bodies' poses) and the contacts
//!    (which bodies carry force, whether each slips).
//! 3. [`lemke_rollout`]: the verifier's rollout with the same optional PD
//!    tracking, built on the public [`wholearm_verify::forward::Forward`] API.
//! 4. [`compare`]: both beside the plan, open loop and tracked
//!    ([`ComparisonReport`]); [`sensitivity_sweep`] varies rapier's polygon
//!    resolution, substeps and contact softness.
//!
//! **Joints: revolute multibody joints** (reduced coordinates), not impulse
//! joints. The verifier's model is in joint coordinates, so a multibody
//! keeps the hand exactly on its kinematic chain: the comparison then measures
//! the contact model (soft contacts, polygon facets, no exact static
//! friction), not joint drift or the compliance of impulse joints, which in a
//! closed grasp loop would add a second spring in series with the contacts.
//! rapier gives multibody joints a default damping of 0.1 N·m·s/rad; it is
//! set to 0 here. Joint torques are applied as `+τ` on the child link and
//! `−τ` on the parent (the multibody maps these body torques onto the
//! joint's generalised force exactly).
//!
//! rapier's contacts are soft and it has no true static friction (a sticking
//! contact creeps at a velocity set by the contact softness), so agreement is
//! a tolerance envelope, measured and reported, not equality.

pub mod closed_loop;
mod compare;
mod lemke;
pub mod scene;
mod tracking;

pub use compare::{
    BodyAgreement, ComparisonReport, ExecutionComparison, ReferenceFailure, ReferenceVerdict, SimulatorSummary,
    SweepAxes, SweepPoint, SweepReport, compare, modes_of_steps, rapier_modes, sensitivity_sweep,
};
pub use lemke::lemke_rollout;
pub use scene::ellipse_polygon;
pub use tracking::{JointReference, Tracking};

use serde::Serialize;

use wholearm_formats::plan::Plan;
use wholearm_verify::saturation::{JointSaturation, TorqueLimits};

/// Settings of the rapier reference. Every field has a default (in brackets).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceSettings {
    /// Vertices of the convex polygon that stands for an ellipse [256] (a
    /// disk is rapier's exact ball and ignores this)
    /// (facet error about `±a·(π/n)²/4`: 7e-6 m for `a` = 0.185 m; facet
    /// length 4.2 mm on the paper's ellipse).
    pub polygon_vertices: usize,
    /// rapier solver substeps per plan step (`IntegrationParameters::num_solver_iterations`) [4].
    pub substeps: usize,
    /// Natural frequency of rapier's soft contact constraint, Hz [120]
    /// (rapier's default is 30, which lets the 3 kg object sink 1.5 mm into
    /// the links; 120 Hz gives 0.15 mm). Applied to every contact, also those
    /// with the fixed palm.
    pub contact_natural_frequency_hz: f64,
    /// Damping ratio of rapier's soft contact constraint [5] (rapier's default: 10).
    pub contact_damping_ratio: f64,
    /// A contact slips when its relative tangential velocity exceeds this, m/s [1e-3],
    /// or, however slowly, when its friction force is on the cone's edge and
    /// opposes the slip (rapier clamped it: Coulomb's sliding). rapier's
    /// sticking contacts creep (up to about 6e-5 m/s inside the cone on the
    /// paper plan), so this is larger than the verifier's
    /// [`wholearm_verify::forward::STICK_VELOCITY_M_S`].
    pub slip_velocity_m_s: f64,
    /// Gains of the tracked execution in [`compare`] [`Tracking::default`].
    pub tracking: Tracking,
    /// A body that carries force at at least this fraction of the steps
    /// "stays closed" (chatter at switching times is allowed) [0.98].
    pub stays_closed_fraction: f64,
    /// The rapier verdict ([`compare::ReferenceVerdict`]): the tracked
    /// execution's final object position must be within this of the goal, m
    /// [0.002] (the verifier's own goal tolerance; measured on every data/ plan
    /// and the paper plan: 0.11–0.67 mm, the largest on `three_links`; README,
    /// "The verdict on modes, torque limits and the rapier replay").
    pub tracked_position_envelope_m: f64,
    /// … and its final angle within this, degrees [0.5] (measured: at most
    /// 0.42°, `three_links`; 0.19° on the paper plan).
    pub tracked_angle_envelope_deg: f64,
    /// A body's closed fraction of the steps in the tracked rapier execution
    /// may differ from the plan's by at most this [0.02] (40 ms of a 2 s task).
    pub closed_fraction_tolerance: f64,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        ReferenceSettings {
            polygon_vertices: 256,
            substeps: 4,
            contact_natural_frequency_hz: 120.0,
            contact_damping_ratio: 5.0,
            slip_velocity_m_s: 1e-3,
            tracking: Tracking::default(),
            stays_closed_fraction: 0.98,
            tracked_position_envelope_m: 0.002,
            tracked_angle_envelope_deg: 0.5,
            closed_fraction_tolerance: 0.02,
        }
    }
}

/// A contact in the rapier world during one step (only contacts that carried
/// a normal impulse are recorded).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceContact {
    /// Finger index, 0-based (`None` for the palm).
    pub finger: Option<usize>,
    /// Link index, 0-based (`None` for the palm).
    pub link: Option<usize>,
    /// Normal force on the object along its inward normal `N`, N (impulse / dt).
    pub f_n: f64,
    /// Tangential force on the object along `T = perp(N)`, N.
    pub f_t: f64,
    /// `|f_T| / (μ f_N)`: 1 on the friction cone's edge.
    pub friction_ratio: f64,
    /// Relative tangential velocity (object minus link) at the contact, m/s, after the step.
    pub v_t: f64,
    /// `|v_T|` above [`ReferenceSettings::slip_velocity_m_s`], or the friction
    /// force on the cone's edge (`friction_ratio` ≥ 1 − 1e-6) against a nonzero slip.
    pub slipping: bool,
    /// Smallest signed distance of the contact's points, m (negative: penetration).
    pub gap_m: f64,
    /// Contact point (impulse-weighted mean of the manifold's points on the object), m.
    pub point_m: [f64; 2],
    /// Object's inward normal `N`.
    pub normal: [f64; 2],
}

/// One recorded step of a rapier rollout: the state at `t = k·dt` and the
/// contacts of the step that ended there (none at `k = 0`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceStep {
    /// Time, s.
    pub t_s: f64,
    /// Object pose `(x m, z m, φ rad)`, φ continuous (not wrapped).
    pub object: [f64; 3],
    /// Object velocity `(ẋ, ż, φ̇)`.
    pub object_velocity: [f64; 3],
    /// Relative joint angles from the link bodies' poses, rad.
    pub joint_angles_rad: Vec<f64>,
    /// Joint velocities, rad/s.
    pub joint_velocities_rad_s: Vec<f64>,
    /// Torques applied over the step that ended here (feed-forward plus PD,
    /// saturated at the scenario's `max_torque_n_m`), N·m; empty at `k = 0`.
    pub tau: Vec<f64>,
    /// Contacts that carried force during the step that ended here.
    pub contacts: Vec<ReferenceContact>,
}

/// A rapier rollout of a plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceTrajectory {
    /// Plan step, s.
    pub dt_s: f64,
    /// Steps `k = 0 …` (one more than the torque rows unless the state became non-finite).
    pub steps: Vec<ReferenceStep>,
    /// Time at which the state became non-finite, if it did.
    pub non_finite_at_s: Option<f64>,
    /// Largest penetration of a force-carrying contact, m (≥ 0).
    pub max_penetration_m: f64,
    /// Whether PD tracking was on.
    pub tracked: bool,
    /// Per torque-limited joint, what the saturation did (empty without limits).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub saturation: Vec<JointSaturation>,
}

/// Replay `plan`'s torques in rapier2d, open loop (`tracking: None`) or with
/// joint-level PD tracking of the planned joint trajectory added to the
/// feed-forward torques. Precondition: `plan` validated ([`Plan::validate`]).
///
/// Per plan step `k`: torques `τ = tau[k] + PD(t_k)`, saturated at the
/// scenario's `max_torque_n_m` ([`TorqueLimits`]), applied as body torques,
/// one rapier step of `dt`, then the state and contacts are read back.
pub fn rapier_rollout(plan: &Plan, settings: &ReferenceSettings, tracking: Option<&Tracking>) -> ReferenceTrajectory {
    let dt = plan.dt_s;
    let mut scene = scene::Scene::new(&plan.scenario, &plan.initial_state, settings, dt);
    let reference = tracking.map(|_| JointReference::new(plan));
    let nj = plan.scenario.n_joints();
    let init = &plan.initial_state;
    let mut traj = ReferenceTrajectory {
        dt_s: dt,
        steps: Vec::with_capacity(plan.tau.len() + 1),
        non_finite_at_s: None,
        max_penetration_m: 0.0,
        tracked: tracking.is_some(),
        saturation: Vec::new(),
    };
    let mut limits = TorqueLimits::new(&plan.scenario);
    traj.steps.push(ReferenceStep {
        t_s: 0.0,
        object: init.object,
        object_velocity: init.object_velocity,
        joint_angles_rad: init.joint_angles_rad.clone(),
        joint_velocities_rad_s: init.joint_velocities_rad_s.clone(),
        tau: Vec::new(),
        contacts: Vec::new(),
    });
    let mut tau = vec![0.0; nj];
    let mut th = init.joint_angles_rad.clone();
    let mut thd = init.joint_velocities_rad_s.clone();
    let mut phi = init.object[2];
    for (k, row) in plan.tau.iter().enumerate() {
        let t = k as f64 * dt;
        tau.copy_from_slice(row);
        if let (Some(gains), Some(r)) = (tracking, &reference) {
            gains.add_pd(r, t, &th, &thd, &mut tau);
        }
        limits.apply(&mut tau);
        scene.set_torques(&tau);
        scene.world.step();
        let prev = th.clone();
        scene.joint_state(&prev, &mut th, &mut thd);
        let (q, qd) = scene.object_state(phi);
        phi = q[2];
        let contacts = scene.contacts(dt, settings.slip_velocity_m_s);
        for c in &contacts {
            traj.max_penetration_m = traj.max_penetration_m.max(-c.gap_m);
        }
        let finite = q.iter().chain(&qd).chain(&th).chain(&thd).all(|v| v.is_finite());
        if !finite {
            traj.non_finite_at_s = Some(t);
            break;
        }
        traj.steps.push(ReferenceStep {
            t_s: (k + 1) as f64 * dt,
            object: q,
            object_velocity: qd,
            joint_angles_rad: th.clone(),
            joint_velocities_rad_s: thd.clone(),
            tau: tau.clone(),
            contacts,
        });
    }
    traj.saturation = limits.report();
    traj
}
