//! The verifier's forward dynamics with optional joint PD tracking.
//!
//! [`lemke_rollout`] mirrors [`crate::verifier::rollout`] stage by stage
//! (semi-implicit Euler `v += a h; x += v h`, `h = dt / substeps`; the LCP with
//! stabilisation and predictive activation; a sliding contact whose slip
//! would reverse within `h` re-solved as a stick candidate) through the public
//! [`Forward`] API, and adds the PD torque of [`Tracking`], evaluated at the
//! start of every substep, to the plan's feed-forward row. Without tracking
//! it reproduces `rollout` exactly (a test checks it), so the two stay in step.

use crate::contact::ContactBody;
use crate::forward::{Forward, ForwardOptions, StateRef, TangentialHint};
use crate::lemke::LcpStatus;
use crate::plan::{Plan, State};
use crate::verifier::{ModeSpan, Trajectory, VerifySettings};
use crate::world::Model;

use super::tracking::{JointReference, Tracking};

/// Roll out `plan`'s torques through the verifier's forward dynamics, open
/// loop (`tracking: None`, identical to [`crate::verifier::rollout`]) or with
/// PD tracking of the planned joint trajectory. Precondition: `plan` validated.
pub fn lemke_rollout(plan: &Plan, settings: &VerifySettings, tracking: Option<&Tracking>) -> Trajectory {
    let model = Model::new(&plan.scenario);
    let nj = model.n_joints;
    let mut fw = Forward::new(model);
    let substeps = settings.substeps.max(1);
    let dt_s = plan.dt_s;
    let h = dt_s / substeps as f64;
    let opts = ForwardOptions {
        gap_omega_rad_s: settings.gap_omega_rad_s,
        slip_gain_per_s: 1.0 / h,
        activation_gap_m: settings.activation_gap_m,
        stick_velocity_m_s: settings.stick_velocity_m_s,
        mode_tolerance: settings.mode_tolerance,
        check_pmatrix: settings.check_pmatrix,
    };
    let reference = tracking.map(|_| JointReference::new(plan));
    let initial = &plan.initial_state;
    let mut traj = Trajectory {
        dt_s,
        states: Vec::with_capacity(plan.tau.len() + 1),
        modes: Vec::new(),
        lcp_failures: 0,
        first_lcp_failure: None,
        pmatrix_failures: 0,
        first_pmatrix_failure: None,
        min_principal_minor: f64::INFINITY,
        min_scaled_principal_minor: f64::INFINITY,
        max_penetration_m: 0.0,
        max_closed_gap_m: 0.0,
        non_finite_at_s: None,
        substeps: 0,
    };
    let (mut q, mut qd) = (initial.object, initial.object_velocity);
    let mut th = initial.joint_angles_rad.clone();
    let mut thd = initial.joint_velocities_rad_s.clone();
    let mut tau = vec![0.0; nj];
    let mut hints = vec![TangentialHint::Auto; fw.bodies().len()];
    let mut raw_modes: Vec<(usize, String)> = Vec::new();
    traj.states.push(initial.clone());
    'steps: for (k, row) in plan.tau.iter().enumerate() {
        for sub in 0..substeps {
            let t = (k * substeps + sub) as f64 * h;
            tau.copy_from_slice(row);
            if let (Some(gains), Some(r)) = (tracking, &reference) {
                gains.add_pd(r, t, &th, &thd, &mut tau);
            }
            hints.fill(TangentialHint::Auto);
            let state = StateRef {
                q: &q,
                qd: &qd,
                theta: &th,
                theta_dot: &thd,
            };
            let mut res = fw.instant(state, &tau, &opts, &hints, Some(h));
            let mut resolve = false;
            for c in &res.contacts {
                let sg = c.mode.sign();
                if sg != 0.0 && c.v_t.abs() > opts.stick_velocity_m_s && sg * (c.v_t + h * c.a_t) < 0.0 {
                    let body = fw.bodies().iter().position(|b| match *b {
                        ContactBody::Link { finger, link } => c.finger == Some(finger) && c.link == Some(link),
                        ContactBody::Palm => c.finger.is_none(),
                    });
                    if let Some(i) = body {
                        hints[i] = TangentialHint::Stick;
                        resolve = true;
                    }
                }
            }
            if resolve {
                let state = StateRef {
                    q: &q,
                    qd: &qd,
                    theta: &th,
                    theta_dot: &thd,
                };
                res = fw.instant(state, &tau, &opts, &hints, Some(h));
            }
            if res.status != LcpStatus::Solved {
                traj.lcp_failures += 1;
                traj.first_lcp_failure.get_or_insert((t, res.status));
            }
            if let Some(p) = &res.pmatrix {
                traj.min_principal_minor = traj.min_principal_minor.min(p.min_minor);
                traj.min_scaled_principal_minor = traj.min_scaled_principal_minor.min(p.min_scaled_minor);
                if !p.is_p {
                    traj.pmatrix_failures += 1;
                    traj.first_pmatrix_failure.get_or_insert_with(|| (t, res.mode.clone()));
                }
            }
            for c in &res.contacts {
                traj.max_penetration_m = traj.max_penetration_m.max(-c.gap_m);
                if c.mode != crate::forward::ContactMode::Separated {
                    traj.max_closed_gap_m = traj.max_closed_gap_m.max(c.gap_m);
                }
            }
            if raw_modes.last().is_none_or(|(_, m)| *m != res.mode) {
                raw_modes.push((k * substeps + sub, res.mode.clone()));
            }
            let a = res.object_acceleration;
            let mut finite = a.iter().all(|v| v.is_finite());
            for i in 0..3 {
                qd[i] += h * a[i];
                q[i] += h * qd[i];
            }
            for j in 0..nj {
                let aj = res.joint_accelerations[j];
                finite &= aj.is_finite();
                thd[j] += h * aj;
                th[j] += h * thd[j];
            }
            traj.substeps += 1;
            if !finite {
                traj.non_finite_at_s = Some(t);
                break 'steps;
            }
        }
        traj.states.push(State {
            object: q,
            object_velocity: qd,
            joint_angles_rad: th.clone(),
            joint_velocities_rad_s: thd.clone(),
        });
    }
    traj.modes = merge_spans(&raw_modes, traj.substeps, h, settings.min_span_steps * substeps);
    traj
}

/// Raw mode changes `(substep, label)` to spans, as the verifier merges
/// them: spans shorter than `min_len` substeps join the span before them (the
/// first joins the one after), equal neighbours are joined.
fn merge_spans(raw: &[(usize, String)], total: usize, h: f64, min_len: usize) -> Vec<ModeSpan> {
    let mut out: Vec<(usize, usize, String)> = Vec::new();
    for (i, (s0, m)) in raw.iter().enumerate() {
        let s1 = raw.get(i + 1).map_or(total, |r| r.0);
        let short = s1 - s0 < min_len;
        match out.last_mut() {
            Some(last) if short || last.2 == *m => last.1 = s1,
            _ => out.push((*s0, s1, m.clone())),
        }
    }
    if out.len() > 1 && out[0].1 - out[0].0 < min_len {
        let first = out.remove(0);
        out[0].0 = first.0;
    }
    out.into_iter()
        .map(|(s0, s1, mode)| ModeSpan {
            t0_s: s0 as f64 * h,
            t1_s: s1 as f64 * h,
            mode,
        })
        .collect()
}
