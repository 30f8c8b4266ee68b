//! A goal on the palm (issue 14): the plan arrives with the palm contact
//! closed, and its last state carries the static support that holds the
//! object there.

use wholearm_formats::plan::{Plan, PlannedBody};
use wholearm_formats::scenario::{Scenario, Shape};
use wholearm_planner::pipeline::{PlanRequest, plan_scenario};

fn plan(scenario: &Scenario) -> Plan {
    plan_scenario(scenario, PlanRequest::Search, |_| {})
        .expect("plans")
        .plan
}

/// The paper's goal (z = 0.15 m, semi-axis 0.15 m, 0°) lies on the palm:
/// the last state holds the last mode's contacts plus the palm, and their
/// forces balance gravity (12) at rest with each rolling force inside its
/// reduced cone and no negative normal force; the palm contact is at the
/// ellipse's lowest point, on the palm.
#[test]
fn paper_goal_on_the_palm_ends_with_the_palm_contact_and_a_static_support() {
    let scenario = Scenario::paper();
    let p = plan(&scenario);
    let text = serde_json::to_string(&p).unwrap();
    let p = Plan::from_json(&text).expect("a plan with a palm contact reads back and validates");
    let last = p.states.last().unwrap();
    assert!((last.t_s - scenario.task.duration_s).abs() < 1e-9);
    let palm: Vec<_> = last
        .contacts
        .iter()
        .filter(|c| c.body == Some(PlannedBody::Palm))
        .collect();
    assert_eq!(palm.len(), 1, "{:?}", last.contacts);
    assert!(
        palm[0].point_m[0].abs() < 1e-6 && palm[0].point_m[1].abs() < 1e-6,
        "{:?}",
        palm[0]
    );
    let links = p.segments.last().unwrap().mode.tokens().len();
    assert_eq!(last.contacts.len(), links + 1);
    // Σ f_N N + f_T T over the contacts = −m g, moments about the centre = 0.
    let q = last.state.object;
    let m = scenario.object.mass_kg;
    let (a, b) = match scenario.object.shape {
        Shape::Ellipse { semi_axes_m } => (semi_axes_m[0], semi_axes_m[1]),
        Shape::Disk { radius_m } => (radius_m, radius_m),
    };
    let mut wrench = [0.0; 3];
    let mu_r = scenario.planner.rolling_friction_margin * scenario.friction;
    for c in &last.contacts {
        // Inward normal of the ellipse at the point (body frame gradient).
        let (s, co) = q[2].sin_cos();
        let (dx, dz) = (c.point_m[0] - q[0], c.point_m[1] - q[1]);
        let (u, v) = (co * dx + s * dz, -s * dx + co * dz);
        let (gu, gv) = (u / (a * a), v / (b * b));
        let norm = (gu * gu + gv * gv).sqrt();
        let n = [-(co * gu - s * gv) / norm, -(s * gu + co * gv) / norm];
        let t = [-n[1], n[0]];
        let f = [c.f_n * n[0] + c.f_t * t[0], c.f_n * n[1] + c.f_t * t[1]];
        wrench[0] += f[0];
        wrench[1] += f[1];
        wrench[2] += dx * f[1] - dz * f[0];
        assert!(c.f_n >= -1e-7, "{c:?}");
        if c.mode == wholearm_formats::mode::ContactKind::Rolling {
            assert!(c.f_t.abs() <= mu_r * c.f_n + 1e-7, "{c:?}");
        }
    }
    let g = scenario.gravity_m_s2;
    let want = [-m * g[0], -m * g[1], 0.0];
    for i in 0..3 {
        assert!((wrench[i] - want[i]).abs() < 1e-5, "wrench {wrench:?} vs {want:?}");
    }
}

/// A goal off the palm (data/disk.json ends 5 cm above it): no contact is
/// added to the last state.
#[test]
fn goal_off_the_palm_adds_no_support() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/disk.json");
    let scenario = Scenario::from_json(&std::fs::read_to_string(path).unwrap()).unwrap();
    let p = plan(&scenario);
    assert!(p.states.last().unwrap().contacts.is_empty());
}
