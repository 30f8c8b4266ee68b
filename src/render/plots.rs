//! `plots.svg` with plotters: joint torques, joint angles, the object's
//! pose, the rollouts' deviation, the friction margin, the smallest
//! principal minor of `A` (21), and per link the contact forces against
//! their friction limits `±μ f_N` — planned (solid) and, for each rollout,
//! realised (dashed: the verifier's forward LCP at the rollout's states,
//! [`crate::series`]). Dashed vertical lines mark the plan's switching
//! times. Legends sit in a column beside each chart, never over the data.

use std::sync::Once;

use plotters::prelude::*;
use wholearm_formats::plan::{Plan, State};
use wholearm_verify::verifier::Trajectory;

use super::RenderError;
use crate::series::Series as Realised;
use wholearm_planner::model::Model;

/// DejaVu Sans (see `assets/DejaVuSans-LICENSE.txt`): plotters measures text
/// with it; the SVG names the family and the viewer draws it.
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

static REGISTER: Once = Once::new();

/// Register the embedded font as plotters' `sans-serif` (once per process).
fn register_font() -> Result<(), RenderError> {
    let mut result = Ok(());
    REGISTER.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            if plotters::style::register_font("sans-serif", style, FONT).is_err() {
                result = Err(RenderError::Plot("the embedded font does not load".into()));
            }
        }
    });
    result
}

/// Size of one panel, px (chart and legend column).
const PANEL: (u32, u32) = (780, 300);
/// Width of the legend column at the right of each panel, px.
const LEGEND_W: u32 = 170;
/// Height of the title band, px.
const TITLE_H: u32 = 40;
/// Millimetres per metre.
const MM_PER_M: f64 = 1e3;
/// Colour of the friction limits `±μ f_N`.
const LIMIT_GREY: RGBColor = RGBColor(120, 120, 120);

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 78, 154),
    RGBColor(217, 72, 15),
    RGBColor(46, 125, 50),
    RGBColor(142, 36, 170),
    RGBColor(0, 131, 143),
    RGBColor(194, 24, 91),
    RGBColor(121, 85, 72),
    RGBColor(97, 97, 97),
];

/// One line on a panel, possibly in several runs (gaps where undefined).
struct Series {
    label: String,
    color: RGBColor,
    dashed: bool,
    width: u32,
    runs: Vec<Vec<(f64, f64)>>,
}

struct Panel {
    title: String,
    y_label: String,
    series: Vec<Series>,
}

fn series(label: impl Into<String>, color: RGBColor, dashed: bool, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.into(),
        color,
        dashed,
        width: 2,
        runs: vec![points],
    }
}

/// Samples of a rollout at about the plan's sampling interval: `(t, state)`.
fn rollout_samples<'a>(traj: &'a Trajectory, every_s: f64) -> impl Iterator<Item = (f64, &'a State)> + 'a {
    let stride = ((every_s / traj.dt_s).round() as usize).max(1);
    let last = traj.states.len() - 1;
    traj.states
        .iter()
        .enumerate()
        .filter(move |(k, _)| k % stride == 0 || *k == last)
        .map(move |(k, s)| (k as f64 * traj.dt_s, s))
}

/// Every panel: joint torques, object pose (plan and rollouts), the
/// rollouts' deviation from the plan, and the contact forces of each link
/// that ever touches.
fn panels(model: &Model, plan: &Plan, rollouts: &[(&str, &Trajectory)], realised: &[Realised]) -> Vec<Panel> {
    let sample_dt = if plan.states.len() > 1 {
        plan.states[1].t_s - plan.states[0].t_s
    } else {
        plan.dt_s
    };
    let named: Vec<(&str, &Realised)> = rollouts.iter().map(|r| r.0).zip(realised).collect();
    let mut out = vec![torque_panel(model, plan, sample_dt)];
    out.push(joint_panel(model, plan, rollouts, sample_dt));
    out.extend(pose_panels(plan, rollouts, sample_dt));
    if !rollouts.is_empty() {
        out.extend(deviation_panels(plan, rollouts));
    }
    out.push(margin_panel(model, plan, &named, sample_dt));
    if !named.is_empty() {
        out.push(minor_panel(&named, sample_dt));
    }
    out.extend(force_panels(model, plan, &named, sample_dt));
    out
}

/// Every `stride`-th sample of a realised series (and its last), `(t, sample)`.
fn realised_samples(r: &Realised, every_s: f64) -> impl Iterator<Item = &crate::series::Sample> {
    let stride = ((every_s / r.dt_s).round() as usize).max(1);
    let last = r.samples.len().saturating_sub(1);
    r.samples
        .iter()
        .enumerate()
        .filter(move |(k, _)| k % stride == 0 || *k == last)
        .map(|(_, s)| s)
}

/// Joint angles, planned (solid) and rolled out (dashed), degrees.
fn joint_panel(model: &Model, plan: &Plan, rollouts: &[(&str, &Trajectory)], sample_dt: f64) -> Panel {
    let mut out = Vec::new();
    for f in 0..model.fingers.len() {
        for l in 0..model.fingers[f].links.len() {
            let j = model.fingers[f].offset + l;
            let color = PALETTE[j % PALETTE.len()];
            out.push(series(
                format!("θ {}.{}, plan", f + 1, l + 1),
                color,
                false,
                plan.states
                    .iter()
                    .map(|s| (s.t_s, s.state.joint_angles_rad[j].to_degrees()))
                    .collect(),
            ));
            for (name, traj) in rollouts {
                out.push(series(
                    format!("θ {}.{}, {name}", f + 1, l + 1),
                    color,
                    true,
                    rollout_samples(traj, sample_dt)
                        .map(|(t, s)| (t, s.joint_angles_rad[j].to_degrees()))
                        .collect(),
                ));
            }
        }
    }
    Panel {
        title: "joint angles θ (solid: plan, dashed: rollouts)".into(),
        y_label: "θ, degrees".into(),
        series: out,
    }
}

/// The friction margin `1 − max |f_T|/(μ f_N)` over the contacts: planned
/// (from the planned forces) and realised.
fn margin_panel(model: &Model, plan: &Plan, realised: &[(&str, &Realised)], sample_dt: f64) -> Panel {
    let planned: Vec<(f64, f64)> = plan
        .states
        .iter()
        .filter(|s| !s.contacts.is_empty())
        .map(|s| {
            let m = s
                .contacts
                .iter()
                .filter(|c| c.f_n > 0.0)
                .map(|c| 1.0 - c.f_t.abs() / (model.mu * c.f_n))
                .fold(1.0, f64::min);
            (s.t_s, m)
        })
        .collect();
    let mut out = vec![series("plan", PALETTE[0], false, planned)];
    for (r, (name, series_r)) in realised.iter().enumerate() {
        out.push(series(
            *name,
            PALETTE[(2 + r) % PALETTE.len()],
            true,
            realised_samples(series_r, sample_dt)
                .map(|s| (s.t_s, s.friction_margin))
                .collect(),
        ));
    }
    Panel {
        title: format!(
            "friction margin 1 − max |f_T|/(μ f_N), μ = {} (0: on the cone)",
            model.mu
        ),
        y_label: "margin".into(),
        series: out,
    }
}

/// The smallest principal minor of `A` (21) of the realised mode along
/// each rollout (positive: a P-matrix).
fn minor_panel(realised: &[(&str, &Realised)], sample_dt: f64) -> Panel {
    let out = realised
        .iter()
        .enumerate()
        .map(|(r, (name, s))| {
            series(
                *name,
                PALETTE[(2 + r) % PALETTE.len()],
                false,
                realised_samples(s, sample_dt)
                    .filter(|x| x.min_principal_minor.is_finite())
                    .map(|x| (x.t_s, x.min_principal_minor))
                    .collect(),
            )
        })
        .collect();
    Panel {
        title: "smallest principal minor of A (21), realised mode".into(),
        y_label: "minor".into(),
        series: out,
    }
}

/// The plan's joint torques, sampled at the planned states' interval.
fn torque_panel(model: &Model, plan: &Plan, sample_dt: f64) -> Panel {
    let stride = ((sample_dt / plan.dt_s).round() as usize).max(1);
    let mut torques = Vec::new();
    for f in 0..model.fingers.len() {
        for l in 0..model.fingers[f].links.len() {
            let j = model.fingers[f].offset + l;
            let pts: Vec<(f64, f64)> = plan
                .tau
                .iter()
                .enumerate()
                .filter(|(k, _)| k % stride == 0 || *k + 1 == plan.tau.len())
                .map(|(k, row)| (k as f64 * plan.dt_s, row[j]))
                .collect();
            torques.push(series(
                format!("τ finger {} joint {}", f + 1, l + 1),
                PALETTE[j % PALETTE.len()],
                false,
                pts,
            ));
        }
    }
    Panel {
        title: "joint torques τ (the plan's torque trajectory)".into(),
        y_label: "τ, N·m".into(),
        series: torques,
    }
}

/// The object's position and angle, planned (solid) and rolled out (dashed).
fn pose_panels(plan: &Plan, rollouts: &[(&str, &Trajectory)], sample_dt: f64) -> [Panel; 2] {
    let planned =
        |f: &dyn Fn(&State) -> f64| -> Vec<(f64, f64)> { plan.states.iter().map(|s| (s.t_s, f(&s.state))).collect() };
    let mut pos = vec![
        series("x, plan", PALETTE[0], false, planned(&|s| s.object[0])),
        series("z, plan", PALETTE[1], false, planned(&|s| s.object[1])),
    ];
    let mut ang = vec![series(
        "φ, plan",
        PALETTE[0],
        false,
        planned(&|s| s.object[2].to_degrees()),
    )];
    for (r, (name, traj)) in rollouts.iter().enumerate() {
        let pts: Vec<(f64, &State)> = rollout_samples(traj, sample_dt).collect();
        let rolled = |f: &dyn Fn(&State) -> f64| -> Vec<(f64, f64)> { pts.iter().map(|(t, s)| (*t, f(s))).collect() };
        let color = |k: usize| PALETTE[k % PALETTE.len()];
        pos.push(series(
            format!("x, {name}"),
            color(2 + 2 * r),
            true,
            rolled(&|s| s.object[0]),
        ));
        pos.push(series(
            format!("z, {name}"),
            color(3 + 2 * r),
            true,
            rolled(&|s| s.object[1]),
        ));
        ang.push(series(
            format!("φ, {name}"),
            color(2 + r),
            true,
            rolled(&|s| s.object[2].to_degrees()),
        ));
    }
    let vs = if rollouts.is_empty() {
        String::new()
    } else {
        format!(
            ", plan vs {}",
            rollouts.iter().map(|r| r.0).collect::<Vec<_>>().join(", ")
        )
    };
    [
        Panel {
            title: format!("object position{vs} (dashed: rollouts)"),
            y_label: "m".into(),
            series: pos,
        },
        Panel {
            title: format!("object angle φ{vs}"),
            y_label: "φ, degrees".into(),
            series: ang,
        },
    ]
}

/// Each rollout's distance from the planned object position and angle, at
/// the planned states' times.
fn deviation_panels(plan: &Plan, rollouts: &[(&str, &Trajectory)]) -> [Panel; 2] {
    let mut dp = Vec::new();
    let mut da = Vec::new();
    for (r, (name, traj)) in rollouts.iter().enumerate() {
        let c = PALETTE[(2 + r) % PALETTE.len()];
        let mut p = Vec::new();
        let mut a = Vec::new();
        for s in &plan.states {
            let k = (s.t_s / traj.dt_s).round() as usize;
            let Some(x) = traj.states.get(k) else { continue };
            let d = (x.object[0] - s.state.object[0]).hypot(x.object[1] - s.state.object[1]);
            p.push((s.t_s, MM_PER_M * d));
            a.push((s.t_s, (x.object[2] - s.state.object[2]).to_degrees()));
        }
        dp.push(series(format!("|Δ(x, z)|, {name}"), c, false, p));
        da.push(series(format!("Δφ, {name}"), c, false, a));
    }
    [
        Panel {
            title: "rollout − plan: object position".into(),
            y_label: "mm".into(),
            series: dp,
        },
        Panel {
            title: "rollout − plan: object angle".into(),
            y_label: "degrees".into(),
            series: da,
        },
    ]
}

/// One panel per link that ever touches: planned `f_N`, `f_T` and the
/// friction limits `±μ f_N`, in runs where the link is in contact.
fn force_panels(model: &Model, plan: &Plan, realised: &[(&str, &Realised)], sample_dt: f64) -> Vec<Panel> {
    let mut links: Vec<(usize, usize)> = plan
        .states
        .iter()
        .flat_map(|s| s.contacts.iter().filter(|c| !c.is_palm()).map(|c| (c.finger, c.link)))
        .collect();
    // Links that touch only in a rollout get their panel too.
    for (_, r) in realised {
        for b in r.bodies() {
            if let Some((f, l)) = b.split_once('.')
                && let (Ok(f), Ok(l)) = (f.parse::<usize>(), l.parse::<usize>())
                && f >= 1
                && l >= 1
            {
                links.push((f - 1, l - 1));
            }
        }
    }
    links.sort();
    links.dedup();
    links
        .into_iter()
        .map(|(f, l)| {
            let mut p = force_panel(model, plan, f, l);
            add_realised_forces(&mut p, realised, f, l, sample_dt);
            p
        })
        .collect()
}

/// The realised `f_N`, `f_T` of link `(f, l)` in each rollout (dashed), in
/// runs where the forward LCP has it as a closed contact.
fn add_realised_forces(panel: &mut Panel, realised: &[(&str, &Realised)], f: usize, l: usize, sample_dt: f64) {
    let body = format!("{}.{}", f + 1, l + 1);
    for (r, (name, s)) in realised.iter().enumerate() {
        let mut runs: [Vec<Vec<(f64, f64)>>; 2] = Default::default();
        let mut open = false;
        for x in realised_samples(s, sample_dt) {
            let Some(c) = x.contacts.iter().find(|c| c.body == body && c.mode != "open") else {
                open = false;
                continue;
            };
            if !open {
                runs.iter_mut().for_each(|r| r.push(Vec::new()));
                open = true;
            }
            for (run, y) in runs.iter_mut().zip([c.f_n_n, c.f_t_n]) {
                run.last_mut().expect("a run is open").push((x.t_s, y));
            }
        }
        let [fnr, ftr] = runs;
        for (label, color, runs) in [
            (format!("f_N, {name}"), PALETTE[(2 + 2 * r) % PALETTE.len()], fnr),
            (format!("f_T, {name}"), PALETTE[(3 + 2 * r) % PALETTE.len()], ftr),
        ] {
            panel.series.push(Series {
                label,
                color,
                dashed: true,
                width: 2,
                runs,
            });
        }
    }
}

fn force_panel(model: &Model, plan: &Plan, f: usize, l: usize) -> Panel {
    // Runs of f_N, f_T, +μ f_N, −μ f_N.
    let mut runs: [Vec<Vec<(f64, f64)>>; 4] = Default::default();
    let mut open = false;
    for s in &plan.states {
        let Some(c) = s.contacts.iter().find(|c| !c.is_palm() && c.finger == f && c.link == l) else {
            open = false;
            continue;
        };
        if !open {
            runs.iter_mut().for_each(|r| r.push(Vec::new()));
            open = true;
        }
        let lim = model.mu * c.f_n;
        for (r, y) in runs.iter_mut().zip([c.f_n, c.f_t, lim, -lim]) {
            r.last_mut().expect("a run is open").push((s.t_s, y));
        }
    }
    let [fnr, ftr, up, lo] = runs;
    let mk = |label: String, color, dashed, width, runs| Series {
        label,
        color,
        dashed,
        width,
        runs,
    };
    Panel {
        title: format!(
            "contact forces on the object, finger {} link {} (dashed: realised)",
            f + 1,
            l + 1
        ),
        y_label: "N".into(),
        series: vec![
            mk("f_N, plan".into(), PALETTE[0], false, 2, fnr),
            mk("f_T, plan".into(), PALETTE[1], false, 2, ftr),
            mk(format!("±μ f_N (μ = {})", model.mu), LIMIT_GREY, true, 1, up),
            mk(String::new(), LIMIT_GREY, true, 1, lo),
        ],
    }
}

/// The whole `plots.svg`.
pub fn plots_svg(
    model: &Model,
    plan: &Plan,
    rollouts: &[(&str, &Trajectory)],
    realised: &[Realised],
    title: &str,
) -> Result<String, RenderError> {
    register_font()?;
    let panels = panels(model, plan, rollouts, realised);
    let cols = 2u32;
    let rows = (panels.len() as u32).div_ceil(cols);
    let size = (cols * PANEL.0, TITLE_H + rows * PANEL.1);
    let switches: Vec<f64> = plan.segments.iter().skip(1).map(|s| s.t0_s).collect();
    let duration = plan.scenario.task.duration_s;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (head, body) = root.split_vertically(TITLE_H);
        head.draw(&Text::new(
            format!(
                "{title} — plan time series; segments: {}; dashed verticals: switching times",
                plan.segments
                    .iter()
                    .map(|s| s.mode.to_string())
                    .collect::<Vec<_>>()
                    .join(" → ")
            ),
            (12, 12),
            ("sans-serif", 16).into_font(),
        ))
        .map_err(plot_err)?;
        let areas = body.split_evenly((rows as usize, cols as usize));
        for (area, panel) in areas.iter().zip(&panels) {
            draw_panel(area, panel, duration, &switches)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(buf)
}

fn plot_err<E: std::fmt::Debug>(e: E) -> RenderError {
    RenderError::Plot(format!("{e:?}"))
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
    duration: f64,
    switches: &[f64],
) -> Result<(), RenderError>
where
    DB::ErrorType: 'static,
{
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &panel.series {
        for run in &s.runs {
            for &(_, y) in run {
                if y.is_finite() {
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
            }
        }
    }
    if !y0.is_finite() {
        (y0, y1) = (-1.0, 1.0);
    }
    let span = (y1 - y0).max(1e-9 * y1.abs().max(1.0)).max(1e-12);
    let (y0, y1) = (y0 - 0.08 * span, y1 + 0.08 * span);
    let (area, legend_area) = area.split_horizontally(PANEL.0 - LEGEND_W);
    let area = &area;
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 14))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(58)
        .build_cartesian_2d(0.0..duration, y0..y1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("t, s")
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 11))
        .light_line_style(RGBColor(240, 240, 240))
        .draw()
        .map_err(plot_err)?;
    let grid = RGBColor(170, 170, 170);
    for &t in switches {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(t, y0), (t, y1)],
                4,
                4,
                grid.stroke_width(1),
            ))
            .map_err(plot_err)?;
    }
    let mut entries = 0;
    for s in &panel.series {
        let style = s.color.stroke_width(s.width);
        for run in s.runs.iter().filter(|r| !r.is_empty()) {
            if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(run.iter().copied(), 6, 4, style))
                    .map_err(plot_err)?;
            } else {
                chart
                    .draw_series(LineSeries::new(run.iter().copied(), style))
                    .map_err(plot_err)?;
            }
        }
        if !s.label.is_empty() && s.runs.iter().any(|r| !r.is_empty()) {
            legend_entry(&legend_area, entries, s)?;
            entries += 1;
        }
    }
    Ok(())
}

/// Entry `i` of a panel's legend column: a short line in the series' style
/// and its label.
fn legend_entry<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    i: usize,
    s: &Series,
) -> Result<(), RenderError>
where
    DB::ErrorType: 'static,
{
    let y = 36 + 15 * i as i32;
    let style = s.color.stroke_width(s.width);
    if s.dashed {
        area.draw(&PathElement::new(vec![(4, y), (10, y)], style))
            .map_err(plot_err)?;
        area.draw(&PathElement::new(vec![(14, y), (20, y)], style))
            .map_err(plot_err)?;
    } else {
        area.draw(&PathElement::new(vec![(4, y), (20, y)], style))
            .map_err(plot_err)?;
    }
    area.draw(&Text::new(s.label.clone(), (26, y - 6), ("sans-serif", 11).into_font()))
        .map_err(plot_err)?;
    Ok(())
}
