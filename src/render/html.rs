//! `index.html`: one self-contained page (no network, no external scripts)
//! with the three pictures inline and an animation of the plan beside each
//! rollout, with play/pause and a time slider. The frames are embedded as
//! JSON; the page draws them on canvases.
//!
//! For tests the page reports on itself in attributes of `<body>`:
//! `data-frame` (the slider's frame), `data-played` (frames advanced while
//! playing), `data-errors` (errors caught by `window.onerror`, unhandled
//! rejections and `console.error`) and `data-error-messages`. Opening it as
//! `index.html#autoplay` starts playing at once.

use std::fmt::Write;

use serde_json::{Value, json};
use wholearm_formats::mode::ModeLabel;
use wholearm_formats::plan::Plan;
use wholearm_verify::verifier::{Trajectory, VerifyReport};

use super::RenderOptions;
use super::scene::{Frame, Scene, fit_width, points_box, state_frame, union};
use super::snapshots::{FORCE, FREE, ROLLING, SLIDING};
use super::svg::{esc, inline};
use wholearm_planner::model::Model;

fn r5(x: f64) -> f64 {
    if x.is_finite() { (x * 1e5).round() / 1e5 } else { 0.0 }
}

fn frame_json(f: &Frame) -> Value {
    let links: Vec<Value> = f
        .links
        .iter()
        .map(|l| json!([r5(l.from[0]), r5(l.from[1]), r5(l.to[0]), r5(l.to[1]), l.kind.name()]))
        .collect();
    let contacts: Vec<Value> = f
        .contacts
        .iter()
        .map(|c| {
            json!([
                r5(c.point[0]),
                r5(c.point[1]),
                r5(c.force[0]),
                r5(c.force[1]),
                r5(c.normal[0]),
                r5(c.normal[1])
            ])
        })
        .collect();
    json!({
        "t": r5(f.t_s),
        "q": [r5(f.object[0]), r5(f.object[1]), r5(f.object[2])],
        "l": links,
        "c": contacts,
        "m": f.mode,
    })
}

/// The plan's contacts at `t`: `f.l` names (1-based) of its mode, `palm`
/// when the mode has the palm.
fn plan_contacts(model: &Model, plan: &Plan, t: f64) -> Vec<String> {
    let mode = super::scene::plan_mode_at(plan, t);
    let Ok(label) = mode.parse::<ModeLabel>() else {
        return Vec::new();
    };
    let mut names: Vec<String> = super::scene::label_links(model, &label)
        .into_iter()
        .map(|(f, l, _)| format!("{}.{}", f + 1, l + 1))
        .collect();
    if mode.contains('P') {
        names.push("palm".into());
    }
    names
}

/// A closed contact of a rollout's sample, as the page draws it.
struct RealisedContact {
    /// Contact point, world, m.
    point: [f64; 2],
    /// Inward normal of the object (unit).
    normal: [f64; 2],
    /// Force on the object, world, N.
    force: [f64; 2],
    /// The plan's mode lacks this contact.
    unplanned: bool,
}

impl RealisedContact {
    /// `[x, z, F_x, F_z, N_x, N_z, unplanned]` (unplanned 1 or 0).
    fn json(&self) -> Value {
        let (p, f, n) = (self.point, self.force, self.normal);
        json!([
            r5(p[0]),
            r5(p[1]),
            r5(f[0]),
            r5(f[1]),
            r5(n[0]),
            r5(n[1]),
            u8::from(self.unplanned)
        ])
    }
}

/// The closed contacts of a realised sample; `planned` names the plan's
/// contacts at that time ([`plan_contacts`]).
fn realised_contacts(s: &crate::series::Sample, planned: &[String]) -> Vec<RealisedContact> {
    s.contacts
        .iter()
        .filter(|c| c.mode != "open")
        .map(|c| {
            let (n, t) = (c.normal, [-c.normal[1], c.normal[0]]);
            RealisedContact {
                point: c.point_m,
                normal: n,
                force: [c.f_n_n * n[0] + c.f_t_n * t[0], c.f_n_n * n[1] + c.f_t_n * t[1]],
                unplanned: !planned.contains(&c.body),
            }
        })
        .collect()
}

/// Width of each animation canvas, px.
const VIEW_W_PX: f64 = 440.0;
/// Margin between the drawn contents and a canvas's edge, px.
const VIEW_MARGIN_PX: f64 = 12.0;
/// How far a rollout may widen the canvas's box beyond the plan's, as a
/// fraction of the plan box's width and height on each side (a rollout that
/// drops the object is clipped rather than shrinking the plan to a dot).
const ROLLOUT_GROWTH: f64 = 0.5;

/// The box the canvases show: the plan's box `plan_box` widened to hold the
/// rollouts' `rollout_box`, by at most [`ROLLOUT_GROWTH`] on each side.
fn view_box(plan_box: [f64; 4], rollout_box: [f64; 4]) -> [f64; 4] {
    let (gw, gh) = (
        ROLLOUT_GROWTH * (plan_box[2] - plan_box[0]),
        ROLLOUT_GROWTH * (plan_box[3] - plan_box[1]),
    );
    [
        rollout_box[0].max(plan_box[0] - gw),
        rollout_box[1].max(plan_box[1] - gh),
        rollout_box[2].min(plan_box[2] + gw),
        rollout_box[3].min(plan_box[3] + gh),
    ]
}

/// The realised mode of a rollout at `t` from its spans.
fn rollout_mode(traj: &Trajectory, t: f64) -> ModeLabel {
    traj.modes
        .iter()
        .find(|m| t >= m.t0_s && t < m.t1_s)
        .or(traj.modes.last())
        .map_or_else(ModeLabel::new, |m| m.mode.clone())
}

/// The page's data: frame times and one view per plan/rollout.
fn data(input: &PageInput<'_>) -> Value {
    let (scene, model, plan, rollouts, options) = (input.scene, input.model, input.plan, input.rollouts, input.options);
    let sample_dt = if scene.frames.len() > 1 {
        scene.frames[1].t_s - scene.frames[0].t_s
    } else {
        plan.dt_s
    };
    let stride = ((options.frame_interval_s / sample_dt).round() as usize).max(1);
    let last = scene.frames.len() - 1;
    let picks: Vec<usize> = (0..scene.frames.len())
        .filter(|i| i % stride == 0 || *i == last)
        .collect();
    let plan_frames: Vec<Value> = picks.iter().map(|&i| frame_json(&scene.frames[i])).collect();
    let mut views = vec![json!({
        "name": "plan",
        "note": "planned states (the planner's model) and planned contact forces",
        "frames": plan_frames,
    })];
    let goal = plan.scenario.task.goal;
    let goal_q = [goal.x_m, goal.z_m, goal.angle_deg.to_radians()];
    let mut rollout_box = scene.bbox;
    for (r, (name, traj)) in rollouts.iter().enumerate() {
        let end = traj.states.len() - 1;
        let realised = input.realised.get(r);
        let frames: Vec<Value> = picks
            .iter()
            .map(|&i| {
                let t = scene.frames[i].t_s;
                let k = ((t / traj.dt_s).round() as usize).min(end);
                let mut f = state_frame(model, &traj.states[k], k as f64 * traj.dt_s, &rollout_mode(traj, t));
                if k < ((t / traj.dt_s).round() as usize) {
                    f.mode = format!("{} (stopped at {:.3} s)", f.mode, end as f64 * traj.dt_s);
                }
                let sample = realised.and_then(|s| s.samples.get(k));
                let planned = plan_contacts(model, plan, t);
                let contacts = sample.map(|s| realised_contacts(s, &planned)).unwrap_or_default();
                rollout_box = union(rollout_box, scene.extent(model, goal_q, &f));
                for c in &contacts {
                    let points = scene.contact_points(model, c.point, c.normal, c.force);
                    rollout_box = union(rollout_box, points_box(&points));
                }
                let mut v = frame_json(&f);
                v["c"] = Value::Array(contacts.iter().map(RealisedContact::json).collect());
                v
            })
            .collect();
        views.push(json!({
            "name": name,
            "note": "rolled out from the plan's torques; link widths from the realised mode; arrows: realised \
                     contact forces (the verifier's LCP); magenta ring: a contact the plan does not have",
            "frames": frames,
        }));
    }
    let (_, bbox) = fit_width(view_box(scene.bbox, rollout_box), VIEW_W_PX, VIEW_MARGIN_PX);
    json!({
        "frameInterval": r5(sample_dt * stride as f64),
        "times": picks.iter().map(|&i| r5(scene.frames[i].t_s)).collect::<Vec<_>>(),
        "bbox": bbox.map(r5),
        "width": VIEW_W_PX,
        "zDown": scene.z_down,
        "palm": [model.palm[0].map(r5), model.palm[1].map(r5)],
        "axes": [model.object.a, model.object.b],
        "goal": [goal.x_m, goal.z_m, r5(goal.angle_deg.to_radians())],
        "mu": model.mu,
        "forceScale": scene.force_scale_m_per_n,
        "coneLen": r5(scene.cone_len_m),
        "style": {
            "rolling": [ROLLING.0, ROLLING.1],
            "sliding": [SLIDING.0, SLIDING.1],
            "free": [FREE.0, FREE.1],
            "force": FORCE,
        },
        "views": views,
    })
}

/// The verify report as an HTML table.
fn verify_table(v: &VerifyReport) -> String {
    let modes = |m: &[wholearm_verify::verifier::ModeSpan]| {
        m.iter()
            .map(|s| format!("{} [{:.3}, {:.3}] s", s.mode, s.t0_s, s.t1_s))
            .collect::<Vec<_>>()
            .join(" → ")
    };
    let rows = [
        (
            "verdict",
            if v.passed {
                "PASSED".to_string()
            } else {
                "FAILED".to_string()
            },
        ),
        ("goal reached", v.reached.to_string()),
        ("final position error", format!("{:.3e} m", v.final_position_error_m)),
        ("final angle error", format!("{:.4}°", v.final_angle_error_deg)),
        (
            "A (21) a P-matrix throughout",
            format!(
                "{} (smallest principal minor {:.3e}, scaled {:.3e})",
                v.pmatrix_held, v.min_principal_minor, v.min_scaled_principal_minor
            ),
        ),
        ("LCP failures", v.lcp_failures.to_string()),
        ("largest penetration", format!("{:.3e} m", v.max_penetration_m)),
        (
            "largest deviation from the plan",
            format!(
                "{:.3e} m, {:.4}°, joints {:.3e} rad",
                v.max_object_deviation_m, v.max_object_angle_deviation_deg, v.max_joint_deviation_rad
            ),
        ),
        ("planned modes", modes(&v.planned_modes)),
        ("realised modes", modes(&v.realised_modes)),
        ("steps × substeps", format!("{} × {}", v.steps, v.substeps)),
    ];
    let mut s = String::from("<table class=\"verify\">\n");
    for (k, val) in rows {
        let _ = writeln!(s, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&val));
    }
    for f in &v.failures {
        let _ = writeln!(s, "<tr><th>failure</th><td>{}</td></tr>", esc(&f.to_string()));
    }
    s.push_str("</table>\n");
    s
}

const STYLE: &str = r#"
body { font-family: "DejaVu Sans", sans-serif; margin: 16px; color: #222; background: #fafafa; }
h1 { font-size: 20px; margin: 0 0 4px; }
h2 { font-size: 16px; margin: 0 0 8px; }
section { background: white; border: 1px solid #ddd; padding: 10px; margin-bottom: 12px; }
svg { max-width: 100%; height: auto; }
.controls { display: flex; gap: 12px; align-items: center; margin-bottom: 8px; }
.controls input[type=range] { flex: 1; }
.views { display: flex; flex-wrap: wrap; gap: 12px; }
.view { border: 1px solid #ccc; background: white; width: 440px; }
.view .caption { font-size: 13px; padding: 4px 6px; }
table.verify th { text-align: left; padding-right: 12px; font-weight: normal; color: #555; }
.meta { font-size: 13px; color: #444; }
"#;

const ERRORS_JS: &str = r#"
(function () {
  var errors = [];
  function record(msg) {
    errors.push(String(msg));
    document.body.setAttribute('data-errors', String(errors.length));
    document.body.setAttribute('data-error-messages', errors.slice(0, 5).join(' | '));
  }
  window.__recordError = record;
  window.onerror = function (msg, src, line, col) { record(msg + ' (line ' + line + ':' + col + ')'); return false; };
  window.addEventListener('unhandledrejection', function (e) { record('unhandled rejection: ' + e.reason); });
  var original = console.error;
  console.error = function () {
    record(Array.prototype.slice.call(arguments).join(' '));
    original.apply(console, arguments);
  };
})();
"#;

const PLAYER_JS: &str = r#"
(function () {
  var D = JSON.parse(document.getElementById('render-data').textContent);
  var n = D.times.length;
  var slider = document.getElementById('slider');
  var button = document.getElementById('play');
  var label = document.getElementById('time');
  var speed = document.getElementById('speed');
  var body = document.body;
  slider.max = String(n - 1);
  var frame = 0, played = 0, playing = false, timer = null;
  var bw = D.bbox[2] - D.bbox[0], bh = D.bbox[3] - D.bbox[1];
  var W = D.width, H = Math.round(W * bh / bw), ppm = W / bw;
  function pt(p) {
    var x = (p[0] - D.bbox[0]) * ppm;
    var y = D.zDown ? (p[1] - D.bbox[1]) * ppm : (D.bbox[3] - p[1]) * ppm;
    return [x, y];
  }
  function rot(phi) { return D.zDown ? phi : -phi; }
  var views = D.views.map(function (v) {
    var box = document.createElement('div');
    box.className = 'view';
    var canvas = document.createElement('canvas');
    canvas.width = W; canvas.height = H;
    var cap = document.createElement('div');
    cap.className = 'caption';
    box.appendChild(canvas); box.appendChild(cap);
    document.getElementById('views').appendChild(box);
    return { data: v, ctx: canvas.getContext('2d'), caption: cap };
  });
  function ellipse(ctx, q, fill, stroke, dash) {
    var c = pt(q);
    ctx.beginPath();
    ctx.ellipse(c[0], c[1], D.axes[0] * ppm, D.axes[1] * ppm, rot(q[2]), 0, 2 * Math.PI);
    ctx.setLineDash(dash ? [4, 3] : []);
    if (fill) { ctx.fillStyle = fill; ctx.fill(); }
    ctx.strokeStyle = stroke; ctx.lineWidth = 1.5; ctx.stroke();
    ctx.setLineDash([]);
  }
  function line(ctx, a, b, color, width) {
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.lineCap = 'round'; ctx.stroke();
  }
  function drawContact(ctx, c) {
    var p = [c[0], c[1]], N = [c[4], c[5]], half = Math.atan(D.mu), L = D.coneLen;
    var o = pt(p);
    ctx.beginPath(); ctx.moveTo(o[0], o[1]);
    [half, -half].forEach(function (a) {
      var d = [N[0] * Math.cos(a) - N[1] * Math.sin(a), N[0] * Math.sin(a) + N[1] * Math.cos(a)];
      var e = pt([p[0] + L * d[0] / Math.cos(a), p[1] + L * d[1] / Math.cos(a)]);
      ctx.lineTo(e[0], e[1]);
    });
    ctx.closePath();
    ctx.fillStyle = 'rgba(76,175,80,0.18)'; ctx.fill();
    ctx.strokeStyle = '#2e7d32'; ctx.lineWidth = 0.8; ctx.stroke();
    if (c[6] === 1) {
      ctx.beginPath(); ctx.arc(o[0], o[1], 9, 0, 2 * Math.PI);
      ctx.strokeStyle = '#d81b60'; ctx.lineWidth = 2.5; ctx.stroke();
    }
    var b = pt([p[0] + D.forceScale * c[2], p[1] + D.forceScale * c[3]]);
    var dx = b[0] - o[0], dy = b[1] - o[1], len = Math.sqrt(dx * dx + dy * dy);
    if (len < 1e-6) return;
    var ux = dx / len, uy = dy / len, h = Math.min(8, 0.6 * len), w = 0.45 * h;
    line(ctx, o, [b[0] - h * ux, b[1] - h * uy], D.style.force, 2);
    ctx.beginPath();
    ctx.moveTo(b[0], b[1]);
    ctx.lineTo(b[0] - h * ux - w * uy, b[1] - h * uy + w * ux);
    ctx.lineTo(b[0] - h * ux + w * uy, b[1] - h * uy - w * ux);
    ctx.closePath(); ctx.fillStyle = D.style.force; ctx.fill();
  }
  function draw(view, i) {
    var ctx = view.ctx, f = view.data.frames[i];
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = 'white'; ctx.fillRect(0, 0, W, H);
    line(ctx, pt(D.palm[0]), pt(D.palm[1]), '#222', 6);
    ellipse(ctx, D.goal, null, '#999', true);
    ellipse(ctx, f.q, '#f3e2b3', '#8a6d1d', false);
    var c = pt(f.q), tip = pt([f.q[0] + D.axes[0] * Math.cos(f.q[2]), f.q[1] + D.axes[0] * Math.sin(f.q[2])]);
    line(ctx, c, tip, '#8a6d1d', 1);
    f.l.forEach(function (l) {
      var s = D.style[l[4]];
      line(ctx, pt([l[0], l[1]]), pt([l[2], l[3]]), s[0], s[1]);
      var j = pt([l[0], l[1]]);
      ctx.beginPath(); ctx.arc(j[0], j[1], 3, 0, 2 * Math.PI);
      ctx.fillStyle = 'white'; ctx.fill(); ctx.strokeStyle = '#222'; ctx.lineWidth = 1; ctx.stroke();
    });
    f.c.forEach(function (k) { drawContact(ctx, k); });
    ctx.fillStyle = '#222'; ctx.font = '13px "DejaVu Sans", sans-serif';
    ctx.fillText('t = ' + f.t.toFixed(3) + ' s', 8, 18);
    view.caption.textContent = view.data.name + ' — ' + f.m + ' — ' + view.data.note;
  }
  function show(i) {
    frame = i;
    slider.value = String(i);
    slider.setAttribute('data-frame', String(i));
    body.setAttribute('data-frame', String(i));
    body.setAttribute('data-played', String(played));
    label.textContent = 't = ' + D.times[i].toFixed(3) + ' s';
    views.forEach(function (v) { draw(v, i); });
  }
  function tick() {
    played += 1;
    show((frame + 1) % n);
  }
  function play() {
    if (playing) return;
    playing = true; button.textContent = 'pause';
    body.setAttribute('data-playing', 'true');
    timer = setInterval(tick, Math.max(5, 1000 * D.frameInterval / Number(speed.value)));
  }
  function pause() {
    playing = false; button.textContent = 'play';
    body.setAttribute('data-playing', 'false');
    if (timer !== null) { clearInterval(timer); timer = null; }
  }
  button.addEventListener('click', function () { if (playing) pause(); else play(); });
  slider.addEventListener('input', function () { pause(); show(Number(slider.value)); });
  speed.addEventListener('change', function () { if (playing) { pause(); play(); } });
  document.addEventListener('keydown', function (e) {
    if (e.key === ' ') { e.preventDefault(); if (playing) pause(); else play(); }
  });
  show(0);
  if (window.location.hash === '#autoplay') play();
})();
"#;

/// What the page shows: the plan's scene, its verdict and rollouts.
pub struct PageInput<'a> {
    /// The plan's frames and drawing constants.
    pub scene: &'a Scene,
    /// The planner's model of the plan's hand (poses of every frame).
    pub model: &'a Model,
    /// The plan.
    pub plan: &'a Plan,
    /// The verifier's report, when given.
    pub verify: Option<&'a VerifyReport>,
    /// Named rollouts drawn beside the plan.
    pub rollouts: &'a [(&'a str, &'a Trajectory)],
    /// Each rollout's realised contacts ([`crate::series`]), in order.
    pub realised: &'a [crate::series::Series],
    /// Render options.
    pub options: &'a RenderOptions,
    /// Page title.
    pub title: &'a str,
}

/// The whole `index.html`, with the three pictures inline.
pub fn page(input: &PageInput<'_>, [snapshots, graph, plots]: [&String; 3]) -> String {
    let json = data(input).to_string();
    // Inside <script>, "</" could end the element early.
    let json = json.replace("</", "<\\/").replace("<!--", "<\\!--");
    let mut s = String::new();
    page_head(&mut s, input.title);
    meta_line(&mut s, input.plan);
    animation_section(&mut s, input.scene, input.model);
    if let Some(v) = input.verify {
        let _ = writeln!(
            s,
            "<section id=\"verify\"><h2>Verification</h2>\n{}</section>",
            verify_table(v)
        );
    }
    for (id, heading, svg) in [
        ("snapshots", "Snapshots", snapshots),
        ("graph", "Contact-mode transition graph", graph),
        ("plots", "Time series", plots),
    ] {
        let _ = writeln!(s, "<section id=\"{id}\"><h2>{heading}</h2>\n{}</section>", inline(svg));
    }
    let _ = writeln!(
        s,
        "<script type=\"application/json\" id=\"render-data\">{json}</script>"
    );
    let _ = writeln!(s, "<script>{PLAYER_JS}</script>");
    let _ = writeln!(s, "</body>\n</html>");
    s
}

/// The document head, the error recorder and the title.
fn page_head(s: &mut String, title: &str) {
    let _ = writeln!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">"
    );
    let _ = writeln!(s, "<title>{} — wholearm plan</title>", esc(title));
    let _ = writeln!(s, "<style>{STYLE}</style>");
    let _ = writeln!(
        s,
        "</head>\n<body data-errors=\"0\" data-frame=\"0\" data-played=\"0\">"
    );
    let _ = writeln!(s, "<script>{ERRORS_JS}</script>");
    let _ = writeln!(s, "<h1>{}</h1>", esc(title));
}

/// One line on the plan: generator, seed, cost, segments, switching times, step.
fn meta_line(s: &mut String, plan: &Plan) {
    let modes = plan
        .segments
        .iter()
        .map(|s| s.mode.to_string())
        .collect::<Vec<_>>()
        .join(" → ");
    let switches: Vec<f64> = plan.segments.iter().skip(1).map(|s| s.t0_s).collect();
    let _ = writeln!(
        s,
        "<p class=\"meta\">{} · seed {} · cost ({}) {} · segments {} · {} · step {} s</p>",
        esc(&plan.generator),
        plan.seed,
        esc(plan.cost.kind.name()),
        esc(&crate::explain::cost_text(plan.cost.value, plan.cost.kind)),
        esc(&modes),
        crate::explain::switching_text(&switches),
        plan.dt_s
    );
}

/// The animation's controls, legend and (empty, filled by the script) views.
fn animation_section(s: &mut String, scene: &Scene, model: &Model) {
    let _ = writeln!(s, "<section id=\"animation\"><h2>Motion</h2>");
    let _ = writeln!(
        s,
        "<div class=\"controls\"><button id=\"play\" type=\"button\">play</button>\
         <input id=\"slider\" type=\"range\" min=\"0\" max=\"0\" step=\"1\" value=\"0\" data-frame=\"0\">\
         <span id=\"time\">t = 0.000 s</span>\
         <label>speed <select id=\"speed\"><option value=\"0.25\">0.25×</option><option value=\"0.5\">0.5×</option>\
         <option value=\"1\" selected>1×</option><option value=\"2\">2×</option></select></label></div>"
    );
    let _ = writeln!(
        s,
        "<p class=\"meta\">Thick blue link: rolling contact; thin orange: sliding; grey: no contact. Arrows: planned \
         contact forces on the object, {} m per N; green: friction cones (μ = {}); dashed: goal pose.</p>",
        scene.force_scale_m_per_n, model.mu
    );
    let _ = writeln!(s, "<div class=\"views\" id=\"views\"></div></section>");
}
