//! The verifier's rollout as time series (issue 16, items 7 and 8): at each
//! plan step the rollout's state, the plan's torques, and what the
//! verifier's forward LCP gives at that state — contact forces and modes,
//! the friction margin and the smallest principal minor of `A` (21). Used
//! by `wholearm export --csv`, `wholearm verify --series` and the plots.
//!
//! The forces are recomputed with the public [`Forward::instant`] at each
//! state the rollout reached, with the rollout's own stabilisation (gap
//! frequency and tolerances of [`VerifySettings`], slip gain `1/h`,
//! predictive activation over `h`); the rollout's extra re-solve of a slip
//! that would reverse within the step is not repeated, so at such rare
//! instants a force may differ from the one the rollout integrated.
//! No I/O here.

use std::fmt::Write;

use serde::Serialize;
use wholearm_formats::plan::Plan;
use wholearm_verify::forward::{ContactMode, Forward, ForwardOptions, StateRef};
use wholearm_verify::verifier::{Trajectory, VerifySettings, rollout, rollout_options};
use wholearm_verify::world::Model as VerifyModel;

/// One contact at one step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactSample {
    /// `"f.l"` (1-based finger and link) or `"palm"`.
    pub body: String,
    /// Realised mode: `"R"` (rolling/sticking), `"S+"`/`"S-"` (sliding) or
    /// `"open"`.
    pub mode: String,
    /// Normal force f_N, N.
    pub f_n_n: f64,
    /// Tangential force f_T, N, along `T` = `normal` turned by +90°.
    pub f_t_n: f64,
    /// Contact point on the object, world `(x, z)`, m.
    pub point_m: [f64; 2],
    /// Inward normal `N` of the object at the point (unit).
    pub normal: [f64; 2],
}

/// One step of the rollout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sample {
    /// Time, s.
    pub t_s: f64,
    /// Object pose `(x m, z m, φ rad)`.
    pub object: [f64; 3],
    /// Joint angles (relative), rad, `nθ`.
    pub joint_angles_rad: Vec<f64>,
    /// The plan's joint torques at this step, N·m, `nθ` (the final state,
    /// after the last step, holds the last step's torques).
    pub tau_n_m: Vec<f64>,
    /// Contacts of the forward LCP at this state.
    pub contacts: Vec<ContactSample>,
    /// Realised contact mode label, e.g. `R1R2`.
    pub mode: String,
    /// Friction margin `1 − max |f_T|/(μ f_N)` over the closed contacts
    /// (1 with none closed).
    pub friction_margin: f64,
    /// Smallest principal minor of `A` (21) of the realised mode (`+∞` with
    /// no contact; NaN when not formed).
    pub min_principal_minor: f64,
}

/// The rollout's time series, one sample per plan step (state `k` at `k·dt`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Series {
    /// Step, s.
    pub dt_s: f64,
    /// The samples.
    pub samples: Vec<Sample>,
}

/// Roll `plan` out with `settings` (as `wholearm verify` does) and sample it.
/// Precondition: `plan` validated.
pub fn rollout_series(plan: &Plan, settings: &VerifySettings) -> Series {
    let traj = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, settings);
    series_of(plan, &traj, settings)
}

/// Sample the rollout `traj` of `plan` (made with `settings`).
pub fn series_of(plan: &Plan, traj: &Trajectory, settings: &VerifySettings) -> Series {
    let h = traj.dt_s / traj.substeps.max(1) as f64;
    // The rollout's own options; `A` (21) is always formed for the series.
    let opts = ForwardOptions {
        check_pmatrix: true,
        ..rollout_options(settings, h)
    };
    let mu = plan.scenario.friction;
    let mut fw = Forward::new(VerifyModel::new(&plan.scenario));
    // The samples are solved in time order, warm-started like the rollout,
    // so a contact that carries force keeps its stabilisation law
    // ([`ForwardOptions::open_gap_step_s`]) as in the rollout.
    fw.set_warm_start(true);
    let zeros = vec![0.0; plan.initial_state.joint_angles_rad.len()];
    let hold = plan.tau.last().unwrap_or(&zeros);
    let samples = traj
        .states
        .iter()
        .enumerate()
        .map(|(k, state)| {
            let tau = plan.tau.get(k).unwrap_or(hold);
            let res = fw.instant(StateRef::of(state), tau, &opts, &[], Some(h));
            let contacts: Vec<ContactSample> = res
                .contacts
                .iter()
                .map(|c| ContactSample {
                    body: match (c.finger, c.link) {
                        (Some(f), Some(l)) => format!("{}.{}", f + 1, l + 1),
                        _ => "palm".into(),
                    },
                    mode: match c.mode {
                        ContactMode::Separated => "open",
                        ContactMode::Rolling => "R",
                        ContactMode::SlidingPositive => "S+",
                        ContactMode::SlidingNegative => "S-",
                    }
                    .into(),
                    f_n_n: c.f_n,
                    f_t_n: c.f_t,
                    point_m: c.point_m,
                    normal: c.normal,
                })
                .collect();
            let friction_margin = res
                .contacts
                .iter()
                .filter(|c| c.mode.kind().is_some() && c.f_n > 0.0)
                .map(|c| 1.0 - c.f_t.abs() / (mu * c.f_n))
                .fold(1.0, f64::min);
            Sample {
                t_s: k as f64 * traj.dt_s,
                object: state.object,
                joint_angles_rad: state.joint_angles_rad.clone(),
                tau_n_m: tau.clone(),
                contacts,
                mode: res.mode.to_string(),
                friction_margin,
                min_principal_minor: res.pmatrix.as_ref().map_or(
                    if res.contacts.iter().any(|c| c.mode.kind().is_some()) {
                        f64::NAN
                    } else {
                        f64::INFINITY
                    },
                    |p| p.min_minor,
                ),
            }
        })
        .collect();
    Series {
        dt_s: traj.dt_s,
        samples,
    }
}

impl Series {
    /// Every body that is a contact at some step, in first-seen order
    /// sorted by name.
    pub fn bodies(&self) -> Vec<String> {
        let mut names: Vec<String> = self
            .samples
            .iter()
            .flat_map(|s| s.contacts.iter().map(|c| c.body.clone()))
            .collect();
        names.sort();
        names.dedup();
        names
    }

    /// The series as CSV: one row per step; units in the column names;
    /// joints numbered `f.l` (1-based finger and link, as in mode labels);
    /// per contact body the mode (`R`, `S+`, `S-`, `open`, empty when not a
    /// contact candidate) and f_N, f_T in N.
    pub fn csv(&self, links_per_finger: &[usize]) -> String {
        let bodies = self.bodies();
        let joints: Vec<String> = links_per_finger
            .iter()
            .enumerate()
            .flat_map(|(f, &n)| (0..n).map(move |l| format!("{}.{}", f + 1, l + 1)))
            .collect();
        let mut s = String::from("t_s,object_x_m,object_z_m,object_phi_rad");
        for j in &joints {
            let _ = write!(s, ",theta_{j}_rad");
        }
        for j in &joints {
            let _ = write!(s, ",tau_{j}_n_m");
        }
        for b in &bodies {
            let _ = write!(s, ",mode_{b},f_n_{b}_n,f_t_{b}_n");
        }
        s.push_str(",mode,friction_margin,min_principal_minor_a\n");
        for x in &self.samples {
            let _ = write!(s, "{},{},{},{}", x.t_s, x.object[0], x.object[1], x.object[2]);
            for v in x.joint_angles_rad.iter().chain(&x.tau_n_m) {
                let _ = write!(s, ",{v}");
            }
            for b in &bodies {
                match x.contacts.iter().find(|c| &c.body == b) {
                    Some(c) => {
                        let _ = write!(s, ",{},{},{}", c.mode, c.f_n_n, c.f_t_n);
                    }
                    None => s.push_str(",,,"),
                }
            }
            let _ = writeln!(s, ",{},{},{}", x.mode, x.friction_margin, x.min_principal_minor);
        }
        s
    }
}
