//! `graph.svg` and `graph.dot`: the contact-mode transition graph (the
//! paper's Fig. 10) from the plan's search report, the search's chosen
//! sequence highlighted in red. When refinement ran (`search.refinement`),
//! the plan the file holds is the refined one, whose subgoals need not be
//! nodes of the graph: it is drawn in blue as a row of its own under the
//! search's tree (classes `refined-row`, `refined-node`, `refined-edge`) and
//! named in the header. Without a search report (`plan --sequence`) the
//! graph is the plan's own chain of segments.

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

/// The refined plan, when refinement ran after the search: the plan the file
/// holds, whose subgoals need not be nodes of the search's graph.
struct Refined {
    /// Rank (0-based) of its initial grasp.
    grasp: usize,
    /// Its segments: mode, start and end time, s.
    segments: Vec<(ModeLabel, f64, f64)>,
    /// Cost (31) of the search's choice and of the refined plan.
    cost_before: f64,
    cost_after: f64,
    /// Candidate sequences the refinement ran.
    evaluations: usize,
}

/// The graph ready to be drawn.
pub struct Graph {
    nodes: Vec<Node>,
    edges: Vec<Edge>,
    chosen_nodes: BTreeSet<usize>,
    chosen_edges: BTreeSet<(usize, usize)>,
    /// Complete sequences: label, cost, chosen.
    sequences: Vec<(String, f64, bool)>,
    /// The refined plan, drawn as a row of its own under the search's tree.
    refined: Option<Refined>,
    /// The unit of the costs (31) shown.
    cost_unit: &'static str,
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
        let refined = search.refinement.as_ref().map(|r| Refined {
            grasp: r.grasp,
            segments: plan.segments.iter().map(|s| (s.mode.clone(), s.t0_s, s.t1_s)).collect(),
            cost_before: r.cost_before,
            cost_after: r.cost_after,
            evaluations: r.evaluations,
        });
        Graph {
            nodes,
            edges,
            chosen_nodes,
            chosen_edges,
            sequences,
            refined,
            cost_unit: crate::explain::cost_unit(plan.cost.kind),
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
            refined: None,
            cost_unit: crate::explain::cost_unit(plan.cost.kind),
            duration_s: plan.scenario.task.duration_s,
            from_search: false,
        }
    }

    fn node_label(&self, node: &Node) -> String {
        let label = match &node.mode {
            NodeMode::Start => format!("grasp {} · 0 s", node.grasp),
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
    /// the edges under the nodes, and a legend. Every text is placed where
    /// its estimated box ([`TextBox`]) overlaps no other text or dot; when
    /// some label finds no free place the rows are drawn taller and the
    /// layout is redone (at most [`RELAYOUTS`] times).
    pub fn svg(&self, title: &str) -> String {
        let mut row_h = ROW_H;
        let mut drawing = self.draw(title, row_h);
        for _ in 0..RELAYOUTS {
            if drawing.crowded == 0 {
                break;
            }
            row_h *= 1.3;
            drawing = self.draw(title, row_h);
        }
        drawing.svg
    }

    /// One layout with rows `row_h` px apart.
    fn draw(&self, title: &str, row_h: f64) -> Drawing {
        let mut texts = Placer::default();
        let header_lines = self.sequences.len().max(1) + usize::from(self.refined.is_some());
        let top = SEQUENCE_Y + SEQUENCE_DY * header_lines as f64 + 16.0;
        let layout = Layout::new(self, top, row_h);
        let mut body = String::new();
        self.svg_header(&mut body, &mut texts, title);
        self.svg_axis(&mut body, &mut texts, &layout);
        // Dots and switching-order circles first: labels are placed around them.
        for node in &self.nodes {
            let (x, y) = (layout.x_of(node.t_s), layout.y_of(node.id));
            texts.add(TextBox::around(x, y, 9.0));
        }
        for e in &self.edges {
            let (ex, ey) = layout.edge_middle(self, e);
            texts.add(TextBox::around(ex, ey, 7.0));
        }
        if let Some(r) = &self.refined {
            texts.add(TextBox::around(layout.x_of(0.0), layout.refined_y(), 9.0));
            for &(_, _, t1) in &r.segments {
                texts.add(TextBox::around(layout.x_of(t1), layout.refined_y(), 9.0));
            }
        }
        for e in &self.edges {
            self.svg_edge(&mut body, &mut texts, &layout, e);
        }
        for node in &self.nodes {
            self.svg_node(&mut body, &mut texts, &layout, node);
        }
        if let Some(r) = &self.refined {
            self.svg_refined(&mut body, &mut texts, &layout, r);
        }
        let legend_y = layout.axis_y() + 48.0;
        for (i, line) in LEGEND.iter().enumerate() {
            let label = Label::new(12.0, legend_y + 14.0 * i as f64, 11.0, Anchor::Start, line);
            texts.add(label.bbox());
            let _ = writeln!(body, "{}", label.svg("fill=\"#555\""));
        }
        let width = (LEFT + PLOT_W + RIGHT).max(texts.right() + 8.0);
        let height = legend_y + 14.0 * (LEGEND.len() - 1) as f64 + 10.0;
        let mut s = open(width, height, "graph", "");
        let _ = writeln!(s, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
        s.push_str(&body);
        s.push_str("</svg>\n");
        Drawing {
            svg: s,
            crowded: texts.crowded,
        }
    }

    /// The title line and one line per complete sequence, numbered as in
    /// the plan file (0-based).
    fn svg_header(&self, s: &mut String, texts: &mut Placer, title: &str) {
        let head = format!(
            "{} — contact-mode transition graph ({} subgoals, {} segments{})",
            title,
            self.nodes.len(),
            self.edges.len(),
            if self.from_search {
                ""
            } else {
                "; the plan's own segments, no search report"
            }
        );
        let label = Label::new(12.0, 22.0, 16.0, Anchor::Start, &head).bold();
        texts.add(label.bbox());
        let _ = writeln!(s, "{}", label.svg(""));
        for (i, (modes, cost, chosen)) in self.sequences.iter().enumerate() {
            let note = match (chosen, self.refined.is_some()) {
                (false, _) => "",
                (true, false) => " (chosen, in red: the plan)",
                (true, true) => " (the search's choice, in red; refined below)",
            };
            let line = format!("sequence {i}: {modes}, cost {cost:.2} {}{note}", self.cost_unit);
            let label = Label::new(12.0, SEQUENCE_Y + SEQUENCE_DY * i as f64, 12.0, Anchor::Start, &line);
            texts.add(label.bbox());
            let _ = writeln!(
                s,
                "{}",
                label.svg(&format!(
                    "class=\"sequence{}\" fill=\"{}\"",
                    if *chosen { " chosen" } else { "" },
                    if *chosen { CHOSEN } else { "#333" }
                ))
            );
        }
        if let Some(r) = &self.refined {
            self.svg_refined_header(s, texts, r);
        }
    }

    /// The header line of the refined plan, under the sequences' lines.
    fn svg_refined_header(&self, s: &mut String, texts: &mut Placer, r: &Refined) {
        let modes: Vec<ModeLabel> = r.segments.iter().map(|(m, _, _)| m.clone()).collect();
        let line = format!(
            "refined plan (the plan written): {} from grasp {}, cost {:.2} {} (from {:.2}; {} candidates run), in blue",
            join_modes(&modes),
            r.grasp,
            r.cost_after,
            self.cost_unit,
            r.cost_before,
            r.evaluations
        );
        let y = SEQUENCE_Y + SEQUENCE_DY * self.sequences.len() as f64;
        let label = Label::new(12.0, y, 12.0, Anchor::Start, &line).bold();
        texts.add(label.bbox());
        let _ = writeln!(
            s,
            "{}",
            label.svg(&format!("class=\"sequence refined-plan\" fill=\"{REFINED}\""))
        );
    }

    /// The refined plan's row: a dot at its start and at the end of each of
    /// its segments, joined by thick straight lines, each dot labelled with
    /// the mode of the segment reaching it and its time; `refined plan`
    /// left of the start.
    fn svg_refined(&self, s: &mut String, texts: &mut Placer, layout: &Layout, r: &Refined) {
        let y = layout.refined_y();
        let mut times = vec![0.0];
        times.extend(r.segments.iter().map(|&(_, _, t1)| t1));
        let _ = writeln!(s, "<g class=\"refined-row\" data-grasp=\"{}\">", r.grasp);
        for (k, w) in times.windows(2).enumerate() {
            let _ = writeln!(
                s,
                "<line class=\"refined-edge\" data-segment=\"{k}\" x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" \
                 stroke=\"{REFINED}\" stroke-width=\"3\"/>",
                n(layout.x_of(w[0])),
                n(y),
                n(layout.x_of(w[1])),
                n(y)
            );
        }
        for (k, &t) in times.iter().enumerate() {
            let x = layout.x_of(t);
            let goal = (t - self.duration_s).abs() < SAME_TIME_S;
            let (text, mode) = match k {
                0 => (format!("grasp {}", r.grasp), String::new()),
                _ => {
                    let m = r.segments[k - 1].0.to_string();
                    (format!("{m} · {t:.3} s"), m)
                }
            };
            let _ = writeln!(
                s,
                "<g class=\"refined-node\" data-t-s=\"{t}\" data-mode=\"{}\">{}\
                 <circle cx=\"{}\" cy=\"{}\" r=\"5.5\" fill=\"{REFINED}\" stroke=\"{REFINED}\" stroke-width=\"1.5\"/>",
                esc(&mode),
                if goal {
                    format!(
                        "<circle cx=\"{}\" cy=\"{}\" r=\"9\" fill=\"none\" stroke=\"{REFINED}\" stroke-width=\"1.5\"/>",
                        n(x),
                        n(y)
                    )
                } else {
                    String::new()
                },
                n(x),
                n(y)
            );
            let candidates = [
                (4.0, 21.0, Anchor::End),
                (-4.0, 21.0, Anchor::Start),
                (4.0, -11.0, Anchor::End),
                (-4.0, -11.0, Anchor::Start),
                (4.0, 34.0, Anchor::End),
                (-4.0, 34.0, Anchor::Start),
                (4.0, -24.0, Anchor::End),
                (-4.0, -24.0, Anchor::Start),
                (4.0, 47.0, Anchor::End),
                (-4.0, 47.0, Anchor::Start),
            ];
            let label = texts.place(x, y, 11.0, &text, &candidates);
            let _ = writeln!(
                s,
                "{}</g>",
                label.svg(&format!(
                    "fill=\"{REFINED}\" stroke=\"white\" stroke-width=\"3\" paint-order=\"stroke\""
                ))
            );
        }
        let label = texts.place(layout.x_of(0.0), y, 11.0, "refined plan", &[(-12.0, 4.0, Anchor::End)]);
        let _ = writeln!(
            s,
            "{}</g>",
            label.svg(&format!("fill=\"{REFINED}\" font-weight=\"bold\""))
        );
    }

    /// The time axis under the graph, a tick every [`TICK_S`].
    fn svg_axis(&self, s: &mut String, texts: &mut Placer, layout: &Layout) {
        let axis_y = layout.axis_y();
        let _ = writeln!(
            s,
            "<g class=\"axis\"><line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#555\"/>",
            n(LEFT),
            n(axis_y),
            n(LEFT + PLOT_W),
            n(axis_y)
        );
        let ticks = (self.duration_s / TICK_S).round().max(1.0) as usize;
        for k in 0..=ticks {
            let t = self.duration_s * k as f64 / ticks as f64;
            let x = layout.x_of(t);
            let label = Label::new(x, axis_y + 14.0, 11.0, Anchor::Middle, &format!("{t:.2}"));
            texts.add(label.bbox());
            let _ = writeln!(
                s,
                "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#eee\"/>{}",
                n(x),
                n(layout.top),
                n(x),
                n(axis_y),
                label.svg("")
            );
        }
        let label = Label::new(
            LEFT + 0.5 * PLOT_W,
            axis_y + 30.0,
            11.0,
            Anchor::Middle,
            "time of the subgoal, s",
        );
        texts.add(label.bbox());
        let _ = writeln!(s, "{}</g>", label.svg(""));
    }

    /// One edge: a curve from subgoal to subgoal, its switching order in a
    /// circle at the middle, and the new contacts beside it.
    fn svg_edge(&self, s: &mut String, texts: &mut Placer, layout: &Layout, e: &Edge) {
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
        let (ex, ey) = layout.edge_middle(self, e);
        let color = if chosen { CHOSEN } else { "#757575" };
        // The order's digits are centred in the circle already reserved.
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
            let text = format!("+{}", self.added_contacts(e).join(","));
            let candidates = [(0.0, 18.0, Anchor::Middle), (0.0, -10.0, Anchor::Middle)];
            let label = texts.place(ex, ey, 9.0, &text, &candidates);
            let _ = writeln!(s, "{}", label.svg(&format!("fill=\"{color}\"")));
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

    /// One subgoal: a dot (ringed at the goal) and its label at the first
    /// free place: roots on their left, others above or below (alternating
    /// with depth), then further around.
    fn svg_node(&self, s: &mut String, texts: &mut Placer, layout: &Layout, node: &Node) {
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
        let above = [(-4.0, -11.0, Anchor::Start), (4.0, -11.0, Anchor::End)];
        let below = [(-4.0, 21.0, Anchor::Start), (4.0, 21.0, Anchor::End)];
        let mut candidates = Vec::new();
        if node.parent.is_none() {
            candidates.push((-12.0, 4.0, Anchor::End));
        }
        let (first, second) = if node.parent.is_none() || self.depth(node.id).is_multiple_of(2) {
            (above, below)
        } else {
            (below, above)
        };
        candidates.extend(first);
        candidates.extend(second);
        candidates.extend([(12.0, 4.0, Anchor::Start), (-12.0, 4.0, Anchor::End)]);
        for k in 1..=3 {
            let dy = 13.0 * k as f64;
            candidates.extend([
                (-4.0, -11.0 - dy, Anchor::Start),
                (-4.0, 21.0 + dy, Anchor::Start),
                (4.0, -11.0 - dy, Anchor::End),
                (4.0, 21.0 + dy, Anchor::End),
            ]);
        }
        let label = texts.place(x, y, 11.0, &self.node_label(node), &candidates);
        let _ = writeln!(
            s,
            "{}</g>",
            label.svg(&format!(
                "fill=\"{}\" stroke=\"white\" stroke-width=\"3\" paint-order=\"stroke\"",
                if chosen { CHOSEN } else { "#222" }
            ))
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
            let _ = writeln!(s, "    label=\"grasp {g}\";");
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
        if let Some(r) = &self.refined {
            let modes: Vec<ModeLabel> = r.segments.iter().map(|(m, _, _)| m.clone()).collect();
            let _ = writeln!(s, "  subgraph cluster_refined {{");
            let _ = writeln!(
                s,
                "    label=\"refined plan (the plan written): {}, cost {:.2} (search's choice {:.2})\"; color=blue; fontcolor=blue;",
                q(&join_modes(&modes)),
                r.cost_after,
                r.cost_before
            );
            let _ = writeln!(
                s,
                "    r0 [label=\"grasp {}\\nt = 0 s\", color=blue, fontcolor=blue];",
                r.grasp
            );
            for (k, (m, _, t1)) in r.segments.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "    r{} [label=\"{}\\nt = {t1:.3} s\", color=blue, fontcolor=blue];",
                    k + 1,
                    q(&m.to_string())
                );
            }
            for k in 0..r.segments.len() {
                let _ = writeln!(s, "    r{k} -> r{} [color=blue, penwidth=2.5];", k + 1);
            }
            let _ = writeln!(s, "  }}");
        }
        let _ = writeln!(s, "}}");
        s
    }
}

/// Colour of the chosen sequence.
const CHOSEN: &str = "#c62828";
/// Colour of the refined plan.
const REFINED: &str = "#1565c0";
/// Height of one row of the tree layout before any relayout, px.
const ROW_H: f64 = 40.0;
/// Margin left of the time axis (root labels), px.
const LEFT: f64 = 100.0;
/// Margin right of the time axis (labels of the goal nodes), px.
const RIGHT: f64 = 140.0;
/// Width of the time axis, px.
const PLOT_W: f64 = 900.0;
/// Baseline of the first sequence line, px.
const SEQUENCE_Y: f64 = 42.0;
/// Step between sequence lines, px.
const SEQUENCE_DY: f64 = 15.0;
/// Spacing of the time axis's ticks, s.
const TICK_S: f64 = 0.25;
/// Subgoal times closer than this are the same (the goal), s.
const SAME_TIME_S: f64 = 1e-9;
/// Times the rows are drawn 1.3× taller when some label found no free place.
const RELAYOUTS: usize = 8;
/// Estimated advance of one character, in units of the font size (DejaVu
/// Sans averages about 0.6 em over capitals, digits and punctuation).
const CHAR_EM: f64 = 0.62;
/// Space kept free around each text box, px.
const PAD: f64 = 1.5;
/// The legend under the axis.
const LEGEND: [&str; 2] = [
    "node: mode of the segment reaching it · time; edge: switching order (dashed: a new whole-arm contact, +link)",
    "double ring: goal; left: the root of each initial grasp (numbered from 0, as in the plan file and --grasp)",
];

/// A finished layout and how many labels found no free place.
struct Drawing {
    svg: String,
    crowded: usize,
}

/// Horizontal alignment of a text at its anchor point.
#[derive(Debug, Clone, Copy)]
enum Anchor {
    Start,
    Middle,
    End,
}

/// A text's estimated extent on the picture, px: `[x0, y0, x1, y1]`.
#[derive(Debug, Clone, Copy)]
struct TextBox([f64; 4]);

impl TextBox {
    /// The square of half-side `r` around a point (a dot or circle).
    fn around(x: f64, y: f64, r: f64) -> TextBox {
        TextBox([x - r, y - r, x + r, y + r])
    }

    fn overlaps(&self, o: &TextBox) -> bool {
        let ([a0, b0, a1, b1], [c0, d0, c1, d1]) = (self.0, o.0);
        a0 < c1 + PAD && c0 < a1 + PAD && b0 < d1 + PAD && d0 < b1 + PAD
    }
}

/// One line of text to draw.
struct Label {
    x: f64,
    y: f64,
    size: f64,
    anchor: Anchor,
    bold: bool,
    text: String,
}

impl Label {
    fn new(x: f64, y: f64, size: f64, anchor: Anchor, text: &str) -> Label {
        Label {
            x,
            y,
            size,
            anchor,
            bold: false,
            text: text.to_string(),
        }
    }

    fn bold(self) -> Label {
        Label { bold: true, ..self }
    }

    /// Estimated box: [`CHAR_EM`] (10 % more when bold) per character, from
    /// 0.8 em above the baseline to 0.25 em below.
    fn bbox(&self) -> TextBox {
        let em = if self.bold { 1.1 * CHAR_EM } else { CHAR_EM };
        let w = self.text.chars().count() as f64 * em * self.size;
        let x0 = match self.anchor {
            Anchor::Start => self.x,
            Anchor::Middle => self.x - 0.5 * w,
            Anchor::End => self.x - w,
        };
        TextBox([x0, self.y - 0.8 * self.size, x0 + w, self.y + 0.25 * self.size])
    }

    /// The `<text>` element with `extra` attributes.
    fn svg(&self, extra: &str) -> String {
        let anchor = match self.anchor {
            Anchor::Start => "",
            Anchor::Middle => " text-anchor=\"middle\"",
            Anchor::End => " text-anchor=\"end\"",
        };
        format!(
            "<text x=\"{}\" y=\"{}\" font-size=\"{}\"{anchor}{}{}{}>{}</text>",
            n(self.x),
            n(self.y),
            n(self.size),
            if self.bold { " font-weight=\"bold\"" } else { "" },
            if extra.is_empty() { "" } else { " " },
            extra,
            esc(&self.text)
        )
    }
}

/// The boxes taken so far, and a count of labels that found no free place.
#[derive(Default)]
struct Placer {
    boxes: Vec<TextBox>,
    crowded: usize,
}

impl Placer {
    fn add(&mut self, b: TextBox) {
        self.boxes.push(b);
    }

    fn free(&self, b: &TextBox) -> bool {
        b.0[0] >= 2.0 && self.boxes.iter().all(|o| !b.overlaps(o))
    }

    /// The label `text` at the first of `candidates` (offsets from `(x, y)`
    /// and anchors) whose box is free; the first candidate, counted as
    /// crowded, when none is.
    fn place(&mut self, x: f64, y: f64, size: f64, text: &str, candidates: &[(f64, f64, Anchor)]) -> Label {
        let at = |&(dx, dy, anchor): &(f64, f64, Anchor)| Label::new(x + dx, y + dy, size, anchor, text);
        let label = match candidates.iter().map(at).find(|l| self.free(&l.bbox())) {
            Some(l) => l,
            None => {
                self.crowded += 1;
                at(&candidates[0])
            }
        };
        self.add(label.bbox());
        label
    }

    /// The rightmost extent of any box, px.
    fn right(&self) -> f64 {
        self.boxes.iter().map(|b| b.0[2]).fold(0.0, f64::max)
    }
}

/// Where the graph's rows and times are drawn.
struct Layout {
    rows: BTreeMap<usize, f64>,
    /// Row of the refined plan (below the tree's rows).
    refined_row: f64,
    n_rows: f64,
    duration_s: f64,
    /// Top of the first row, px.
    top: f64,
    /// Height of one row, px.
    row_h: f64,
}

impl Layout {
    /// The refined plan's row, when there is one, goes half a row below
    /// the tree's last and has room for a label under it.
    fn new(graph: &Graph, top: f64, row_h: f64) -> Layout {
        let (rows, n_rows) = graph.rows();
        let refined_row = n_rows.max(1.0) + 0.5;
        Layout {
            rows,
            refined_row,
            n_rows: if graph.refined.is_some() {
                refined_row + 1.5
            } else {
                n_rows.max(1.0)
            },
            duration_s: graph.duration_s,
            top,
            row_h,
        }
    }

    fn axis_y(&self) -> f64 {
        self.top + self.n_rows * self.row_h + 10.0
    }

    fn x_of(&self, t: f64) -> f64 {
        LEFT + PLOT_W * (t / self.duration_s).clamp(0.0, 1.0)
    }

    fn y_of(&self, id: usize) -> f64 {
        self.top + self.rows.get(&id).copied().unwrap_or(0.0) * self.row_h + 0.5 * self.row_h
    }

    /// The y of the refined plan's row, px.
    fn refined_y(&self) -> f64 {
        self.top + self.refined_row * self.row_h + 0.5 * self.row_h
    }

    /// The middle of edge `e`, where its switching order is drawn.
    fn edge_middle(&self, graph: &Graph, e: &Edge) -> (f64, f64) {
        let t = |id: usize| graph.node(id).map_or(0.0, |n| n.t_s);
        (
            0.5 * (self.x_of(t(e.from)) + self.x_of(t(e.to))),
            0.5 * (self.y_of(e.from) + self.y_of(e.to)),
        )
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
