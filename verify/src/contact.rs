//! Contact geometry between the object and each link or the palm: signed
//! gap, contact points on both bodies, the contact frame `N, T`, the wrench
//! columns `G_N, G_T`, the hand Jacobian rows `J_N, J_T` and the
//! velocity-product terms of the acceleration-level constraint (20).
//!
//! Conventions: `N` is the inward normal of the object's surface at the
//! contact, the direction of the force the link (or palm) applies to the
//! object; `T = perp(N)`. Relative velocity and acceleration are
//! object-minus-link, of the material points at the contact:
//! `v_N = G_Nᵀ q̇ − J_N θ̇` (15), positive when separating.
//!
//! Geometry, computed here analytically (no shared code with the planner):
//! a link is a capsule of radius `r` around the segment `p_k → p_{k+1}`; the
//! palm is a segment of radius 0. The object is the ellipse
//! `c + R(φ) (a cos ψ, b sin ψ)`. The gap is
//! - *face contact*, when the ellipse point deepest toward the segment's line
//!   projects inside the segment: `d = N·(c − p_k) − h(N) − r` with the
//!   support function `h(n) = √(a²(n·e₁)² + b²(n·e₂)²)` and `N = ±perp(u_k)`
//!   the line's normal toward the object's centre; this is exact also for
//!   shallow penetration (`d < 0`);
//! - *end contact* otherwise: the distance from the nearer segment end to
//!   the ellipse (closest point by Newton on ψ), minus `r`.
//!
//! The gap is evaluated generically ([`Real`]) so that second-order jets give
//! `d̈` at zero acceleration exactly: `b_N = ẋᵀ ∇²d ẋ`, the `Ġ_Nᵀ q̇ − J̇_N θ̇`
//! term of (20). Its gradient is `(G_N, −J_N)` (envelope theorem).

use crate::jet::{Jet, Real};
use crate::world::{ChainPose, Model, ObjectModel, cross, dot, perp, sub};

/// The body the object touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ContactBody {
    /// Link `link` (0-based) of finger `finger` (0-based).
    Link {
        /// Finger index, 0-based.
        finger: usize,
        /// Link index in the finger, 0-based.
        link: usize,
    },
    /// The fixed palm.
    Palm,
}

/// Which feature of the link's segment is closest to the object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feature {
    /// The segment's interior (its line).
    Face,
    /// The segment's start point (the link's joint).
    Start,
    /// The segment's end point (next joint or tip).
    End,
}

/// Gap, normal and object contact point, in the chosen scalar.
#[derive(Debug, Clone, Copy)]
pub struct GapGeometry<S> {
    /// Signed gap `d`, m (negative: penetration).
    pub d: S,
    /// Inward normal `N` of the object at the contact.
    pub normal: [S; 2],
    /// Contact point on the object's surface, world frame.
    pub p_object: [S; 2],
    /// The segment feature in contact.
    pub feature: Feature,
}

/// Signed gap between the object at pose `q` and the capsule of radius
/// `radius` around the segment `start → start + length·u` (`u` unit).
pub fn segment_gap<S: Real>(
    obj: &ObjectModel,
    q: [S; 3],
    start: [S; 2],
    u: [S; 2],
    length: f64,
    radius: f64,
) -> GapGeometry<S> {
    segment_gap_rotated(obj, q, q[2].cos_sin(), start, u, length, radius)
}

/// [`segment_gap`] given `rot = q[2].cos_sin()` (the object's `(cos φ,
/// sin φ)`, shared by all bodies at one state).
pub fn segment_gap_rotated<S: Real>(
    obj: &ObjectModel,
    q: [S; 3],
    rot: (S, S),
    start: [S; 2],
    u: [S; 2],
    length: f64,
    radius: f64,
) -> GapGeometry<S> {
    let c = [q[0], q[1]];
    let cs = [c[0] - start[0], c[1] - start[1]];
    let nl = [-u[1], u[0]];
    let side = if (nl[0] * cs[0] + nl[1] * cs[1]).val() >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let n = [nl[0].scale(side), nl[1].scale(side)];
    let e1 = [rot.0, rot.1];
    let e2 = [-e1[1], e1[0]];
    let (a2, b2) = (obj.a * obj.a, obj.b * obj.b);
    let ne1 = n[0] * e1[0] + n[1] * e1[1];
    let ne2 = n[0] * e2[0] + n[1] * e2[1];
    let h = (ne1 * ne1).scale(a2) + (ne2 * ne2).scale(b2);
    let h = h.sqrt();
    let k1 = ne1.scale(a2) / h;
    let k2 = ne2.scale(b2) / h;
    let p_o = [c[0] - k1 * e1[0] - k2 * e2[0], c[1] - k1 * e1[1] - k2 * e2[1]];
    let s = (u[0] * (p_o[0] - start[0]) + u[1] * (p_o[1] - start[1])).val();
    if (0.0..=length).contains(&s) {
        let d = n[0] * cs[0] + n[1] * cs[1] - h - S::cst(radius);
        return GapGeometry {
            d,
            normal: n,
            p_object: p_o,
            feature: Feature::Face,
        };
    }
    let (end, feature) = if s < 0.0 {
        (start, Feature::Start)
    } else {
        (
            [start[0] + u[0].scale(length), start[1] + u[1].scale(length)],
            Feature::End,
        )
    };
    let mut g = point_gap_rotated(obj, q, rot, end, radius);
    g.feature = feature;
    g
}

/// Signed gap between the object at pose `q` and a disk of radius `radius`
/// centred at `p` (a link's end). Precondition: `p` is outside the ellipse
/// or only shallowly inside.
pub fn point_gap<S: Real>(obj: &ObjectModel, q: [S; 3], p: [S; 2], radius: f64) -> GapGeometry<S> {
    point_gap_rotated(obj, q, q[2].cos_sin(), p, radius)
}

/// [`point_gap`] given `rot = q[2].cos_sin()`.
pub fn point_gap_rotated<S: Real>(obj: &ObjectModel, q: [S; 3], rot: (S, S), p: [S; 2], radius: f64) -> GapGeometry<S> {
    let (a, b) = (obj.a, obj.b);
    let e1 = [rot.0, rot.1];
    let e2 = [-e1[1], e1[0]];
    let r = [p[0] - q[0], p[1] - q[1]];
    let ux = r[0] * e1[0] + r[1] * e1[1];
    let uy = r[0] * e2[0] + r[1] * e2[1];
    // ψ of the closest ellipse point: g(ψ) = (u − e(ψ))·e'(ψ) = 0.
    let (uxv, uyv) = (ux.val(), uy.val());
    let mut psi = (uyv / b).atan2(uxv / a);
    for _ in 0..60 {
        let (sn, cn) = psi.sin_cos();
        let g = -a * uxv * sn + b * uyv * cn + (a * a - b * b) * sn * cn;
        let dg = -a * uxv * cn - b * uyv * sn + (a * a - b * b) * (cn * cn - sn * sn);
        if dg == 0.0 {
            break;
        }
        let step = g / dg;
        psi -= step;
        if step.abs() < 1e-15 {
            break;
        }
    }
    // A few Newton steps on jets carry the derivatives of ψ to second order.
    let mut psi_s = S::cst(psi);
    let ab = a * a - b * b;
    for _ in 0..3 {
        let (cn, sn) = psi_s.cos_sin();
        let g = -(ux * sn).scale(a) + (uy * cn).scale(b) + (sn * cn).scale(ab);
        let dg = -(ux * cn).scale(a) - (uy * sn).scale(b) + (cn * cn - sn * sn).scale(ab);
        psi_s = psi_s - g / dg;
    }
    let (cn, sn) = psi_s.cos_sin();
    let ex = cn.scale(a);
    let ey = sn.scale(b);
    let nx = cn.scale(b);
    let ny = sn.scale(a);
    let nn = (nx * nx + ny * ny).sqrt();
    let (nx, ny) = (nx / nn, ny / nn);
    let d = nx * (ux - ex) + ny * (uy - ey) - S::cst(radius);
    let normal = [-(nx * e1[0] + ny * e2[0]), -(nx * e1[1] + ny * e2[1])];
    let p_object = [q[0] + ex * e1[0] + ey * e2[0], q[1] + ex * e1[1] + ey * e2[1]];
    GapGeometry {
        d,
        normal,
        p_object,
        feature: Feature::End,
    }
}

/// The gap between the object and `body` at configuration `(q, θ)`, generic.
pub fn body_gap<S: Real>(model: &Model, body: ContactBody, q: [S; 3], theta: &[S]) -> GapGeometry<S> {
    match body {
        ContactBody::Link { finger, link } => {
            let (p, u) = model.link_frame(finger, link, theta);
            let l = model.fingers[finger].links[link];
            segment_gap(&model.object, q, p, u, l.length, l.radius)
        }
        ContactBody::Palm => {
            let pm = &model.palm;
            let p = [S::cst(pm.from[0]), S::cst(pm.from[1])];
            let u = [S::cst(pm.dir[0]), S::cst(pm.dir[1])];
            segment_gap(&model.object, q, p, u, pm.length, 0.0)
        }
    }
}

/// A contact's frame and kinematics at one state (all world frame, SI).
#[derive(Debug, Clone, PartialEq)]
pub struct ContactFrame {
    /// The touching body.
    pub body: ContactBody,
    /// Signed gap `d`, m.
    pub gap: f64,
    /// The segment feature in contact.
    pub feature: Feature,
    /// `N`, inward normal of the object.
    pub normal: [f64; 2],
    /// `T = perp(N)`.
    pub tangent: [f64; 2],
    /// Contact point on the object, m.
    pub point_object: [f64; 2],
    /// Contact point on the link's surface, `point_object − d·N`, m.
    pub point_link: [f64; 2],
    /// Wrench column of a unit force `N` at the object point: `[N; (p − c) × N]`.
    pub G_N: [f64; 3],
    /// Wrench column of a unit force `T`.
    pub G_T: [f64; 3],
    /// `N·J_p` of the link's material point at `point_link` (`nθ`; zero for the palm).
    pub J_N: Vec<f64>,
    /// `T·J_p` (`nθ`).
    pub J_T: Vec<f64>,
    /// Relative normal velocity `G_Nᵀ q̇ − J_N θ̇`, m/s (> 0 separating).
    pub v_N: f64,
    /// Relative tangential velocity `G_Tᵀ q̇ − J_T θ̇`, m/s.
    pub v_T: f64,
    /// `d̈` at zero accelerations: `Ġ_Nᵀ q̇ − J̇_N θ̇` of (20), exact, m/s².
    pub b_N: f64,
    /// Velocity-product part of the relative tangential acceleration of the
    /// material points: `T·(−φ̇²(p_o − c) − J̇_p θ̇)`, m/s². Exact for the
    /// rolling constraint at a rolling state (there the contact points move
    /// tangentially on both surfaces and the transport terms vanish).
    pub b_T: f64,
}

impl ContactFrame {
    /// An empty frame for a hand with `n_joints` joints (storage to reuse).
    pub fn empty(n_joints: usize) -> Self {
        ContactFrame {
            body: ContactBody::Palm,
            gap: f64::INFINITY,
            feature: Feature::Face,
            normal: [0.0; 2],
            tangent: [0.0; 2],
            point_object: [0.0; 2],
            point_link: [0.0; 2],
            G_N: [0.0; 3],
            G_T: [0.0; 3],
            J_N: vec![0.0; n_joints],
            J_T: vec![0.0; n_joints],
            v_N: 0.0,
            v_T: 0.0,
            b_N: 0.0,
            b_T: 0.0,
        }
    }
}

/// Seed jets `x + ẋ t` for the configuration, so that evaluating the gap on
/// them gives `d, ḋ, d̈|_{ẍ=0}`.
fn seed(q: &[f64; 3], qd: &[f64; 3], theta: &[f64], theta_dot: &[f64], tj: &mut Vec<Jet>) -> [Jet; 3] {
    tj.clear();
    tj.extend(theta.iter().zip(theta_dot).map(|(&t, &td)| Jet::new(t, td, 0.0)));
    [
        Jet::new(q[0], qd[0], 0.0),
        Jet::new(q[1], qd[1], 0.0),
        Jet::new(q[2], qd[2], 0.0),
    ]
}

/// Scratch for [`contact_frame`].
#[derive(Debug, Clone, Default)]
pub struct ContactScratch {
    theta_jets: Vec<Jet>,
    jx: Vec<f64>,
    jz: Vec<f64>,
}

/// Only the gap of `body` at `(q, θ)` (cheap; for detection).
pub fn gap(model: &Model, body: ContactBody, q: &[f64; 3], theta: &[f64]) -> f64 {
    body_gap(model, body, *q, theta).d
}

/// Fill `out` with the full contact frame of `body` at the state
/// `(q, q̇, θ, θ̇)`. `poses`: the chain poses of every finger at this state
/// ([`Model::chain_pose`]). Sizes: `theta`, `theta_dot` have `nθ` entries;
/// `out` was made by [`ContactFrame::empty`] for `nθ` joints.
#[allow(clippy::too_many_arguments)]
pub fn contact_frame(
    model: &Model,
    body: ContactBody,
    q: &[f64; 3],
    qd: &[f64; 3],
    theta: &[f64],
    theta_dot: &[f64],
    poses: &[ChainPose],
    scratch: &mut ContactScratch,
    out: &mut ContactFrame,
) {
    let rot = q[2].cos_sin();
    contact_frame_rotated(model, body, q, qd, theta, theta_dot, poses, rot, scratch, out);
}

/// [`contact_frame`] given `rot = q[2].cos_sin()` (the object's `(cos φ,
/// sin φ)`, shared by all bodies at one state; the same result).
#[allow(clippy::too_many_arguments)]
pub fn contact_frame_rotated(
    model: &Model,
    body: ContactBody,
    q: &[f64; 3],
    qd: &[f64; 3],
    theta: &[f64],
    theta_dot: &[f64],
    poses: &[ChainPose],
    rot: (f64, f64),
    scratch: &mut ContactScratch,
    out: &mut ContactFrame,
) {
    let qj = seed(q, qd, theta, theta_dot, &mut scratch.theta_jets);
    // body_gap on the jets, with the link's direction from the pose and the
    // object's rotation from `rot` (the same values as evaluating the sines
    // and cosines again).
    let rot = qj[2].cos_sin_known(rot.0, rot.1);
    let g = match body {
        ContactBody::Link { finger, link } => {
            let (p, u) = model.link_frame_posed(finger, link, &scratch.theta_jets, &poses[finger]);
            let l = model.fingers[finger].links[link];
            segment_gap_rotated(&model.object, qj, rot, p, u, l.length, l.radius)
        }
        ContactBody::Palm => {
            let pm = &model.palm;
            let p = [Jet::cst(pm.from[0]), Jet::cst(pm.from[1])];
            let u = [Jet::cst(pm.dir[0]), Jet::cst(pm.dir[1])];
            segment_gap_rotated(&model.object, qj, rot, p, u, pm.length, 0.0)
        }
    };
    let n = [g.normal[0].v, g.normal[1].v];
    let t = perp(n);
    let p_o = [g.p_object[0].v, g.p_object[1].v];
    let d = g.d.v;
    let p_l = [p_o[0] - d * n[0], p_o[1] - d * n[1]];
    let c = [q[0], q[1]];
    let r = sub(p_o, c);
    out.body = body;
    out.gap = d;
    out.feature = g.feature;
    out.normal = n;
    out.tangent = t;
    out.point_object = p_o;
    out.point_link = p_l;
    out.G_N = [n[0], n[1], cross(r, n)];
    out.G_T = [t[0], t[1], cross(r, t)];
    let nj = model.n_joints;
    out.J_N.resize(nj, 0.0);
    out.J_T.resize(nj, 0.0);
    scratch.jx.resize(nj, 0.0);
    scratch.jz.resize(nj, 0.0);
    // Object material point's velocity-product acceleration −φ̇² (p − c).
    let w2 = qd[2] * qd[2];
    let mut bias = [-w2 * r[0], -w2 * r[1]];
    match body {
        ContactBody::Link { finger, link } => {
            let pose = &poses[finger];
            model.point_jacobian(finger, link, pose, p_l, &mut scratch.jx, &mut scratch.jz);
            for j in 0..nj {
                out.J_N[j] = n[0] * scratch.jx[j] + n[1] * scratch.jz[j];
                out.J_T[j] = t[0] * scratch.jx[j] + t[1] * scratch.jz[j];
            }
            let al = model.point_bias_acceleration(finger, link, pose, p_l);
            bias = sub(bias, al);
        }
        ContactBody::Palm => {
            out.J_N.fill(0.0);
            out.J_T.fill(0.0);
        }
    }
    out.v_N = relative_velocity(&out.G_N, &out.J_N, qd, theta_dot);
    out.v_T = relative_velocity(&out.G_T, &out.J_T, qd, theta_dot);
    out.b_N = g.d.dd;
    out.b_T = dot(t, bias);
}

/// Relative velocity of a contact along one direction of its frame (15):
/// `v = Gᵀ q̇ − J θ̇` (object minus link, m/s), with `G` the wrench column
/// (3) and `J` the hand Jacobian row (`nθ`) of that direction. Stacked over
/// the contacts of a mode it gives (18) (`= 0` for the directions the mode
/// holds) and (19) (the sliding velocities).
pub fn relative_velocity(G: &[f64; 3], J: &[f64], qd: &[f64; 3], theta_dot: &[f64]) -> f64 {
    let object = G[0] * qd[0] + G[1] * qd[1] + G[2] * qd[2];
    let hand = J.iter().zip(theta_dot).map(|(a, b)| a * b).sum::<f64>();
    object - hand
}

/// Relative acceleration of a contact along one direction of its frame, the
/// left side of (20) for that row: `a = Gᵀ q̈ − J θ̈ + b` (m/s²), with `b`
/// the velocity-product term (`ContactFrame::b_N` or `b_T`). A maintained
/// contact has `a_N = 0`, a rolling one also `a_T = 0`.
pub fn relative_acceleration(G: &[f64; 3], J: &[f64], qdd: &[f64; 3], theta_ddot: &[f64], b: f64) -> f64 {
    relative_velocity(G, J, qdd, theta_ddot) + b
}

/// Every body the object can touch, in label order: links by (finger,
/// link), then the palm.
pub fn all_bodies(model: &Model) -> Vec<ContactBody> {
    let mut v: Vec<ContactBody> = model
        .fingers
        .iter()
        .enumerate()
        .flat_map(|(f, c)| (0..c.links.len()).map(move |k| ContactBody::Link { finger: f, link: k }))
        .collect();
    v.push(ContactBody::Palm);
    v
}
