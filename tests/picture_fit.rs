//! The pictures are as large as what they draw (issue 16, item 7: "the
//! bottom quarter of each canvas is empty"): for the plan of every scenario
//! in `data/` and the default (paper) plan,
//! - every snapshot panel of `snapshots.svg` holds its drawn contents (palm,
//!   goal, object, links, joints, friction cones, force arrows, with their
//!   stroke widths) with a gap of at most [`MARGIN_PX`] on every side and
//!   nothing outside, and the picture ends within two gaps of its panels;
//! - the animation canvases of `index.html` (one box for every frame of the
//!   plan and of the rollout) hold the geometry of every frame, and the
//!   union of it comes within [`MARGIN_PX`] + 1 px of each edge.
//!
//! Extents are computed here from the drawn elements and the page's frame
//! data, independently of the renderer's own estimate.

mod common;

use std::sync::OnceLock;

use wholearm::render::{RenderOptions, RenderedFile, render_verified};
use wholearm_planner::pipeline::{PlanRequest, plan_scenario};

/// The largest allowed gap between drawn contents and a panel's or
/// canvas's edge, px.
const MARGIN_PX: f64 = 12.0;
/// The snapshots' gap between panels and around them, px.
const GAP_PX: f64 = 12.0;

/// Every scenario's rendered files, named by the scenario, with its number
/// of segments.
fn rendered() -> &'static Vec<(String, Vec<RenderedFile>, usize)> {
    static ALL: OnceLock<Vec<(String, Vec<RenderedFile>, usize)>> = OnceLock::new();
    ALL.get_or_init(|| {
        let scenarios = common::data_scenarios();
        let out: Vec<_> = scenarios
            .iter()
            .filter_map(|(name, scenario)| {
                let planned = plan_scenario(scenario, PlanRequest::Search, |_| {}).ok()?;
                let files = render_verified(&planned.plan, &RenderOptions::default()).expect("renders");
                Some((name.clone(), files, planned.plan.segments.len()))
            })
            .collect();
        assert!(out.len() >= 8, "only {} scenarios planned", out.len());
        out
    })
}

fn file<'a>(files: &'a [RenderedFile], name: &str) -> &'a str {
    &files.iter().find(|f| f.name == name).expect("rendered").contents
}

fn attr(tag: &str, name: &str) -> Option<f64> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    tag[i..].find('"').and_then(|j| tag[i..i + j].parse().ok())
}

fn attr_str<'a>(tag: &'a str, name: &str) -> &'a str {
    let key = format!(" {name}=\"");
    let Some(i) = tag.find(&key).map(|i| i + key.len()) else {
        return "";
    };
    tag[i..].find('"').map_or("", |j| &tag[i..i + j])
}

/// A box `[x0, y0, x1, y1]` that grows to hold points.
#[derive(Clone, Copy, Debug)]
struct Extent([f64; 4]);

impl Extent {
    fn empty() -> Extent {
        Extent([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY])
    }
    fn add(&mut self, x: f64, y: f64, r: f64) {
        let b = &mut self.0;
        *b = [b[0].min(x - r), b[1].min(y - r), b[2].max(x + r), b[3].max(y + r)];
    }
    /// Gaps left, top, right, bottom to the box `outer`.
    fn gaps(&self, outer: [f64; 4]) -> [f64; 4] {
        let b = self.0;
        [b[0] - outer[0], b[1] - outer[1], outer[2] - b[2], outer[3] - b[3]]
    }
}

/// The numbers of an SVG path's `d` or a polygon's `points`, as points.
fn points(text: &str) -> Vec<(f64, f64)> {
    let nums: Vec<f64> = text
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
        .filter_map(|s| s.parse().ok())
        .collect();
    nums.chunks(2).map(|p| (p[0], p[1])).collect()
}

/// The drawn extent of the shapes in `svg` (lines, circles, ellipses with
/// a `rotate` transform, paths and polygons of straight pieces), with half
/// their stroke widths; the panel's own frame (`class="panel"`) is left out.
fn drawn_extent(svg: &str) -> Extent {
    let mut e = Extent::empty();
    let mut rest = svg;
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let end = rest.find('>').unwrap();
        let tag = &rest[..end];
        let name = tag.split_whitespace().next().unwrap_or("");
        let tag = &format!(" {tag}");
        if attr_str(tag, "class") == "panel" {
            continue;
        }
        let half = 0.5 * attr(tag, "stroke-width").unwrap_or(1.0);
        let num = |k: &str| attr(tag, k).unwrap_or_else(|| panic!("<{name}> without {k}"));
        match name {
            "line" => {
                e.add(num("x1"), num("y1"), half);
                e.add(num("x2"), num("y2"), half);
            }
            "circle" => e.add(num("cx"), num("cy"), num("r") + half),
            "ellipse" => {
                let (cx, cy, rx, ry) = (num("cx"), num("cy"), num("rx"), num("ry"));
                let t = attr_str(tag, "transform");
                let deg: f64 = t
                    .strip_prefix("rotate(")
                    .and_then(|r| r.split_whitespace().next())
                    .map_or(0.0, |d| d.parse().unwrap());
                let (s, c) = deg.to_radians().sin_cos();
                e.add(cx, cy, 0.0);
                let (hx, hy) = ((rx * c).hypot(ry * s) + half, (rx * s).hypot(ry * c) + half);
                e.add(cx - hx, cy - hy, 0.0);
                e.add(cx + hx, cy + hy, 0.0);
            }
            "path" | "polygon" => {
                let key = if name == "path" { "d" } else { "points" };
                for (x, y) in points(attr_str(tag, key)) {
                    e.add(x, y, half);
                }
            }
            _ => {}
        }
    }
    e
}

/// Each `<g class="snapshot…">` of `snapshots.svg`: its panel's box and
/// its text up to the next snapshot.
fn snapshot_panels(svg: &str) -> Vec<([f64; 4], &str)> {
    let mut out = Vec::new();
    // Each piece runs to the next snapshot (the last one to the end).
    for body in svg.split("<g class=\"snapshot").skip(1) {
        let i = body.find("<rect class=\"panel\"").expect("a panel frame");
        let tag = &body[i..i + body[i..].find('>').unwrap()];
        let (x, y, w, h) = (
            attr(tag, "x").unwrap(),
            attr(tag, "y").unwrap(),
            attr(tag, "width").unwrap(),
            attr(tag, "height").unwrap(),
        );
        out.push(([x, y, x + w, y + h], body));
    }
    out
}

fn canvas(svg: &str) -> (f64, f64) {
    let tag = &svg[svg.find("<svg ").unwrap()..];
    let tag = &tag[..tag.find('>').unwrap()];
    (attr(tag, "width").unwrap(), attr(tag, "height").unwrap())
}

/// Where the snapshots' panels fail to fit what they draw.
fn snapshot_misfits(svg: &str) -> Vec<String> {
    let panels = snapshot_panels(svg);
    let mut bad = Vec::new();
    if panels.is_empty() {
        bad.push("no snapshot panels".into());
    }
    let (w, h) = canvas(svg);
    let mut all = Extent::empty();
    for (k, (panel, body)) in panels.iter().enumerate() {
        let e = drawn_extent(body);
        all.add(panel[0], panel[1], 0.0);
        all.add(panel[2], panel[3], 0.0);
        let gaps = e.gaps(*panel);
        for (side, g) in ["left", "top", "right", "bottom"].iter().zip(gaps) {
            if !(0.0..=MARGIN_PX).contains(&g) {
                bad.push(format!("panel {k}: {side} gap {g:.1} px (0 to {MARGIN_PX} px allowed)"));
            }
        }
    }
    let [_, _, right, bottom] = all.gaps([0.0, 0.0, w, h]);
    if !(0.0..=2.0 * GAP_PX).contains(&right) || !(0.0..=2.0 * GAP_PX).contains(&bottom) {
        bad.push(format!(
            "the {w}×{h} picture leaves {right:.1} px right and {bottom:.1} px below its panels"
        ));
    }
    bad
}

/// The page's embedded frame data.
fn page_data(html: &str) -> serde_json::Value {
    let start = html.find("id=\"render-data\">").unwrap() + "id=\"render-data\">".len();
    let end = start + html[start..].find("</script>").unwrap();
    serde_json::from_str(&html[start..end].replace("<\\/", "</").replace("<\\!--", "<!--")).unwrap()
}

/// Where the animation's box fails to fit every frame's geometry: links,
/// the object's and the goal's ellipses, the palm, and each contact's
/// friction cone and force arrow.
fn canvas_misfits(html: &str) -> Vec<String> {
    let d = page_data(html);
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let bbox: Vec<f64> = d["bbox"].as_array().unwrap().iter().map(f).collect();
    let width = f(&d["width"]);
    let ppm = width / (bbox[2] - bbox[0]);
    let (a, b) = (f(&d["axes"][0]), f(&d["axes"][1]));
    let (mu, force_scale, cone_len) = (f(&d["mu"]), f(&d["forceScale"]), f(&d["coneLen"]));
    let mut e = Extent::empty();
    let ellipse = |e: &mut Extent, q: &serde_json::Value| {
        let (x, z, phi) = (f(&q[0]), f(&q[1]), f(&q[2]));
        let (s, c) = phi.sin_cos();
        let (hx, hz) = ((a * c).hypot(b * s), (a * s).hypot(b * c));
        e.add(x - hx, z - hz, 0.0);
        e.add(x + hx, z + hz, 0.0);
    };
    ellipse(&mut e, &d["goal"]);
    for p in d["palm"].as_array().unwrap() {
        e.add(f(&p[0]), f(&p[1]), 0.0);
    }
    let half = mu.atan();
    for view in d["views"].as_array().unwrap() {
        for frame in view["frames"].as_array().unwrap() {
            ellipse(&mut e, &frame["q"]);
            for l in frame["l"].as_array().unwrap() {
                e.add(f(&l[0]), f(&l[1]), 0.0);
                e.add(f(&l[2]), f(&l[3]), 0.0);
            }
            for c in frame["c"].as_array().unwrap() {
                let (p, force, n) = ([f(&c[0]), f(&c[1])], [f(&c[2]), f(&c[3])], [f(&c[4]), f(&c[5])]);
                e.add(p[0], p[1], 0.0);
                e.add(p[0] + force_scale * force[0], p[1] + force_scale * force[1], 0.0);
                for sign in [1.0, -1.0] {
                    let (s, co) = (sign * half).sin_cos();
                    let dir = [n[0] * co - n[1] * s, n[0] * s + n[1] * co];
                    e.add(p[0] + cone_len * dir[0] / co, p[1] + cone_len * dir[1] / co, 0.0);
                }
            }
        }
    }
    let mut bad = Vec::new();
    let gaps = e.gaps([bbox[0], bbox[1], bbox[2], bbox[3]]);
    for (side, g) in ["x min", "z min", "x max", "z max"].iter().zip(gaps) {
        let px = g * ppm;
        // 1 px for the page's rounding of coordinates and of the height.
        if !(0.0..=MARGIN_PX + 1.0).contains(&px) {
            bad.push(format!("{side}: gap {px:.1} px (0 to {} px allowed)", MARGIN_PX + 1.0));
        }
    }
    bad
}

#[test]
fn the_checkers_see_a_misfit() {
    // A panel with its contents in its upper half, and a picture much
    // taller than its one panel.
    let svg = "<svg width=\"300\" height=\"400\"><g class=\"snapshot\" id=\"snapshot-0\">\n\
               <rect class=\"panel\" x=\"10\" y=\"10\" width=\"100\" height=\"100\"/>\n\
               <line x1=\"20\" y1=\"20\" x2=\"100\" y2=\"50\" stroke-width=\"2\"/>\n</g>\n</svg>";
    let bad = snapshot_misfits(svg);
    assert_eq!(bad.len(), 2, "{bad:#?}"); // the bottom gap, the picture
    assert!(bad[0].contains("bottom gap 59.0 px"), "{bad:#?}");
    // Contents that leave the panel.
    let svg = svg.replace("y2=\"50\"", "y2=\"120\"");
    assert!(snapshot_misfits(&svg)[0].contains("bottom gap -11.0 px"));
}

#[test]
fn snapshot_panels_fit_their_contents_for_every_data_plan() {
    let mut bad = Vec::new();
    for (name, files, _) in rendered() {
        let svg = file(files, "snapshots.svg");
        bad.extend(snapshot_misfits(svg).into_iter().map(|m| format!("{name}: {m}")));
    }
    assert!(bad.is_empty(), "{} misfits:\n{}", bad.len(), bad.join("\n"));
}

#[test]
fn animation_canvases_fit_every_frame_for_every_data_plan() {
    let mut bad = Vec::new();
    for (name, files, _) in rendered() {
        let html = file(files, "index.html");
        let views = page_data(html)["views"].as_array().unwrap().len();
        assert!(views >= 2, "{name}: the plan and the rollout are animated");
        bad.extend(canvas_misfits(html).into_iter().map(|m| format!("{name}: {m}")));
    }
    assert!(bad.is_empty(), "{} misfits:\n{}", bad.len(), bad.join("\n"));
}

/// The page's line on the plan gives the cost with its unit and the
/// switching times in words: "one segment, no switch" for a plan of one
/// segment, never "switching at []" (issue 16, item 6).
#[test]
fn page_states_cost_units_and_switches_in_words() {
    let mut one_segment = 0;
    for (name, files, segments) in rendered() {
        let html = file(files, "index.html");
        let start = html.find("<p class=\"meta\">").expect("a meta line");
        let meta = &html[start..start + html[start..].find("</p>").unwrap()];
        assert!(meta.contains(" N²·m²·s"), "{name}: {meta}");
        assert!(!meta.contains("[]"), "{name}: {meta}");
        if *segments == 1 {
            one_segment += 1;
            assert!(meta.contains("one segment, no switch"), "{name}: {meta}");
        } else {
            assert!(meta.contains("switching at "), "{name}: {meta}");
        }
        let graph = file(files, "graph.svg");
        assert!(
            !graph.contains("N²m²s") && graph.contains(" N²·m²·s"),
            "{name}: graph costs"
        );
    }
    assert!(one_segment >= 1, "no data/ plan of one segment");
}
