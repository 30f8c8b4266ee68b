//! The plan file's `search` block: what the planner's search produced (the
//! transition graph of the paper's Fig. 10, the complete sequences, the
//! failure table). The verifier ignores it; the renderer draws it.
//!
//! Every struct lists its fields in alphabetical order: that is the order of
//! the keys in the file.

use std::collections::BTreeMap;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::mode::ModeLabel;
use crate::scenario::{CostKind, FieldError, ViaPose};

/// What a subgoal of the graph was reached by: `"start"` in files for a root.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NodeMode {
    /// The root of an initial grasp's tree.
    Start,
    /// The mode of the segment that reached the subgoal.
    Mode(ModeLabel),
}

/// The file's text of [`NodeMode::Start`].
const START: &str = "start";

impl std::fmt::Display for NodeMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NodeMode::Start => f.write_str(START),
            NodeMode::Mode(m) => write!(f, "{m}"),
        }
    }
}

impl Serialize for NodeMode {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for NodeMode {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<NodeMode, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        if text == START {
            return Ok(NodeMode::Start);
        }
        text.parse().map(NodeMode::Mode).map_err(serde::de::Error::custom)
    }
}

/// A subgoal of the graph (a node of Fig. 10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphNode {
    /// Contacts at the subgoal, as `finger.link` (1-based).
    pub contacts: Vec<String>,
    /// Cost (31) accumulated from the root.
    pub cost: f64,
    /// Which initial grasp's tree it belongs to (rank in the family, 0-based).
    pub grasp: usize,
    /// Node id: its index in [`SearchGraph::nodes`].
    pub id: usize,
    /// Mode of the segment that reached it (`"start"` for a root).
    pub mode: NodeMode,
    /// Parent node, `None` for a root.
    pub parent: Option<usize>,
    /// Object pose `(x m, z m, φ rad)` at the subgoal: a subgoal is a
    /// (time, pose) pair. Written when the search ran along a path other
    /// than the straight one (see [`SearchReport::path`]); on the straight
    /// path it is `q̃(t_s)` of the straight line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<[f64; 3]>,
    /// Step index of the subgoal.
    pub step: usize,
    /// Time of the subgoal, s.
    pub t_s: f64,
}

/// A segment of the graph (an edge of Fig. 10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphEdge {
    /// Cost (31) of the segment.
    pub cost: f64,
    /// From node id.
    pub from: usize,
    /// Mode of the segment.
    pub mode: ModeLabel,
    /// Whether a new whole-arm contact was made at its end.
    pub new_contact: bool,
    /// Order of switching: the depth of the segment in its sequence (1 = first).
    pub order: usize,
    /// To node id.
    pub to: usize,
}

/// The contact-mode transition graph.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchGraph {
    /// Segments.
    pub edges: Vec<GraphEdge>,
    /// Subgoals.
    pub nodes: Vec<GraphNode>,
}

/// A complete sequence found by the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FoundSequence {
    /// Cost (31).
    pub cost: f64,
    /// Rank of its initial grasp in the family (0-based).
    pub grasp: usize,
    /// Mode labels of the segments.
    pub modes: Vec<ModeLabel>,
    /// Node ids from the root to the goal.
    pub nodes: Vec<usize>,
    /// Switching times (interior), s.
    pub switching_times_s: Vec<f64>,
}

/// Everything the search produced (the plan file's `search` block).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchReport {
    /// Index in `sequences` of the chosen (minimum-cost) one.
    pub chosen: Option<usize>,
    /// Cost integrand.
    pub cost_kind: CostKind,
    /// Subgoal expansions in all.
    pub expansions: usize,
    /// How many segment tries each cause ended.
    pub failures: BTreeMap<String, usize>,
    /// The furthest time any subgoal reached, s.
    pub furthest_time_s: f64,
    /// The transition graph.
    pub graph: SearchGraph,
    /// Initial grasps tried.
    pub grasps_tried: usize,
    /// The nominal path the graph was grown along, when it is not the
    /// scenario's straight path or when the scenario's own path failed
    /// (absent otherwise, as before paths existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathReport>,
    /// Refinement after the selection (31), when it ran (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refinement: Option<RefinementReport>,
    /// Seed used.
    pub seed: u64,
    /// When the search over the scenario's initial-grasp family
    /// (`planner.grasp_candidates` members) found no complete sequence on
    /// any path, the size of the wider family then searched along the
    /// scenario's own path (absent otherwise, as before it existed). A plan
    /// found there carries that size as its scenario's
    /// `planner.grasp_candidates`, so that its grasp rank reproduces.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub widened_family: Option<usize>,
    /// Segment tries in all.
    pub segment_tries: usize,
    /// The complete sequences, in the order found.
    pub sequences: Vec<FoundSequence>,
}

/// The nominal path of the search (the `search.path` block).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathReport {
    /// Which path the graph below was grown along: 0 the scenario's own
    /// (straight, or through `task.via_poses`), `i ≥ 1` the `i`-th generated one.
    pub attempt: usize,
    /// Paths searched in all (the scenario's own included).
    pub paths_tried: usize,
    /// The via-poses of that path (empty: the straight path).
    pub via_poses: Vec<ViaPose>,
}

/// What refinement after the search did (the `search.refinement` block):
/// the plan file holds the refined sequence; `chosen` still names the
/// search's own pick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefinementReport {
    /// Cost (31) of the refined plan (≤ `cost_before`).
    pub cost_after: f64,
    /// Cost (31) of the search's choice.
    pub cost_before: f64,
    /// Candidate sequences run.
    pub evaluations: usize,
    /// Rank of the refined plan's initial grasp (0-based).
    pub grasp: usize,
    /// Mode labels of the refined plan's segments.
    pub modes: Vec<ModeLabel>,
    /// Its interior switching times, s.
    pub switching_times_s: Vec<f64>,
    /// The via-poses of the refined plan's path, when it has any (moved by
    /// the refinement from those of the search's path).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub via_poses: Vec<ViaPose>,
}

impl SearchReport {
    /// Check the references inside the report: node ids are their indices,
    /// parents, edges and sequences name existing nodes, `chosen` names an
    /// existing sequence, and every label fits the hand
    /// (`links_per_finger[f]` links on finger `f`). Fields are named below
    /// `search`.
    pub fn validate(&self, links_per_finger: &[usize]) -> Result<(), FieldError> {
        let nodes = self.graph.nodes.len();
        let node_ref = |field: &dyn Fn() -> String, id: usize| {
            if id < nodes {
                Ok(())
            } else {
                Err(FieldError::new(
                    field(),
                    format!("no node {id} (the graph has {nodes})"),
                ))
            }
        };
        let label = |field: &dyn Fn() -> String, m: &ModeLabel| {
            m.check(links_per_finger)
                .map_err(|e| FieldError::new(field(), e.to_string()))
        };
        for (i, n) in self.graph.nodes.iter().enumerate() {
            let f = |name: &str| format!("search.graph.nodes[{i}].{name}");
            if n.id != i {
                return Err(FieldError::new(f("id"), format!("is {}, must be its index {i}", n.id)));
            }
            if let Some(p) = n.parent {
                node_ref(&|| f("parent"), p)?;
            }
            if let NodeMode::Mode(m) = &n.mode {
                label(&|| f("mode"), m)?;
            }
        }
        for (i, e) in self.graph.edges.iter().enumerate() {
            let f = |name: &str| format!("search.graph.edges[{i}].{name}");
            node_ref(&|| f("from"), e.from)?;
            node_ref(&|| f("to"), e.to)?;
            label(&|| f("mode"), &e.mode)?;
        }
        for (i, s) in self.sequences.iter().enumerate() {
            for (k, &id) in s.nodes.iter().enumerate() {
                node_ref(&|| format!("search.sequences[{i}].nodes[{k}]"), id)?;
            }
            for (k, m) in s.modes.iter().enumerate() {
                label(&|| format!("search.sequences[{i}].modes[{k}]"), m)?;
            }
        }
        if let Some(c) = self.chosen
            && c >= self.sequences.len()
        {
            return Err(FieldError::new(
                "search.chosen",
                format!("no sequence {c} (the report has {})", self.sequences.len()),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A root and one child reached by `R1R2`, in one complete sequence.
    fn report() -> SearchReport {
        let node = |id, parent, mode| GraphNode {
            contacts: vec!["1.2".into(), "2.2".into()],
            cost: 0.0,
            grasp: 0,
            id,
            mode,
            parent,
            pose: None,
            step: id,
            t_s: 0.001 * id as f64,
        };
        let r1r2: ModeLabel = "R1R2".parse().unwrap();
        SearchReport {
            chosen: Some(0),
            graph: SearchGraph {
                edges: vec![GraphEdge {
                    cost: 1.0,
                    from: 0,
                    mode: r1r2.clone(),
                    new_contact: false,
                    order: 1,
                    to: 1,
                }],
                nodes: vec![
                    node(0, None, NodeMode::Start),
                    node(1, Some(0), NodeMode::Mode(r1r2.clone())),
                ],
            },
            sequences: vec![FoundSequence {
                cost: 1.0,
                grasp: 0,
                modes: vec![r1r2],
                nodes: vec![0, 1],
                switching_times_s: vec![],
            }],
            ..SearchReport::default()
        }
    }

    #[test]
    fn a_consistent_report_validates_and_broken_references_are_named() {
        let lpf = [2, 2];
        assert_eq!(report().validate(&lpf), Ok(()));
        let field = |edit: &dyn Fn(&mut SearchReport)| {
            let mut r = report();
            edit(&mut r);
            r.validate(&lpf).unwrap_err().field
        };
        assert_eq!(field(&|r| r.graph.nodes[1].id = 5), "search.graph.nodes[1].id");
        assert_eq!(
            field(&|r| r.graph.nodes[1].parent = Some(9)),
            "search.graph.nodes[1].parent"
        );
        assert_eq!(field(&|r| r.graph.edges[0].to = 2), "search.graph.edges[0].to");
        assert_eq!(
            field(&|r| r.graph.edges[0].mode = "R3".parse().unwrap()),
            "search.graph.edges[0].mode"
        );
        assert_eq!(field(&|r| r.sequences[0].nodes[1] = 4), "search.sequences[0].nodes[1]");
        assert_eq!(field(&|r| r.chosen = Some(1)), "search.chosen");
    }

    #[test]
    fn node_modes_read_start_or_a_label() {
        let start: NodeMode = serde_json::from_str("\"start\"").unwrap();
        assert_eq!(start, NodeMode::Start);
        let m: NodeMode = serde_json::from_str("\"S1.1S1R2\"").unwrap();
        assert_eq!(serde_json::to_string(&m).unwrap(), "\"S1.1S1R2\"");
        assert!(serde_json::from_str::<NodeMode>("\"begin\"").is_err());
    }
}
