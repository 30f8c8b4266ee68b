//! Actuator limits in the inverse problem (issue 14): each joint's torque
//! must stay in `[−max_i, max_i]` (`max_torque_n_m` of its link; absent:
//! unlimited).
//!
//! The torque (13) is affine in the contact forces once `θ̈` is fixed by
//! (33): `τ = τ₀ + J_Aμᵀ f_A` with `τ₀ = Ma θ̈ + ga`. The limits are
//! therefore linear constraints of the force QP (32):
//!
//! ```text
//! min ½ f_Aᵀ f_A  s.t.  G_Aμ f_A = Mo q̈ − go            (12)
//!                       f_N ≥ 0, |f_T| ≤ μ_r f_N         (14)
//!                       −max_i ≤ τ₀_i + (J_Aμᵀ f_A)_i ≤ max_i
//! ```
//!
//! The QP without the limits is solved first (the planner's usual path,
//! [`crate::force_qp::contact_forces_fast`]); when its torques are within
//! the limits its optimum is also the optimum with them, and nothing
//! changes. Only otherwise is the QP above solved (clarabel), with the
//! limits tightened by [`LIMIT_BACKOFF`] so that the interior-point answer
//! lies inside the true limits. Infeasible: [`Failure::TorqueLimit`] names
//! the joint whose limit the unlimited optimum exceeds most (relative to
//! its limit).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::contact_mode::{ContactKind, Mode};
use crate::force_qp::{clarabel_qp, cone_rhs, cone_rows};
use crate::inverse::Failure;
use crate::model::Model;

/// Relative back-off of the limits in the constrained QP: it is solved for
/// `|τ_i| ≤ (1 − LIMIT_BACKOFF) max_i`, which leaves room for clarabel's
/// tolerances (1e-8 relative) so that the torques it returns respect the
/// true limits.
pub const LIMIT_BACKOFF: f64 = 1e-6;

/// The joint torque limits of `model` (length nθ, N·m), or `None` when no
/// joint has one. Unlimited joints are `+∞`.
pub fn torque_limits(model: &Model) -> Option<Vec<f64>> {
    let limits: Vec<f64> = model
        .links()
        .map(|l| model.link(l).max_torque.unwrap_or(f64::INFINITY))
        .collect();
    limits.iter().any(|m| m.is_finite()).then_some(limits)
}

/// The joint whose torque in `tau` exceeds its limit most, relative to the
/// limit, with that ratio `|τ_i| / max_i`; `None` when every torque is
/// within its limit (`limits` and `tau` of length nθ).
pub fn worst_excess(tau: &[f64], limits: &[f64]) -> Option<(usize, f64)> {
    tau.iter()
        .zip(limits)
        .enumerate()
        .filter(|(_, (t, m))| t.abs() > **m)
        .map(|(i, (t, m))| (i, t.abs() / m))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
}

/// The forces of the QP (32) with the torque limits as constraints (module
/// docs), solved by clarabel. `G_Amu` is 3 × k, `wrench` = `Mo q̈ − go`,
/// `J_Amu` k × nθ, `tau0` = `Ma θ̈ + ga` (length nθ), `limits` (length
/// nθ, `+∞` = unlimited). `unlimited_tau` (the torques of the QP without
/// limits) names the joint when the problem is infeasible.
#[allow(clippy::too_many_arguments)]
pub fn limited_contact_forces(
    mode: &Mode,
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
    f_min: f64,
    J_Amu: &DMatrix<f64>,
    tau0: &[f64],
    limits: &[f64],
    unlimited_tau: &[f64],
) -> Result<DVector<f64>, Failure> {
    let kinds: Vec<ContactKind> = mode.contacts.iter().map(|c| c.kind).collect();
    let k = mode.k();
    let mut rows = Vec::new();
    for (i, (&max, &t0)) in limits.iter().zip(tau0).enumerate() {
        if !max.is_finite() {
            continue;
        }
        let max = max * (1.0 - LIMIT_BACKOFF);
        let column: Vec<f64> = (0..k).map(|r| J_Amu[(r, i)]).collect();
        rows.push((column.clone(), max - t0));
        rows.push((column.iter().map(|x| -x).collect(), max + t0));
    }
    forces_qp(&kinds, G_Amu, wrench, mu_r, f_min, rows).map_err(|f| match f {
        Failure::FrictionCone { .. } => Failure::TorqueLimit {
            joint: worst_excess(unlimited_tau, limits).map_or(0, |(j, _)| j),
        },
        f => f,
    })
}

/// The QP (32) for contacts of the kinds `kinds` (in row order: `f_N`, and
/// `f_T` for a rolling one) with further inequality rows `extra` (`r·f ≤ b`),
/// by clarabel. `G_Amu` is 3 × k; returns `f_A` (length k). Infeasible:
/// [`Failure::FrictionCone`] (its `link` meaningless: the caller names the
/// cause).
pub fn forces_qp(
    kinds: &[ContactKind],
    G_Amu: &DMatrix<f64>,
    wrench: &Vector3<f64>,
    mu_r: f64,
    f_min: f64,
    extra: Vec<(Vec<f64>, f64)>,
) -> Result<DVector<f64>, Failure> {
    let k = G_Amu.ncols();
    // Inequalities r·f ≤ b: the friction rows of (14), then `extra`.
    let mut rows = cone_rows(kinds, k, mu_r);
    let mut rhs = cone_rhs(kinds, f_min);
    for (r, b) in extra {
        rows.push(r);
        rhs.push(b);
    }
    clarabel_qp(G_Amu, wrench, &rows, &rhs)?.ok_or(Failure::FrictionCone {
        link: wholearm_formats::scenario::LinkRef { finger: 0, link: 0 },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact_mode::ModeContact;
    use wholearm_formats::scenario::LinkRef;

    /// One rolling contact on a one-joint arm, the object's wrench fully
    /// determined: `f = (w_x, w_z)` in the contact frame. The limits allow
    /// it or rule it out, exactly at `|τ₀ + J_Aμᵀ f| = max`.
    fn one_contact() -> (Mode, DMatrix<f64>, Vector3<f64>, DMatrix<f64>) {
        let mode = Mode {
            contacts: vec![ModeContact {
                link: LinkRef { finger: 0, link: 0 },
                kind: ContactKind::Rolling,
            }],
        };
        // N = +x, T = +z at the object's centre: G_Aμ = [[1, 0], [0, 1], [0, 0]].
        let g = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        let w = Vector3::new(2.0, 0.1, 0.0);
        // τ = τ₀ + 0.3 f_N + 0.5 f_T.
        let j = DMatrix::from_row_slice(2, 1, &[0.3, 0.5]);
        (mode, g, w, j)
    }

    /// With a limit above the determined torque the forces are the
    /// equality's solution and the torque is within the limit.
    #[test]
    fn limit_that_holds_keeps_the_determined_forces() {
        let (mode, g, w, j) = one_contact();
        let tau0 = [1.0];
        let tau = 1.0 + 0.3 * 2.0 + 0.5 * 0.1; // 1.65
        let f = limited_contact_forces(&mode, &g, &w, 0.5, 0.0, &j, &tau0, &[1.7], &[tau]).expect("feasible");
        assert!((f[0] - 2.0).abs() < 1e-7 && (f[1] - 0.1).abs() < 1e-7, "{f}");
        let t = tau0[0] + 0.3 * f[0] + 0.5 * f[1];
        assert!(t.abs() <= 1.7, "{t}");
    }

    /// With a limit below the determined torque no force satisfies (12) and
    /// the limit: infeasible, naming the joint.
    #[test]
    fn limit_below_the_determined_torque_is_infeasible_and_names_the_joint() {
        let (mode, g, w, j) = one_contact();
        let r = limited_contact_forces(&mode, &g, &w, 0.5, 0.0, &j, &[1.0], &[1.6], &[1.65]);
        assert_eq!(r, Err(Failure::TorqueLimit { joint: 0 }));
    }

    /// A redundant case: two contacts share the wrench; the limit moves the
    /// load to the contact that costs the limited joint less, and the
    /// result meets the limit, (12) and the cones.
    #[test]
    fn limit_redistributes_the_load_between_contacts() {
        let mode = Mode {
            contacts: vec![
                ModeContact {
                    link: LinkRef { finger: 0, link: 0 },
                    kind: ContactKind::Sliding,
                },
                ModeContact {
                    link: LinkRef { finger: 1, link: 0 },
                    kind: ContactKind::Sliding,
                },
            ],
        };
        // Two frictionless normals along +z, at x = ±0.1: net force 2 N up, no moment.
        let g = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 1.0, -0.1, 0.1]);
        let w = Vector3::new(0.0, 2.0, 0.0);
        // Joint 0 carries f_1, joint 1 carries f_2; unlimited optimum f = (1, 1).
        let j = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
        let limited = |g: &DMatrix<f64>| {
            limited_contact_forces(
                &mode,
                g,
                &w,
                0.5,
                0.0,
                &j,
                &[0.0, 0.0],
                &[0.5, f64::INFINITY],
                &[1.0, 1.0],
            )
        };
        let f = limited(&g);
        // The moment row fixes f_1 = f_2 = 1: the limit 0.5 on joint 0 is infeasible.
        assert_eq!(f, Err(Failure::TorqueLimit { joint: 0 }));
        // Without the moment row constraint (a disk's centre on the line of both), the
        // limit can be met: f = (0.5, 1.5).
        let g = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
        let f = limited(&g).expect("feasible");
        assert!(
            f[0] <= 0.5 && (f[0] - 0.5).abs() < 1e-5 && (f[0] + f[1] - 2.0).abs() < 1e-7,
            "{f}"
        );
    }

    #[test]
    fn worst_excess_is_relative_to_the_limit() {
        assert_eq!(worst_excess(&[1.0, -3.0], &[2.0, 4.0]), None);
        assert_eq!(worst_excess(&[2.2, -5.0], &[2.0, 4.0]), Some((1, 1.25)));
        assert_eq!(worst_excess(&[9.0], &[f64::INFINITY]), None);
    }
}
