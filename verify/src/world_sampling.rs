//! "True" worlds in which a plan is executed (issue 13): sampled from the
//! plan's declared uncertainty ([`sample_world`]), given by another scenario
//! file ([`given_world`]), or the plan's own model ([`nominal_world`]).
//!
//! A world is the plan's scenario with other physical parameters (object
//! mass and inertia, friction, link masses), an initial state with the
//! object displaced, an actuation delay, and the levels of the torque and
//! measurement noise drawn during an execution. Displacing the object keeps
//! the grasp closed: the fingers close on the object where it really is
//! ([`close_initial_contacts`]: the joint angles move, by the least-norm
//! Gauss–Newton correction, until every initially touching link has its
//! planned gap again).
//!
//! Sampling is seeded and reproducible: world `i` of seed `s` draws from its
//! own ChaCha8 stream (seed `s`, stream `i`), so it does not depend on how
//! many worlds are drawn or in which order or on how many threads.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use wholearm_formats::plan::{Plan, State};
use wholearm_formats::scenario::{FieldError, Scenario, Shape, Uncertainty};

use crate::contact::{ContactBody, all_bodies, gap};
use crate::world::Model;

/// The parameters that make a world differ from the plan's model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldParameters {
    /// True object mass over the planned one.
    pub object_mass_factor: f64,
    /// True object inertia over the planned one.
    pub object_inertia_factor: f64,
    /// True μ over the planned one.
    pub friction_factor: f64,
    /// True mass (and inertia) of each link over the planned one, links in
    /// finger order.
    pub link_mass_factors: Vec<f64>,
    /// Actuation delay, s.
    pub actuation_delay_s: f64,
    /// Initial object displacement `(Δx m, Δz m, Δφ rad)` from the plan's start.
    pub initial_offset: [f64; 3],
}

impl WorldParameters {
    /// The plan's own model: every factor 1, no delay, no displacement.
    pub fn nominal(n_links: usize) -> Self {
        Self {
            object_mass_factor: 1.0,
            object_inertia_factor: 1.0,
            friction_factor: 1.0,
            link_mass_factors: vec![1.0; n_links],
            actuation_delay_s: 0.0,
            initial_offset: [0.0; 3],
        }
    }

    /// The scalar parameters by name, for correlating failures with them:
    /// the link factors enter as their mean, the displacement as its length
    /// (m) and its angle's magnitude (degrees).
    pub fn named(&self) -> [(&'static str, f64); 7] {
        let n = self.link_mass_factors.len().max(1) as f64;
        [
            ("object_mass", self.object_mass_factor),
            ("object_inertia", self.object_inertia_factor),
            ("friction", self.friction_factor),
            ("link_masses", self.link_mass_factors.iter().sum::<f64>() / n),
            ("actuation_delay", self.actuation_delay_s),
            (
                "initial_position_error",
                self.initial_offset[0].hypot(self.initial_offset[1]),
            ),
            ("initial_angle_error", self.initial_offset[2].abs().to_degrees()),
        ]
    }
}

/// A world to execute a plan in.
#[derive(Debug, Clone)]
pub struct World {
    /// Index of the sample (0 for a single world).
    pub index: usize,
    /// How it differs from the plan's model.
    pub parameters: WorldParameters,
    /// The true scenario (the plan's, with the true parameters).
    pub scenario: Scenario,
    /// The true initial state.
    pub initial: State,
    /// Standard deviation of the torque noise per joint and step, N·m.
    pub torque_noise_sd: Vec<f64>,
    /// Standard deviation of the measured object pose per step `(m, m, rad)`.
    pub measurement_sd: [f64; 3],
    /// Seed of this world's noise streams.
    pub noise_seed: u64,
}

/// The plan's own world: its scenario and initial state, no noise, no delay.
/// Executing the plan open loop here is exactly [`crate::verifier::rollout`].
pub fn nominal_world(plan: &Plan) -> World {
    World {
        index: 0,
        parameters: WorldParameters::nominal(plan.scenario.n_joints()),
        scenario: plan.scenario.clone(),
        initial: plan.initial_state.clone(),
        torque_noise_sd: vec![0.0; plan.scenario.n_joints()],
        measurement_sd: [0.0; 3],
        noise_seed: 0,
    }
}

/// SplitMix64: one well-mixed 64-bit value from `x`.
fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// World `index` of `seed`, drawn from `uncertainty` around `plan`'s model
/// (module docs for the distributions, [`Uncertainty`] for the fields).
pub fn sample_world(plan: &Plan, uncertainty: &Uncertainty, seed: u64, index: usize) -> World {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    let mut factor = |r: f64| {
        if r > 0.0 {
            1.0 + r * (2.0 * rng.random::<f64>() - 1.0)
        } else {
            1.0
        }
    };
    let object_mass_factor = factor(uncertainty.object_mass_rel);
    let object_inertia_factor = factor(uncertainty.object_inertia_rel);
    let friction_factor = factor(uncertainty.friction_rel);
    let link_mass_factors: Vec<f64> = (0..plan.scenario.n_joints())
        .map(|_| factor(uncertainty.link_mass_rel))
        .collect();
    let actuation_delay_s = uncertainty.actuation_delay_s * rng.random::<f64>();
    // Uniform in the disk: radius √u·r, angle uniform.
    let radius = uncertainty.initial_position_error_m * rng.random::<f64>().sqrt();
    let direction = std::f64::consts::TAU * rng.random::<f64>();
    let angle = uncertainty.initial_angle_error_deg.to_radians() * (2.0 * rng.random::<f64>() - 1.0);
    let parameters = WorldParameters {
        object_mass_factor,
        object_inertia_factor,
        friction_factor,
        link_mass_factors,
        actuation_delay_s,
        initial_offset: [radius * direction.cos(), radius * direction.sin(), angle],
    };
    let noise_seed = splitmix64(rng.random::<u64>());
    let mut world = build_world(plan, &plan.scenario, parameters, index, noise_seed);
    world.torque_noise_sd = rms_torques(plan)
        .iter()
        .map(|rms| uncertainty.torque_noise_rel * rms)
        .collect();
    world.measurement_sd = [
        uncertainty.measurement_position_noise_m,
        uncertainty.measurement_position_noise_m,
        uncertainty.measurement_angle_noise_deg.to_radians(),
    ];
    world
}

/// The RMS planned torque of each joint, N·m.
pub fn rms_torques(plan: &Plan) -> Vec<f64> {
    let n = plan.scenario.n_joints();
    let steps = plan.tau.len().max(1) as f64;
    (0..n)
        .map(|j| (plan.tau.iter().map(|row| row[j] * row[j]).sum::<f64>() / steps).sqrt())
        .collect()
}

/// The plan's scenario with `parameters` applied (factors on the masses,
/// inertias and friction of `base`, which has the plan's topology), the
/// initial state displaced and the grasp closed on it.
fn build_world(plan: &Plan, base: &Scenario, parameters: WorldParameters, index: usize, noise_seed: u64) -> World {
    let mut scenario = base.clone();
    scenario.object.mass_kg *= parameters.object_mass_factor;
    scenario.object.inertia_kg_m2 *= parameters.object_inertia_factor;
    scenario.friction *= parameters.friction_factor;
    for (link, f) in scenario
        .fingers
        .iter_mut()
        .flat_map(|finger| finger.links.iter_mut())
        .zip(&parameters.link_mass_factors)
    {
        link.mass_kg *= f;
        link.inertia_kg_m2 *= f;
    }
    let initial = close_initial_contacts(plan, &scenario, parameters.initial_offset);
    World {
        index,
        parameters,
        torque_noise_sd: vec![0.0; scenario.n_joints()],
        measurement_sd: [0.0; 3],
        scenario,
        initial,
        noise_seed,
    }
}

/// The initial state with the object displaced by `offset` from the plan's
/// initial pose, and the joint angles corrected (least-norm Gauss–Newton on
/// the gaps, finite-difference Jacobian) so that every body touching the
/// object in the plan's initial state (gap within the activation gap) has
/// its planned gap again. At rest. With a zero offset the plan's initial
/// state itself.
pub fn close_initial_contacts(plan: &Plan, scenario: &Scenario, offset: [f64; 3]) -> State {
    let mut initial = plan.initial_state.clone();
    if offset == [0.0; 3] {
        return initial;
    }
    let model = Model::new(scenario);
    let q0 = initial.object;
    let touching: Vec<(ContactBody, f64)> = all_bodies(&model)
        .into_iter()
        .filter(|b| matches!(b, ContactBody::Link { .. }))
        .map(|b| (b, gap(&model, b, &q0, &initial.joint_angles_rad)))
        .filter(|(_, d)| d.abs() <= wholearm_formats::scenario::CONTACT_ACTIVATION_GAP_M)
        .collect();
    let q: [f64; 3] = std::array::from_fn(|i| q0[i] + offset[i]);
    let mut theta = initial.joint_angles_rad.clone();
    let n = theta.len();
    let residual = |theta: &[f64]| -> DVector<f64> {
        DVector::from_iterator(
            touching.len(),
            touching.iter().map(|&(b, d0)| gap(&model, b, &q, theta) - d0),
        )
    };
    for _ in 0..20 {
        let r = residual(&theta);
        if r.amax() <= 1e-13 {
            break;
        }
        let h = 1e-7;
        let mut jac = DMatrix::zeros(touching.len(), n);
        for j in 0..n {
            let (mut plus, mut minus) = (theta.clone(), theta.clone());
            plus[j] += h;
            minus[j] -= h;
            let column = (residual(&plus) - residual(&minus)) / (2.0 * h);
            jac.set_column(j, &column);
        }
        let Ok(step) = jac.svd(true, true).solve(&r, 1e-12) else {
            break;
        };
        for (t, s) in theta.iter_mut().zip(step.iter()) {
            *t -= s;
        }
    }
    initial.object = q;
    initial.object_velocity = [0.0; 3];
    initial.joint_angles_rad = theta;
    initial.joint_velocities_rad_s = vec![0.0; n];
    initial
}

/// The world another scenario file describes (`wholearm verify --world`):
/// its masses, inertias, friction and gravity, its start pose (the object
/// displaced from the plan's start by the difference), no noise and no delay.
/// It must have the plan's topology and geometry: another number of
/// fingers or links, another shape type or other lengths and positions are
/// bad input, the field named.
pub fn given_world(plan: &Plan, world: &Scenario) -> Result<World, FieldError> {
    check_same_hand(&plan.scenario, world)?;
    let p = &plan.scenario;
    let mut parameters = WorldParameters::nominal(p.n_joints());
    let start = |s: &Scenario| s.task.start.to_q();
    let (s0, s1) = (start(p), start(world));
    parameters.initial_offset = std::array::from_fn(|i| s1[i] - s0[i]);
    // The factors are only reported; the world's own values are used.
    parameters.object_mass_factor = world.object.mass_kg / p.object.mass_kg;
    parameters.object_inertia_factor = world.object.inertia_kg_m2 / p.object.inertia_kg_m2;
    parameters.friction_factor = if p.friction > 0.0 {
        world.friction / p.friction
    } else {
        1.0
    };
    parameters.link_mass_factors = p
        .fingers
        .iter()
        .zip(&world.fingers)
        .flat_map(|(a, b)| a.links.iter().zip(&b.links).map(|(la, lb)| lb.mass_kg / la.mass_kg))
        .collect();
    let mut scenario = p.clone();
    scenario.object.mass_kg = world.object.mass_kg;
    scenario.object.inertia_kg_m2 = world.object.inertia_kg_m2;
    scenario.friction = world.friction;
    scenario.gravity_m_s2 = world.gravity_m_s2;
    for (fa, fb) in scenario.fingers.iter_mut().zip(&world.fingers) {
        for (la, lb) in fa.links.iter_mut().zip(&fb.links) {
            la.mass_kg = lb.mass_kg;
            la.inertia_kg_m2 = lb.inertia_kg_m2;
        }
    }
    let initial = close_initial_contacts(plan, &scenario, parameters.initial_offset);
    Ok(World {
        index: 0,
        parameters,
        torque_noise_sd: vec![0.0; scenario.n_joints()],
        measurement_sd: [0.0; 3],
        scenario,
        initial,
        noise_seed: 0,
    })
}

/// `world` must have `plan`'s hand and object: the same number of fingers
/// and links, shape type, and the same geometry (palm, bases, link lengths
/// and radii, shape dimensions).
fn check_same_hand(plan: &Scenario, world: &Scenario) -> Result<(), FieldError> {
    let differ = |field: String, what: &str| {
        Err(FieldError::new(
            field,
            format!(
                "differs from the plan's scenario: a world may change masses, inertias, friction, gravity and the start pose, not the {what}"
            ),
        ))
    };
    if world.fingers.len() != plan.fingers.len() {
        return differ("fingers".into(), "number of fingers");
    }
    if world.palm != plan.palm {
        return differ("palm".into(), "palm");
    }
    for (i, (fa, fb)) in plan.fingers.iter().zip(&world.fingers).enumerate() {
        if fa.links.len() != fb.links.len() {
            return differ(format!("fingers[{i}].links"), "number of links");
        }
        if fa.base_m != fb.base_m {
            return differ(format!("fingers[{i}].base_m"), "hand's geometry");
        }
        for (k, (la, lb)) in fa.links.iter().zip(&fb.links).enumerate() {
            if la.length_m != lb.length_m {
                return differ(format!("fingers[{i}].links[{k}].length_m"), "hand's geometry");
            }
            if la.radius_m != lb.radius_m {
                return differ(format!("fingers[{i}].links[{k}].radius_m"), "hand's geometry");
            }
        }
    }
    match (&plan.object.shape, &world.object.shape) {
        (Shape::Ellipse { .. }, Shape::Disk { .. }) | (Shape::Disk { .. }, Shape::Ellipse { .. }) => {
            differ("object.shape.type".into(), "object's shape type")
        }
        (a, b) if a != b => differ("object.shape".into(), "object's dimensions"),
        _ => Ok(()),
    }
}
