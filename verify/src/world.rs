//! The verifier's own model of the world: the object (3 DOF), the hand's
//! serial chains and the fixed palm, with their kinematics and equations of
//! motion (12), (13).
//!
//! Conventions (DESIGN.md): plane `(x, z)`, angles from `+x` toward `+z`,
//! `perp(v) = (−v_z, v_x)` is `v` turned by +90°, the planar cross product is
//! `a × b = a_x b_z − a_z b_x`. Joint angles are relative: link `k` of a
//! finger has absolute angle `α_k = θ_0 + … + θ_k`. Links are straight bars
//! from joint `k` at `p_k` to `p_{k+1} = p_k + L_k (cos α_k, sin α_k)`, centre
//! of mass at the midpoint. Generalised coordinates `x = (q, θ)` with
//! `q = (x, z, φ)` and `θ` all joints of all fingers in finger order.
//!
//! The [`Model`] is built once from a validated scenario and never changes
//! (immutable model, mutable state).

use nalgebra::{DMatrix, DVector};

use crate::jet::Real;
use wholearm_formats::scenario::Scenario;

/// `v` turned by +90°.
#[inline]
pub fn perp(v: [f64; 2]) -> [f64; 2] {
    [-v[1], v[0]]
}

/// Planar cross product `a × b = a_x b_z − a_z b_x`.
#[inline]
pub fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Dot product.
#[inline]
pub fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

#[inline]
pub(crate) fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// One link of a chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkModel {
    /// Joint-to-joint length `L`, m.
    pub length: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Inertia about the centre of mass, kg·m².
    pub inertia: f64,
    /// Half-thickness (capsule radius), m.
    pub radius: f64,
}

/// One finger: a serial chain of revolute links based at `base`.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainModel {
    /// Position of the first joint, world frame, m.
    pub base: [f64; 2],
    /// Links from the palm outward.
    pub links: Vec<LinkModel>,
    /// Index of this finger's first joint in the full joint vector.
    pub offset: usize,
}

/// The object: an ellipse (a disk has `a = b`) with centre of mass at its centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectModel {
    /// Semi-axis along the body's first axis, m.
    pub a: f64,
    /// Semi-axis along the body's second axis, m.
    pub b: f64,
    /// Mass `m`, kg.
    pub mass: f64,
    /// Inertia `I` about the centre, kg·m².
    pub inertia: f64,
}

/// The palm: a fixed segment with the unit normal `n` toward the object's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PalmModel {
    /// One end, m.
    pub from: [f64; 2],
    /// Unit direction from `from` to the other end.
    pub dir: [f64; 2],
    /// Length, m.
    pub length: f64,
    /// Unit normal, the palm's direction turned by ±90° so that `n_z ≥ 0`.
    pub normal: [f64; 2],
}

/// The immutable model of hand, object and palm.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The fingers.
    pub fingers: Vec<ChainModel>,
    /// Total number of joints `nθ`.
    pub n_joints: usize,
    /// The object.
    pub object: ObjectModel,
    /// The palm.
    pub palm: PalmModel,
    /// Gravity `(g_x, g_z)`, m/s².
    pub gravity: [f64; 2],
    /// Coulomb friction μ, used for every link and for the palm.
    pub mu: f64,
}

/// Joint positions and absolute link angles of one finger.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainPose {
    /// `p_0 … p_n`: the joints and the tip, world frame (`n + 1` points).
    pub joints: Vec<[f64; 2]>,
    /// Unit direction `u_k` of each link (`n` vectors).
    pub dirs: Vec<[f64; 2]>,
    /// Absolute angular velocity `ω_k = θ̇_0 + … + θ̇_k` of each link.
    pub omega: Vec<f64>,
}

impl Model {
    /// Build the model from a scenario. Precondition: the scenario is
    /// validated ([`Scenario::validate`]).
    pub fn new(scenario: &Scenario) -> Self {
        let mut offset = 0;
        let fingers = scenario
            .fingers
            .iter()
            .map(|f| {
                let chain = ChainModel {
                    base: f.base_m,
                    links: f
                        .links
                        .iter()
                        .map(|l| LinkModel {
                            length: l.length_m,
                            mass: l.mass_kg,
                            inertia: l.inertia_kg_m2,
                            radius: l.radius_m,
                        })
                        .collect(),
                    offset,
                };
                offset += f.links.len();
                chain
            })
            .collect();
        let (a, b) = scenario.object.shape.semi_axes();
        let (p0, p1) = (scenario.palm.from_m, scenario.palm.to_m);
        let length = ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2)).sqrt();
        let dir = [(p1[0] - p0[0]) / length, (p1[1] - p0[1]) / length];
        let mut normal = perp(dir);
        if normal[1] < 0.0 {
            normal = [-normal[0], -normal[1]];
        }
        Model {
            fingers,
            n_joints: offset,
            object: ObjectModel {
                a,
                b,
                mass: scenario.object.mass_kg,
                inertia: scenario.object.inertia_kg_m2,
            },
            palm: PalmModel {
                from: p0,
                dir,
                length,
                normal,
            },
            gravity: scenario.gravity_m_s2,
            mu: scenario.friction,
        }
    }

    /// Number of generalised coordinates `3 + nθ`.
    pub fn n_dof(&self) -> usize {
        3 + self.n_joints
    }

    /// Joint positions, link directions and link angular velocities of
    /// finger `f`. `theta`, `theta_dot`: all `nθ` joints.
    pub fn chain_pose(&self, f: usize, theta: &[f64], theta_dot: &[f64]) -> ChainPose {
        let n = self.fingers[f].links.len();
        let mut pose = ChainPose {
            joints: Vec::with_capacity(n + 1),
            dirs: Vec::with_capacity(n),
            omega: Vec::with_capacity(n),
        };
        self.chain_pose_into(f, theta, theta_dot, &mut pose);
        pose
    }

    /// [`Model::chain_pose`] into existing storage (no allocation once sized).
    pub fn chain_pose_into(&self, f: usize, theta: &[f64], theta_dot: &[f64], pose: &mut ChainPose) {
        let chain = &self.fingers[f];
        pose.joints.clear();
        pose.dirs.clear();
        pose.omega.clear();
        let mut p = chain.base;
        let (mut alpha, mut w) = (0.0, 0.0);
        pose.joints.push(p);
        for (k, link) in chain.links.iter().enumerate() {
            alpha += theta[chain.offset + k];
            w += theta_dot[chain.offset + k];
            let (sn, cs) = f64::sin_cos(alpha);
            let u = [cs, sn];
            p = [p[0] + link.length * u[0], p[1] + link.length * u[1]];
            pose.joints.push(p);
            pose.dirs.push(u);
            pose.omega.push(w);
        }
    }

    /// Joint `k` position and link `k` direction of finger `f`, generic over
    /// the scalar (values or jets). `theta`: all `nθ` joints.
    pub fn link_frame<S: Real>(&self, f: usize, k: usize, theta: &[S]) -> ([S; 2], [S; 2]) {
        let chain = &self.fingers[f];
        let mut p = [S::cst(chain.base[0]), S::cst(chain.base[1])];
        let mut alpha = S::cst(0.0);
        for j in 0..=k {
            alpha = alpha + theta[chain.offset + j];
            let (c, s) = alpha.cos_sin();
            let u = [c, s];
            if j == k {
                return (p, u);
            }
            let l = chain.links[j].length;
            p = [p[0] + u[0].scale(l), p[1] + u[1].scale(l)];
        }
        unreachable!("k < number of links")
    }

    /// [`Model::link_frame`] with the directions' cosines and sines taken
    /// from `pose` ([`Model::chain_pose`] at the values of `theta`): the
    /// same result without evaluating them again.
    pub fn link_frame_posed<S: Real>(&self, f: usize, k: usize, theta: &[S], pose: &ChainPose) -> ([S; 2], [S; 2]) {
        let chain = &self.fingers[f];
        let mut p = [S::cst(chain.base[0]), S::cst(chain.base[1])];
        let mut alpha = S::cst(0.0);
        for j in 0..=k {
            alpha = alpha + theta[chain.offset + j];
            let (c, s) = alpha.cos_sin_known(pose.dirs[j][0], pose.dirs[j][1]);
            let u = [c, s];
            if j == k {
                return (p, u);
            }
            let l = chain.links[j].length;
            p = [p[0] + u[0].scale(l), p[1] + u[1].scale(l)];
        }
        unreachable!("k < number of links")
    }

    /// Hand Jacobian of the material point of link `k` of finger `f` that is
    /// at world point `p` (`2 × nθ`, written into `J` as two rows
    /// `J[0], J[1]` of length `nθ`): column `j` of the finger's joints up to
    /// `k` is `perp(p − p_j)`, every other column is zero.
    pub fn point_jacobian(&self, f: usize, k: usize, pose: &ChainPose, p: [f64; 2], jx: &mut [f64], jz: &mut [f64]) {
        jx.fill(0.0);
        jz.fill(0.0);
        let off = self.fingers[f].offset;
        for j in 0..=k {
            let r = perp(sub(p, pose.joints[j]));
            jx[off + j] = r[0];
            jz[off + j] = r[1];
        }
    }

    /// Velocity-product acceleration `J̇_p θ̇` of the material point of link
    /// `k` at world point `p`: `−Σ_{j<k} L_j ω_j² u_j − ω_k² (p − p_k)`.
    pub fn point_bias_acceleration(&self, f: usize, k: usize, pose: &ChainPose, p: [f64; 2]) -> [f64; 2] {
        let chain = &self.fingers[f];
        let mut a = [0.0, 0.0];
        for j in 0..k {
            let s = chain.links[j].length * pose.omega[j] * pose.omega[j];
            a[0] -= s * pose.dirs[j][0];
            a[1] -= s * pose.dirs[j][1];
        }
        let w2 = pose.omega[k] * pose.omega[k];
        let r = sub(p, pose.joints[k]);
        [a[0] - w2 * r[0], a[1] - w2 * r[1]]
    }

    /// Hand mass matrix `Ma(θ)` (`nθ × nθ`, block diagonal by finger, SPD)
    /// and the bias `ga(θ, θ̇)` of (13) (Coriolis, centrifugal and gravity:
    /// `Ma θ̈ + ga = τ − J_Aμᵀ f_A`), written into `Ma` and `ga`
    /// (top-left `nθ` block and entries of the given storage, offset `at`).
    ///
    /// Newton–Euler projection: `Ma = Σ_k m_k J_ckᵀ J_ck + I_k 1_kᵀ 1_k`,
    /// `ga = Σ_k m_k J_ckᵀ (J̇_ck θ̇ − g)`, with `J_ck` the Jacobian of link
    /// `k`'s centre of mass and `1_k` the indicator of the joints up to `k`
    /// (in 2D `I ω̇` has no gyroscopic term).
    pub fn hand_dynamics(
        &self,
        theta: &[f64],
        theta_dot: &[f64],
        M: &mut DMatrix<f64>,
        g: &mut DVector<f64>,
        at: usize,
    ) {
        let poses: Vec<ChainPose> = (0..self.fingers.len())
            .map(|f| self.chain_pose(f, theta, theta_dot))
            .collect();
        self.hand_dynamics_posed(&poses, M, g, at);
    }

    /// [`Model::hand_dynamics`] from the chain poses of every finger
    /// ([`Model::chain_pose`]) at the state.
    pub fn hand_dynamics_posed(&self, poses: &[ChainPose], M: &mut DMatrix<f64>, g: &mut DVector<f64>, at: usize) {
        let n = self.n_joints;
        // Column-major storage: entry (r, c) at c·nr + r.
        let nr = M.nrows();
        assert!(
            M.ncols() >= at + n && nr >= at + n && g.len() >= at + n,
            "hand_dynamics: storage too small"
        );
        let M = M.as_mut_slice();
        for i in 0..n {
            g[at + i] = 0.0;
            for j in 0..n {
                M[(at + j) * nr + at + i] = 0.0;
            }
        }
        let max_links = self.fingers.iter().map(|c| c.links.len()).max().unwrap_or(0);
        let mut stack = [[0.0; 2]; 16];
        let mut heap = Vec::new();
        let jc: &mut [[f64; 2]] = if max_links <= stack.len() {
            &mut stack
        } else {
            heap.resize(max_links, [0.0; 2]);
            &mut heap
        };
        for (f, chain) in self.fingers.iter().enumerate() {
            let pose = &poses[f];
            let off = chain.offset;
            for (k, link) in chain.links.iter().enumerate() {
                let c = mid(pose.joints[k], pose.joints[k + 1]);
                for (slot, pj) in jc.iter_mut().zip(&pose.joints[..=k]) {
                    *slot = perp(sub(c, *pj));
                }
                let ab = self.point_bias_acceleration(f, k, pose, c);
                let rhs = [ab[0] - self.gravity[0], ab[1] - self.gravity[1]];
                for i in 0..=k {
                    g[at + off + i] += link.mass * dot(jc[i], rhs);
                    for j in 0..=k {
                        M[(at + off + j) * nr + at + off + i] += link.mass * dot(jc[i], jc[j]) + link.inertia;
                    }
                }
            }
        }
    }

    /// Kinetic plus potential energy of the hand alone, J:
    /// `½ θ̇ᵀ Ma θ̇ − Σ_k m_k g·c_k`.
    pub fn hand_energy(&self, theta: &[f64], theta_dot: &[f64]) -> f64 {
        let mut e = 0.0;
        for (f, chain) in self.fingers.iter().enumerate() {
            let pose = self.chain_pose(f, theta, theta_dot);
            let mut vj = [0.0, 0.0]; // velocity of joint k
            for (k, link) in chain.links.iter().enumerate() {
                let c = mid(pose.joints[k], pose.joints[k + 1]);
                let w = pose.omega[k];
                let r = perp(sub(c, pose.joints[k]));
                let vc = [vj[0] + w * r[0], vj[1] + w * r[1]];
                e += 0.5 * link.mass * dot(vc, vc) + 0.5 * link.inertia * w * w - link.mass * dot(self.gravity, c);
                let rt = perp(sub(pose.joints[k + 1], pose.joints[k]));
                vj = [vj[0] + w * rt[0], vj[1] + w * rt[1]];
            }
        }
        e
    }

    /// The equations of motion (12), (13) without contact forces, as
    /// matrices: `M = diag(Mo, Ma(θ))` (`n × n`, `n = 3 + nθ`) and the free
    /// generalised force `F₀ = [go; τ − ga(θ, θ̇)]` (`n`), so that
    /// `M ẍ = F₀ + Σ_c W_c f_c` with `W = [G; −Jᵀ]`. `theta`, `theta_dot`,
    /// `tau`: `nθ` each (rad, rad/s, N·m). The verifier's step assembles the
    /// same entries in place (`Forward` stage 1).
    pub fn equations_of_motion(&self, theta: &[f64], theta_dot: &[f64], tau: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
        let n = self.n_dof();
        let mut M = DMatrix::zeros(n, n);
        let mut F0 = DVector::zeros(n);
        let (mo, go) = (self.object_mass(), self.object_gravity());
        for r in 0..3 {
            M[(r, r)] = mo[r];
            F0[r] = go[r];
        }
        // Ma and ga into the hand block; then F₀ = τ − ga there.
        self.hand_dynamics(theta, theta_dot, &mut M, &mut F0, 3);
        for j in 0..self.n_joints {
            F0[3 + j] = tau[j] - F0[3 + j];
        }
        (M, F0)
    }

    /// Object mass matrix `Mo = diag(m, m, I)` (12).
    pub fn object_mass(&self) -> [f64; 3] {
        [self.object.mass, self.object.mass, self.object.inertia]
    }

    /// Object gravity wrench `go = (m g_x, m g_z, 0)` (12).
    pub fn object_gravity(&self) -> [f64; 3] {
        [
            self.object.mass * self.gravity[0],
            self.object.mass * self.gravity[1],
            0.0,
        ]
    }
}

#[inline]
fn mid(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]
}
