//! `plots.svg` with plotters: joint torques, contact forces against their
//! friction limits `±μ f_N`, the object's pose, and the rollouts against the
//! plan. Dashed vertical lines mark the plan's switching times.

use std::sync::Once;

use plotters::prelude::*;
use wholearm_formats::plan::{Plan, State};
use wholearm_verify::verifier::Trajectory;

use super::RenderError;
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

/// Size of one panel, px.
const PANEL: (u32, u32) = (620, 300);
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
fn panels(model: &Model, plan: &Plan, rollouts: &[(&str, &Trajectory)]) -> Vec<Panel> {
    let sample_dt = if plan.states.len() > 1 {
        plan.states[1].t_s - plan.states[0].t_s
    } else {
        plan.dt_s
    };
    let mut out = vec![torque_panel(model, plan, sample_dt)];
    out.extend(pose_panels(plan, rollouts, sample_dt));
    if !rollouts.is_empty() {
        out.extend(deviation_panels(plan, rollouts));
    }
    out.extend(force_panels(model, plan));
    out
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
fn force_panels(model: &Model, plan: &Plan) -> Vec<Panel> {
    let mut links: Vec<(usize, usize)> = plan
        .states
        .iter()
        .flat_map(|s| s.contacts.iter().filter(|c| !c.is_palm()).map(|c| (c.finger, c.link)))
        .collect();
    links.sort();
    links.dedup();
    links.into_iter().map(|(f, l)| force_panel(model, plan, f, l)).collect()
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
        title: format!("contact forces on the object, finger {} link {}", f + 1, l + 1),
        y_label: "N".into(),
        series: vec![
            mk("f_N".into(), PALETTE[0], false, 2, fnr),
            mk("f_T".into(), PALETTE[1], false, 2, ftr),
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
    title: &str,
) -> Result<String, RenderError> {
    register_font()?;
    let panels = panels(model, plan, rollouts);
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
    let mut any_label = false;
    for s in &panel.series {
        let style = s.color.stroke_width(s.width);
        let mut labelled = s.label.is_empty();
        for run in &s.runs {
            if run.is_empty() {
                continue;
            }
            let ann = if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(run.iter().copied(), 6, 4, style))
                    .map_err(plot_err)?
            } else {
                chart
                    .draw_series(LineSeries::new(run.iter().copied(), style))
                    .map_err(plot_err)?
            };
            if !labelled {
                labelled = true;
                any_label = true;
                ann.label(s.label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
            }
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .label_font(("sans-serif", 11))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(plot_err)?;
    }
    Ok(())
}
