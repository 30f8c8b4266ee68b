//! One sweep point: plan the scenario, verify the chosen plan, and sum the
//! outcome up as one table row.

use std::time::Instant;

use serde::{Deserialize, Serialize};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Scenario;
use wholearm_planner::pipeline::{PlanFailure, PlanRequest, plan_scenario};
use wholearm_verify::{VerifySettings, verify_plan};

use super::spec::Point;

/// How a point ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointStatus {
    /// A plan was found (and verified, when the sweep verifies).
    Planned,
    /// The planner found no complete sequence (or no initial grasp).
    Infeasible,
    /// The point's scenario is invalid (e.g. a combination of values that
    /// no hand can grasp, or geometry the validation rejects).
    BadInput,
    /// The run panicked (a bug: the message is kept).
    Panicked,
    /// The run exceeded the sweep's `point_time_limit_s` and was stopped.
    TimedOut,
}

impl PointStatus {
    /// The name used in tables.
    pub fn name(self) -> &'static str {
        match self {
            PointStatus::Planned => "planned",
            PointStatus::Infeasible => "infeasible",
            PointStatus::BadInput => "bad_input",
            PointStatus::Panicked => "panicked",
            PointStatus::TimedOut => "timed_out",
        }
    }
}

/// One row of a sweep's table. Everything but the two times is a function of
/// the point's scenario alone (same bytes on any machine and backend).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    /// The point's index.
    pub index: usize,
    /// Its axis values, in axis order.
    pub params: Vec<f64>,
    /// How it ended.
    pub status: PointStatus,
    /// A plan was found.
    pub feasible: bool,
    /// Cost (31) of the chosen plan (units of its integrand, N²m²s for
    /// `tau_squared`).
    pub cost: Option<f64>,
    /// The verifier's verdict on the chosen plan (`None`: not verified).
    pub passed: Option<bool>,
    /// The object reached the goal within tolerance in the verifier.
    pub reached: Option<bool>,
    /// Final object position error in the verifier, m.
    pub final_position_error_m: Option<f64>,
    /// Final object angle error in the verifier, degrees.
    pub final_angle_error_deg: Option<f64>,
    /// The chosen mode sequence (`R1R2 -> S1.1S1R2`), empty without a plan.
    pub modes: String,
    /// Why it failed: the dominant cause of the planner's failure table, the
    /// verifier's first failure, or the error; empty when it passed.
    pub failure: String,
    /// Furthest time the search reached, s.
    pub furthest_time_s: Option<f64>,
    /// Wall time of planning, s (a measurement: differs between runs).
    pub plan_time_s: f64,
    /// Wall time of verification, s (a measurement: differs between runs).
    pub verify_time_s: f64,
}

impl PointResult {
    /// A row for a point that produced no plan, with the reason.
    pub fn failed(point: &Point, status: PointStatus, failure: impl Into<String>) -> PointResult {
        PointResult {
            index: point.index,
            params: point.params.clone(),
            status,
            feasible: false,
            cost: None,
            passed: None,
            reached: None,
            final_position_error_m: None,
            final_angle_error_deg: None,
            modes: String::new(),
            failure: failure.into(),
            furthest_time_s: None,
            plan_time_s: 0.0,
            verify_time_s: 0.0,
        }
    }

    /// The row with its two wall times zeroed: what must agree between two
    /// runs of the same sweep on any backend.
    pub fn without_times(&self) -> PointResult {
        PointResult {
            plan_time_s: 0.0,
            verify_time_s: 0.0,
            ..self.clone()
        }
    }
}

/// Plan `point`'s scenario (the randomized search, seeded by its
/// `planner.seed`), then verify the chosen plan with default settings when
/// `verify` is set. Never panics on a bad scenario (status `bad_input`);
/// the caller isolates panics and time limits.
pub fn run_point(point: &Point, verify: bool) -> PointResult {
    let scenario = match Scenario::from_json(&point.scenario.to_string()) {
        Ok(s) => s,
        Err(e) => return PointResult::failed(point, PointStatus::BadInput, e.to_string()),
    };
    let started = Instant::now();
    let planned = plan_scenario(&scenario, PlanRequest::Search, |_| {});
    let plan_time_s = started.elapsed().as_secs_f64();
    let (mut row, furthest_time_s) = match planned {
        Ok(planned) => {
            let furthest = planned.plan.search.as_ref().map(|r| r.furthest_time_s);
            (planned_row(point, &planned.plan, verify), furthest)
        }
        Err(PlanFailure::NoSequence(report)) => {
            let dominant = report.failures.iter().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)));
            let cause = dominant.map_or("no complete sequence".to_string(), |(c, n)| format!("{c} ({n} tries)"));
            let row = PointResult::failed(point, PointStatus::Infeasible, cause);
            (row, Some(report.furthest_time_s))
        }
        Err(PlanFailure::NoGrasp(e)) => (
            PointResult::failed(point, PointStatus::Infeasible, e.to_string()),
            Some(0.0),
        ),
        Err(e @ PlanFailure::Rerun(_)) => (PointResult::failed(point, PointStatus::Panicked, e.to_string()), None),
        Err(e) => return PointResult::failed(point, PointStatus::BadInput, e.to_string()),
    };
    row.furthest_time_s = furthest_time_s;
    row.plan_time_s = plan_time_s;
    row
}

/// The row of a planned point, with the verdict when `verify` is set.
fn planned_row(point: &Point, plan: &Plan, verify: bool) -> PointResult {
    let mut row = PointResult::failed(point, PointStatus::Planned, "");
    row.feasible = true;
    row.cost = Some(plan.cost.value);
    row.modes = plan
        .segments
        .iter()
        .map(|s| s.mode.to_string())
        .collect::<Vec<_>>()
        .join(" -> ");
    if verify {
        let started = Instant::now();
        let report = verify_plan(plan, &VerifySettings::default());
        row.verify_time_s = started.elapsed().as_secs_f64();
        row.passed = Some(report.passed);
        row.reached = Some(report.reached);
        row.final_position_error_m = Some(report.final_position_error_m);
        row.final_angle_error_deg = Some(report.final_angle_error_deg);
        row.failure = report.failures.first().map(|f| f.to_string()).unwrap_or_default();
    }
    row
}
