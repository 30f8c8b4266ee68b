//! `snapshots.svg`: hand, palm and object at evenly spaced times and at every
//! switching time (the paper's Fig. 11).

use std::fmt::Write;

use wholearm_formats::plan::Plan;

use super::RenderOptions;
use super::scene::{ContactDraw, Frame, LinkDraw, LinkKind, Scene, cone_corners, fit_width, norm};
use super::svg::{arrow, esc, n, open, time};
use wholearm_planner::model::Model;

/// Colours and widths, shared with the HTML page.
pub const ROLLING: (&str, f64) = ("#1f4e9a", 7.0);
/// Sliding link: thin.
pub const SLIDING: (&str, f64) = ("#d9480f", 2.0);
/// Link not in contact.
pub const FREE: (&str, f64) = ("#888888", 4.0);
/// Force arrows.
pub const FORCE: &str = "#c2185b";

/// Width of a snapshot cell (the widest panel), px.
const PANEL_W: f64 = 280.0;
/// Label band above each panel, px.
const LABEL_H: f64 = 44.0;
/// Margin between what a panel draws and the panel's edge, px: strokes and
/// arrow heads (at most 4 px beyond the geometry) stay inside it.
pub const MARGIN_PX: f64 = 12.0;
/// Columns of panels.
const COLUMNS: usize = 4;
/// Height of the legend band above the panels, px.
const LEGEND_H: f64 = 96.0;
/// The legend's lines need this width, px.
const LEGEND_MIN_W: f64 = 760.0;
/// Gap between panels and around them, px.
const GAP: f64 = 12.0;
/// Length of a force arrow's head, px.
const ARROW_HEAD_PX: f64 = 8.0;
/// Target length of the legend's force scale bar, px.
const SCALE_BAR_PX: f64 = 40.0;

/// World → screen mapping of one panel.
#[derive(Clone, Copy)]
pub struct View {
    /// Panel origin, px.
    pub origin: [f64; 2],
    /// Pixels per metre.
    pub ppm: f64,
    /// World box `[x0, z0, x1, z1]`.
    pub bbox: [f64; 4],
    /// `z` grows down the page.
    pub z_down: bool,
}

impl View {
    /// Screen point of world point `p`.
    pub fn pt(&self, p: [f64; 2]) -> [f64; 2] {
        let x = self.origin[0] + (p[0] - self.bbox[0]) * self.ppm;
        let y = if self.z_down {
            self.origin[1] + (p[1] - self.bbox[1]) * self.ppm
        } else {
            self.origin[1] + (self.bbox[3] - p[1]) * self.ppm
        };
        [x, y]
    }
    /// Screen rotation (degrees, SVG convention) of a world angle.
    pub fn angle_deg(&self, phi: f64) -> f64 {
        if self.z_down {
            phi.to_degrees()
        } else {
            -phi.to_degrees()
        }
    }
}

/// Which frames to draw: `count` evenly spaced times and every switching
/// time, nearest samples, without repeats; a switching time is kept with the
/// sample that shows it (samples need not fall on switching times).
pub fn snapshot_frames(scene: &Scene, plan: &Plan, count: usize) -> Vec<(usize, Option<f64>)> {
    let duration = plan.scenario.task.duration_s;
    let mut picks: Vec<(usize, Option<f64>)> = (0..count)
        .map(|i| (scene.nearest(duration * i as f64 / (count - 1) as f64), None))
        .collect();
    for s in plan.segments.iter().skip(1) {
        picks.push((scene.nearest(s.t0_s), Some(s.t0_s)));
    }
    // Switching entries sort after plain ones of the same frame; keep them.
    picks.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.is_some().cmp(&b.1.is_some())));
    let mut out: Vec<(usize, Option<f64>)> = Vec::new();
    for p in picks {
        match out.last_mut() {
            Some(last) if last.0 == p.0 => {
                if p.1.is_some() {
                    last.1 = p.1;
                }
            }
            _ => out.push(p),
        }
    }
    out
}

/// The label of a segment boundary at `ts`: the modes of the plan's
/// segments on both sides (not the mode of the sample drawn, which may lie
/// before `ts`), `switch` when they differ, `subgoal` when the mode stays.
pub fn boundary_label(plan: &Plan, ts: f64) -> String {
    let before = plan.segments.iter().rev().find(|s| s.t1_s <= ts + 0.5 * plan.dt_s);
    let after = plan.segments.iter().find(|s| s.t0_s >= ts - 0.5 * plan.dt_s);
    match (before, after) {
        (Some(b), Some(a)) if b.mode == a.mode => format!("{} (subgoal at {})", a.mode, time(ts)),
        (Some(b), Some(a)) => format!("{} → {} (switch at {})", b.mode, a.mode, time(ts)),
        _ => super::scene::plan_mode_at(plan, ts),
    }
}

/// Where the panels go: the common scale, each panel's world box and its
/// place on the page.
struct Layout {
    /// Pixels per metre, the same in every panel.
    ppm: f64,
    /// Per panel: the world box drawn (its frame's [`Scene::extent`] grown
    /// by [`MARGIN_PX`]) and its top-left corner on the page, px.
    panels: Vec<([f64; 4], [f64; 2])>,
    /// Per panel: the centre of its cell's label band, px.
    label_at: Vec<[f64; 2]>,
    /// The picture's width and height, px.
    size: [f64; 2],
}

impl Layout {
    /// Panels in rows of [`COLUMNS`] cells [`PANEL_W`] wide, one scale for
    /// all. Each panel is as large as its own frame's contents plus
    /// [`MARGIN_PX`], placed so that the palm's centre is at the same place
    /// in every cell of a row (the same x in every column), under the
    /// cells' label bands; each row is as high as its panels need, and the
    /// widest reach left and right of the palm fills [`PANEL_W`].
    /// `title_chars`: the length of the picture's title line.
    fn new(scene: &Scene, model: &Model, plan: &Plan, picks: &[(usize, Option<f64>)], title_chars: usize) -> Layout {
        let goal = plan.scenario.task.goal;
        let goal = [goal.x_m, goal.z_m, goal.angle_deg.to_radians()];
        let palm = [
            0.5 * (model.palm[0][0] + model.palm[1][0]),
            0.5 * (model.palm[0][1] + model.palm[1][1]),
        ];
        let raw: Vec<[f64; 4]> = picks
            .iter()
            .map(|&(i, _)| scene.extent(model, goal, &scene.frames[i]))
            .collect();
        // Reach of the contents from the palm's centre, m: left, right,
        // up and down the page.
        let reach = |b: &[f64; 4], pad: f64| {
            let (above, below) = if scene.z_down {
                (palm[1] - b[1], b[3] - palm[1])
            } else {
                (b[3] - palm[1], palm[1] - b[1])
            };
            [palm[0] - b[0] + pad, b[2] - palm[0] + pad, above + pad, below + pad]
        };
        let widest = raw
            .iter()
            .map(|b| reach(b, 0.0))
            .fold([0.0f64; 2], |m, r| [m[0].max(r[0]), m[1].max(r[1])]);
        let (ppm, _) = fit_width([0.0, 0.0, widest[0] + widest[1], 0.0], PANEL_W, MARGIN_PX);
        let pad = MARGIN_PX / ppm;
        let left = widest[0] + pad;
        let cols = COLUMNS.min(picks.len()).max(1);
        let mut panels = Vec::with_capacity(raw.len());
        let mut label_at = Vec::with_capacity(raw.len());
        let mut y = LEGEND_H;
        for row in raw.chunks(cols) {
            let reaches: Vec<[f64; 4]> = row.iter().map(|b| reach(b, pad)).collect();
            let up = reaches.iter().map(|r| r[2]).fold(0.0, f64::max);
            let down = reaches.iter().map(|r| r[3]).fold(0.0, f64::max);
            for (c, (b, r)) in row.iter().zip(&reaches).enumerate() {
                let cell_x = GAP + c as f64 * (PANEL_W + GAP);
                let bbox = [b[0] - pad, b[1] - pad, b[2] + pad, b[3] + pad];
                panels.push((bbox, [cell_x + (left - r[0]) * ppm, y + LABEL_H + (up - r[2]) * ppm]));
                label_at.push([cell_x + 0.5 * PANEL_W, y]);
            }
            y += LABEL_H + (up + down) * ppm + GAP;
        }
        // As wide as the panels reach, or as the legend's longest line.
        let right = panels
            .iter()
            .map(|(b, o)| o[0] + (b[2] - b[0]) * ppm)
            .fold(0.0, f64::max);
        let title_w = 24.0 + 0.6 * 16.0 * title_chars as f64;
        Layout {
            ppm,
            panels,
            label_at,
            size: [(right + GAP).max(LEGEND_MIN_W).max(title_w), y],
        }
    }
}

/// The whole `snapshots.svg`.
pub fn snapshots_svg(scene: &Scene, model: &Model, plan: &Plan, options: &RenderOptions, title: &str) -> String {
    let picks = snapshot_frames(scene, plan, options.snapshot_count);
    let heading = title_line(plan, title);
    let layout = Layout::new(scene, model, plan, &picks, heading.chars().count());
    let ppm = layout.ppm;
    let extra = format!(
        " data-px-per-m=\"{ppm}\" data-force-scale-m-per-n=\"{}\" data-z-down=\"{}\" data-margin-px=\"{MARGIN_PX}\"",
        scene.force_scale_m_per_n, scene.z_down
    );
    let mut s = open(layout.size[0], layout.size[1], "snapshots", &extra);
    let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
    let _ = writeln!(
        s,
        "<text x=\"12\" y=\"22\" font-size=\"16\" font-weight=\"bold\">{}</text>",
        esc(&heading)
    );
    legend(&mut s, scene, model, ppm);
    for (slot, &(i, switch)) in picks.iter().enumerate() {
        let is_switch = switch.is_some();
        let (bbox, origin) = layout.panels[slot];
        let view = View {
            origin,
            ppm,
            bbox,
            z_down: scene.z_down,
        };
        let frame = &scene.frames[i];
        let label = match switch {
            Some(ts) => boundary_label(plan, ts),
            None => frame.mode.clone(),
        };
        let _ = writeln!(
            s,
            "<g class=\"snapshot{}\" id=\"snapshot-{slot}\" data-t-s=\"{}\" data-mode=\"{}\">",
            if is_switch { " switching" } else { "" },
            frame.t_s,
            esc(&frame.mode)
        );
        let _ = writeln!(
            s,
            "<rect class=\"panel\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"{}\" \
             stroke-width=\"{}\"/>",
            n(origin[0]),
            n(origin[1]),
            n((bbox[2] - bbox[0]) * ppm),
            n((bbox[3] - bbox[1]) * ppm),
            if is_switch { "#d9480f" } else { "#cccccc" },
            if is_switch { 2 } else { 1 }
        );
        draw_frame(&mut s, &view, model, plan, frame, scene);
        let [cx, label_y] = layout.label_at[slot];
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"14\" text-anchor=\"middle\">t = {}</text>",
            n(cx),
            n(label_y + 18.0),
            time(frame.t_s)
        );
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"13\" text-anchor=\"middle\" fill=\"#333\">{}</text>",
            n(cx),
            n(label_y + 36.0),
            esc(&label)
        );
        s.push_str("</g>\n");
    }
    s.push_str("</svg>\n");
    s
}

/// Draw palm, goal outline, object, links, contact forces and friction cones.
pub fn draw_frame(s: &mut String, view: &View, model: &Model, plan: &Plan, frame: &Frame, scene: &Scene) {
    draw_bodies(s, view, model, plan, frame);
    for l in &frame.links {
        draw_link(s, view, l);
    }
    for c in &frame.contacts {
        draw_contact(s, view, model, scene, c);
    }
}

/// The palm, the goal's outline, the object and its first axis.
fn draw_bodies(s: &mut String, view: &View, model: &Model, plan: &Plan, frame: &Frame) {
    let [p0, p1] = model.palm.map(|p| view.pt(p));
    let _ = writeln!(
        s,
        "<line class=\"palm\" x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#222\" stroke-width=\"6\"/>",
        n(p0[0]),
        n(p0[1]),
        n(p1[0]),
        n(p1[1])
    );
    let goal = plan.scenario.task.goal;
    ellipse(
        s,
        view,
        model,
        [goal.x_m, goal.z_m, goal.angle_deg.to_radians()],
        "goal",
        "none",
        "#999",
        true,
    );
    ellipse(s, view, model, frame.object, "object", "#f3e2b3", "#8a6d1d", false);
    let c = view.pt([frame.object[0], frame.object[1]]);
    let tip = view.pt([
        frame.object[0] + model.object.a * frame.object[2].cos(),
        frame.object[1] + model.object.a * frame.object[2].sin(),
    ]);
    let _ = writeln!(
        s,
        "<line class=\"object-axis\" x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#8a6d1d\" stroke-width=\"1\"/>",
        n(c[0]),
        n(c[1]),
        n(tip[0]),
        n(tip[1])
    );
}

/// A link, thick when rolling, thin when sliding, and its joint.
fn draw_link(s: &mut String, view: &View, l: &LinkDraw) {
    let (color, width) = match l.kind {
        LinkKind::Rolling => ROLLING,
        LinkKind::Sliding => SLIDING,
        LinkKind::Free => FREE,
    };
    let (a, b) = (view.pt(l.from), view.pt(l.to));
    let _ = writeln!(
        s,
        "<line class=\"link link-{}\" data-finger=\"{}\" data-link=\"{}\" x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" \
         stroke=\"{color}\" stroke-width=\"{}\" stroke-linecap=\"round\"/>",
        l.kind.name(),
        l.finger + 1,
        l.link + 1,
        n(a[0]),
        n(a[1]),
        n(b[0]),
        n(b[1]),
        n(width)
    );
    let _ = writeln!(
        s,
        "<circle class=\"joint\" cx=\"{}\" cy=\"{}\" r=\"3\" fill=\"white\" stroke=\"#222\"/>",
        n(a[0]),
        n(a[1])
    );
}

/// A planned contact: its friction cone and the force on the object (to the
/// scene's scale), titled with its components.
fn draw_contact(s: &mut String, view: &View, model: &Model, scene: &Scene, c: &ContactDraw) {
    let (force_scale, cone_len) = (scene.force_scale_m_per_n, scene.cone_len_m);
    let p = c.point;
    let [o, l, r] = cone_corners(model.mu, cone_len, p, c.normal).map(|q| view.pt(q));
    let _ = writeln!(
        s,
        "<path class=\"cone\" d=\"M{} {} L{} {} L{} {} Z\" fill=\"#4caf50\" fill-opacity=\"0.18\" \
         stroke=\"#2e7d32\" stroke-width=\"0.8\"/>",
        n(o[0]),
        n(o[1]),
        n(l[0]),
        n(l[1]),
        n(r[0]),
        n(r[1])
    );
    let end = [p[0] + force_scale * c.force[0], p[1] + force_scale * c.force[1]];
    let b = view.pt(end);
    let mut a = arrow(o, b, ARROW_HEAD_PX, "force", FORCE, 2.0);
    if !a.is_empty() {
        let title = format!(
            "<title>finger {} link {}: f_N = {:.2} N, f_T = {:.2} N (|f| = {:.2} N)</title></g>",
            c.finger + 1,
            c.link + 1,
            c.f_n,
            c.f_t,
            norm(c.force)
        );
        a = a.replacen("</g>", &title, 1);
    }
    s.push_str(&a);
}

#[allow(clippy::too_many_arguments)]
fn ellipse(s: &mut String, view: &View, model: &Model, q: [f64; 3], class: &str, fill: &str, stroke: &str, dash: bool) {
    let c = view.pt([q[0], q[1]]);
    let _ = writeln!(
        s,
        "<ellipse class=\"{class}\" cx=\"{}\" cy=\"{}\" rx=\"{}\" ry=\"{}\" transform=\"rotate({} {} {})\" \
         fill=\"{fill}\" stroke=\"{stroke}\" stroke-width=\"1.5\"{}/>",
        n(c[0]),
        n(c[1]),
        n(model.object.a * view.ppm),
        n(model.object.b * view.ppm),
        n(view.angle_deg(q[2])),
        n(c[0]),
        n(c[1]),
        if dash { " stroke-dasharray=\"4 3\"" } else { "" }
    );
}

/// The picture's heading: the title, the number of segments and their modes.
fn title_line(plan: &Plan, title: &str) -> String {
    format!(
        "{title} — snapshots of the plan ({} segments: {})",
        plan.segments.len(),
        plan.segments
            .iter()
            .map(|g| g.mode.to_string())
            .collect::<Vec<_>>()
            .join(" → ")
    )
}

fn legend(s: &mut String, scene: &Scene, model: &Model, ppm: f64) {
    let _ = writeln!(s, "<g class=\"legend\" font-size=\"12\">");
    let mut x = 12.0;
    let y = 46.0;
    for (label, (color, w)) in [
        ("rolling contact", ROLLING),
        ("sliding contact", SLIDING),
        ("no contact", FREE),
    ] {
        let _ = writeln!(
            s,
            "<line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"{color}\" stroke-width=\"{w}\" \
             stroke-linecap=\"round\"/><text x=\"{}\" y=\"{}\">{label}</text>",
            n(x),
            n(x + 28.0),
            n(x + 36.0),
            n(y + 4.0)
        );
        x += 150.0;
    }
    // Force scale bar: a round force whose arrow is about SCALE_BAR_PX long.
    let px_per_n = scene.force_scale_m_per_n * ppm;
    let bar_n = round_down_125(SCALE_BAR_PX / px_per_n);
    let s_len = bar_n * px_per_n;
    s.push_str(&arrow([x, y], [x + s_len, y], ARROW_HEAD_PX, "force-scale", FORCE, 2.0));
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\">{} N of force on the object ({} m/N)</text>",
        n(x + s_len + 8.0),
        n(y + 4.0),
        bar_n,
        scene.force_scale_m_per_n
    );
    let y2 = 72.0;
    let _ = writeln!(
        s,
        "<path d=\"M12 {y2} L40 {} L40 {} Z\" fill=\"#4caf50\" fill-opacity=\"0.18\" stroke=\"#2e7d32\"/>\
         <text x=\"48\" y=\"{}\">friction cone, μ = {}</text>",
        n(y2 - 6.0),
        n(y2 + 6.0),
        n(y2 + 4.0),
        model.mu
    );
    let _ = writeln!(
        s,
        "<ellipse cx=\"222\" cy=\"{y2}\" rx=\"14\" ry=\"8\" fill=\"none\" stroke=\"#999\" stroke-dasharray=\"4 3\"/>\
         <text x=\"242\" y=\"{}\">goal pose</text>",
        n(y2 + 4.0)
    );
    let g = model.gravity;
    let gn = g[0].hypot(g[1]);
    if gn > 0.0 {
        let dir = if scene.z_down { [g[0], g[1]] } else { [g[0], -g[1]] };
        let a = [340.0, y2 - 8.0];
        let b = [a[0] + 16.0 * dir[0] / gn, a[1] + 16.0 * dir[1] / gn];
        s.push_str(&arrow(a, b, 6.0, "gravity", "#222", 1.5));
        let _ = writeln!(
            s,
            "<text x=\"356\" y=\"{}\">gravity {} m/s²; x →, z {}; scale {} px = 0.1 m</text>",
            n(y2 + 4.0),
            gn,
            if scene.z_down { "↓" } else { "↑" },
            n(0.1 * ppm)
        );
    }
    s.push_str("</g>\n");
}

/// The largest 1, 2 or 5 × 10^k not above `x` (x > 0).
fn round_down_125(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let base = 10f64.powf(x.log10().floor());
    let m = x / base;
    let k = if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    };
    k * base
}
