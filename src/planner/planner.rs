//! The hybrid planner (section 4.2): randomized switching times along the
//! nominal trajectory, the inverse problem per contact mode over each
//! segment, a graph of subgoals, and the minimum-cost selection (31).
//!
//! Search: from a subgoal at `t_j` (state at rest, a contact set) the next
//! switching time `t_{j+1}` is drawn at random (segment length uniform in
//! `[segment_min_s, segment_max_s]` in whole steps, or `t_goal` with
//! probability `goal_bias`); every mode that (22), (23) allow for the contact
//! set is run over the segment (in parallel, results kept in mode order); each
//! mode feasible at every instant yields a subgoal at `t_{j+1}` (Fig. 7). When
//! none does, the time is drawn again, up to `max_draws` times. A link that
//! comes to touch the object during a segment (a whole-arm contact) is made a
//! new contact: the segment is shortened, by bisection on its end step, to
//! end where the link is within `touch_tolerance_m` of the object, at rest,
//! and the subgoal there carries the larger contact set. Subgoals are
//! expanded latest-time first (ties: lower cost, then creation order) until
//! the graph holds `itmax` complete sequences or `max_expansions` is spent.
//! One graph is grown per initial grasp, best first, until `graphs` of them
//! reach the goal (Fig. 10 shows three); the cheapest sequence of all is
//! chosen. Everything is seeded: the same scenario and seed give the same
//! graphs and plan, whatever the thread count.

use std::collections::BTreeMap;
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{LinkRef, PlannerSettings, Scenario, ViaPose};
use wholearm_formats::search::NodeMode;
pub use wholearm_formats::search::{
    FoundSequence, GraphEdge, GraphNode, PathReport, RefinementReport, SearchGraph, SearchReport,
};

use crate::contact_mode::{Mode, allowed_modes};
use crate::geometry::link_object_distance;
use crate::initial_grasp::GraspCandidate;
use crate::inverse::{Failure, HandObjectState, SegmentOutcome, TimedFailure};
use crate::model::Model;
use crate::path::{generated_path, with_via_poses};
use crate::pipeline::{GraspStart, search_generator};
use crate::refine::{GRASP_BUDGET_DIVISOR, TIMING_BUDGET_DIVISOR, refine, refine_grasp, refine_timing};
use crate::sequence::{SegmentSpec, SequenceFailure, close_touch, run_one};
use crate::trajectory::NominalTrajectory;

/// The chosen sequence, ready to be run into a plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Chosen {
    /// Rank of its grasp.
    pub grasp: usize,
    /// Its segments.
    pub segments: Vec<SegmentSpec>,
    /// The via-poses of the nominal path it runs along (empty: straight).
    pub via_poses: Vec<ViaPose>,
    /// Grasp `grasp` moved continuously by refinement
    /// ([`crate::refine::refine_grasp`]), when the sequence is cheaper from
    /// there: the sequence starts from it (`None`: from `grasp` itself).
    pub moved: Option<GraspCandidate>,
}

impl Chosen {
    /// The scenario the sequence runs in: `scenario` with its nominal path
    /// through [`Chosen::via_poses`].
    pub fn scenario(&self, scenario: &Scenario) -> Scenario {
        with_via_poses(scenario, &self.via_poses)
    }

    /// The initial grasp the sequence starts from: [`Chosen::moved`], or
    /// rank [`Chosen::grasp`] of `grasps` (the family it was chosen from).
    pub fn start<'a>(&'a self, grasps: &'a [GraspCandidate]) -> &'a GraspCandidate {
        self.moved.as_ref().unwrap_or(&grasps[self.grasp])
    }
}

struct Node {
    k: usize,
    state: HandObjectState,
    contacts: Vec<LinkRef>,
    cost: f64,
    depth: usize,
    /// The segment that reached it.
    segment: Option<SegmentSpec>,
    parent: Option<usize>,
}

/// What one mode did over one drawn segment.
enum Try {
    Reached(SegmentSpec, Box<SegmentOutcome>, Option<LinkRef>),
    Failed(Vec<TimedFailure>),
    /// A whole-arm touch came less than `segment_min_s` after the segment's
    /// start: the segment ending at it would be too short (the failures
    /// met, the last a [`Failure::ShortSegment`]).
    TouchTooSoon(Vec<TimedFailure>),
}

fn link_name(l: LinkRef) -> String {
    format!("{}.{}", l.finger + 1, l.link + 1)
}

/// Run `mode` from `node` to step `k1`; on a new whole-arm contact, shorten
/// the segment by bisection to end at the touch. Every failure met is
/// returned for the failure table.
fn try_mode(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    node: &Node,
    mode: &Mode,
    k1: usize,
) -> Try {
    // The subgoal's pose may lie off the step grid (a closed touch).
    let start_shift = node.segment.as_ref().map_or(0.0, |s| s.pose_shift_s[1]);
    let spec = SegmentSpec {
        pose_shift_s: [start_shift, 0.0],
        ..SegmentSpec::new(node.k, k1, mode.clone())
    };
    let first = match run_one(model, scenario, nominal, &spec, &node.state) {
        Ok(out) => return Try::Reached(spec, Box::new(out), None),
        Err(f) => f,
    };
    let Failure::NewContact { link } = first.failure else {
        return Try::Failed(vec![first]);
    };
    let mut failures = vec![first.clone()];
    // Largest end step before the touch at which the segment is feasible.
    let dt = scenario.planner.dt_s;
    let (mut lo, mut hi) = (node.k, ((first.t / dt).round() as usize).min(k1));
    let mut best: Option<(SegmentSpec, SegmentOutcome)> = None;
    while hi > lo + 1 {
        let mid = (lo + hi) / 2;
        let spec = SegmentSpec {
            k1: mid,
            ..spec.clone()
        };
        match run_one(model, scenario, nominal, &spec, &node.state) {
            Ok(out) => {
                lo = mid;
                best = Some((spec, out));
            }
            Err(f) => {
                let touch = matches!(f.failure, Failure::NewContact { link: l } if l == link);
                hi = mid;
                if !touch {
                    failures.push(f);
                }
            }
        }
    }
    if let Some((spec, out)) = best {
        let gap = link_object_distance(model, link, out.end.q, &out.end.theta);
        let (k_goal, min_steps) = (scenario.n_steps(), min_segment_steps(&scenario.planner));
        if gap <= scenario.planner.touch_tolerance_m {
            if segment_ends_ok(spec.k0, spec.k1, k_goal, min_steps) {
                let (spec, out) = close_touch(model, scenario, nominal, spec, out, &node.state, link);
                return Try::Reached(spec, Box::new(out), Some(link));
            }
            failures.push(TimedFailure {
                t: spec.k1 as f64 * dt,
                failure: Failure::ShortSegment { link },
            });
            if spec.k1 < spec.k0 + min_steps {
                return Try::TouchTooSoon(failures);
            }
        }
    }
    Try::Failed(failures)
}

/// One initial grasp's transition graph, with local node ids (0 = root).
struct Tree {
    /// Rank of its initial grasp.
    grasp: usize,
    /// Time step, s.
    dt: f64,
    nodes: Vec<GraphNode>,
    edges: Vec<GraphEdge>,
    sequences: Vec<FoundSequence>,
    complete: Vec<Vec<SegmentSpec>>,
    failures: BTreeMap<String, usize>,
    segment_tries: usize,
    expansions: usize,
    furthest_time_s: f64,
}

/// Plan: search the scenario's own nominal path ([`search_along`]); when
/// that finds no complete sequence, the generated paths
/// ([`crate::path::generated_path`], up to `generated_paths` of them) one
/// after the other, until one does; then select the minimum-cost sequence
/// (31) of that path's graphs and refine it ([`crate::refine::refine`],
/// then the continuous move of its initial grasp, [`move_grasp`]).
/// Returns the report (of the path that succeeded, or of the scenario's own
/// path when none did) and the chosen sequence, if any. `progress` sees the
/// report after each batch of graphs.
pub fn plan(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    progress: impl FnMut(&SearchReport),
) -> (SearchReport, Option<Chosen>) {
    plan_within(model, scenario, grasps, None, progress)
}

/// [`plan`] with a wall-clock `deadline`: no graph is expanded, no path
/// started and no refinement candidate run after it; the best sequence
/// found by then is returned. A deadline makes the result depend on the
/// machine's speed and load; without one (the evaluation budgets
/// `max_expansions`, `generated_paths`, `refine_evaluations` only) the same
/// scenario and seed give the same result at any thread count.
pub fn plan_within(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    deadline: Option<Instant>,
    mut progress: impl FnMut(&SearchReport),
) -> (SearchReport, Option<Chosen>) {
    let settings = &scenario.planner;
    let mut own: Option<SearchReport> = None;
    let mut paths_tried = 0;
    for attempt in 0..=settings.generated_paths {
        if attempt > 0 && past(deadline) {
            break;
        }
        let via = if attempt == 0 {
            scenario.task.via_poses.clone()
        } else {
            generated_path(scenario, attempt)
        };
        if attempt > 0 && via.is_empty() {
            continue;
        }
        paths_tried += 1;
        let along = with_via_poses(scenario, &via);
        let path = (attempt > 0 || !via.is_empty()).then(|| PathReport {
            attempt,
            paths_tried,
            via_poses: via.clone(),
        });
        let (mut report, complete) = search_along(model, &along, grasps, path, deadline, &mut progress);
        let Some(i) = report.chosen else {
            own.get_or_insert(report);
            continue;
        };
        if let Some(p) = &mut report.path {
            p.paths_tried = paths_tried;
        }
        let chosen = Chosen {
            grasp: complete[i].0,
            segments: complete[i].1.clone(),
            via_poses: via,
            moved: None,
        };
        let mut chosen = refine_chosen(model, &along, grasps, &mut report, &complete, chosen, deadline);
        // Along the path refinement left (its via-poses may have moved).
        let refined_path = chosen.scenario(scenario);
        chosen.moved = move_grasp(model, &refined_path, grasps, &mut report, &mut chosen, deadline);
        move_timing(model, &refined_path, grasps, &mut report, &mut chosen, deadline);
        return (report, Some(chosen));
    }
    let mut report = own.expect("the scenario's own path is always searched");
    if paths_tried > 1 || !scenario.task.via_poses.is_empty() {
        report.path = Some(PathReport {
            attempt: 0,
            paths_tried,
            via_poses: scenario.task.via_poses.clone(),
        });
    }
    (report, None)
}

fn past(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// Build the transition graph of each of the best initial grasps in
/// `grasps` (best first) along `scenario`'s nominal path, each collecting
/// up to `itmax` complete sequences, until `graphs` of them hold one (the
/// paper builds three graphs for itmax = 2); returns the report, with the
/// minimum-cost sequence (31) as `chosen` (if any), and every complete
/// sequence with its grasp rank. `path` goes into the report (and, when
/// set, each subgoal's pose).
///
/// The trees are grown in parallel, as many at a time as graphs are still
/// wanted, each with its own random stream (the seed's stream number is the
/// grasp's rank), and merged in rank order: the result does not depend on
/// the thread count. `progress` sees the report after each batch.
pub fn search_along(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    path: Option<PathReport>,
    deadline: Option<Instant>,
    mut progress: impl FnMut(&SearchReport),
) -> (SearchReport, Vec<(usize, Vec<SegmentSpec>)>) {
    let settings = &scenario.planner;
    let nominal = NominalTrajectory::new(&scenario.task, settings.nominal);
    let mut report = SearchReport {
        seed: settings.seed,
        cost_kind: settings.cost,
        path,
        ..SearchReport::default()
    };
    let mut complete: Vec<(usize, Vec<SegmentSpec>)> = Vec::new();
    let candidates = grasps.len().min(settings.grasp_candidates);
    let (mut next, mut built) = (0, 0);
    while built < settings.graphs && next < candidates && !past(deadline) {
        let end = (next + settings.graphs - built).min(candidates);
        let trees: Vec<Tree> = (next..end)
            .into_par_iter()
            .map(|g| grow_tree(model, scenario, &nominal, g, &grasps[g], deadline))
            .collect();
        for (g, tree) in (next..end).zip(trees) {
            built += usize::from(!tree.sequences.is_empty());
            merge_tree(&mut report, &mut complete, g, tree);
        }
        report.grasps_tried += end - next;
        next = end;
        progress(&report);
    }
    if report.path.is_some() {
        for n in &mut report.graph.nodes {
            n.pose = Some(nominal.at(n.t_s));
        }
    }
    report.chosen = report
        .sequences
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.cost.total_cmp(&b.1.cost).then(a.0.cmp(&b.0)))
        .map(|(i, _)| i);
    (report, complete)
}

/// Refinement after the selection (31), kept apart from the search: runs
/// when `refine_evaluations > 0` and records itself in `report.refinement`.
fn refine_chosen(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    report: &mut SearchReport,
    complete: &[(usize, Vec<SegmentSpec>)],
    chosen: Chosen,
    deadline: Option<Instant>,
) -> Chosen {
    let settings = &scenario.planner;
    if settings.refine_evaluations == 0 {
        return chosen;
    }
    let found: Vec<(Chosen, f64)> = complete
        .iter()
        .zip(&report.sequences)
        .map(|((g, segs), s)| {
            let c = Chosen {
                grasp: *g,
                segments: segs.clone(),
                via_poses: chosen.via_poses.clone(),
                moved: None,
            };
            (c, s.cost)
        })
        .collect();
    let before = report.sequences[report.chosen.expect("chosen is set")].cost;
    let r = refine(model, scenario, grasps, &found, &chosen, before, deadline);
    report.refinement = Some(RefinementReport {
        cost_before: r.cost_before,
        cost_after: r.cost_after,
        evaluations: r.evaluations,
        grasp: r.chosen.grasp,
        modes: r.chosen.segments.iter().map(|s| s.mode.label(model)).collect(),
        switching_times_s: r
            .chosen
            .segments
            .iter()
            .skip(1)
            .map(|s| s.k0 as f64 * settings.dt_s)
            .collect(),
        via_poses: if r.chosen.via_poses == chosen.via_poses {
            Vec::new()
        } else {
            r.chosen.via_poses.clone()
        },
    });
    r.chosen
}

/// Append a tree to the report, its node ids shifted past those already there.
fn merge_tree(report: &mut SearchReport, complete: &mut Vec<(usize, Vec<SegmentSpec>)>, g: usize, tree: Tree) {
    let id0 = report.graph.nodes.len();
    report.graph.nodes.extend(tree.nodes.into_iter().map(|mut n| {
        n.id += id0;
        n.parent = n.parent.map(|p| p + id0);
        n
    }));
    report.graph.edges.extend(tree.edges.into_iter().map(|mut e| {
        e.from += id0;
        e.to += id0;
        e
    }));
    report.sequences.extend(tree.sequences.into_iter().map(|mut s| {
        s.nodes.iter_mut().for_each(|n| *n += id0);
        s
    }));
    complete.extend(tree.complete.into_iter().map(|c| (g, c)));
    for (cause, count) in tree.failures {
        *report.failures.entry(cause).or_insert(0) += count;
    }
    report.segment_tries += tree.segment_tries;
    report.expansions += tree.expansions;
    report.furthest_time_s = report.furthest_time_s.max(tree.furthest_time_s);
}

/// Grow the transition graph of initial grasp `g` (rank in the family)
/// until it holds `itmax` complete sequences or `max_expansions` is spent:
/// pick the open subgoal to expand ([`pick_open`]), draw a segment end
/// ([`draw_segment_end`]), run every allowed mode over it in parallel
/// ([`try_mode`]), and add a subgoal per mode that reaches the end
/// ([`Tree::add_subgoal`]); draw again, up to `max_draws` times, while none
/// does.
fn grow_tree(
    model: &Model,
    scenario: &Scenario,
    nominal: &NominalTrajectory,
    g: usize,
    grasp: &GraspCandidate,
    deadline: Option<Instant>,
) -> Tree {
    let settings = &scenario.planner;
    let dt = settings.dt_s;
    let k_goal = scenario.n_steps();
    let min_steps = min_segment_steps(settings);
    let max_steps = ((settings.segment_max_s / dt).round() as usize).max(min_steps);
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    rng.set_stream(g as u64);
    let mut tree = Tree::new(g, dt);
    let mut nodes: Vec<Node> = vec![Node {
        k: 0,
        state: grasp.state(scenario.task.start.to_q()),
        contacts: grasp.links.clone(),
        cost: 0.0,
        depth: 0,
        segment: None,
        parent: None,
    }];
    tree.nodes.push(graph_node(g, &nodes[0], 0, None, NodeMode::Start, dt));
    let mut open: Vec<usize> = vec![0];
    while tree.complete.len() < settings.itmax
        && tree.expansions < settings.max_expansions
        && !open.is_empty()
        && !past(deadline)
    {
        let n = open.swap_remove(pick_open(&nodes, &open));
        tree.expansions += 1;
        // A sliver subgoal (less than `segment_min_s` before the goal) is
        // finished by its incoming segment run on to the goal from its
        // parent, in the same mode only: no segment shorter than
        // `segment_min_s` is written (issue 14).
        let sliver = k_goal - nodes[n].k < min_steps;
        let (from, modes) = match (&nodes[n].segment, nodes[n].parent) {
            (Some(seg), Some(p)) if sliver => (p, vec![seg.mode.clone()]),
            _ => (n, allowed_modes(model, &nodes[n].contacts)),
        };
        for _ in 0..settings.max_draws {
            let k1 = draw_segment_end(&mut rng, nodes[n].k, k_goal, min_steps, max_steps, settings.goal_bias);
            let node = &nodes[from];
            // A touch too soon after `from` in the mode that reached it:
            // that incoming segment run on from its parent to the touch.
            let parent = node.segment.as_ref().zip(node.parent);
            let tries: Vec<(usize, Try)> = modes
                .par_iter()
                .map(|m| match (try_mode(model, scenario, nominal, node, m, k1), parent) {
                    (Try::TouchTooSoon(mut fs), Some((seg, p))) if seg.mode == *m => {
                        match try_mode(model, scenario, nominal, &nodes[p], m, k1) {
                            Try::Failed(more) | Try::TouchTooSoon(more) => {
                                fs.extend(more);
                                (from, Try::Failed(fs))
                            }
                            reached => (p, reached),
                        }
                    }
                    (t, _) => (from, t),
                })
                .collect();
            tree.segment_tries += tries.len();
            let mut any = false;
            for (from, t) in tries {
                match t {
                    Try::Failed(fs) | Try::TouchTooSoon(fs) => tree.count_failures(fs),
                    Try::Reached(spec, out, new_link) => {
                        any = true;
                        let reached = Reached {
                            parent: from,
                            spec,
                            out,
                            new_link,
                        };
                        if let Some(c) = tree.add_subgoal(model, settings, &mut nodes, reached, k_goal) {
                            open.push(c);
                        }
                    }
                }
            }
            // A sliver's run to the goal is the same at every draw.
            if any || sliver {
                break;
            }
        }
    }
    tree
}

/// Position in `open` of the subgoal to expand next: latest time first;
/// ties: lower cost, then older.
fn pick_open(nodes: &[Node], open: &[usize]) -> usize {
    (0..open.len())
        .max_by(|&a, &b| {
            let (na, nb) = (&nodes[open[a]], &nodes[open[b]]);
            na.k.cmp(&nb.k)
                .then(nb.cost.total_cmp(&na.cost))
                .then(open[b].cmp(&open[a]))
        })
        .expect("open is not empty")
}

/// The end step of a segment from step `k`: the goal `k_goal` when at most
/// `min_steps` remain or with probability `goal_bias`, else `k` plus a length
/// uniform in `[min_steps, min(max_steps, remaining)]`. A drawn end may
/// leave less than `min_steps` before the goal (a *sliver* subgoal); such a
/// subgoal is not finished by a segment of its own but by its incoming
/// segment run on to the goal (see [`grow_tree`]).
fn draw_segment_end(
    rng: &mut ChaCha8Rng,
    k: usize,
    k_goal: usize,
    min_steps: usize,
    max_steps: usize,
    goal_bias: f64,
) -> usize {
    let remaining = k_goal - k;
    if remaining <= min_steps || rng.random_bool(goal_bias) {
        k_goal
    } else {
        k + rng.random_range(min_steps..=max_steps.min(remaining))
    }
}

/// Whether a segment `[k0, k1)` keeps `segment_min_s` (`min_steps` steps)
/// and leaves either nothing or at least `min_steps` before the goal
/// `k_goal`, so that the segment after it can keep it too. Every segment the
/// search and the refinement write passes this (issue 14: a whole-arm touch
/// re-found by bisection could end a segment one step before the goal).
pub fn segment_ends_ok(k0: usize, k1: usize, k_goal: usize, min_steps: usize) -> bool {
    k1 >= k0 + min_steps && (k1 == k_goal || k1 + min_steps <= k_goal)
}

/// `segment_min_s` of `settings` in whole steps (at least one).
pub fn min_segment_steps(settings: &PlannerSettings) -> usize {
    ((settings.segment_min_s / settings.dt_s).round() as usize).max(1)
}

/// A mode that reached the end of its segment from subgoal `parent`.
struct Reached {
    parent: usize,
    spec: SegmentSpec,
    out: Box<SegmentOutcome>,
    new_link: Option<LinkRef>,
}

impl Tree {
    fn new(grasp: usize, dt: f64) -> Self {
        Tree {
            grasp,
            dt,
            nodes: Vec::new(),
            edges: Vec::new(),
            sequences: Vec::new(),
            complete: Vec::new(),
            failures: BTreeMap::new(),
            segment_tries: 0,
            expansions: 0,
            furthest_time_s: 0.0,
        }
    }

    /// Count each failure under its cause and note how far it got.
    fn count_failures(&mut self, failures: Vec<TimedFailure>) {
        for f in failures {
            *self.failures.entry(f.failure.cause()).or_insert(0) += 1;
            self.furthest_time_s = self.furthest_time_s.max(f.t);
        }
    }

    /// The subgoal a mode reached, as a node (its contacts those of the
    /// mode, plus a new whole-arm contact), a graph node and an edge; at the
    /// goal a complete sequence (while fewer than `itmax`). Returns the new
    /// node's index when it is open (not at the goal).
    fn add_subgoal(
        &mut self,
        model: &Model,
        settings: &PlannerSettings,
        nodes: &mut Vec<Node>,
        reached: Reached,
        k_goal: usize,
    ) -> Option<usize> {
        let Reached {
            parent: n,
            spec,
            out,
            new_link,
        } = reached;
        let (g, dt) = (self.grasp, self.dt);
        let parent = &nodes[n];
        let mut contacts = spec.mode.links();
        if let Some(l) = new_link {
            contacts.push(l);
            contacts.sort();
        }
        let seg_cost = out.cost(settings.cost);
        let child = Node {
            k: spec.k1,
            state: out.end.clone(),
            contacts,
            cost: parent.cost + seg_cost,
            depth: parent.depth + 1,
            segment: Some(spec.clone()),
            parent: Some(n),
        };
        let c = nodes.len();
        self.furthest_time_s = self.furthest_time_s.max(child.k as f64 * dt);
        let label = spec.mode.label(model);
        self.nodes
            .push(graph_node(g, &child, c, Some(n), NodeMode::Mode(label.clone()), dt));
        self.edges.push(GraphEdge {
            from: n,
            to: c,
            mode: label,
            order: child.depth,
            cost: seg_cost,
            new_contact: new_link.is_some(),
        });
        let at_goal = child.k == k_goal;
        nodes.push(child);
        if !at_goal {
            return Some(c);
        }
        if self.complete.len() < settings.itmax {
            let path = path_to(nodes, c);
            self.sequences.push(found_sequence(nodes, &path, g, model, dt));
            self.complete
                .push(path.iter().filter_map(|&i| nodes[i].segment.clone()).collect());
        }
        None
    }
}

/// The plan file of a chosen sequence: the sequence is run again from its
/// grasp (moved, if refinement moved it; deterministically, so exactly as
/// the search ran it) along its path and written with the search report
/// embedded (the plan's scenario carries the path as `task.via_poses`).
/// The plan `wholearm plan` writes for the same scenario and seed.
pub fn chosen_plan(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    report: &SearchReport,
    chosen: &Chosen,
) -> Result<Plan, SequenceFailure> {
    let start = match &chosen.moved {
        Some(g) => GraspStart::Moved(g),
        None => GraspStart::Ranked,
    };
    crate::pipeline::plan_file(
        model,
        &chosen.scenario(scenario),
        grasps,
        chosen.grasp,
        start,
        &chosen.segments,
        search_generator(scenario),
        Some(report.clone()),
    )
    .map(|(plan, _)| plan)
}

/// The continuous move of the chosen initial grasp after the refinement
/// ([`refine_grasp`], with `refine_evaluations / GRASP_BUDGET_DIVISOR`
/// evaluations more): when it finds a cheaper start, `chosen` takes the
/// segments as run from it, `report.refinement` its cost, evaluations and
/// switching times, and the moved grasp is returned. `scenario` is the one
/// the sequence runs in. Nothing when refinement is off.
fn move_grasp(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    report: &mut SearchReport,
    chosen: &mut Chosen,
    deadline: Option<Instant>,
) -> Option<GraspCandidate> {
    let budget = scenario.planner.refine_evaluations / GRASP_BUDGET_DIVISOR;
    let refinement = report.refinement.as_mut()?;
    if budget == 0 || past(deadline) {
        return None;
    }
    let r = refine_grasp(
        model,
        scenario,
        &grasps[chosen.grasp],
        &chosen.segments,
        refinement.cost_after,
        budget,
        deadline,
    );
    refinement.evaluations += r.evaluations;
    let grasp = r.grasp?;
    take_segments(refinement, chosen, r.segments, r.cost, scenario.planner.dt_s);
    Some(grasp)
}

/// A cheaper result of a refinement move: `chosen` takes its `segments`,
/// the report its `cost` and switching times (`dt` apart).
fn take_segments(
    refinement: &mut RefinementReport,
    chosen: &mut Chosen,
    segments: Vec<SegmentSpec>,
    cost: f64,
    dt: f64,
) {
    refinement.cost_after = cost;
    refinement.switching_times_s = segments.iter().skip(1).map(|s| s.k0 as f64 * dt).collect();
    chosen.segments = segments;
}

/// The time-law move after the continuous grasp move ([`refine_timing`],
/// with `refine_evaluations / TIMING_BUDGET_DIVISOR` evaluations more):
/// when a cheaper set of laws is found, `chosen` takes its segments and
/// `report.refinement` its cost, evaluations and switching times.
/// `scenario` is the one the sequence runs in. Nothing when refinement is off.
fn move_timing(
    model: &Model,
    scenario: &Scenario,
    grasps: &[GraspCandidate],
    report: &mut SearchReport,
    chosen: &mut Chosen,
    deadline: Option<Instant>,
) {
    let budget = scenario.planner.refine_evaluations / TIMING_BUDGET_DIVISOR;
    let Some(refinement) = report.refinement.as_mut() else {
        return;
    };
    if budget == 0 || past(deadline) {
        return;
    }
    let r = refine_timing(
        model,
        scenario,
        chosen.start(grasps),
        &chosen.segments,
        refinement.cost_after,
        budget,
        deadline,
    );
    refinement.evaluations += r.evaluations;
    if r.moved {
        take_segments(refinement, chosen, r.segments, r.cost, scenario.planner.dt_s);
    }
}

fn path_to(nodes: &[Node], mut i: usize) -> Vec<usize> {
    let mut path = vec![i];
    while let Some(p) = nodes[i].parent {
        path.push(p);
        i = p;
    }
    path.reverse();
    path
}

fn found_sequence(nodes: &[Node], path: &[usize], grasp: usize, model: &Model, dt: f64) -> FoundSequence {
    let segs: Vec<&SegmentSpec> = path.iter().filter_map(|&i| nodes[i].segment.as_ref()).collect();
    FoundSequence {
        grasp,
        nodes: path.to_vec(),
        modes: segs.iter().map(|s| s.mode.label(model)).collect(),
        switching_times_s: segs.iter().skip(1).map(|s| s.k0 as f64 * dt).collect(),
        cost: nodes[*path.last().expect("a path has a node")].cost,
    }
}

fn graph_node(grasp: usize, node: &Node, id: usize, parent: Option<usize>, mode: NodeMode, dt: f64) -> GraphNode {
    GraphNode {
        id,
        grasp,
        t_s: node.k as f64 * dt,
        step: node.k,
        mode,
        contacts: node.contacts.iter().map(|&l| link_name(l)).collect(),
        parent,
        pose: None,
        cost: node.cost,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A segment keeps `min_steps` and leaves nothing or at least
    /// `min_steps` before the goal.
    #[test]
    fn segment_ends_ok_rejects_slivers_at_both_ends() {
        assert!(segment_ends_ok(0, 200, 2000, 200));
        assert!(!segment_ends_ok(0, 199, 2000, 200));
        assert!(segment_ends_ok(1800, 2000, 2000, 200));
        assert!(!segment_ends_ok(1000, 1999, 2000, 200));
        assert!(segment_ends_ok(1000, 1800, 2000, 200));
        assert!(!segment_ends_ok(1000, 1801, 2000, 200));
    }
}
