//! `graph.svg` is legible: no two of its texts overprint and none leaves the
//! canvas, for the plan of every scenario in `data/`, the default (paper)
//! plan and a plan of a given sequence (issue 16, item 1: sequences 3–6 of
//! the paper plan were drawn on one line, labels near t = 2 s collided).
//!
//! When refinement ran, the plan written is the refined one: the graph
//! draws it as its own labelled row (its modes, times and cost), and still
//! marks the search's choice.
//!
//! Text extents are estimated from the font size and the character count
//! alone (0.6 em per character, 0.75 em above the baseline to 0.2 em below),
//! independently of the renderer's own estimate.

mod common;

use wholearm::render::{RenderOptions, render};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Scenario;
use wholearm_planner::pipeline::{PlanRequest, plan_scenario};

/// One `<text>` of an SVG: its box `[x0, y0, x1, y1]` and its content.
#[derive(Debug)]
struct TextBox {
    rect: [f64; 4],
    text: String,
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    tag[i..].find('"').map(|j| &tag[i..i + j])
}

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

/// Every `<text>` element's estimated box (texts hold no child elements in
/// our SVGs; the test fails if one does).
fn text_boxes(svg: &str) -> Vec<TextBox> {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find("<text ") {
        rest = &rest[i..];
        let open_end = rest.find('>').expect("a closed <text> tag");
        let tag = &rest[..open_end];
        let close = rest.find("</text>").expect("a </text>");
        let content = &rest[open_end + 1..close];
        assert!(!content.contains('<'), "a <text> with child elements: {content}");
        let text = unescape(content);
        let num = |k: &str| -> f64 {
            attr(tag, k)
                .unwrap_or_else(|| panic!("<text> without {k}: {tag}"))
                .parse()
                .unwrap()
        };
        let (x, y, size) = (num("x"), num("y"), num("font-size"));
        let w = text.chars().count() as f64 * 0.6 * size;
        let x0 = match attr(tag, "text-anchor") {
            Some("middle") => x - 0.5 * w,
            Some("end") => x - w,
            _ => x,
        };
        out.push(TextBox {
            rect: [x0, y - 0.75 * size, x0 + w, y + 0.2 * size],
            text,
        });
        rest = &rest[close..];
    }
    out
}

fn canvas(svg: &str) -> (f64, f64) {
    let tag = &svg[svg.find("<svg ").unwrap()..];
    let tag = &tag[..tag.find('>').unwrap()];
    (
        attr(tag, "width").unwrap().parse().unwrap(),
        attr(tag, "height").unwrap().parse().unwrap(),
    )
}

/// The overlapping pairs and the texts outside the canvas of `svg`.
fn collisions(svg: &str) -> Vec<String> {
    let boxes = text_boxes(svg);
    let (w, h) = canvas(svg);
    let mut bad = Vec::new();
    for (i, a) in boxes.iter().enumerate() {
        let [x0, y0, x1, y1] = a.rect;
        if x0 < 0.0 || y0 < 0.0 || x1 > w || y1 > h {
            bad.push(format!("{:?} leaves the {w}×{h} canvas at {:?}", a.text, a.rect));
        }
        for b in &boxes[i + 1..] {
            let [c0, d0, c1, d1] = b.rect;
            if x0 < c1 && c0 < x1 && y0 < d1 && d0 < y1 {
                bad.push(format!("{:?} {:?} overlaps {:?} {:?}", a.text, a.rect, b.text, b.rect));
            }
        }
    }
    bad
}

fn graph_svg(plan: &Plan) -> String {
    let files = render(plan, None, &[], &RenderOptions::default()).expect("renders");
    files
        .into_iter()
        .find(|f| f.name == "graph.svg")
        .expect("a graph")
        .contents
}

#[test]
fn the_checker_sees_an_overlap() {
    let svg = "<svg width=\"200\" height=\"100\"><text x=\"10\" y=\"20\" font-size=\"11\">sequence 3: R1R2</text>\
               <text x=\"30\" y=\"22\" font-size=\"11\">sequence 4</text>\
               <text x=\"190\" y=\"90\" font-size=\"11\" text-anchor=\"middle\">2.00</text></svg>";
    let bad = collisions(svg);
    assert_eq!(bad.len(), 2, "{bad:#?}"); // the pair, and the tick leaving the canvas
}

#[test]
fn graph_texts_never_overlap_for_any_data_plan() {
    let scenarios = common::data_scenarios();
    let mut bad = Vec::new();
    let mut drawn = 0;
    let mut refined = 0;
    for (name, scenario) in &scenarios {
        let Ok(planned) = plan_scenario(scenario, PlanRequest::Search, |_| {}) else {
            continue; // an infeasible scenario draws no graph
        };
        drawn += 1;
        let svg = graph_svg(&planned.plan);
        assert!(text_boxes(&svg).len() > 10, "{name}: the graph has its texts");
        bad.extend(collisions(&svg).into_iter().map(|c| format!("{name}: {c}")));
        bad.extend(
            refined_plan_misses(&planned.plan, &svg)
                .into_iter()
                .map(|c| format!("{name}: {c}")),
        );
        refined += usize::from(planned.plan.search.as_ref().is_some_and(|s| s.refinement.is_some()));
    }
    assert!(drawn >= 6, "only {drawn} scenarios planned");
    assert!(refined >= 6, "only {refined} plans were refined");
    assert!(bad.is_empty(), "{} problems:\n{}", bad.len(), bad.join("\n"));
}

/// The `<g>` or `<line>` opening tags of class `class` in `svg`.
fn tags_of_class<'a>(svg: &'a str, class: &str) -> Vec<&'a str> {
    let key = format!("class=\"{class}\"");
    svg.match_indices(&key)
        .map(|(i, _)| {
            let start = svg[..i].rfind('<').unwrap();
            &svg[start..i + svg[i..].find('>').unwrap()]
        })
        .collect()
}

/// What the graph of `plan` gets wrong about the plan written: with a
/// refinement report, the refined row must have a dot at the start and at
/// the end of each of the plan's segments (the segment's mode and end
/// time), a line per segment, and a header naming its modes, grasp and
/// cost; the search's chosen sequence stays marked (its header line and
/// its nodes).
fn refined_plan_misses(plan: &Plan, svg: &str) -> Vec<String> {
    let Some(search) = &plan.search else {
        return Vec::new();
    };
    let mut bad = Vec::new();
    if let Some(chosen) = search.chosen {
        let marked = tags_of_class(svg, "graph-node chosen").len();
        if marked != search.sequences[chosen].nodes.len() {
            bad.push(format!(
                "{marked} chosen nodes, sequence {chosen} has {}",
                search.sequences[chosen].nodes.len()
            ));
        }
        if !svg.contains(&format!("sequence {chosen}: ")) || !svg.contains("class=\"sequence chosen\"") {
            bad.push("the search's choice is not named".into());
        }
    }
    let Some(r) = &search.refinement else {
        if svg.contains("refined") {
            bad.push("a refined row without a refinement".into());
        }
        return bad;
    };
    let nodes = tags_of_class(svg, "refined-node");
    let edges = tags_of_class(svg, "refined-edge");
    if nodes.len() != plan.segments.len() + 1 || edges.len() != plan.segments.len() {
        bad.push(format!(
            "refined row: {} dots and {} lines for {} segments",
            nodes.len(),
            edges.len(),
            plan.segments.len()
        ));
        return bad;
    }
    for (tag, seg) in nodes[1..].iter().zip(&plan.segments) {
        let t: f64 = attr(tag, "data-t-s").unwrap().parse().unwrap();
        if (t - seg.t1_s).abs() > 1e-9 || attr(tag, "data-mode") != Some(&seg.mode.to_string()) {
            bad.push(format!(
                "refined dot {tag} for segment {} ending at {}",
                seg.mode, seg.t1_s
            ));
        }
    }
    let modes: Vec<String> = plan.segments.iter().map(|s| s.mode.to_string()).collect();
    let header = format!(
        "refined plan (the plan written): {} from grasp {}, cost {:.2} {}",
        modes.join(" → "),
        r.grasp,
        plan.cost.value,
        wholearm::explain::cost_unit(plan.cost.kind)
    );
    if !text_boxes(svg).iter().any(|b| b.text.starts_with(&header)) {
        bad.push(format!("no header line {header:?}"));
    }
    if !text_boxes(svg).iter().any(|b| b.text == "refined plan") {
        bad.push("the refined row is not labelled".into());
    }
    bad
}

#[test]
fn graph_of_a_given_sequence_has_no_overlapping_texts() {
    let scenario = Scenario {
        uncertainty: None,
        ..Scenario::paper()
    };
    let request = PlanRequest::Sequence {
        spec: "0:0.599:S1R2,0.599:1.201:R1R2,1.201:1.95:R1R2,1.95:1.98:R1R2,1.98:2:R1R2",
        grasp: 8,
        grasp_psi: None,
    };
    let plan = plan_scenario(&scenario, request, |_| {})
        .expect("the sequence runs")
        .plan;
    let bad = collisions(&graph_svg(&plan));
    assert!(bad.is_empty(), "{bad:#?}");
}
