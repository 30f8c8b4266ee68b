//! The planar whole-arm hand and the object: kinematics and dynamics (12), (13).
//!
//! Notation: `θ ∈ R^nθ` stacks the relative joint angles of all fingers in
//! finger order; link `k` of a finger has absolute angle `α_k = Σ_{i≤k} θ_i`
//! and runs from joint point `p_k` to `p_{k+1} = p_k + l_k e_k`, with
//! `e_k = (cos α_k, sin α_k)`. Its centre of mass is at the midpoint. Points
//! are in the world (palm) frame, `(x, z)`.
//!
//! The hand's equation of motion is `Ma(θ) θ̈ = τ − J_Aμᵀ f_A − ga(θ, θ̇)` (13);
//! the object's is `Mo q̈ = G_Aμ f_A + go` (12).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use wholearm_formats::scenario::{LinkRef, Scenario, Shape};

use crate::dual::{Dual, Real, V2};

/// One link of the model, in SI units.
#[derive(Debug, Clone)]
pub struct LinkModel {
    /// Length, m.
    pub length: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Inertia about the centre of mass, kg·m².
    pub inertia: f64,
    /// Half-thickness, m.
    pub radius: f64,
    /// Joint limits, rad.
    pub limits: Option<(f64, f64)>,
    /// Actuator limit of its joint, `|τ| ≤ max`, N·m (`None`: unlimited).
    pub max_torque: Option<f64>,
}

/// One finger: base point, links, and where its joints sit in `θ`.
#[derive(Debug, Clone)]
pub struct FingerModel {
    /// First joint position, m.
    pub base: [f64; 2],
    /// Links from base to tip.
    pub links: Vec<LinkModel>,
    /// Index of its first joint in the full joint vector.
    pub offset: usize,
}

/// The object: an ellipse (a disk has equal semi-axes).
#[derive(Debug, Clone, Copy)]
pub struct ObjectModel {
    /// Semi-axis along the body's first axis, m.
    pub a: f64,
    /// Semi-axis along the body's second axis, m.
    pub b: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Inertia about the centre, kg·m².
    pub inertia: f64,
}

/// The immutable model built once from a validated scenario.
#[derive(Debug, Clone)]
pub struct Model {
    /// The fingers.
    pub fingers: Vec<FingerModel>,
    /// The object.
    pub object: ObjectModel,
    /// Total number of joints `nθ`.
    pub n_joints: usize,
    /// Gravity `(g_x, g_z)`, m/s².
    pub gravity: [f64; 2],
    /// Friction coefficient μ (nominal).
    pub mu: f64,
    /// The smallest and the largest μ of the scenario's declared uncertainty
    /// set (issue 13; `[μ, μ]` without an `uncertainty` block): the range
    /// the planner makes its friction conditions hold over
    /// ([`crate::robust`]).
    pub mu_set: [f64; 2],
    /// Palm segment ends.
    pub palm: [[f64; 2]; 2],
}

impl Model {
    /// Build the model of a validated scenario.
    pub fn new(scenario: &Scenario) -> Self {
        let mut offset = 0;
        let fingers = scenario
            .fingers
            .iter()
            .map(|f| {
                let finger = FingerModel {
                    base: f.base_m,
                    links: f
                        .links
                        .iter()
                        .map(|l| LinkModel {
                            length: l.length_m,
                            mass: l.mass_kg,
                            inertia: l.inertia_kg_m2,
                            radius: l.radius_m,
                            limits: l.joint_limits_deg.map(|[a, b]| (a.to_radians(), b.to_radians())),
                            max_torque: l.max_torque_n_m,
                        })
                        .collect(),
                    offset,
                };
                offset += f.links.len();
                finger
            })
            .collect();
        let (a, b) = match scenario.object.shape {
            Shape::Ellipse { semi_axes_m } => (semi_axes_m[0], semi_axes_m[1]),
            Shape::Disk { radius_m } => (radius_m, radius_m),
        };
        Self {
            fingers,
            object: ObjectModel {
                a,
                b,
                mass: scenario.object.mass_kg,
                inertia: scenario.object.inertia_kg_m2,
            },
            n_joints: offset,
            gravity: scenario.gravity_m_s2,
            mu: scenario.friction,
            mu_set: crate::robust::friction_set(scenario),
            palm: [scenario.palm.from_m, scenario.palm.to_m],
        }
    }

    /// All links, in finger order.
    pub fn links(&self) -> impl Iterator<Item = LinkRef> + '_ {
        self.fingers
            .iter()
            .enumerate()
            .flat_map(|(f, finger)| (0..finger.links.len()).map(move |link| LinkRef { finger: f, link }))
    }

    /// The link model of `l`.
    pub fn link(&self, l: LinkRef) -> &LinkModel {
        &self.fingers[l.finger].links[l.link]
    }

    /// Index in `θ` of the joint of link `l`.
    pub fn joint_index(&self, l: LinkRef) -> usize {
        self.fingers[l.finger].offset + l.link
    }

    /// Joint points `p_0 … p_n` and absolute angles `α_0 … α_{n−1}` of a
    /// finger for the full joint vector `theta` (length `nθ`).
    pub fn finger_points<T: Real>(&self, finger: usize, theta: &[T]) -> (Vec<V2<T>>, Vec<T>) {
        let f = &self.fingers[finger];
        let mut points = Vec::with_capacity(f.links.len() + 1);
        let mut angles = Vec::with_capacity(f.links.len());
        let mut p = V2::cst(f.base);
        let mut alpha = T::cst(0.0);
        points.push(p);
        for (k, link) in f.links.iter().enumerate() {
            alpha = alpha + theta[f.offset + k];
            p = p + V2::unit(alpha).scale(T::cst(link.length));
            angles.push(alpha);
            points.push(p);
        }
        (points, angles)
    }

    /// Frame of link `l`: its joint point `p_k` and unit direction `e_k`.
    pub fn link_frame<T: Real>(&self, l: LinkRef, theta: &[T]) -> (V2<T>, V2<T>) {
        let f = &self.fingers[l.finger];
        let mut p = V2::cst(f.base);
        let mut alpha = T::cst(0.0);
        for k in 0..l.link {
            alpha = alpha + theta[f.offset + k];
            p = p + V2::unit(alpha).scale(T::cst(f.links[k].length));
        }
        alpha = alpha + theta[f.offset + l.link];
        (p, V2::unit(alpha))
    }

    /// Columns of the translational Jacobian `J_p = ∂p/∂θ` (2 × nθ, as `nθ`
    /// vectors) of the material point `p` of link `l` (given in the world
    /// frame): `∂p/∂θ_j = (p − p_j)^⊥` for the joints `j ≤ k` of its finger.
    pub fn point_jacobian<T: Real>(&self, l: LinkRef, p: V2<T>, theta: &[T]) -> Vec<V2<T>> {
        let f = &self.fingers[l.finger];
        let (points, _) = self.finger_points(l.finger, theta);
        let zero = V2::new(T::cst(0.0), T::cst(0.0));
        let mut cols = vec![zero; self.n_joints];
        for j in 0..=l.link {
            cols[f.offset + j] = (p - points[j]).perp();
        }
        cols
    }

    /// Velocity of the material point of link `l` that is at `p` now.
    pub fn point_velocity<T: Real>(&self, l: LinkRef, p: V2<T>, theta: &[T], theta_dot: &[f64]) -> V2<T> {
        let f = &self.fingers[l.finger];
        let (points, _) = self.finger_points(l.finger, theta);
        let mut v = V2::new(T::cst(0.0), T::cst(0.0));
        for j in 0..=l.link {
            v = v + (p - points[j]).perp().scale(T::cst(theta_dot[f.offset + j]));
        }
        v
    }

    /// [`Model::point_velocity`] at the instant of `fr` for a point `p`
    /// carried by link `l` (dual parts: its motion along `θ̇`).
    pub fn point_velocity_at(&self, fr: &Frames, l: LinkRef, p: V2<Dual>, theta_dot: &[f64]) -> V2<Dual> {
        let f = &self.fingers[l.finger];
        let mut v = V2::new(Dual::cst(0.0), Dual::cst(0.0));
        for j in 0..=l.link {
            v = v
                + (p - fr.p[f.offset + j])
                    .perp()
                    .scale(Dual::cst(theta_dot[f.offset + j]));
        }
        v
    }

    /// Centre of mass of link `l`.
    pub fn link_com<T: Real>(&self, l: LinkRef, theta: &[T]) -> V2<T> {
        let (p, e) = self.link_frame(l, theta);
        p + e.scale(T::cst(0.5 * self.link(l).length))
    }

    /// The frames of every link and of the object at `(q, q̇, θ, θ̇)`; see [`Frames`].
    pub fn frames(&self, q: [f64; 3], q_dot: [f64; 3], theta: &[f64], theta_dot: &[f64]) -> Frames {
        let mut fr = Frames::default();
        self.update_frames(&mut fr, q, q_dot, theta, theta_dot);
        fr
    }

    /// Recompute `fr` for `(q, q̇, θ, θ̇)` in place (its buffers are reused).
    /// `θ`, `θ̇` have length nθ.
    pub fn update_frames(&self, fr: &mut Frames, q: [f64; 3], q_dot: [f64; 3], theta: &[f64], theta_dot: &[f64]) {
        // Sized once (nθ entries, overwritten below; a no-op when reused).
        let zero = V2::<Dual>::cst([0.0, 0.0]);
        for v in [&mut fr.p, &mut fr.e, &mut fr.tip] {
            v.resize(self.n_joints, zero);
        }
        // The operations of `finger_points` / `link_frame`, once per link.
        for f in &self.fingers {
            let mut p = V2::<Dual>::cst(f.base);
            let mut alpha = Dual::cst(0.0);
            for (k, link) in f.links.iter().enumerate() {
                let j = f.offset + k;
                alpha = alpha + Dual::new(theta[j], theta_dot[j]);
                let e = V2::unit(alpha);
                fr.p[j] = p;
                fr.e[j] = e;
                p = p + e.scale(Dual::cst(link.length));
                fr.tip[j] = p;
            }
        }
        fr.q = std::array::from_fn(|i| Dual::new(q[i], q_dot[i]));
        fr.u = V2::unit(fr.q[2]);
    }

    /// Hand inertia matrix `Ma(θ)` of (13) (nθ × nθ, symmetric positive
    /// definite): `Σ_links m J_cᵀ J_c + I J_ωᵀ J_ω`, with `J_c` (2 × nθ) the
    /// Jacobian of the link's centre of mass ([`Model::point_jacobian`]) and
    /// `J_ω` (1 × nθ) ones on the joints of the link's chain.
    pub fn mass_matrix(&self, theta: &[f64]) -> DMatrix<f64> {
        let n = self.n_joints;
        let mut m = DMatrix::zeros(n, n);
        for l in self.links() {
            let link = self.link(l);
            let J_c = jacobian_matrix(&self.point_jacobian(l, self.link_com(l, theta), theta), |x| x);
            let J_w = self.angular_jacobian(l);
            m += J_c.transpose() * &J_c * link.mass + J_w.transpose() * &J_w * link.inertia;
        }
        m
    }

    /// The angular Jacobian `J_ω = ∂α_k/∂θ` of link `l` (1 × nθ): ones on
    /// the joints of its chain.
    fn angular_jacobian(&self, l: LinkRef) -> DMatrix<f64> {
        let first = self.fingers[l.finger].offset;
        let k = self.joint_index(l);
        DMatrix::from_fn(
            1,
            self.n_joints,
            |_, j| if (first..=k).contains(&j) { 1.0 } else { 0.0 },
        )
    }

    /// Fast path of [`Model::mass_matrix`] at the instant of `fr`, written
    /// into `m` (resized to nθ × nθ if needed): the entries summed link by
    /// link from the frames' joint points, no Jacobian formed. Agrees to
    /// round-off (test `fast_paths::mass_matrix_into_matches_jacobian_sum`).
    pub fn mass_matrix_into(&self, fr: &Frames, m: &mut DMatrix<f64>) {
        let n = self.n_joints;
        if m.shape() == (n, n) {
            m.as_mut_slice().fill(0.0);
        } else {
            *m = DMatrix::zeros(n, n);
        }
        for l in self.links() {
            let link = self.link(l);
            let f = &self.fingers[l.finger];
            let k = f.offset + l.link;
            let com = fr.p[k].value() + fr.e[k].value().scale(0.5 * link.length);
            for i in 0..=l.link {
                let ci = (com - fr.p[f.offset + i].value()).perp();
                for j in 0..=l.link {
                    let cj = (com - fr.p[f.offset + j].value()).perp();
                    m[(f.offset + i, f.offset + j)] += link.mass * ci.dot(cj) + link.inertia;
                }
            }
        }
    }

    /// Coriolis matrix `C(θ, θ̇) = Σ m J_cᵀ J̇_c` (nθ × nθ), so that the
    /// velocity-product torque is `C θ̇` and `Ṁa − 2C` is skew-symmetric.
    /// `J̇_c` is the dual part of `J_c` evaluated at `θ + θ̇ε`.
    pub fn coriolis_matrix(&self, theta: &[f64], theta_dot: &[f64]) -> DMatrix<f64> {
        let n = self.n_joints;
        let moving: Vec<Dual> = theta.iter().zip(theta_dot).map(|(&x, &v)| Dual::new(x, v)).collect();
        let mut c = DMatrix::zeros(n, n);
        for l in self.links() {
            let cols = self.point_jacobian(l, self.link_com(l, &moving), &moving);
            let J_c = jacobian_matrix(&cols, |x| x.re);
            let J_c_dot = jacobian_matrix(&cols, |x| x.du);
            c += J_c.transpose() * J_c_dot * self.link(l).mass;
        }
        c
    }

    /// Fast path of [`Model::coriolis_matrix`] at the instant of `fr`
    /// (whose dual parts carry `θ̇`), written into `c` (resized to nθ × nθ if
    /// needed). Agrees to round-off (test
    /// `fast_paths::bias_torques_into_matches_jacobian_sum`).
    pub fn coriolis_matrix_into(&self, fr: &Frames, c: &mut DMatrix<f64>) {
        let n = self.n_joints;
        if c.shape() == (n, n) {
            c.as_mut_slice().fill(0.0);
        } else {
            *c = DMatrix::zeros(n, n);
        }
        for l in self.links() {
            let link = self.link(l);
            let f = &self.fingers[l.finger];
            let k = f.offset + l.link;
            let com = fr.p[k] + fr.e[k].scale(Dual::cst(0.5 * link.length));
            for i in 0..=l.link {
                let ci = (com - fr.p[f.offset + i]).perp();
                for j in 0..=l.link {
                    let cj = (com - fr.p[f.offset + j]).perp();
                    c[(f.offset + i, f.offset + j)] += link.mass * (ci.x.re * cj.x.du + ci.z.re * cj.z.du);
                }
            }
        }
    }

    /// `ga(θ, θ̇)` of (13): velocity-product and gravity torques,
    /// `Σ m J_cᵀ (J̇_c θ̇ − g) = C θ̇ − Σ m J_cᵀ g`; length nθ, N·m.
    pub fn bias_torques(&self, theta: &[f64], theta_dot: &[f64]) -> DVector<f64> {
        let mut ga = self.coriolis_matrix(theta, theta_dot) * DVector::from_column_slice(theta_dot);
        let g = nalgebra::Vector2::from(self.gravity);
        for l in self.links() {
            let J_c = jacobian_matrix(&self.point_jacobian(l, self.link_com(l, theta), theta), |x| x);
            ga -= J_c.transpose() * g * self.link(l).mass;
        }
        ga
    }

    /// Fast path of [`Model::bias_torques`] at the instant of `fr` (whose
    /// `θ̇` is `theta_dot`), written into `ga` (resized to nθ if needed); `c`
    /// is scratch for the Coriolis matrix. Agrees to round-off (test
    /// `fast_paths::bias_torques_into_matches_jacobian_sum`).
    pub fn bias_torques_into(&self, fr: &Frames, theta_dot: &[f64], c: &mut DMatrix<f64>, ga: &mut DVector<f64>) {
        let n = self.n_joints;
        self.coriolis_matrix_into(fr, c);
        if ga.len() != n {
            *ga = DVector::zeros(n);
        }
        // `C θ̇`, summed over the columns in order (as nalgebra's gemv does).
        for i in 0..n {
            let mut s = c[(i, 0)] * theta_dot[0];
            for (j, &v) in theta_dot.iter().enumerate().skip(1) {
                s += c[(i, j)] * v;
            }
            ga[i] = s;
        }
        let g = V2::cst(self.gravity);
        let zero = V2::new(0.0, 0.0);
        for l in self.links() {
            let f = &self.fingers[l.finger];
            let k = f.offset + l.link;
            let link = self.link(l);
            let com = fr.p[k].value() + fr.e[k].value().scale(0.5 * link.length);
            for j in 0..n {
                // Columns of joints outside the link's chain are zero.
                let col = if j >= f.offset && j <= k {
                    (com - fr.p[j].value()).perp()
                } else {
                    zero
                };
                ga[j] -= link.mass * col.dot(g);
            }
        }
    }

    /// Hand kinetic energy `½ θ̇ᵀ Ma θ̇`.
    pub fn kinetic_energy(&self, theta: &[f64], theta_dot: &[f64]) -> f64 {
        let v = DVector::from_column_slice(theta_dot);
        0.5 * (v.transpose() * self.mass_matrix(theta) * &v)[0]
    }

    /// Hand potential energy in gravity, `−Σ m gᵀ c`.
    pub fn potential_energy(&self, theta: &[f64]) -> f64 {
        let g = V2::cst(self.gravity);
        self.links()
            .map(|l| -self.link(l).mass * g.dot(self.link_com(l, theta)))
            .sum()
    }

    /// Object mass matrix `Mo = diag(m, m, I)`.
    pub fn object_mass_matrix(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(self.object.mass, self.object.mass, self.object.inertia))
    }

    /// External wrench on the object `go = (m g_x, m g_z, 0)` of (12).
    pub fn object_gravity(&self) -> Vector3<f64> {
        Vector3::new(
            self.object.mass * self.gravity[0],
            self.object.mass * self.gravity[1],
            0.0,
        )
    }

    /// The object's equation of motion (12) solved for the contact wrench:
    /// the `G_Aμ f_A = Mo q̈ − go` the contacts must apply to give the object
    /// the acceleration `q_ddot` (m/s², m/s², rad/s²); N, N, N·m.
    pub fn required_contact_wrench(&self, q_ddot: [f64; 3]) -> Vector3<f64> {
        self.object_mass_matrix() * Vector3::from(q_ddot) - self.object_gravity()
    }

    /// The object's boundary point farthest along unit direction `d`
    /// (support point), at pose `q = (x, z, φ)`.
    pub fn object_support<T: Real>(&self, q: [T; 3], d: V2<T>) -> V2<T> {
        self.object_support_at(V2::new(q[0], q[1]), V2::unit(q[2]), d)
    }

    /// [`Model::object_support`] for the object centred at `c` with first
    /// body axis `u = (cos φ, sin φ)` (as in [`Frames::u`]).
    pub fn object_support_at<T: Real>(&self, c: V2<T>, u: V2<T>, d: V2<T>) -> V2<T> {
        let (a, b) = (self.object.a, self.object.b);
        let v = u.perp();
        let du = d.dot(u);
        let dv = d.dot(v);
        let h = (du * du * (a * a) + dv * dv * (b * b)).sqrt();
        c + u.scale(du * (a * a) / h) + v.scale(dv * (b * b) / h)
    }
}

/// The `2 × nθ` matrix of the Jacobian columns `cols` (as from
/// [`Model::point_jacobian`]), each entry mapped by `part`.
fn jacobian_matrix<T: Real>(cols: &[V2<T>], part: impl Fn(T) -> f64) -> DMatrix<f64> {
    DMatrix::from_fn(2, cols.len(), |r, j| part(if r == 0 { cols[j].x } else { cols[j].z }))
}

/// The hand's equation of motion (13) solved for the torques:
/// `τ = Ma θ̈ + J_Aμᵀ f_A + ga` (length nθ, N·m), with `ma` = `Ma(θ)`
/// (nθ × nθ), `theta_ddot` (nθ), `J_Amu` (k × nθ), `f_A` (k), `ga` (nθ).
pub fn joint_torques(
    ma: &DMatrix<f64>,
    theta_ddot: &[f64],
    J_Amu: &DMatrix<f64>,
    f_A: &DVector<f64>,
    ga: &DVector<f64>,
) -> DVector<f64> {
    ma * DVector::from_column_slice(theta_ddot) + J_Amu.transpose() * f_A + ga
}

/// Fast path of [`joint_torques`] (13): each product summed in the order
/// nalgebra's products use, without the temporaries; the same bits (test
/// `fast_paths::joint_torques_fast_matches_equation`). `k ≥ 1`, `nθ ≥ 1`.
pub fn joint_torques_fast(
    ma: &DMatrix<f64>,
    theta_ddot: &[f64],
    J_Amu: &DMatrix<f64>,
    f_A: &DVector<f64>,
    ga: &DVector<f64>,
) -> Vec<f64> {
    let n = theta_ddot.len();
    let k = f_A.len();
    (0..n)
        .map(|i| {
            let mut m_a = ma[(i, 0)] * theta_ddot[0];
            for j in 1..n {
                m_a += ma[(i, j)] * theta_ddot[j];
            }
            let mut j_f = J_Amu[(0, i)] * f_A[0];
            for r in 1..k {
                j_f += J_Amu[(r, i)] * f_A[r];
            }
            m_a + j_f + ga[i]
        })
        .collect()
}

/// The frames of every link and of the object at one instant `(q, q̇, θ, θ̇)`,
/// computed once (one sine and cosine per joint and one for `φ`) and shared
/// by the contact kinematics, Jacobians and dynamics of that instant
/// ([`Model::update_frames`]).
///
/// Entries are dual numbers whose dual parts are the time derivatives along
/// `(q̇, θ̇)`. Their real parts are bit-identical to the `f64` results of
/// [`Model::link_frame`] and [`Model::finger_points`] (the same operations in
/// the same order), so code using either agrees exactly. Per-link vectors
/// are indexed by the link's joint index (length nθ).
#[derive(Debug, Clone)]
pub struct Frames {
    /// Joint point `p_k` (the link's base), m.
    pub p: Vec<V2<Dual>>,
    /// Unit direction `e_k`.
    pub e: Vec<V2<Dual>>,
    /// End point `p_{k+1} = p_k + l_k e_k`, m.
    pub tip: Vec<V2<Dual>>,
    /// Object pose `q` (dual parts `q̇`).
    pub q: [Dual; 3],
    /// The object's first body axis `u = (cos φ, sin φ)`.
    pub u: V2<Dual>,
}

impl Default for Frames {
    fn default() -> Self {
        let zero = Dual::cst(0.0);
        Frames {
            p: Vec::new(),
            e: Vec::new(),
            tip: Vec::new(),
            q: [zero; 3],
            u: V2::new(zero, zero),
        }
    }
}
