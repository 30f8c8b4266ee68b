//! `graph.svg` is legible: no two of its texts overprint and none leaves the
//! canvas, for the plan of every scenario in `data/`, the default (paper)
//! plan and a plan of a given sequence (issue 16, item 1: sequences 3–6 of
//! the paper plan were drawn on one line, labels near t = 2 s collided).
//!
//! Text extents are estimated from the font size and the character count
//! alone (0.6 em per character, 0.75 em above the baseline to 0.2 em below),
//! independently of the renderer's own estimate.

use std::path::Path;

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
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let mut scenarios: Vec<(String, Scenario)> = vec![("default".into(), Scenario::paper())];
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    for p in files {
        let text = std::fs::read_to_string(&p).unwrap();
        scenarios.push((p.display().to_string(), Scenario::from_json(&text).unwrap()));
    }
    let mut bad = Vec::new();
    let mut drawn = 0;
    for (name, scenario) in &scenarios {
        let Ok(planned) = plan_scenario(scenario, PlanRequest::Search, |_| {}) else {
            continue; // an infeasible scenario draws no graph
        };
        drawn += 1;
        let svg = graph_svg(&planned.plan);
        assert!(text_boxes(&svg).len() > 10, "{name}: the graph has its texts");
        bad.extend(collisions(&svg).into_iter().map(|c| format!("{name}: {c}")));
    }
    assert!(drawn >= 6, "only {drawn} scenarios planned");
    assert!(bad.is_empty(), "{} collisions:\n{}", bad.len(), bad.join("\n"));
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
    };
    let plan = plan_scenario(&scenario, request, |_| {})
        .expect("the sequence runs")
        .plan;
    let bad = collisions(&graph_svg(&plan));
    assert!(bad.is_empty(), "{bad:#?}");
}
