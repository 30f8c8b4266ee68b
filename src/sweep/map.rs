//! The feasibility and cost map of a sweep over two of its axes: SVG
//! heatmaps (one cell per grid value pair; points of other axes sharing a
//! cell are summed up in it) and an HTML page holding both and the table.

use std::collections::BTreeMap;
use std::fmt::Write;

use super::point::{PointResult, PointStatus};
use crate::render::svg::{esc, inline, n, open};

/// Outcome classes of the feasibility map, best first, with their colours.
const CLASSES: [(&str, &str); 4] = [
    ("verified", "#2e7d32"),
    ("planned, verification failed", "#f9a825"),
    ("infeasible", "#c62828"),
    ("error (bad input, panic, time-out)", "#9e9e9e"),
];

fn class_of(r: &PointResult) -> usize {
    match (r.status, r.passed) {
        (PointStatus::Planned, Some(true) | None) => 0,
        (PointStatus::Planned, Some(false)) => 1,
        (PointStatus::Infeasible, _) => 2,
        _ => 3,
    }
}

/// Viridis-like colour for `t ∈ [0, 1]` (five stops, linear between).
fn ramp(t: f64) -> String {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t.clamp(0.0, 1.0) * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let c: Vec<u8> = (0..3)
        .map(|k| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8)
        .collect();
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// A cell of the map: the rows whose two map parameters are `(x, y)`.
struct Cell<'a> {
    x: usize,
    y: usize,
    rows: Vec<&'a PointResult>,
}

/// Distinct values of parameter `j` over `rows`, sorted.
fn distinct(rows: &[PointResult], j: usize) -> Vec<f64> {
    let mut v: Vec<f64> = rows.iter().map(|r| r.params[j]).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

fn cells<'a>(rows: &'a [PointResult], (jx, jy): (usize, usize), xs: &[f64], ys: &[f64]) -> Vec<Cell<'a>> {
    let pos = |v: &[f64], x: f64| v.iter().position(|&u| u == x).expect("value from the same rows");
    let mut map: BTreeMap<(usize, usize), Vec<&PointResult>> = BTreeMap::new();
    for r in rows {
        map.entry((pos(xs, r.params[jx]), pos(ys, r.params[jy])))
            .or_default()
            .push(r);
    }
    map.into_iter().map(|((x, y), rows)| Cell { x, y, rows }).collect()
}

/// Layout of a heatmap.
const CELL_MAX: f64 = 36.0;
const LEFT: f64 = 90.0;
const TOP: f64 = 50.0;
const LEGEND_W: f64 = 250.0;

/// Which map to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapKind {
    /// The best outcome class in each cell, and how many of its points passed.
    Feasibility,
    /// The smallest cost of a verified plan in each cell.
    Cost,
}

/// One heatmap as a standalone SVG. `names` are the two axes' paths,
/// `axes` their indices into each row's parameters.
pub fn heatmap_svg(
    title: &str,
    rows: &[PointResult],
    axes: (usize, usize),
    names: (&str, &str),
    kind: MapKind,
) -> String {
    let (xs, ys) = (distinct(rows, axes.0), distinct(rows, axes.1));
    let cell = (480.0 / xs.len().max(1) as f64)
        .min(CELL_MAX)
        .min(360.0 / ys.len().max(1) as f64)
        .max(4.0);
    let (w, h) = (cell * xs.len() as f64, cell * ys.len() as f64);
    let width = LEFT + w + 20.0 + LEGEND_W;
    let height = TOP + h + 70.0;
    let mut s = open(
        width,
        height,
        &format!(
            "sweep-map {}",
            if kind == MapKind::Cost { "cost" } else { "feasibility" }
        ),
        "",
    );
    let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"24\" font-size=\"15\">{}</text>",
        n(LEFT),
        esc(title)
    );
    let costs: Vec<f64> = rows
        .iter()
        .filter(|r| class_of(r) == 0)
        .filter_map(|r| r.cost)
        .collect();
    let (lo, hi) = costs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &c| (a.min(c), b.max(c)));
    for c in cells(rows, axes, &xs, &ys) {
        let (px, py) = (LEFT + c.x as f64 * cell, TOP + h - (c.y + 1) as f64 * cell);
        let best = c.rows.iter().map(|r| class_of(r)).min().expect("a cell has rows");
        let passed = c.rows.iter().filter(|r| class_of(r) == 0).count();
        let min_cost = c
            .rows
            .iter()
            .filter(|r| class_of(r) == 0)
            .filter_map(|r| r.cost)
            .fold(f64::INFINITY, f64::min);
        let (fill, label) = match kind {
            MapKind::Feasibility => (
                CLASSES[best].1.to_string(),
                format!("{}; {passed} of {} verified", CLASSES[best].0, c.rows.len()),
            ),
            MapKind::Cost if min_cost.is_finite() => {
                let t = if hi > lo { (min_cost - lo) / (hi - lo) } else { 0.5 };
                (ramp(t), format!("min cost {min_cost:.2}"))
            }
            MapKind::Cost => ("#eeeeee".to_string(), CLASSES[best].0.to_string()),
        };
        let _ = writeln!(
            s,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{fill}\" stroke=\"white\" stroke-width=\"0.5\">\
             <title>{} = {}, {} = {}: {}</title></rect>",
            n(px),
            n(py),
            n(cell),
            n(cell),
            esc(names.0),
            xs[c.x],
            esc(names.1),
            ys[c.y],
            esc(&label)
        );
    }
    axis_ticks(&mut s, &xs, &ys, cell, h, names);
    legend(&mut s, kind, LEFT + w + 20.0, (lo, hi));
    s.push_str("</svg>\n");
    s
}

/// Tick labels (at most about 8 per axis) and the axis names.
fn axis_ticks(s: &mut String, xs: &[f64], ys: &[f64], cell: f64, h: f64, names: (&str, &str)) {
    let every = |len: usize| len.div_ceil(8).max(1);
    for (i, x) in xs.iter().enumerate().step_by(every(xs.len())) {
        let px = LEFT + (i as f64 + 0.5) * cell;
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"middle\">{}</text>",
            n(px),
            n(TOP + h + 14.0),
            tick(*x)
        );
    }
    for (i, y) in ys.iter().enumerate().step_by(every(ys.len())) {
        let py = TOP + h - (i as f64 + 0.5) * cell + 3.0;
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"end\">{}</text>",
            n(LEFT - 6.0),
            n(py),
            tick(*y)
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\">{}</text>",
        n(LEFT + xs.len() as f64 * cell / 2.0),
        n(TOP + h + 34.0),
        esc(names.0)
    );
    let _ = writeln!(
        s,
        "<text x=\"14\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\" transform=\"rotate(-90 14 {})\">{}</text>",
        n(TOP + h / 2.0),
        n(TOP + h / 2.0),
        esc(names.1)
    );
}

/// A tick label: up to 4 significant digits, no trailing zeros.
fn tick(x: f64) -> String {
    let s = format!("{:.4}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

fn legend(s: &mut String, kind: MapKind, x: f64, (lo, hi): (f64, f64)) {
    match kind {
        MapKind::Feasibility => {
            for (i, (name, color)) in CLASSES.iter().enumerate() {
                let y = TOP + 20.0 * i as f64;
                let _ = writeln!(
                    s,
                    "<rect x=\"{}\" y=\"{}\" width=\"14\" height=\"14\" fill=\"{color}\"/>",
                    n(x),
                    n(y)
                );
                let _ = writeln!(
                    s,
                    "<text x=\"{}\" y=\"{}\" font-size=\"11\">{}</text>",
                    n(x + 20.0),
                    n(y + 11.0),
                    esc(name)
                );
            }
        }
        MapKind::Cost => {
            for i in 0..=10 {
                let y = TOP + 12.0 * i as f64;
                let t = 1.0 - i as f64 / 10.0;
                let _ = writeln!(
                    s,
                    "<rect x=\"{}\" y=\"{}\" width=\"14\" height=\"12\" fill=\"{}\"/>",
                    n(x),
                    n(y),
                    ramp(t)
                );
            }
            let label = |v: f64| if v.is_finite() { format!("{v:.2}") } else { "–".into() };
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" font-size=\"11\">{} (highest)</text>",
                n(x + 20.0),
                n(TOP + 10.0),
                label(hi)
            );
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" font-size=\"11\">{} (lowest)</text>",
                n(x + 20.0),
                n(TOP + 130.0),
                label(lo)
            );
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" font-size=\"11\">cost (31) of verified plans;</text>",
                n(x),
                n(TOP + 156.0)
            );
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" font-size=\"11\">grey: none verified</text>",
                n(x),
                n(TOP + 170.0)
            );
        }
    }
}

/// The HTML page: title, counts per status, both maps and the CSV table's
/// first rows.
pub fn map_html(title: &str, feasibility_svg: &str, cost_svg: &str, rows: &[PointResult], csv: &str) -> String {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for r in rows {
        *counts.entry(r.status.name()).or_default() += 1;
    }
    let verified = rows.iter().filter(|r| class_of(r) == 0).count();
    let summary: Vec<String> = counts.iter().map(|(k, v)| format!("{k}: {v}")).collect();
    let mut table = String::from("<table>\n");
    for (i, line) in csv.lines().take(201).enumerate() {
        let tag = if i == 0 { "th" } else { "td" };
        let cells: String = split_csv_line(line)
            .iter()
            .map(|c| format!("<{tag}>{}</{tag}>", esc(c)))
            .collect();
        let _ = writeln!(table, "<tr>{cells}</tr>");
    }
    table.push_str("</table>\n");
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{t}</title>\n<style>\
         body{{font-family:DejaVu Sans,sans-serif;margin:1.5em}} table{{border-collapse:collapse;font-size:12px}} \
         td,th{{border:1px solid #ccc;padding:2px 6px}} .maps{{display:flex;flex-wrap:wrap;gap:1em}}</style>\n</head>\n<body>\n\
         <h1>{t}</h1>\n<p>{n} points; {verified} verified; {s}.</p>\n<div class=\"maps\">\n{f}\n{c}\n</div>\n\
         <h2>Results (first 200 rows; all in results.csv and results.parquet)</h2>\n{table}</body>\n</html>\n",
        t = esc(title),
        n = rows.len(),
        s = esc(&summary.join(", ")),
        f = inline(feasibility_svg),
        c = inline(cost_svg),
    )
}

/// Split one CSV line written by [`super::table::Table::to_csv`] into cells.
fn split_csv_line(line: &str) -> Vec<String> {
    let mut cells = vec![String::new()];
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                cells.last_mut().expect("non-empty").push('"');
            }
            ('"', _) => quoted = !quoted,
            (',', false) => cells.push(String::new()),
            (c, _) => cells.last_mut().expect("non-empty").push(c),
        }
    }
    cells
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(index: usize, x: f64, y: f64, status: PointStatus, passed: Option<bool>, cost: Option<f64>) -> PointResult {
        PointResult {
            index,
            params: vec![x, y],
            status,
            feasible: status == PointStatus::Planned,
            cost,
            passed,
            reached: passed,
            final_position_error_m: None,
            final_angle_error_deg: None,
            modes: String::new(),
            failure: "a, \"quoted\" cause".into(),
            furthest_time_s: None,
            plan_time_s: 0.0,
            verify_time_s: 0.0,
        }
    }

    #[test]
    fn one_cell_per_value_pair_coloured_by_class() {
        let rows = vec![
            row(0, 0.0, 0.0, PointStatus::Planned, Some(true), Some(90.0)),
            row(1, 0.0, 1.0, PointStatus::Planned, Some(false), Some(80.0)),
            row(2, 1.0, 0.0, PointStatus::Infeasible, None, None),
            row(3, 1.0, 1.0, PointStatus::TimedOut, None, None),
        ];
        let svg = heatmap_svg("t", &rows, (0, 1), ("a", "b"), MapKind::Feasibility);
        assert_eq!(
            svg.matches("<rect x=").count(),
            4 + CLASSES.len(),
            "4 cells and the legend"
        );
        for (_, color) in CLASSES {
            assert_eq!(svg.matches(&format!("fill=\"{color}\" stroke")).count(), 1, "{color}");
        }
        let cost = heatmap_svg("t", &rows, (0, 1), ("a", "b"), MapKind::Cost);
        assert!(
            cost.contains("min cost 90.00"),
            "only the verified plan's cost is drawn"
        );
        assert!(!cost.contains("min cost 80.00"));
    }

    #[test]
    fn csv_cells_split_back() {
        assert_eq!(split_csv_line("1,\"a, \"\"b\"\"\",,x"), vec!["1", "a, \"b\"", "", "x"]);
    }

    #[test]
    fn ramp_ends() {
        assert_eq!(ramp(0.0), "#440154");
        assert_eq!(ramp(1.0), "#fde725");
    }
}
