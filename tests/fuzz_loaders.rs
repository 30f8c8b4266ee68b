//! Fuzzing the scenario and plan loaders with mutated files: byte edits,
//! truncations, and JSON values replaced by hostile ones at random places.
//! Loading must return a value or a field error — never panic — and a
//! scenario that loads must build a model and a grasp search without
//! panicking either.

use proptest::prelude::*;
use serde_json::{Value, json};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{PAPER_SCENARIO_JSON, Scenario};
use wholearm_planner::initial_grasp::initial_grasps;
use wholearm_planner::model::Model;

/// Every path to a leaf or container in `v`.
fn paths(v: &Value, prefix: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    out.push(prefix.clone());
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                prefix.push(k.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(i.to_string());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn set(v: &mut Value, path: &[String], new: Value) {
    let mut cur = v;
    for p in path {
        cur = match cur {
            Value::Object(m) => m.get_mut(p).expect("path exists"),
            Value::Array(a) => &mut a[p.parse::<usize>().unwrap()],
            _ => unreachable!(),
        };
    }
    *cur = new;
}

fn hostile() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(json!(null)),
        Just(json!(0)),
        Just(json!(-1)),
        Just(json!(1e308)),
        Just(json!(-1e-308)),
        Just(json!(1e-12)),
        Just(json!("")),
        Just(json!("NaN")),
        Just(json!([])),
        Just(json!({})),
        Just(json!([0.0, 0.0])),
        Just(json!(true)),
        (-1e3f64..1e3).prop_map(|x| json!(x)),
        (0usize..20).prop_map(|x| json!(x)),
    ]
}

fn check_scenario_text(text: &str) {
    if let Ok(s) = Scenario::from_json(text) {
        let m = Model::new(&s);
        let _ = initial_grasps(&m, &s, 2);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn scenario_loader_survives_value_mutations(picks in prop::collection::vec((any::<prop::sample::Index>(), hostile()), 1..4)) {
        let mut v: Value = serde_json::from_str(PAPER_SCENARIO_JSON).unwrap();
        for (idx, new) in picks {
            let mut all = Vec::new();
            paths(&v, &mut Vec::new(), &mut all);
            let path = idx.get(&all).clone();
            set(&mut v, &path, new);
        }
        check_scenario_text(&v.to_string());
    }

    #[test]
    fn scenario_loader_survives_byte_edits(edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6), cut in any::<prop::sample::Index>()) {
        let mut bytes = PAPER_SCENARIO_JSON.as_bytes().to_vec();
        for (i, b) in edits {
            let i = i.index(bytes.len());
            bytes[i] = b;
        }
        let keep = cut.index(bytes.len() + 1);
        bytes.truncate(keep.max(bytes.len() / 2));
        if let Ok(text) = std::str::from_utf8(&bytes) {
            check_scenario_text(text);
        }
    }
}

/// A small valid plan text to mutate: the paper scenario with torques of the
/// right shape (not a feasible plan — the loader checks shapes, not physics).
fn plan_text() -> String {
    let scenario: Value = serde_json::from_str(PAPER_SCENARIO_JSON).unwrap();
    let row = json!([0.0, 0.0, 0.0, 0.0]);
    let state = json!({"object": [0.0, 0.3, 0.35], "object_velocity": [0.0, 0.0, 0.0],
        "joint_angles_rad": [1.0, 1.0, 1.0, 1.0], "joint_velocities_rad_s": [0.0, 0.0, 0.0, 0.0]});
    let sample = |t_s: f64| {
        json!({"t_s": t_s, "state": state, "object_acceleration": [0.0, 0.0, 0.0],
            "joint_accelerations_rad_s2": [0.0, 0.0, 0.0, 0.0], "contacts": []})
    };
    let digest = wholearm_formats::plan::scenario_digest(&Scenario::paper());
    json!({
        "format": 1, "scenario": scenario, "scenario_digest": digest, "dt_s": 0.001, "initial_state": state,
        "tau": vec![row; 2000], "segments": [{"t0_s": 0.0, "t1_s": 2.0, "mode": "R1R2"}],
        "states": [sample(0.0), sample(2.0)], "cost": {"kind": "tau_squared", "value": 0.0}, "seed": 1, "generator": "test"
    })
    .to_string()
}

#[test]
fn the_plan_fixture_loads() {
    Plan::from_json(&plan_text()).expect("the unmutated fixture is valid");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn plan_loader_survives_value_mutations(picks in prop::collection::vec((any::<prop::sample::Index>(), hostile()), 1..3)) {
        let mut v: Value = serde_json::from_str(&plan_text()).unwrap();
        for (idx, new) in picks {
            let mut all = Vec::new();
            paths(&v, &mut Vec::new(), &mut all);
            let path = idx.get(&all).clone();
            set(&mut v, &path, new);
        }
        let _ = Plan::from_json(&v.to_string());
    }
}
