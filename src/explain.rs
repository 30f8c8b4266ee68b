//! Words for the command line (issue 16, items 3 and 5): the unit of a
//! cost, how a plan's initial grasp was chosen, and what to change when the
//! search finds no plan. No I/O; `src/main.rs` prints these.

use wholearm_formats::scenario::{CostKind, Scenario};
use wholearm_formats::search::{NodeMode, SearchReport};

/// The unit of the cost (31) of `kind`: `N²·m²·s` for `∫τᵀτ dt`, `J` for
/// `∫|τᵀθ̇| dt`.
pub fn cost_unit(kind: CostKind) -> &'static str {
    match kind {
        CostKind::TauSquared => "N²·m²·s",
        CostKind::AbsPower => "J",
    }
}

/// A cost with its unit, e.g. `89.4353 N²·m²·s`.
pub fn cost_text(value: f64, kind: CostKind) -> String {
    format!("{value:.4} {}", cost_unit(kind))
}

/// Interior switching times in words: `switching at 0.677, 0.919 s`, or
/// `one segment, no switch` (never `switching at []`).
pub fn switching_text(t: &[f64]) -> String {
    if t.is_empty() {
        "one segment, no switch".into()
    } else {
        let times: Vec<String> = t.iter().map(|t| format!("{t:.3}")).collect();
        format!("switching at {} s", times.join(", "))
    }
}

/// What a failure-table cause means and what a user could change, from the
/// cause's text (the planner's `Failure::cause`).
fn remedy(cause: &str) -> (&'static str, &'static str) {
    if cause.starts_with("penetration of link") && cause.contains("into link") {
        (
            "the fingers run into each other",
            "a larger object (more room between the fingers), a goal needing less turning, or other initial contacts",
        )
    } else if cause.starts_with("penetration") {
        (
            "a link would pass into the object",
            "a larger duration (task.duration_s), a nearer goal, or other initial contacts",
        )
    } else if cause.starts_with("friction cone") || cause.starts_with("no slip") {
        (
            "the contact forces leave the friction cone",
            "a larger friction coefficient, a lighter object, a slower motion (larger task.duration_s) or a nearer goal",
        )
    } else if cause.starts_with("new contact") {
        (
            "a further link touches the object where no contact was planned",
            "another initial grasp (--grasp), a smaller object, or allow more segments (planner budget)",
        )
    } else if cause.starts_with("contact off") {
        (
            "a contact point rolls or slides off the end of its link",
            "a larger object or longer links, or a goal needing less motion",
        )
    } else if cause.starts_with("rank of J_A") || cause.contains("torque") {
        (
            "the hand cannot produce the needed contact forces in this posture",
            "other initial contacts or a nearer goal",
        )
    } else {
        (
            "the segment is infeasible",
            "a larger search budget (planner.itmax, planner.max_expansions), another seed, or a nearer goal",
        )
    }
}

/// A short diagnosis of a search that found no complete sequence: where it
/// got stuck (time, segment, grasp), the dominant cause in words, what to
/// change, and why the failure table's counts exceed the segment tries.
pub fn diagnose_no_sequence(report: &SearchReport, scenario: &Scenario) -> Vec<String> {
    let mut lines = Vec::new();
    let furthest = report
        .graph
        .nodes
        .iter()
        .max_by(|a, b| a.t_s.total_cmp(&b.t_s).then(b.id.cmp(&a.id)));
    match furthest {
        Some(n) => {
            let depth =
                std::iter::successors(Some(n), |x| x.parent.and_then(|p| report.graph.nodes.get(p))).count() - 1;
            let path: Vec<String> =
                std::iter::successors(Some(n), |x| x.parent.and_then(|p| report.graph.nodes.get(p)))
                    .filter_map(|x| match &x.mode {
                        NodeMode::Start => None,
                        NodeMode::Mode(m) => Some(format!("{m} to {:.3} s", x.t_s)),
                    })
                    .collect::<Vec<_>>();
            let path: Vec<String> = path.into_iter().rev().collect();
            lines.push(format!(
                "stuck: the furthest subgoal is t = {:.3} s of {} s (node {}, grasp {}, after {depth} segment(s){}); every \
                 segment tried from the subgoals failed, the furthest of them at t = {:.3} s",
                n.t_s,
                scenario.task.duration_s,
                n.id,
                n.grasp,
                if path.is_empty() {
                    String::new()
                } else {
                    format!(": {}", path.join(", "))
                },
                report.furthest_time_s
            ));
        }
        None => lines.push("stuck: no subgoal was reached".into()),
    }
    let top = report.failures.iter().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)));
    if let Some((cause, count)) = top {
        let total: usize = report.failures.values().sum();
        let (words, change) = remedy(cause);
        lines.push(format!(
            "dominant cause: {cause} ({count} of {total} failed runs, {:.0} %): {words}",
            100.0 * *count as f64 / total.max(1) as f64
        ));
        lines.push(format!("what to change: {change}"));
    }
    let p = &scenario.planner;
    let budget = report.grasps_tried * p.max_expansions;
    lines.push(if report.expansions < budget {
        format!(
            "budget: not the limit: the search stopped after {} of {budget} allowed expansions ({} initial grasps × \
             planner.max_expansions {}) because no open subgoal was left (all planner.max_draws {} draws from each failed); \
             another --seed may draw other switching times",
            report.expansions, report.grasps_tried, p.max_expansions, p.max_draws
        )
    } else {
        format!(
            "budget: exhausted ({} expansions over {} initial grasps, planner.max_expansions {} each): raise \
             planner.max_expansions or planner.grasp_candidates, or try another --seed",
            report.expansions, report.grasps_tried, p.max_expansions
        )
    });
    lines.push(
        "the table counts failed runs, not tries: a try that touches a new link is shortened by bisection, and each \
         bisection run that fails for another cause is counted too, so the counts can exceed the segment tries"
            .into(),
    );
    lines
}
