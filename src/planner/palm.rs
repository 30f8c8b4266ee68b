//! The palm as a contact body (issue 14): the kinematics of the object on
//! the fixed palm and the support at a goal on the palm.
//!
//! The palm is the fixed straight edge from `palm.from_m` to `palm.to_m`
//! (no thickness). A contact with it is a contact like a link's
//! ([`crate::geometry`]) on a body that does not move: the inward normal `N`
//! is the palm's normal pointing toward the object's centre, `T = N^⊥`; the
//! gap is `d = Nᵀ(x_o − p_0)` at the object's support point `x_o` in
//! direction `−N`; the object's wrench columns are `[N; (x_o − c) × N]` and
//! `[T; (x_o − c) × T]`, and its hand Jacobian rows are zero (no joint moves
//! the palm). The relative velocity is the object's material point's alone,
//! and the velocity-product terms of (20) are those of the object only:
//! `d̈` at zero accelerations along `N`, `Tᵀ(−φ̇² (x_o − c))` along `T`
//! (rolling of a convex curve on a fixed straight line).
//!
//! Where the task's goal lies on the palm, the object arrives on it at rest:
//! the plan's last state carries the contacts of the last mode and the palm
//! with static forces ([`static_forces`], the QP (32) at `q̈ = 0`).

use nalgebra::{DMatrix, Vector3};

use crate::actuator::forces_qp;
use crate::contact_mode::ContactKind;
use crate::dual::{Dual, Real, V2};
use crate::inverse::{Body, Failure};
use crate::model::Model;

/// The object's contact with the palm at an instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PalmContact {
    /// Signed gap, m (negative: the object reaches past the palm's line).
    pub gap: f64,
    /// Position of the contact along the palm from `palm.from_m`, m.
    pub s: f64,
    /// Inward normal `N` of the object's surface at the contact (unit):
    /// the palm's normal toward the object.
    pub n: [f64; 2],
    /// Tangent `T = N^⊥`.
    pub t: [f64; 2],
    /// Contact point on the object, world frame, m.
    pub point: [f64; 2],
    /// Object wrench of a unit force along `N`.
    pub g_n: Vector3<f64>,
    /// Object wrench of a unit force along `T`.
    pub g_t: Vector3<f64>,
    /// Relative normal velocity `v_N = g_nᵀ q̇` (= ḋ), m/s.
    pub v_n: f64,
    /// Relative tangential velocity `v_T = g_tᵀ q̇` (object minus palm), m/s.
    pub v_t: f64,
    /// Velocity-product term of (20) along `N`: `d̈` at `q̈ = 0`, m/s².
    pub bias_n: f64,
    /// Velocity-product term of (20) along `T`: `Tᵀ(−φ̇² (x_o − c))`, m/s².
    pub bias_t: f64,
}

/// The palm's start point, unit direction and length.
fn palm_edge(model: &Model) -> (V2<f64>, V2<f64>, f64) {
    let [a, b] = model.palm;
    let d = V2::new(b[0] - a[0], b[1] - a[1]);
    let len = d.dot(d).sqrt();
    (V2::cst(a), d.scale(1.0 / len), len)
}

/// The object's contact with the palm at pose `q` and velocity `q_dot`
/// (module docs), computed once in dual numbers seeded along `q̇`.
pub fn palm_contact(model: &Model, q: [f64; 3], q_dot: [f64; 3]) -> PalmContact {
    let (p0, e, _) = palm_edge(model);
    let side = if e.perp().dot(V2::new(q[0], q[1]) - p0) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let n = e.perp().scale(side);
    let qd: [Dual; 3] = std::array::from_fn(|i| Dual::new(q[i], q_dot[i]));
    let c = V2::new(qd[0], qd[1]);
    let nd = V2::new(Dual::cst(n.x), Dual::cst(n.z));
    let x_o = model.object_support(qd, -nd);
    let r_d = x_o - c;
    let v_o = V2::cst([q_dot[0], q_dot[1]]) + r_d.perp().scale(Dual::cst(q_dot[2]));
    let v_n = nd.dot(v_o);
    let t = n.perp();
    let (x, r) = (x_o.value(), r_d.value());
    PalmContact {
        gap: n.dot(x - p0),
        s: e.dot(x - p0),
        n: n.re(),
        t: t.re(),
        point: x.re(),
        g_n: Vector3::new(n.x, n.z, r.cross(n)),
        g_t: Vector3::new(t.x, t.z, r.cross(t)),
        v_n: v_n.re,
        v_t: t.dot(v_o.value()),
        bias_n: v_n.du,
        bias_t: t.dot(r.scale(-q_dot[2] * q_dot[2])),
    }
}

/// Whether the object at `q` touches the palm within `tolerance` (m), with
/// its contact point on the palm segment.
pub fn touches_palm(model: &Model, q: [f64; 3], tolerance: f64) -> bool {
    let (_, _, len) = palm_edge(model);
    let c = palm_contact(model, q, [0.0; 3]);
    c.gap <= tolerance && (0.0..=len).contains(&c.s)
}

/// One contact of a static support: its kind, its object wrench columns and,
/// sliding, the sign `σ` of its last slip (19) (`f_T = −μ σ f_N`, (9)–(11)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticContact {
    /// The body the object touches (for naming an infeasible support).
    pub body: Body,
    /// Rolling (static friction `|f_T| ≤ μ_r f_N`) or sliding.
    pub kind: ContactKind,
    /// Object wrench of a unit force along `N`.
    pub g_n: Vector3<f64>,
    /// Object wrench of a unit force along `T`.
    pub g_t: Vector3<f64>,
    /// Sliding direction, ±1 (0: no friction); ignored when rolling.
    pub sigma: f64,
}

/// The contact forces `(f_N, f_T)` per contact that hold the object at rest
/// (`q̈ = 0`, so `G_Aμ f_A = −go` (12)) with the least `½ f_Aᵀ f_A` inside
/// the friction constraints (14): the QP (32) at rest, by clarabel, with
/// the paper's `f_N ≥ 0` (not `planner.min_normal_force_n`: the palm and the
/// last state's links carry no torque of the plan here).
/// `mu_r` bounds rolling contacts, `mu` sets sliding friction. Infeasible:
/// [`Failure::FrictionCone`] naming the first link contact (or
/// [`Failure::Penetration`] of the object into the palm when the palm
/// is the only body).
pub fn static_forces(
    model: &Model,
    mu: f64,
    mu_r: f64,
    contacts: &[StaticContact],
) -> Result<Vec<(f64, f64)>, Failure> {
    let kinds: Vec<ContactKind> = contacts.iter().map(|c| c.kind).collect();
    let k: usize = kinds
        .iter()
        .map(|&c| if c == ContactKind::Rolling { 2 } else { 1 })
        .sum();
    let mut g = DMatrix::zeros(3, k);
    let mut col = 0;
    for c in contacts {
        match c.kind {
            ContactKind::Rolling => {
                g.set_column(col, &c.g_n);
                g.set_column(col + 1, &c.g_t);
                col += 2;
            }
            ContactKind::Sliding => {
                g.set_column(col, &(c.g_n + c.g_t * (-mu * c.sigma)));
                col += 1;
            }
        }
    }
    let wrench = -model.object_gravity();
    let f = forces_qp(&kinds, &g, &wrench, mu_r, 0.0, Vec::new()).map_err(|e| match e {
        Failure::FrictionCone { .. } => match contacts.iter().find_map(|c| match c.body {
            Body::Link(l) => Some(l),
            _ => None,
        }) {
            Some(link) => Failure::FrictionCone { link },
            None => Failure::Penetration {
                a: Body::Object,
                b: Body::Palm,
                depth: 0.0,
            },
        },
        e => e,
    })?;
    let mut out = Vec::with_capacity(contacts.len());
    let mut row = 0;
    for c in contacts {
        match c.kind {
            ContactKind::Rolling => {
                out.push((f[row], f[row + 1]));
                row += 2;
            }
            ContactKind::Sliding => {
                out.push((f[row], -mu * c.sigma * f[row]));
                row += 1;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use wholearm_formats::scenario::{Scenario, Shape};

    /// The paper's hand with the object made `shape` and gravity `g`.
    fn model_with(shape: Shape, g: [f64; 2]) -> Model {
        let mut s = Scenario::paper();
        s.object.shape = shape;
        s.gravity_m_s2 = g;
        Model::new(&s)
    }

    fn ellipse() -> Model {
        model_with(
            Shape::Ellipse {
                semi_axes_m: [0.185, 0.15],
            },
            [0.0, 9.81],
        )
    }

    /// A disk of radius r at height z over the level palm: gap z − r, contact
    /// under the centre, N = +z, and the wrench columns of a force there.
    #[test]
    fn disk_over_level_palm_has_the_exact_gap_and_frame() {
        let m = model_with(Shape::Disk { radius_m: 0.1 }, [0.0, 9.81]);
        let c = palm_contact(&m, [0.02, 0.13, 0.4], [0.0; 3]);
        assert!((c.gap - 0.03).abs() < 1e-15, "{}", c.gap);
        assert!((c.s - 0.12).abs() < 1e-15, "{}", c.s);
        assert_eq!(c.n, [0.0, 1.0]);
        assert_eq!(c.t, [-1.0, 0.0]);
        assert!((c.point[0] - 0.02).abs() < 1e-15 && (c.point[1] - 0.03).abs() < 1e-15);
        // r = (0, −0.1): r × N = 0, r × T = 0·0 − (−0.1)(−1) = −0.1.
        assert!((c.g_n - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
        assert!((c.g_t - Vector3::new(-1.0, 0.0, -0.1)).norm() < 1e-15);
    }

    /// `v_N`, `v_T` and the velocity-product terms of (20) against finite
    /// differences of the gap and of the material point's motion at zero
    /// acceleration (`q(h) = q + q̇ h`), for an ellipse tilted over the palm.
    #[test]
    fn palm_contact_kinematics_match_finite_differences() {
        let m = ellipse();
        let q = [0.01, 0.2, 0.3];
        for q_dot in [[0.0, 0.0, 1.3], [0.2, -0.1, 0.0], [0.05, -0.3, -0.9]] {
            let c = palm_contact(&m, q, q_dot);
            let h = 1e-4;
            let at = |s: f64| palm_contact(&m, std::array::from_fn(|i| q[i] + q_dot[i] * s), [0.0; 3]).gap;
            let v_n = (at(h) - at(-h)) / (2.0 * h);
            let a_n = (at(h) - 2.0 * at(0.0) + at(-h)) / (h * h);
            assert!((c.v_n - v_n).abs() < 1e-8, "{q_dot:?}: v_N {} vs {v_n}", c.v_n);
            assert!((c.bias_n - a_n).abs() < 1e-5, "{q_dot:?}: d̈ {} vs {a_n}", c.bias_n);
            // The object's material point at the contact, carried rigidly.
            let r = [c.point[0] - q[0], c.point[1] - q[1]];
            let carried = |s: f64| {
                let (sn, cs) = (q_dot[2] * s).sin_cos();
                [
                    q[0] + q_dot[0] * s + cs * r[0] - sn * r[1],
                    q[1] + q_dot[1] * s + sn * r[0] + cs * r[1],
                ]
            };
            let along_t = |p: [f64; 2]| p[0] * c.t[0] + p[1] * c.t[1];
            let v_t = (along_t(carried(h)) - along_t(carried(-h))) / (2.0 * h);
            let a_t = (along_t(carried(h)) - 2.0 * along_t(carried(0.0)) + along_t(carried(-h))) / (h * h);
            assert!((c.v_t - v_t).abs() < 1e-8, "{q_dot:?}: v_T {} vs {v_t}", c.v_t);
            assert!((c.bias_t - a_t).abs() < 1e-5, "{q_dot:?}: a_T {} vs {a_t}", c.bias_t);
        }
    }

    /// Rolling on the fixed straight palm is holonomic: an ellipse turned
    /// by φ while its contact point travels the arc length it unrolls keeps
    /// the gap at zero, and the contact point's motion along the palm equals
    /// the arc length along the ellipse between the two contact points.
    #[test]
    fn rolling_on_the_palm_conserves_arc_length() {
        let m = ellipse();
        let (a, b) = (0.185, 0.15);
        // The lowest point of the ellipse turned by φ, in body coordinates:
        // the support point in −z.
        let body_point = |phi: f64| {
            let (s, c) = phi.sin_cos();
            // −N = (0, −1) in body axes: d_u = −sin φ, d_v = −cos φ.
            let (du, dv) = (-s, -c);
            let h = (du * du * a * a + dv * dv * b * b).sqrt();
            (du * a * a / h, dv * b * b / h)
        };
        let arc = |p0: f64, p1: f64| {
            // Arc length along the ellipse between the body points of p0, p1.
            let n = 20000;
            (0..n)
                .map(|i| {
                    let (x0, y0) = body_point(p0 + (p1 - p0) * i as f64 / n as f64);
                    let (x1, y1) = body_point(p0 + (p1 - p0) * (i + 1) as f64 / n as f64);
                    ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt()
                })
                .sum::<f64>()
        };
        // Place the ellipse on the palm at φ0, then roll to φ1: the centre
        // height follows from the gap, x from the arc length (rolling toward −x
        // for increasing φ with T = (−1, 0)).
        // Height of the centre over the palm line: the support function in −z.
        let height = |phi: f64| (a * a * phi.sin().powi(2) + b * b * phi.cos().powi(2)).sqrt();
        let (phi0, phi1) = (0.0_f64, 0.35_f64);
        let c0 = palm_contact(&m, [0.0, height(phi0), phi0], [0.0; 3]);
        assert!(c0.gap.abs() < 1e-12, "{}", c0.gap);
        // Contact point after rolling: it moved by the unrolled arc length.
        let l = arc(phi0, phi1);
        let (bx, by) = body_point(phi1);
        let (s1, c1) = phi1.sin_cos();
        let offset_x = c1 * bx - s1 * by;
        let x_centre = c0.point[0] - l - offset_x;
        let c1c = palm_contact(&m, [x_centre, height(phi1), phi1], [0.0; 3]);
        assert!(c1c.gap.abs() < 1e-12, "{}", c1c.gap);
        assert!(
            (c1c.point[0] - (c0.point[0] - l)).abs() < 1e-9,
            "contact moved {} along the palm, arc {l}",
            c0.point[0] - c1c.point[0]
        );
        // And the rolling velocity: with ẋ = −(ds/dφ) φ̇ the tangential
        // velocity of the material point vanishes (no slip).
        let dphi = 1e-5;
        let ds = arc(phi1, phi1 + dphi) / dphi;
        let dz = (height(phi1 + dphi) - height(phi1 - dphi)) / (2.0 * dphi);
        let (bx2, by2) = body_point(phi1 + dphi);
        let (s2, c2) = (phi1 + dphi).sin_cos();
        let dx = (-(ds * dphi) - (c2 * bx2 - s2 * by2 - offset_x)) / dphi;
        let v = palm_contact(&m, [x_centre, height(phi1), phi1], [dx, dz, 1.0]);
        assert!(v.v_t.abs() < 1e-4 && v.v_n.abs() < 1e-4, "v_T {} v_N {}", v.v_t, v.v_n);
    }

    /// An object resting on a level palm alone, gravity toward the palm: the
    /// palm's normal force is the weight, no friction.
    #[test]
    fn object_resting_on_a_level_palm_is_held_by_its_weight() {
        let m = model_with(Shape::Disk { radius_m: 0.1 }, [0.0, -9.81]);
        let c = palm_contact(&m, [0.03, 0.1, 0.0], [0.0; 3]);
        let contact = StaticContact {
            body: Body::Palm,
            kind: ContactKind::Rolling,
            g_n: c.g_n,
            g_t: c.g_t,
            sigma: 0.0,
        };
        let f = static_forces(&m, m.mu, 0.9 * m.mu, &[contact]).expect("held");
        let weight = m.object.mass * 9.81;
        assert!((f[0].0 - weight).abs() < 1e-7 * weight, "{:?} vs {weight}", f[0]);
        assert!(f[0].1.abs() < 1e-7 * weight, "{:?}", f[0]);
        // Gravity away from the palm: the palm cannot pull.
        let m = model_with(Shape::Disk { radius_m: 0.1 }, [0.0, 9.81]);
        assert!(static_forces(&m, m.mu, 0.9 * m.mu, &[contact]).is_err());
    }

    #[test]
    fn touches_palm_only_within_the_tolerance_and_over_the_palm() {
        let m = model_with(Shape::Disk { radius_m: 0.1 }, [0.0, 9.81]);
        assert!(touches_palm(&m, [0.0, 0.1, 0.0], 1e-9));
        assert!(touches_palm(&m, [0.0, 0.10005, 0.0], 1e-4));
        assert!(!touches_palm(&m, [0.0, 0.1002, 0.0], 1e-4));
        assert!(!touches_palm(&m, [0.3, 0.1, 0.0], 1e-4));
    }
}
