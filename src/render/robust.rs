//! `robust.svg`: the plan executed closed loop in Monte Carlo worlds of its
//! declared uncertainty (issue 13). Top: success against each uncertain
//! parameter (one dot per world, green succeeded, red failed, at the
//! parameter's value; the bar above is the success rate of the worlds in
//! each fifth of the parameter's range). Bottom: the spread of the object's
//! trajectories `x`, `z`, `φ` over the worlds (thin lines, failed worlds in
//! red) around the plan (black).
//!
//! Hand-written SVG (no fonts needed); classes for tests: `robust-world`
//! (one dot per world and parameter), `robust-trajectory` (one line per
//! world and coordinate), `robust-plan`.

use std::fmt::Write as _;

use wholearm_formats::plan::Plan;
use wholearm_verify::monte_carlo::{WorldOutcome, execute, judge_world, sample_worlds};
use wholearm_verify::verifier::{Trajectory, VerifySettings};
use wholearm_verify::world_sampling::World;

use super::svg::{esc, n, open};

/// Worlds drawn by [`robust_svg_of`] [40].
pub const ROBUST_SAMPLES: usize = 40;
/// Seed of those worlds [1].
pub const ROBUST_SEED: u64 = 1;

/// Width of the picture and the height of one row of panels, px.
const W: f64 = 960.0;
const ROW_H: f64 = 170.0;
const MARGIN: f64 = 46.0;
const OK: &str = "#2e7d32";
const FAIL: &str = "#c62828";

/// One world's execution: its parameters, verdict and trajectory.
pub struct Execution<'a> {
    /// The world.
    pub world: &'a World,
    /// Its verdict.
    pub outcome: &'a WorldOutcome,
    /// The closed-loop trajectory.
    pub trajectory: &'a Trajectory,
}

/// Execute `plan` closed loop in [`ROBUST_SAMPLES`] worlds of its declared
/// uncertainty (seed [`ROBUST_SEED`]) with the planner's controller and
/// draw [`robust_svg`]. `None` when the plan declares no uncertainty or its
/// controller cannot be built.
pub fn robust_svg_of(plan: &Plan, title: &str) -> Option<String> {
    let uncertainty = plan.scenario.uncertainty.as_ref()?;
    let factory =
        crate::robust::planner_controller(plan, wholearm_planner::controller::ControllerGains::default()).ok()?;
    let settings = VerifySettings::default();
    let worlds = sample_worlds(plan, uncertainty, ROBUST_SAMPLES, ROBUST_SEED);
    let runs: Vec<(Trajectory, WorldOutcome)> = {
        use rayon::prelude::*;
        worlds
            .par_iter()
            .map(|w| {
                let mut c = factory();
                let traj = execute(plan, w, Some(c.as_mut()), &settings);
                let outcome = judge_world(plan, w, &traj, &settings);
                (traj, outcome)
            })
            .collect()
    };
    let executions: Vec<Execution<'_>> = worlds
        .iter()
        .zip(&runs)
        .map(|(world, (trajectory, outcome))| Execution {
            world,
            outcome,
            trajectory,
        })
        .collect();
    Some(robust_svg(plan, &executions, title))
}

/// Map `v` from `[lo, hi]` onto `[a, b]` (the middle when the range is empty).
fn scale(v: f64, lo: f64, hi: f64, a: f64, b: f64) -> f64 {
    if hi > lo {
        a + (v - lo) / (hi - lo) * (b - a)
    } else {
        0.5 * (a + b)
    }
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
}

/// `robust.svg` of `executions` (module docs).
pub fn robust_svg(plan: &Plan, executions: &[Execution<'_>], title: &str) -> String {
    let names: Vec<&'static str> = executions
        .first()
        .map(|e| e.world.parameters.named().iter().map(|(n, _)| *n).collect())
        .unwrap_or_default();
    let cols = 4usize;
    let param_rows = names.len().div_ceil(cols);
    let height = 50.0 + (param_rows as f64 + 3.0) * ROW_H;
    let mut s = open(W, height, "robust", "");
    let successes = executions.iter().filter(|e| e.outcome.success).count();
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"24\" font-size=\"16\" text-anchor=\"middle\">{} — closed loop in {} sampled worlds: {} succeeded</text>",
        n(W / 2.0),
        esc(title),
        executions.len(),
        successes
    );
    let panel_w = W / cols as f64;
    for (p, name) in names.iter().enumerate() {
        let (x0, y0) = ((p % cols) as f64 * panel_w, 40.0 + (p / cols) as f64 * ROW_H);
        parameter_panel(&mut s, executions, p, name, [x0, y0, panel_w, ROW_H]);
    }
    let y_traj = 40.0 + param_rows as f64 * ROW_H;
    for (i, (label, unit_scale, unit)) in [
        ("x", 1e3, "mm"),
        ("z", 1e3, "mm"),
        ("φ", 180.0 / std::f64::consts::PI, "°"),
    ]
    .into_iter()
    .enumerate()
    {
        trajectory_panel(
            &mut s,
            plan,
            executions,
            (i, label, unit_scale, unit),
            [0.0, y_traj + i as f64 * ROW_H, W, ROW_H],
        );
    }
    s.push_str("</svg>\n");
    s
}

/// Success against parameter `p` in the box `[x, y, w, h]`.
fn parameter_panel(s: &mut String, executions: &[Execution<'_>], p: usize, name: &str, b: [f64; 4]) {
    let [x, y, w, h] = b;
    let (l, r, top, bottom) = (x + 20.0, x + w - 12.0, y + 30.0, y + h - 30.0);
    let values: Vec<(f64, bool)> = executions
        .iter()
        .map(|e| (e.world.parameters.named()[p].1, e.outcome.success))
        .collect();
    let (lo, hi) = range(values.iter().map(|v| v.0));
    let _ = writeln!(
        s,
        "<g class=\"robust-parameter\"><text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\">{}</text>\
         <rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#999\"/>",
        n(0.5 * (l + r)),
        n(y + 18.0),
        esc(name),
        n(l),
        n(top),
        n(r - l),
        n(bottom - top)
    );
    // Success rate per fifth of the range, as bars of height ∝ rate.
    let bins = 5usize;
    for k in 0..bins {
        let (a, c) = (
            lo + (hi - lo) * k as f64 / bins as f64,
            lo + (hi - lo) * (k + 1) as f64 / bins as f64,
        );
        let inside: Vec<bool> = values
            .iter()
            .filter(|(v, _)| *v >= a && (*v < c || (k + 1 == bins && *v <= c)))
            .map(|(_, ok)| *ok)
            .collect();
        if inside.is_empty() {
            continue;
        }
        let rate = inside.iter().filter(|ok| **ok).count() as f64 / inside.len() as f64;
        let (xa, xc) = (scale(a, lo, hi, l, r), scale(c, lo, hi, l, r));
        let yb = scale(rate, 0.0, 1.0, bottom, top);
        let _ = writeln!(
            s,
            "<rect class=\"robust-rate\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#90caf9\" opacity=\"0.6\"><title>{:.2}</title></rect>",
            n(xa),
            n(yb),
            n((xc - xa).max(0.0)),
            n(bottom - yb),
            rate
        );
    }
    for (v, ok) in &values {
        let cy = if *ok { top + 6.0 } else { bottom - 6.0 };
        let _ = writeln!(
            s,
            "<circle class=\"robust-world\" cx=\"{}\" cy=\"{}\" r=\"2.5\" fill=\"{}\"/>",
            n(scale(*v, lo, hi, l, r)),
            n(cy),
            if *ok { OK } else { FAIL }
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\" font-size=\"10\">{}</text><text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"end\">{}</text></g>",
        n(l),
        n(bottom + 14.0),
        short(lo),
        n(r),
        n(bottom + 14.0),
        short(hi)
    );
}

fn short(v: f64) -> String {
    if v != 0.0 && v.abs() < 1e-2 {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

/// Coordinate `i` of the object over the worlds, against time.
fn trajectory_panel(
    s: &mut String,
    plan: &Plan,
    executions: &[Execution<'_>],
    coordinate: (usize, &str, f64, &str),
    b: [f64; 4],
) {
    let (i, label, unit_scale, unit) = coordinate;
    let [x, y, w, h] = b;
    let (l, r, top, bottom) = (x + MARGIN + 20.0, x + w - 20.0, y + 20.0, y + h - 20.0);
    let t_end = plan.tau.len() as f64 * plan.dt_s;
    let stride = 10usize;
    let values = executions
        .iter()
        .flat_map(|e| e.trajectory.states.iter().step_by(stride).map(|st| st.object[i]))
        .chain(plan.states.iter().map(|st| st.state.object[i]));
    let (lo, hi) = range(values);
    let pad = 0.05 * (hi - lo).max(1e-9);
    let (lo, hi) = (lo - pad, hi + pad);
    let _ = writeln!(
        s,
        "<g class=\"robust-spread\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#999\"/>\
         <text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"end\">{} ({})</text>\
         <text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"end\">{:.1}</text><text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"end\">{:.1}</text>\
         <text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"end\">{:.2} s</text>",
        n(l),
        n(top),
        n(r - l),
        n(bottom - top),
        n(l - 6.0),
        n(0.5 * (top + bottom)),
        esc(label),
        unit,
        n(l - 6.0),
        n(top + 10.0),
        hi * unit_scale,
        n(l - 6.0),
        n(bottom),
        lo * unit_scale,
        n(r),
        n(bottom + 14.0),
        t_end
    );
    let polyline = |pts: &mut dyn Iterator<Item = (f64, f64)>| -> String {
        pts.map(|(t, v)| format!("{},{}", n(scale(t, 0.0, t_end, l, r)), n(scale(v, lo, hi, bottom, top))))
            .collect::<Vec<_>>()
            .join(" ")
    };
    // Failed worlds last, so that they are drawn on top.
    let mut order: Vec<&Execution<'_>> = executions.iter().collect();
    order.sort_by_key(|e| !e.outcome.success);
    for e in order {
        let dt = e.trajectory.dt_s;
        let mut pts = e
            .trajectory
            .states
            .iter()
            .enumerate()
            .step_by(stride)
            .filter(|(_, st)| st.object[i].is_finite())
            .map(|(k, st)| (k as f64 * dt, st.object[i].clamp(lo, hi)));
        let _ = writeln!(
            s,
            "<polyline class=\"robust-trajectory\" fill=\"none\" stroke=\"{}\" stroke-width=\"0.8\" opacity=\"0.5\" points=\"{}\"/>",
            if e.outcome.success { "#1e4e9a" } else { FAIL },
            polyline(&mut pts)
        );
    }
    let mut plan_pts = plan.states.iter().map(|st| (st.t_s, st.state.object[i]));
    let _ = writeln!(
        s,
        "<polyline class=\"robust-plan\" fill=\"none\" stroke=\"black\" stroke-width=\"1.5\" stroke-dasharray=\"5,3\" points=\"{}\"/></g>",
        polyline(&mut plan_pts)
    );
}
