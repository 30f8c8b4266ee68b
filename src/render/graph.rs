//! `graph.svg` and `graph.dot`: the contact-mode transition graph (the
//! paper's Fig. 10) from the plan's search report, the chosen sequence
//! highlighted. Without a search report (`plan --sequence`) the graph is the
//! plan's own chain of segments.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write;

use wholearm_formats::plan::Plan;

use wholearm_formats::mode::ModeLabel;
use wholearm_formats::search::{NodeMode, SearchReport};
use wholearm_planner::model::Model;

use super::scene::label_links;
use super::svg::{esc, n, open};

/// A subgoal.
struct Node {
    id: usize,
    grasp: usize,
    t_s: f64,
    mode: NodeMode,
    contacts: Vec<String>,
    parent: Option<usize>,
    cost: f64,
    /// Object pose `(x, z, φ rad)` of the subgoal, when the search ran off the straight path.
    pose: Option<[f64; 3]>,
}

/// A segment between subgoals.
struct Edge {
    from: usize,
    to: usize,
    order: usize,
    new_contact: bool,
}

/// The graph ready to be drawn.
pub struct Graph {
    nodes: Vec<Node>,
    edges: Vec<Edge>,
    chosen_nodes: BTreeSet<usize>,
    chosen_edges: BTreeSet<(usize, usize)>,
    /// Complete sequences: label, cost, chosen.
    sequences: Vec<(String, f64, bool)>,
    duration_s: f64,
    from_search: bool,
}

impl Graph {
    /// The graph of `search`, or of the plan's segments when there is none.
    pub fn new(plan: &Plan, search: Option<&SearchReport>) -> Graph {
        let duration_s = plan.scenario.task.duration_s;
        let Some(search) = search else {
            return Self::from_segments(plan);
        };
        let nodes: Vec<Node> = search
            .graph
            .nodes
            .iter()
            .map(|g| Node {
                id: g.id,
                grasp: g.grasp,
                t_s: g.t_s,
                mode: g.mode.clone(),
                contacts: g.contacts.clone(),
                parent: g.parent,
                cost: g.cost,
                pose: g.pose,
            })
            .collect();
        let edges = search
            .graph
            .edges
            .iter()
            .map(|e| Edge {
                from: e.from,
                to: e.to,
                order: e.order,
                new_contact: e.new_contact,
            })
            .collect();
        let mut chosen_nodes = BTreeSet::new();
        let mut chosen_edges = BTreeSet::new();
        if let Some(seq) = search.chosen.and_then(|i| search.sequences.get(i)) {
            chosen_nodes.extend(seq.nodes.iter().copied());
            chosen_edges.extend(seq.nodes.windows(2).map(|w| (w[0], w[1])));
        }
        let sequences = search
            .sequences
            .iter()
            .enumerate()
            .map(|(i, s)| (join_modes(&s.modes), s.cost, search.chosen == Some(i)))
            .collect();
        Graph {
            nodes,
            edges,
            chosen_nodes,
            chosen_edges,
            sequences,
            duration_s,
            from_search: true,
        }
    }

    fn from_segments(plan: &Plan) -> Graph {
        let model = Model::new(&plan.scenario);
        let contacts_of = |mode: &ModeLabel| -> Vec<String> {
            label_links(&model, mode)
                .into_iter()
                .map(|(f, l, _)| format!("{}.{}", f + 1, l + 1))
                .collect()
        };
        let first = plan.segments.first().map_or_else(ModeLabel::new, |s| s.mode.clone());
        let mut nodes = vec![Node {
            id: 0,
            grasp: 0,
            t_s: 0.0,
            mode: NodeMode::Start,
            contacts: contacts_of(&first),
            parent: None,
            cost: 0.0,
            pose: None,
        }];
        let mut edges = Vec::new();
        for (i, s) in plan.segments.iter().enumerate() {
            nodes.push(Node {
                id: i + 1,
                grasp: 0,
                t_s: s.t1_s,
                mode: NodeMode::Mode(s.mode.clone()),
                contacts: contacts_of(&s.mode),
                parent: Some(i),
                cost: f64::NAN,
                pose: None,
            });
            edges.push(Edge {
                from: i,
                to: i + 1,
                order: i + 1,
                new_contact: false,
            });
        }
        let modes: Vec<ModeLabel> = plan.segments.iter().map(|s| s.mode.clone()).collect();
        let label = join_modes(&modes);
        Graph {
            chosen_nodes: nodes.iter().map(|n| n.id).collect(),
            chosen_edges: edges.iter().map(|e| (e.from, e.to)).collect(),
            nodes,
            edges,
            sequences: vec![(label, plan.cost.value, true)],
            duration_s: plan.scenario.task.duration_s,
            from_search: false,
        }
    }

    fn node_label(&self, node: &Node) -> String {
        let label = match &node.mode {
            NodeMode::Start => format!("grasp {} · 0 s", node.grasp + 1),
            NodeMode::Mode(m) => format!("{m} · {:.3} s", node.t_s),
        };
        label + &pose_text(node.pose, " @ ")
    }

    /// Rows of a tidy tree layout: leaves get successive rows, a parent the
    /// middle of its children's; an extra half row between grasps' trees.
    fn rows(&self) -> (BTreeMap<usize, f64>, f64) {
        let mut children: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for node in &self.nodes {
            if let Some(p) = node.parent {
                children.entry(p).or_default().push(node.id);
            }
        }
        for c in children.values_mut() {
            c.sort_by(|a, b| {
                let (na, nb) = (self.node(*a), self.node(*b));
                na.map(|x| x.t_s)
                    .partial_cmp(&nb.map(|x| x.t_s))
                    .unwrap_or(std::cmp::Ordering::Equal)
                    .then(a.cmp(b))
            });
        }
        let mut rows = BTreeMap::new();
        let mut next = 0.0;
        let roots: Vec<usize> = self.nodes.iter().filter(|n| n.parent.is_none()).map(|n| n.id).collect();
        for (k, &r) in roots.iter().enumerate() {
            if k > 0 {
                next += 0.5;
            }
            place(r, &children, &mut rows, &mut next);
        }
        // Orphans (a parent missing from the file) get their own rows.
        for node in &self.nodes {
            if !rows.contains_key(&node.id) {
                place(node.id, &children, &mut rows, &mut next);
            }
        }
        (rows, next)
    }

    /// Segments from the root to node `id`.
    fn depth(&self, id: usize) -> usize {
        let mut d = 0;
        let mut cur = self.node(id).and_then(|n| n.parent);
        while let Some(p) = cur {
            d += 1;
            if d > self.nodes.len() {
                break; // a malformed cycle
            }
            cur = self.node(p).and_then(|n| n.parent);
        }
        d
    }

    fn node(&self, id: usize) -> Option<&Node> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// The SVG picture: a header with the complete sequences, the time axis,
    /// the edges under the nodes, and a legend line.
    pub fn svg(&self, title: &str) -> String {
        let layout = Layout::new(self);
        let mut s = open(layout.width(), layout.height(), "graph", "");
        let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
        self.svg_header(&mut s, title);
        self.svg_axis(&mut s, &layout);
        for e in &self.edges {
            self.svg_edge(&mut s, &layout, e);
        }
        for node in &self.nodes {
            self.svg_node(&mut s, &layout, node);
        }
        let _ = writeln!(
            s,
            "<text x=\"12\" y=\"{}\" font-size=\"11\" fill=\"#555\">node: mode of the segment reaching it · time; edge: \
             switching order (dashed: a new whole-arm contact, +link); double ring: goal; left: the root of each initial grasp</text>",
            n(layout.height() - 8.0)
        );
        s.push_str("</svg>\n");
        s
    }

    /// The title line and one line per complete sequence (at most
    /// [`SEQUENCE_LINES`] distinct rows).
    fn svg_header(&self, s: &mut String, title: &str) {
        let _ = writeln!(
            s,
            "<text x=\"12\" y=\"22\" font-size=\"16\" font-weight=\"bold\">{} — contact-mode transition graph \
             ({} subgoals, {} segments{})</text>",
            esc(title),
            self.nodes.len(),
            self.edges.len(),
            if self.from_search {
                ""
            } else {
                "; the plan's own segments, no search report"
            }
        );
        for (i, (label, cost, chosen)) in self.sequences.iter().enumerate() {
            let _ = writeln!(
                s,
                "<text class=\"sequence{}\" x=\"12\" y=\"{}\" font-size=\"12\" fill=\"{}\">sequence {}: {}, cost {:.2} \
                 N²m²s{}</text>",
                if *chosen { " chosen" } else { "" },
                n(SEQUENCE_Y + SEQUENCE_DY * i.min(SEQUENCE_LINES - 1) as f64),
                if *chosen { CHOSEN } else { "#333" },
                i + 1,
                esc(label),
                cost,
                if *chosen { " (chosen, in red)" } else { "" }
            );
        }
    }

    /// The time axis under the graph, a tick every [`TICK_S`].
    fn svg_axis(&self, s: &mut String, layout: &Layout) {
        let axis_y = layout.axis_y();
        let _ = writeln!(
            s,
            "<g class=\"axis\" font-size=\"11\"><line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#555\"/>",
            n(LEFT),
            n(axis_y),
            n(LEFT + PLOT_W),
            n(axis_y)
        );
        let ticks = (self.duration_s / TICK_S).round().max(1.0) as usize;
        for k in 0..=ticks {
            let t = self.duration_s * k as f64 / ticks as f64;
            let x = layout.x_of(t);
            let _ = writeln!(
                s,
                "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#eee\"/><text x=\"{}\" y=\"{}\" \
                 text-anchor=\"middle\">{:.2}</text>",
                n(x),
                n(TOP),
                n(x),
                n(axis_y),
                n(x),
                n(axis_y + 14.0),
                t
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">time of the subgoal, s</text></g>",
            n(LEFT + 0.5 * PLOT_W),
            n(axis_y + 30.0)
        );
    }

    /// One edge: a curve from subgoal to subgoal, its switching order in a
    /// circle at the middle, and the new contacts under it.
    fn svg_edge(&self, s: &mut String, layout: &Layout, e: &Edge) {
        let (x0, y0, x1, y1) = (
            layout.x_of(self.node(e.from).map_or(0.0, |n| n.t_s)),
            layout.y_of(e.from),
            layout.x_of(self.node(e.to).map_or(0.0, |n| n.t_s)),
            layout.y_of(e.to),
        );
        let chosen = self.chosen_edges.contains(&(e.from, e.to));
        let xm = 0.5 * (x0 + x1);
        let _ = writeln!(
            s,
            "<g class=\"graph-edge{}\" data-from=\"{}\" data-to=\"{}\" data-order=\"{}\"><path d=\"M{} {} C{} {} {} \
             {} {} {}\" fill=\"none\" stroke=\"{}\" stroke-width=\"{}\"{}/>",
            if chosen { " chosen" } else { "" },
            e.from,
            e.to,
            e.order,
            n(x0),
            n(y0),
            n(xm),
            n(y0),
            n(xm),
            n(y1),
            n(x1),
            n(y1),
            if chosen { CHOSEN } else { "#9e9e9e" },
            if chosen { 3 } else { 1 },
            if e.new_contact { " stroke-dasharray=\"5 3\"" } else { "" }
        );
        let (ex, ey) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let color = if chosen { CHOSEN } else { "#757575" };
        let _ = writeln!(
            s,
            "<circle cx=\"{}\" cy=\"{}\" r=\"6.5\" fill=\"white\" stroke=\"{color}\" stroke-width=\"1\"/>\
             <text x=\"{}\" y=\"{}\" font-size=\"9\" text-anchor=\"middle\" fill=\"{color}\">{}</text>",
            n(ex),
            n(ey),
            n(ex),
            n(ey + 3.2),
            e.order
        );
        if e.new_contact {
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\" font-size=\"9\" text-anchor=\"middle\" fill=\"{color}\">{}</text>",
                n(ex),
                n(ey + 16.0),
                esc(&format!("+{}", self.added_contacts(e).join(",")))
            );
        }
        s.push_str("</g>\n");
    }

    /// Contacts at the end of `e` that its start lacks.
    fn added_contacts(&self, e: &Edge) -> Vec<String> {
        match (self.node(e.from), self.node(e.to)) {
            (Some(a), Some(b)) => b.contacts.iter().filter(|c| !a.contacts.contains(c)).cloned().collect(),
            _ => Vec::new(),
        }
    }

    /// One subgoal: a dot (ringed at the goal) and its label, roots on their
    /// left, others above or below alternating with depth so that short
    /// segments stay legible.
    fn svg_node(&self, s: &mut String, layout: &Layout, node: &Node) {
        let (x, y) = (layout.x_of(node.t_s), layout.y_of(node.id));
        let chosen = self.chosen_nodes.contains(&node.id);
        let goal = (node.t_s - self.duration_s).abs() < SAME_TIME_S;
        let mode = esc(&node.mode.to_string());
        let _ = writeln!(
            s,
            "<g class=\"graph-node{}\" id=\"node-{}\" data-t-s=\"{}\" data-mode=\"{mode}\"><title>node {}: {mode} at {:.3} \
             s, contacts {}, cost {:.3}</title>",
            if chosen { " chosen" } else { "" },
            node.id,
            node.t_s,
            node.id,
            node.t_s,
            esc(&node.contacts.join(" ")),
            node.cost
        );
        let stroke = if chosen { CHOSEN } else { "#333" };
        if goal {
            let _ = writeln!(
                s,
                "<circle cx=\"{}\" cy=\"{}\" r=\"9\" fill=\"none\" stroke=\"{stroke}\" stroke-width=\"1.5\"/>",
                n(x),
                n(y)
            );
        }
        let _ = writeln!(
            s,
            "<circle cx=\"{}\" cy=\"{}\" r=\"5.5\" fill=\"{}\" stroke=\"{stroke}\" stroke-width=\"1.5\"/>",
            n(x),
            n(y),
            if chosen { CHOSEN } else { "white" }
        );
        let (lx, ly, anchor) = if node.parent.is_none() {
            (x - 10.0, y + 4.0, "end")
        } else if self.depth(node.id).is_multiple_of(2) {
            (x - 4.0, y - 10.0, "start")
        } else {
            (x - 4.0, y + 19.0, "start")
        };
        let _ = writeln!(
            s,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\" font-size=\"11\" fill=\"{}\" stroke=\"white\" \
             stroke-width=\"3\" paint-order=\"stroke\">{}</text></g>",
            n(lx),
            n(ly),
            if chosen { CHOSEN } else { "#222" },
            esc(&self.node_label(node))
        );
    }

    /// The same graph for Graphviz (`dot -Tsvg graph.dot`).
    pub fn dot(&self, title: &str) -> String {
        let q = |s: &str| s.replace('\\', "\\\\").replace('"', "\\\"");
        let mut s = String::new();
        let _ = writeln!(s, "// {} — contact-mode transition graph", q(title));
        let _ = writeln!(s, "digraph contact_modes {{");
        let _ = writeln!(s, "  rankdir=LR;");
        let _ = writeln!(s, "  label=\"{}\";", q(title));
        let _ = writeln!(
            s,
            "  node [shape=box, style=rounded, fontname=\"DejaVu Sans\", fontsize=10];"
        );
        let _ = writeln!(s, "  edge [fontname=\"DejaVu Sans\", fontsize=9];");
        let mut grasps: BTreeMap<usize, Vec<&Node>> = BTreeMap::new();
        for node in &self.nodes {
            grasps.entry(node.grasp).or_default().push(node);
        }
        for (g, nodes) in grasps {
            let _ = writeln!(s, "  subgraph cluster_grasp{g} {{");
            let _ = writeln!(s, "    label=\"grasp {}\";", g + 1);
            for node in nodes {
                let chosen = self.chosen_nodes.contains(&node.id);
                let _ = writeln!(
                    s,
                    "    n{} [label=\"{}\\nt = {:.3} s{}\\ncontacts {}\"{}];",
                    node.id,
                    q(&node.mode.to_string()),
                    node.t_s,
                    pose_text(node.pose, "\\n"),
                    q(&node.contacts.join(" ")),
                    if chosen {
                        ", color=red, penwidth=2.5, fontcolor=red"
                    } else {
                        ""
                    }
                );
            }
            let _ = writeln!(s, "  }}");
        }
        for e in &self.edges {
            let chosen = self.chosen_edges.contains(&(e.from, e.to));
            let _ = writeln!(
                s,
                "  n{} -> n{} [label=\"{}\"{}{}];",
                e.from,
                e.to,
                e.order,
                if chosen {
                    ", color=red, penwidth=2.5, fontcolor=red"
                } else {
                    ""
                },
                if e.new_contact { ", style=dashed" } else { "" }
            );
        }
        let _ = writeln!(s, "}}");
        s
    }
}

/// Colour of the chosen sequence.
const CHOSEN: &str = "#c62828";
/// Height of one row of the tree layout, px.
const ROW_H: f64 = 40.0;
/// Margin left of the time axis (root labels), px.
const LEFT: f64 = 100.0;
/// Margin right of the time axis, px.
const RIGHT: f64 = 110.0;
/// Height of the header above the first row, px.
const TOP: f64 = 86.0;
/// Width of the time axis, px.
const PLOT_W: f64 = 900.0;
/// Space under the rows for the axis and the legend line, px.
const BOTTOM: f64 = 60.0;
/// Baseline of the first sequence line, px, and the step between lines.
const SEQUENCE_Y: f64 = 42.0;
/// Step between sequence lines, px.
const SEQUENCE_DY: f64 = 15.0;
/// Rows of sequence lines in the header.
const SEQUENCE_LINES: usize = 3;
/// Spacing of the time axis's ticks, s.
const TICK_S: f64 = 0.25;
/// Subgoal times closer than this are the same (the goal), s.
const SAME_TIME_S: f64 = 1e-9;

/// Where the graph's rows and times are drawn.
struct Layout {
    rows: BTreeMap<usize, f64>,
    n_rows: f64,
    duration_s: f64,
}

impl Layout {
    fn new(graph: &Graph) -> Layout {
        let (rows, n_rows) = graph.rows();
        Layout {
            rows,
            n_rows: n_rows.max(1.0),
            duration_s: graph.duration_s,
        }
    }

    fn width(&self) -> f64 {
        LEFT + PLOT_W + RIGHT
    }

    fn height(&self) -> f64 {
        TOP + self.n_rows * ROW_H + BOTTOM
    }

    fn axis_y(&self) -> f64 {
        TOP + self.n_rows * ROW_H + 10.0
    }

    fn x_of(&self, t: f64) -> f64 {
        LEFT + PLOT_W * (t / self.duration_s).clamp(0.0, 1.0)
    }

    fn y_of(&self, id: usize) -> f64 {
        TOP + self.rows.get(&id).copied().unwrap_or(0.0) * ROW_H + 0.5 * ROW_H
    }
}

fn place(id: usize, children: &BTreeMap<usize, Vec<usize>>, rows: &mut BTreeMap<usize, f64>, next: &mut f64) -> f64 {
    if rows.contains_key(&id) {
        return rows[&id];
    }
    let row = match children.get(&id) {
        Some(kids) if !kids.is_empty() => {
            // Mark as visiting so a malformed cycle cannot recurse forever.
            rows.insert(id, *next);
            let ys: Vec<f64> = kids.iter().map(|&k| place(k, children, rows, next)).collect();
            0.5 * (ys[0] + ys[ys.len() - 1])
        }
        _ => {
            let r = *next;
            *next += 1.0;
            r
        }
    };
    rows.insert(id, row);
    row
}

/// A subgoal's pose as `(x, z) m, φ°` after `sep`; empty without one.
fn pose_text(pose: Option<[f64; 3]>, sep: &str) -> String {
    pose.map_or(String::new(), |[x, z, phi]| {
        format!("{sep}({x:.3}, {z:.3}) m, {:.1}°", phi.to_degrees())
    })
}

/// Mode labels joined by arrows: `R1R2 → S1R2`.
fn join_modes(modes: &[ModeLabel]) -> String {
    modes.iter().map(ModeLabel::to_string).collect::<Vec<_>>().join(" → ")
}
