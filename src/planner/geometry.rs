//! Contact geometry between the object and the links and palm.
//!
//! A contact lies on a link's side: the link's centre line, offset by its
//! radius, is a straight edge; the contact normal `N` is the edge's normal
//! pointing into the object (the direction in which the link pushes the
//! object) and `T = N^⊥` (N turned by +90°). The signed gap is
//! `d = min_{x ∈ object} Nᵀ(x − p_k) − r`, attained at the object's support
//! point in direction `−N` — exact for a smooth convex object.
//!
//! Velocities and the velocity-product terms of (20) are computed exactly with
//! dual numbers (see [`crate::dual`]): the normal one as `d̈` at zero
//! accelerations ([`contact_velocity`] seeded along the motion), the
//! tangential one as the tangential relative acceleration of the two material
//! points at zero accelerations (see [`ContactKinematics::bias_t`]).

use nalgebra::{DVector, Vector3};
use wholearm_formats::scenario::LinkRef;

use crate::dual::{Dual, Real, V2};
use crate::model::{Frames, Model};

/// Which side of link `l`'s centre line the object's centre is on: `+1` if on
/// the side of `e_k^⊥`, else `−1`.
pub fn contact_side(model: &Model, l: LinkRef, q: [f64; 3], theta: &[f64]) -> f64 {
    let (p, e) = model.link_frame(l, theta);
    let c = V2::new(q[0], q[1]);
    if e.perp().dot(c - p) >= 0.0 { 1.0 } else { -1.0 }
}

/// Gap, normal `N`, object contact point `x_o` and position `s` along the
/// link (from its joint) of the edge contact of link `l` on side `side`.
pub fn edge_contact<T: Real>(model: &Model, l: LinkRef, side: f64, q: [T; 3], theta: &[T]) -> (T, V2<T>, V2<T>, T) {
    let (p, e) = model.link_frame(l, theta);
    edge_contact_at(model, l, side, V2::new(q[0], q[1]), V2::unit(q[2]), p, e)
}

/// [`edge_contact`] for the object centred at `c` with first body axis `u`
/// and link `l`'s frame `(p_k, e_k)` given.
pub fn edge_contact_at<T: Real>(
    model: &Model,
    l: LinkRef,
    side: f64,
    c: V2<T>,
    u: V2<T>,
    p: V2<T>,
    e: V2<T>,
) -> (T, V2<T>, V2<T>, T) {
    let n = e.perp().scale(T::cst(side));
    let x_o = model.object_support_at(c, u, -n);
    let gap = n.dot(x_o - p) + (-model.link(l).radius);
    let s = e.dot(x_o - p);
    (gap, n, x_o, s)
}

/// Gap and relative velocity `(v_N, v_T)` of the object's material point at
/// the contact minus the link's material point there (15), for the state
/// `(q, θ)` (any [`Real`]) and velocities `(q̇, θ̇)`. With `Dual` inputs seeded
/// along `(q̇, θ̇)` the dual parts are the exact time derivatives along the
/// motion at fixed velocities; the normal one is the `ġ_nᵀq̇ − j̇_nᵀθ̇` of (20)
/// (`d̈` at zero accelerations). The tangential one includes the rotation of
/// `T` and is not used: [`contact_kinematics`] takes the material points'
/// relative acceleration instead.
pub fn contact_velocity<T: Real>(
    model: &Model,
    l: LinkRef,
    side: f64,
    q: [T; 3],
    theta: &[T],
    q_dot: [f64; 3],
    theta_dot: &[f64],
) -> (T, T, T) {
    let (gap, n, x_o, _) = edge_contact(model, l, side, q, theta);
    let c = V2::new(q[0], q[1]);
    let v_o = V2::cst([q_dot[0], q_dot[1]]) + (x_o - c).perp().scale(T::cst(q_dot[2]));
    // The link's material point is the one nearest the object: its surface
    // point across the gap (the same point as x_o when the contact is closed).
    let x_l = x_o - n.scale(gap);
    let v_l = model.point_velocity(l, x_l, theta, theta_dot);
    let dv = v_o - v_l;
    (gap, n.dot(dv), n.perp().dot(dv))
}

/// Storage of a hand Jacobian row (length nθ) in [`ContactKinematics`].
pub trait JacobianRow: Clone + std::fmt::Debug {
    /// The row of length `n` with entries `f(j)`.
    fn from_fn(n: usize, f: impl FnMut(usize) -> f64) -> Self;
    /// Its entries.
    fn as_slice(&self) -> &[f64];
}

impl JacobianRow for DVector<f64> {
    fn from_fn(n: usize, mut f: impl FnMut(usize) -> f64) -> Self {
        DVector::from_fn(n, |j, _| f(j))
    }
    fn as_slice(&self) -> &[f64] {
        self.as_slice()
    }
}

/// A Jacobian row of at most [`StackRow::CAPACITY`] entries on the stack,
/// for the inverse problem's hot loop (no allocation per contact).
#[derive(Debug, Clone, Copy)]
pub struct StackRow {
    len: usize,
    v: [f64; StackRow::CAPACITY],
}

impl StackRow {
    /// Largest row length.
    pub const CAPACITY: usize = 8;
}

impl JacobianRow for StackRow {
    /// # Panics
    /// If `n > CAPACITY`.
    fn from_fn(n: usize, mut f: impl FnMut(usize) -> f64) -> Self {
        assert!(n <= Self::CAPACITY, "StackRow: {n} entries");
        let mut v = [0.0; Self::CAPACITY];
        for (j, x) in v[..n].iter_mut().enumerate() {
            *x = f(j);
        }
        StackRow { len: n, v }
    }
    fn as_slice(&self) -> &[f64] {
        &self.v[..self.len]
    }
}

/// Everything about one contact at an instant, in f64. The Jacobian rows
/// are `DVector`s unless another [`JacobianRow`] is asked for.
#[derive(Debug, Clone)]
pub struct ContactKinematics<J = DVector<f64>> {
    /// The link.
    pub link: LinkRef,
    /// Side of the link's centre line the contact is on (±1).
    pub side: f64,
    /// Signed gap, m (negative: penetration).
    pub gap: f64,
    /// Position of the contact along the link from its joint, m.
    pub s: f64,
    /// Inward normal of the object's surface at the contact (unit).
    pub n: [f64; 2],
    /// Tangent `T = N^⊥`.
    pub t: [f64; 2],
    /// Contact point on the object, world frame, m.
    pub point: [f64; 2],
    /// Object wrench of a unit force along `N` at the contact: `[N; (x_o − c) × N]`.
    pub g_n: Vector3<f64>,
    /// Object wrench of a unit force along `T`.
    pub g_t: Vector3<f64>,
    /// Hand Jacobian row along `N`: `Nᵀ J_p(θ)` (length nθ).
    pub j_n: J,
    /// Hand Jacobian row along `T`.
    pub j_t: J,
    /// Relative normal velocity `v_N = g_nᵀ q̇ − j_nᵀ θ̇` (= ḋ), m/s.
    pub v_n: f64,
    /// Relative tangential velocity `v_T` (object minus link), m/s.
    pub v_t: f64,
    /// Velocity-product term of (20) along `N`: `ġ_nᵀ q̇ − j̇_nᵀ θ̇`, m/s².
    pub bias_n: f64,
    /// Velocity-product term of (20) along `T`: the tangential relative
    /// acceleration of the two material points at zero accelerations,
    /// `Tᵀ(−φ̇²(x_o − c) − J̇_p θ̇)`, with `J̇_p θ̇` that of the link's material
    /// point `x_l = x_o − d N` (so no rotating-frame term `Ṫᵀ(v_o − v_l)`).
    pub bias_t: f64,
}

/// Contact kinematics of link `l` on side `side` at state `(q, q̇, θ, θ̇)`.
pub fn contact_kinematics(
    model: &Model,
    l: LinkRef,
    side: f64,
    q: [f64; 3],
    q_dot: [f64; 3],
    theta: &[f64],
    theta_dot: &[f64],
) -> ContactKinematics {
    contact_kinematics_at(
        model,
        &model.frames(q, q_dot, theta, theta_dot),
        l,
        side,
        q_dot,
        theta_dot,
    )
}

/// [`contact_kinematics`] at the instant of `fr` (whose velocities are
/// `q_dot`, `theta_dot`): no sine or cosine is evaluated here.
///
/// The contact is computed once in dual numbers seeded along the motion;
/// its real parts are the values (gap, normal, point) and its dual parts
/// give the normal velocity-product term, as in [`contact_velocity`].
pub fn contact_kinematics_at<J: JacobianRow>(
    model: &Model,
    fr: &Frames,
    l: LinkRef,
    side: f64,
    q_dot: [f64; 3],
    theta_dot: &[f64],
) -> ContactKinematics<J> {
    let k = model.joint_index(l);
    let first = model.fingers[l.finger].offset;
    let (pd, ed) = (fr.p[k], fr.e[k]);
    let cd = V2::new(fr.q[0], fr.q[1]);
    let (gap_d, n_d, x_o_d, s_d) = edge_contact_at(model, l, side, cd, fr.u, pd, ed);
    let (gap, n, x_o, s) = (gap_d.re, n_d.value(), x_o_d.value(), s_d.re);
    // Relative velocity (15) and its derivative along the motion (see `contact_velocity`).
    let v_o = V2::cst([q_dot[0], q_dot[1]]) + (x_o_d - cd).perp().scale(Dual::cst(q_dot[2]));
    let v_l = model.point_velocity_at(fr, l, x_o_d - n_d.scale(gap_d), theta_dot);
    let dv = v_o - v_l;
    let (vn, vt) = (n_d.dot(dv), n_d.perp().dot(dv));
    let t = n.perp();
    let r = x_o - cd.value();
    let g_n = Vector3::new(n.x, n.z, r.cross(n));
    let g_t = Vector3::new(t.x, t.z, r.cross(t));
    let x_l = x_o - n.scale(gap);
    // Columns of J_p: `(x_l − p_j)^⊥` for the joints of the link's chain, zero elsewhere.
    let zero = V2::new(0.0, 0.0);
    let col = |j: usize| {
        if (first..=k).contains(&j) {
            (x_l - fr.p[j].value()).perp()
        } else {
            zero
        }
    };
    let nj = model.n_joints;
    let j_n = J::from_fn(nj, |j| n.dot(col(j)));
    let j_t = J::from_fn(nj, |j| t.dot(col(j)));
    // Tangential velocity-product term: relative acceleration of the material
    // points. The object point's is `−φ̇² (x_o − c)`; the link point's, `J̇_p θ̇`,
    // is the derivative along θ̇ of its velocity with the point carried by the
    // link (fixed link-frame coordinates `(a, b)` along `e_k`, `e_k^⊥`).
    let a_o = r.scale(-q_dot[2] * q_dot[2]);
    let (p_k, e_k) = (pd.value(), ed.value());
    let (a, b) = (e_k.dot(x_l - p_k), e_k.perp().dot(x_l - p_k));
    let x_l_moving = pd + ed.scale(Dual::cst(a)) + ed.perp().scale(Dual::cst(b));
    let v_l = model.point_velocity_at(fr, l, x_l_moving, theta_dot);
    let a_l = V2::new(v_l.x.du, v_l.z.du);
    let bias_t = t.dot(a_o - a_l);
    ContactKinematics {
        link: l,
        side,
        gap,
        s,
        n: n.re(),
        t: t.re(),
        point: x_o.re(),
        g_n,
        g_t,
        j_n,
        j_t,
        v_n: vn.re,
        v_t: vt.re,
        bias_n: vn.du,
        bias_t,
    }
}

/// Signed distance from point `p` to the object's boundary (negative inside).
pub fn point_object_distance(model: &Model, q: [f64; 3], p: [f64; 2]) -> f64 {
    let (s, c) = q[2].sin_cos();
    point_object_distance_at(model, V2::new(q[0], q[1]), V2::new(c, s), p)
}

/// [`point_object_distance`] for the object centred at `c` with first body
/// axis `u = (cos φ, sin φ)`.
pub fn point_object_distance_at(model: &Model, c: V2<f64>, u: V2<f64>, p: [f64; 2]) -> f64 {
    let (s, co) = (u.z, u.x);
    let (dx, dz) = (p[0] - c.x, p[1] - c.z);
    let u = dx * co + dz * s;
    let v = -dx * s + dz * co;
    point_ellipse_signed_distance(model.object.a, model.object.b, u, v)
}

/// Signed distance from `(u, v)` (ellipse frame) to the ellipse with
/// semi-axes `a` (along u), `b` (along v); negative inside. Eberly's robust
/// bisection on the Lagrange parameter (Distance from a point to an ellipse,
/// Geometric Tools), accurate to round-off.
pub fn point_ellipse_signed_distance(a: f64, b: f64, u: f64, v: f64) -> f64 {
    // Work with e0 >= e1 and the point in the first quadrant.
    let (e0, e1, y0, y1) = if a >= b {
        (a, b, u.abs(), v.abs())
    } else {
        (b, a, v.abs(), u.abs())
    };
    let inside = (y0 / e0).powi(2) + (y1 / e1).powi(2) < 1.0;
    let dist = if y1 > 0.0 {
        if y0 > 0.0 {
            let z0 = y0 / e0;
            let z1 = y1 / e1;
            let g = z0 * z0 + z1 * z1 - 1.0;
            if g != 0.0 {
                let r0 = (e0 / e1).powi(2);
                let sbar = bisect_root(r0, z0, z1, g);
                let x0 = r0 * y0 / (sbar + r0);
                let x1 = y1 / (sbar + 1.0);
                ((x0 - y0).powi(2) + (x1 - y1).powi(2)).sqrt()
            } else {
                0.0
            }
        } else {
            (y1 - e1).abs()
        }
    } else {
        let numer0 = e0 * y0;
        let denom0 = e0 * e0 - e1 * e1;
        if numer0 < denom0 {
            let xde0 = numer0 / denom0;
            let x0 = e0 * xde0;
            let x1 = e1 * (1.0 - xde0 * xde0).max(0.0).sqrt();
            ((x0 - y0).powi(2) + x1 * x1).sqrt()
        } else {
            (y0 - e0).abs()
        }
    };
    if inside { -dist } else { dist }
}

/// Most bisection steps of [`bisect_root`] (a cap: the loop ends as soon as
/// the midpoint no longer moves).
const ELLIPSE_BISECTION_STEPS: usize = 200;

/// The root of Eberly's `G(s)` on its bracket (see
/// [`point_ellipse_signed_distance`]).
fn bisect_root(r0: f64, z0: f64, z1: f64, g: f64) -> f64 {
    let n0 = r0 * z0;
    let mut s0 = z1 - 1.0;
    let mut s1 = if g < 0.0 { 0.0 } else { (n0 * n0 + z1 * z1).sqrt() - 1.0 };
    let mut s = 0.0;
    for _ in 0..ELLIPSE_BISECTION_STEPS {
        s = 0.5 * (s0 + s1);
        if s == s0 || s == s1 {
            break;
        }
        let ratio0 = n0 / (s + r0);
        let ratio1 = z1 / (s + 1.0);
        let gs = ratio0 * ratio0 + ratio1 * ratio1 - 1.0;
        if gs > 0.0 {
            s0 = s;
        } else if gs < 0.0 {
            s1 = s;
        } else {
            break;
        }
    }
    s
}

/// Signed distance between the object and a straight edge from `p0` along
/// unit `e` of length `len`, thickened by `radius`; negative when they
/// overlap (then it is the depth of the deepest object point past the edge's
/// line, or of the edge's end inside the object).
pub fn edge_object_distance(model: &Model, q: [f64; 3], p0: [f64; 2], e: [f64; 2], len: f64, radius: f64) -> f64 {
    let c = V2::new(q[0], q[1]);
    edge_object_distance_at(model, c, V2::unit(q[2]), p0, e, len, radius)
}

/// [`edge_object_distance`] for the object centred at `c` with first body
/// axis `u = (cos φ, sin φ)`.
pub fn edge_object_distance_at(
    model: &Model,
    c: V2<f64>,
    u: V2<f64>,
    p0: [f64; 2],
    e: [f64; 2],
    len: f64,
    radius: f64,
) -> f64 {
    let p = V2::cst(p0);
    let e = V2::cst(e);
    let side = if e.perp().dot(c - p) >= 0.0 { 1.0 } else { -1.0 };
    let n = e.perp().scale(side);
    let x_o = model.object_support_at(c, u, -n);
    let s = e.dot(x_o - p);
    if (0.0..=len).contains(&s) {
        n.dot(x_o - p) - radius
    } else {
        let p1 = p + e.scale(len);
        let d0 = point_object_distance_at(model, c, u, p.re());
        let d1 = point_object_distance_at(model, c, u, p1.re());
        d0.min(d1) - radius
    }
}

/// Signed distance between link `l` (as a whole segment) and the object.
pub fn link_object_distance(model: &Model, l: LinkRef, q: [f64; 3], theta: &[f64]) -> f64 {
    let (p, e) = model.link_frame(l, theta);
    let link = model.link(l);
    edge_object_distance(model, q, p.re(), e.re(), link.length, link.radius)
}

/// [`link_object_distance`] at the instant of `fr`.
pub fn link_object_distance_at(model: &Model, fr: &Frames, l: LinkRef) -> f64 {
    let k = model.joint_index(l);
    let link = model.link(l);
    let (c, u) = (V2::new(fr.q[0].re, fr.q[1].re), fr.u.value());
    edge_object_distance_at(
        model,
        c,
        u,
        fr.p[k].value().re(),
        fr.e[k].value().re(),
        link.length,
        link.radius,
    )
}

/// Signed distance between the palm segment and the object.
pub fn palm_object_distance(model: &Model, q: [f64; 3]) -> f64 {
    palm_object_distance_at(model, V2::new(q[0], q[1]), V2::unit(q[2]))
}

/// [`palm_object_distance`] for the object centred at `c` with first body
/// axis `u = (cos φ, sin φ)`.
pub fn palm_object_distance_at(model: &Model, c: V2<f64>, u: V2<f64>) -> f64 {
    let [a, b] = model.palm;
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let e = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
    edge_object_distance_at(model, c, u, a, e, len, 0.0)
}

/// Distance between segments `[a0, a1]` and `[b0, b1]` (0 when they cross).
pub fn segment_distance(a0: [f64; 2], a1: [f64; 2], b0: [f64; 2], b1: [f64; 2]) -> f64 {
    if segments_cross(a0, a1, b0, b1) {
        return 0.0;
    }
    // One square root of the smallest square: the same number as the
    // smallest of the four distances (the square root is monotone and
    // correctly rounded).
    point_segment_distance2(a0, b0, b1)
        .min(point_segment_distance2(a1, b0, b1))
        .min(point_segment_distance2(b0, a0, a1))
        .min(point_segment_distance2(b1, a0, a1))
        .sqrt()
}

/// Squared distance from `p` to the segment `[a, b]`.
fn point_segment_distance2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dz * dz;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dz) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dz).powi(2)
}

fn segments_cross(a0: [f64; 2], a1: [f64; 2], b0: [f64; 2], b1: [f64; 2]) -> bool {
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
    let d1 = orient(b0, b1, a0);
    let d2 = orient(b0, b1, a1);
    let d3 = orient(a0, a1, b0);
    let d4 = orient(a0, a1, b1);
    ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
}
