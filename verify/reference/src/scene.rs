//! The scenario built in rapier2d-f64, and reading its state back.
//!
//! Bodies (world frame = the scenario's `(x, z)` plane, rapier's `(x, y)`):
//! - the palm: one fixed body at the origin carrying a segment collider
//!   from `palm.from_m` to `palm.to_m`; it is the root of the multibody;
//! - each link: a dynamic body whose local frame has its origin at the
//!   link's midpoint (the centre of mass) and its `x` axis along the link,
//!   so the body's angle is the link's absolute angle `α_k`; collider: the
//!   segment `(−L/2, 0) → (L/2, 0)`, a capsule when the link has a radius;
//! - the object: a dynamic body at the object's centre, angle `φ`; collider:
//!   a disk as rapier's exact ball, an ellipse as a convex polygon
//!   ([`ellipse_polygon`]); see [`object_shape`].
//!
//! Every collider has density 0; each body's mass and inertia are set
//! explicitly from the scenario (`additional_mass_properties`, centre of mass
//! at the body origin). Joints: revolute multibody joints, palm → link 0 →
//! link 1 → …, with the joint's parent frame turned by the initial joint angle
//! so that the multibody's coordinate 0 is the plan's initial configuration.
//! Collision groups let the object touch the links and the palm and nothing
//! else touch anything (the verifier models no link–link or link–palm
//! contact either).

use rapier2d_f64::prelude::*;

use wholearm_formats::plan::State;
use wholearm_formats::scenario::{Scenario, Shape};

use super::ReferenceSettings;

/// Collision group of the object.
const GROUP_OBJECT: Group = Group::GROUP_1;
/// Collision group of the links and the palm.
const GROUP_HAND: Group = Group::GROUP_2;

/// Vertices of a convex polygon approximating the ellipse with semi-axes
/// `a, b` (along the body's first and second axes), counter-clockwise, `n ≥ 3`.
///
/// The vertices sit at `s·(a cos ψ_i, b sin ψ_i)`, `ψ_i = 2πi/n`, scaled by
/// `s = 2/(1 + cos(π/n))` so that the polygon's edges cut the ellipse: the
/// radial error (in the ellipse's affine-circle picture) is `±s·(1 − cos(π/n))/2`
/// of the local radius instead of `0 … −(1 − cos(π/n))` for the inscribed
/// polygon, about `±a·(π/n)²/4` (1.1e-4 m for `a` = 0.185 m, `n` = 64).
pub fn ellipse_polygon(a: f64, b: f64, n: usize) -> Vec<[f64; 2]> {
    let n = n.max(3);
    let s = 2.0 / (1.0 + (std::f64::consts::PI / n as f64).cos());
    (0..n)
        .map(|i| {
            let psi = std::f64::consts::TAU * i as f64 / n as f64;
            [s * a * psi.cos(), s * b * psi.sin()]
        })
        .collect()
}

/// The object's collider shape: a disk is rapier's exact ball; an ellipse is
/// the convex polygon of [`ellipse_polygon`] with
/// [`ReferenceSettings::polygon_vertices`] vertices (rapier has no ellipse).
///
/// Why not a polygon for the disk too: a polygon rolling or sliding on a link
/// rocks over its vertices. Measured on a disk (r = 0.1 m, 1 kg) on a segment
/// (`tests/reference_sliding.rs`): sliding at 1 m/s, the 256-gon's normal force
/// swings between 0.5 and 2.3 mg from step to step (the ball: mg to 2e-4);
/// rolling at 1 m/s it loses 0.6 % of its speed in 0.1 s (4096-gon 0.05 %, the
/// ball 0.003 %). On the spin_disk plan the polygon's contact points sit up to
/// 2 mm (256-gon) or 1 mm (4096-gon) from the tangent point, the ball's within
/// 0.1 mm; restarted from the Lemke state every 0.1 s, rapier's object
/// position after 0.1 s is 0.12–0.18 mm (rms) from Lemke's with the 256-gon and
/// 0.035 mm with the ball.
pub(crate) fn object_shape(shape: &Shape, settings: &ReferenceSettings) -> ColliderBuilder {
    match *shape {
        Shape::Disk { radius_m } => ColliderBuilder::ball(radius_m),
        Shape::Ellipse { .. } => {
            let (a, b) = shape.semi_axes();
            let pts: Vec<Vector> = ellipse_polygon(a, b, settings.polygon_vertices)
                .into_iter()
                .map(v)
                .collect();
            ColliderBuilder::convex_polyline(pts).expect("a regular sampling of an ellipse is convex")
        }
    }
}

/// A link of the hand in the rapier world.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LinkBody {
    pub finger: usize,
    pub link: usize,
    pub body: RigidBodyHandle,
    pub collider: ColliderHandle,
}

/// The scenario as a rapier world, with the handles needed to drive and read it.
pub(crate) struct Scene {
    pub world: PhysicsWorld,
    pub object: RigidBodyHandle,
    pub object_collider: ColliderHandle,
    pub palm_collider: ColliderHandle,
    /// Links in joint order (finger by finger, base outward): index = joint index.
    pub links: Vec<LinkBody>,
    /// Index of the parent link in `links` for each joint (`None`: the palm).
    pub parent: Vec<Option<usize>>,
    pub mu: f64,
}

/// Every collider's material: massless (bodies carry the scenario's mass
/// properties), friction `mu` with the `Min` combine rule (so the pair's
/// coefficient is `mu`), no restitution, in `groups`.
fn material(builder: ColliderBuilder, mu: f64, groups: InteractionGroups) -> ColliderBuilder {
    builder
        .density(0.0)
        .friction(mu)
        .friction_combine_rule(CoefficientCombineRule::Min)
        .restitution(0.0)
        .restitution_combine_rule(CoefficientCombineRule::Min)
        .collision_groups(groups)
}

fn v(p: [f64; 2]) -> Vector {
    Vector::new(p[0], p[1])
}

impl Scene {
    /// Build the world for `scenario` at the state `initial`. Preconditions:
    /// the scenario is validated and `initial` has its `nθ` joints.
    pub fn new(scenario: &Scenario, initial: &State, settings: &ReferenceSettings, dt_s: f64) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = v(scenario.gravity_m_s2);
        world.integration_parameters = integration_parameters(settings, dt_s);
        let mu = scenario.friction;
        let hand_groups = InteractionGroups::new(GROUP_HAND, GROUP_OBJECT, InteractionTestMode::And);
        let object_groups = InteractionGroups::new(GROUP_OBJECT, GROUP_HAND, InteractionTestMode::And);

        // The palm: fixed, the multibody's root.
        let palm = world.insert_body(RigidBodyBuilder::fixed());
        let palm_collider = world.insert_collider(
            material(
                ColliderBuilder::segment(v(scenario.palm.from_m), v(scenario.palm.to_m)),
                mu,
                hand_groups,
            ),
            Some(palm),
        );
        let (links, parent) = insert_fingers(&mut world, scenario, initial, palm, hand_groups);
        set_joint_velocities(&mut world, &links, initial);
        let (object, object_collider) = insert_object(&mut world, scenario, initial, settings, object_groups);
        Scene {
            world,
            object,
            object_collider,
            palm_collider,
            links,
            parent,
            mu,
        }
    }

    /// Absolute angle and angular velocity of joint `j`'s link.
    fn link_angle(&self, j: usize) -> (f64, f64) {
        let rb = &self.world.bodies[self.links[j].body];
        (rb.rotation().angle(), rb.angvel())
    }

    /// Relative joint angles (wrapped to `(−π, π]` around `previous`) and
    /// joint velocities, from the link bodies' poses.
    pub fn joint_state(&self, previous: &[f64], theta: &mut [f64], theta_dot: &mut [f64]) {
        for j in 0..self.links.len() {
            let (a, w) = self.link_angle(j);
            let (ap, wp) = match self.parent[j] {
                Some(p) => self.link_angle(p),
                None => (0.0, 0.0),
            };
            theta[j] = previous[j] + wrap(a - ap - previous[j]);
            theta_dot[j] = w - wp;
        }
    }

    /// Object pose `(x, z, φ)` (φ unwrapped around `previous_phi`) and velocity.
    pub fn object_state(&self, previous_phi: f64) -> ([f64; 3], [f64; 3]) {
        let rb = &self.world.bodies[self.object];
        let t = rb.translation();
        let phi = previous_phi + wrap(rb.rotation().angle() - previous_phi);
        let lv = rb.linvel();
        ([t.x, t.y, phi], [lv.x, lv.y, rb.angvel()])
    }

    /// Apply joint torques `tau` (`nθ`, N·m) for the next step: `+τ_j` on
    /// joint `j`'s link, `−τ_j` on its parent (nothing on the fixed palm).
    /// Earlier torques are cleared first (rapier keeps user torques until reset).
    pub fn set_torques(&mut self, tau: &[f64]) {
        for l in &self.links {
            self.world.bodies[l.body].reset_torques(true);
        }
        for (j, &t) in tau.iter().enumerate() {
            self.world.bodies[self.links[j].body].add_torque(t, true);
            if let Some(p) = self.parent[j] {
                self.world.bodies[self.links[p].body].add_torque(-t, true);
            }
        }
    }

    /// The contacts of the last step between the object and each link and the
    /// palm that carried a normal impulse, in (finger, link) order, palm last.
    /// `dt_s`: the step, to turn impulses into forces; `slip_velocity_m_s`: the
    /// slip threshold.
    pub fn contacts(&self, dt_s: f64, slip_velocity_m_s: f64) -> Vec<super::ReferenceContact> {
        let mut out = Vec::new();
        let bodies = self
            .links
            .iter()
            .map(|l| (Some((l.finger, l.link)), l.collider, Some(l.body)))
            .chain(std::iter::once((None, self.palm_collider, None)));
        for (which, collider, body) in bodies {
            if let Some(c) = self.pair_contact(collider, body, dt_s, slip_velocity_m_s) {
                out.push(super::ReferenceContact {
                    finger: which.map(|w| w.0),
                    link: which.map(|w| w.1),
                    ..c
                });
            }
        }
        out
    }

    fn pair_contact(
        &self,
        other: ColliderHandle,
        other_body: Option<RigidBodyHandle>,
        dt_s: f64,
        slip_velocity_m_s: f64,
    ) -> Option<super::ReferenceContact> {
        let pair = self.world.contact_pair(self.object_collider, other)?;
        let object_first = pair.collider1 == self.object_collider;
        let obj = &self.world.bodies[self.object];
        let (mut f_n, mut f_t, mut gap) = (0.0, 0.0, f64::INFINITY);
        let (mut p_sum, mut w_sum) = ([0.0, 0.0], 0.0);
        let mut normal = [0.0, 0.0];
        for m in pair.solver_manifolds() {
            // World normal: outward of collider 1. The object's inward normal N
            // (direction of the force on the object) is −n₁ if the object is
            // collider 1, +n₁ otherwise.
            let n1 = m.data.normal;
            let n = if object_first { [-n1.x, -n1.y] } else { [n1.x, n1.y] };
            let t = [-n[1], n[0]];
            for pt in &m.points {
                // Impulses apply to collider 1's body: +impulse along n₁.
                let jn = pt.data.impulse;
                let jt = pt.data.tangent_impulse[0];
                if jn <= 0.0 {
                    continue;
                }
                // Force on the object: along N with magnitude jn/dt; the friction
                // impulse is along the tangent rapier uses for n₁ (t₁ = (n₁ₓ, n₁ᵧ) turned by −90°).
                let t1 = [n1.y, -n1.x];
                let sign = if object_first { 1.0 } else { -1.0 };
                let ft_world = [sign * jt * t1[0] / dt_s, sign * jt * t1[1] / dt_s];
                f_n += jn / dt_s;
                f_t += ft_world[0] * t[0] + ft_world[1] * t[1];
                normal = n;
                gap = gap.min(pt.dist);
                let lp = if object_first { pt.local_p1 } else { pt.local_p2 };
                let wp = obj.position() * lp;
                p_sum = [p_sum[0] + jn * wp.x, p_sum[1] + jn * wp.y];
                w_sum += jn;
            }
        }
        if w_sum <= 0.0 {
            return None;
        }
        let p = [p_sum[0] / w_sum, p_sum[1] / w_sum];
        let pv = Vector::new(p[0], p[1]);
        let v_obj = obj.velocity_at_point(pv);
        let v_link = other_body.map_or(Vector::ZERO, |h| self.world.bodies[h].velocity_at_point(pv));
        let t = [-normal[1], normal[0]];
        let v_t = (v_obj.x - v_link.x) * t[0] + (v_obj.y - v_link.y) * t[1];
        let friction_ratio = if f_n > 0.0 { f_t.abs() / (self.mu * f_n) } else { 0.0 };
        Some(super::ReferenceContact {
            finger: None,
            link: None,
            f_n,
            f_t,
            friction_ratio,
            v_t,
            slipping: slips(v_t, f_t, friction_ratio, slip_velocity_m_s),
            gap_m: gap,
            point_m: p,
            normal,
        })
    }
}

/// Whether a contact slides: its slip speed exceeds `slip_velocity_m_s`, or
/// its friction force is on the cone's edge (rapier clamped it) and opposes
/// the slip (Coulomb's sliding, however slow).
fn slips(v_t: f64, f_t: f64, friction_ratio: f64, slip_velocity_m_s: f64) -> bool {
    v_t.abs() > slip_velocity_m_s || (friction_ratio >= 1.0 - CONE_EDGE && v_t * f_t < 0.0)
}

/// A friction ratio within this of 1 is on the cone's edge.
const CONE_EDGE: f64 = 1e-6;

/// rapier's integration parameters for our settings: step `dt_s`, substeps,
/// contact softness on every contact (also those with the fixed palm), no
/// contact recycling (it keeps stale contact points while bodies move less
/// than a few cm).
pub(crate) fn integration_parameters(settings: &ReferenceSettings, dt_s: f64) -> IntegrationParameters {
    let softness = SpringCoefficients::new(settings.contact_natural_frequency_hz, settings.contact_damping_ratio);
    IntegrationParameters {
        dt: dt_s,
        num_solver_iterations: settings.substeps.max(1),
        contact_softness: softness,
        static_contact_softness: softness,
        contact_recycling: false,
        ..IntegrationParameters::default()
    }
}

/// `a` wrapped to `(−π, π]`.
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// The fingers' links as dynamic bodies at `initial`'s configuration and
/// velocities, each joined to its parent (the palm body `palm` or the
/// previous link) by a revolute multibody joint. Returns the links in joint
/// order and each joint's parent link (`None`: the palm).
fn insert_fingers(
    world: &mut PhysicsWorld,
    scenario: &Scenario,
    initial: &State,
    palm: RigidBodyHandle,
    hand_groups: InteractionGroups,
) -> (Vec<LinkBody>, Vec<Option<usize>>) {
    let mu = scenario.friction;
    let mut links: Vec<LinkBody> = Vec::new();
    let mut parent = Vec::new();
    let mut joint = 0;
    for (f, finger) in scenario.fingers.iter().enumerate() {
        let mut p = finger.base_m;
        let mut alpha = 0.0;
        let mut omega = 0.0;
        let mut v_joint = [0.0, 0.0];
        for (k, link) in finger.links.iter().enumerate() {
            let theta0 = initial.joint_angles_rad[joint];
            alpha += theta0;
            omega += initial.joint_velocities_rad_s[joint];
            let u = [alpha.cos(), alpha.sin()];
            let half = 0.5 * link.length_m;
            let c = [p[0] + half * u[0], p[1] + half * u[1]];
            let v_c = [v_joint[0] - omega * half * u[1], v_joint[1] + omega * half * u[0]];
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(Pose::new(v(c), alpha))
                    .linvel(v(v_c))
                    .angvel(omega)
                    .additional_mass_properties(MassProperties::new(Vector::ZERO, link.mass_kg, link.inertia_kg_m2))
                    .can_sleep(false),
            );
            let shape = if link.radius_m > 0.0 {
                ColliderBuilder::capsule_x(half, link.radius_m)
            } else {
                ColliderBuilder::segment(Vector::new(-half, 0.0), Vector::new(half, 0.0))
            };
            let collider = world.insert_collider(material(shape, mu, hand_groups), Some(body));
            // Joint: parent frame at the joint, turned by the initial joint angle.
            let (parent_body, anchor) = if k == 0 {
                (palm, finger.base_m)
            } else {
                (links[joint - 1].body, [0.5 * finger.links[k - 1].length_m, 0.0])
            };
            let data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(Pose::new(v(anchor), theta0))
                .local_frame2(Pose::new(Vector::new(-half, 0.0), 0.0))
                .contacts_enabled(false)
                .build();
            world
                .insert_multibody_joint(parent_body, body, data)
                .expect("a chain from the palm is a valid multibody");
            parent.push(if k == 0 { None } else { Some(joint - 1) });
            links.push(LinkBody {
                finger: f,
                link: k,
                body,
                collider,
            });
            let tip_arm = [-omega * link.length_m * u[1], omega * link.length_m * u[0]];
            v_joint = [v_joint[0] + tip_arm[0], v_joint[1] + tip_arm[1]];
            p = [p[0] + link.length_m * u[0], p[1] + link.length_m * u[1]];
            joint += 1;
        }
    }
    (links, parent)
}

/// The multibody's joint velocities from `initial`, without rapier's default
/// joint damping (0.1 N·m·s/rad per angular DOF).
fn set_joint_velocities(world: &mut PhysicsWorld, links: &[LinkBody], initial: &State) {
    if let Some(first) = links.first() {
        let (mb, _) = world
            .multibody_joints
            .get_mut(MultibodyJointHandle(first.body.0))
            .expect("the first link is a multibody link");
        mb.damping_mut().fill(0.0);
        let ids: Vec<usize> = links
            .iter()
            .map(|l| {
                let (mb, id) = world
                    .multibody_joints
                    .get(MultibodyJointHandle(l.body.0))
                    .expect("every link is a multibody link");
                mb.link(id).expect("link id").assembly_id()
            })
            .collect();
        let (mb, _) = world
            .multibody_joints
            .get_mut(MultibodyJointHandle(first.body.0))
            .expect("the first link is a multibody link");
        let mut vel = mb.generalized_velocity_mut();
        for (j, id) in ids.into_iter().enumerate() {
            vel[id] = initial.joint_velocities_rad_s[j];
        }
    }
}

/// The object as a dynamic body at `initial`'s pose and velocity, with its
/// collider (see [`object_shape`]): `(body, collider)`.
fn insert_object(
    world: &mut PhysicsWorld,
    scenario: &Scenario,
    initial: &State,
    settings: &ReferenceSettings,
    object_groups: InteractionGroups,
) -> (RigidBodyHandle, ColliderHandle) {
    let mu = scenario.friction;
    let q = initial.object;
    let qd = initial.object_velocity;
    let object = world.insert_body(
        RigidBodyBuilder::dynamic()
            .pose(Pose::new(Vector::new(q[0], q[1]), q[2]))
            .linvel(Vector::new(qd[0], qd[1]))
            .angvel(qd[2])
            .additional_mass_properties(MassProperties::new(
                Vector::ZERO,
                scenario.object.mass_kg,
                scenario.object.inertia_kg_m2,
            ))
            .can_sleep(false),
    );
    let object_collider = world.insert_collider(
        material(object_shape(&scenario.object.shape, settings), mu, object_groups),
        Some(object),
    );
    (object, object_collider)
}

#[cfg(test)]
mod tests {
    use super::slips;

    #[test]
    fn a_contact_slides_when_fast_or_on_the_cone_edge_against_its_slip() {
        // Faster than the threshold: sliding, wherever the force is.
        assert!(slips(2e-3, -0.1, 0.5, 1e-3));
        assert!(slips(-2e-3, 0.0, 0.0, 1e-3));
        // Slow, but the friction force is clamped on the cone and opposes the slip: Coulomb sliding.
        assert!(slips(3e-6, -0.4, 1.0, 1e-3));
        assert!(slips(-3e-6, 0.4, 1.0 + 1e-12, 1e-3));
        // Slow and inside the cone: a sticking contact that creeps.
        assert!(!slips(6e-5, -1.8, 0.69, 1e-3));
        assert!(!slips(3e-6, -0.4, 1.0 - 1e-3, 1e-3));
        // On the edge but the force does not oppose the slip: not a slide of this contact.
        assert!(!slips(3e-6, 0.4, 1.0, 1e-3));
        // At rest on the edge: no slip.
        assert!(!slips(0.0, 0.4, 1.0, 1e-3));
    }
}
