//! Every key of a real plan file is documented in `docs/plan_schema.md`
//! with its unit and meaning (issue 16, item 8): the searched and refined
//! default plan (with its `search` and `uncertainty` blocks), a disk, and a
//! plan of a given sequence (no `search`).

use std::collections::BTreeSet;
use std::path::Path;

use wholearm_formats::scenario::Scenario;
use wholearm_planner::pipeline::{PlanRequest, plan_scenario};

/// Key paths of `v`: `a.b` for objects, `a[]` for array elements. The
/// keys of `search.failures` are data (causes), not schema.
fn key_paths(v: &serde_json::Value, prefix: &str, out: &mut BTreeSet<String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.insert(path.clone());
                if path != "search.failures" {
                    key_paths(x, &path, out);
                }
            }
        }
        serde_json::Value::Array(a) => {
            for x in a {
                key_paths(x, &format!("{prefix}[]"), out);
            }
        }
        _ => {}
    }
}

/// The keys documented: the first cell of each table row, `` `key` ``.
fn documented() -> BTreeSet<String> {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/plan_schema.md")).unwrap();
    text.lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|l| l.split_once("` |"))
        .map(|(k, rest)| {
            let cells: Vec<&str> = rest.split(" | ").collect();
            assert!(cells.len() >= 2, "row of `{k}` has a unit and a meaning");
            assert!(
                !cells[1].trim().trim_end_matches('|').trim().is_empty(),
                "`{k}` has a meaning"
            );
            k.to_string()
        })
        .collect()
}

#[test]
fn every_key_of_a_real_plan_is_documented() {
    let data = |f: &str| {
        Scenario::from_json(
            &std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(f)).unwrap(),
        )
        .unwrap()
    };
    let plans = [
        plan_scenario(&Scenario::paper(), PlanRequest::Search, |_| {}),
        plan_scenario(&data("disk.json"), PlanRequest::Search, |_| {}),
        plan_scenario(
            &data("lift_only.json"),
            PlanRequest::Sequence {
                spec: "0:1:R1R2,1:2:R1R2",
                grasp: 3,
                grasp_psi: None,
            },
            |_| {},
        ),
    ];
    let mut keys = BTreeSet::new();
    for p in plans {
        let plan = p.expect("plans").plan;
        key_paths(&serde_json::to_value(&plan).unwrap(), "", &mut keys);
    }
    assert!(keys.contains("search.refinement.grasp") && keys.contains("scenario.object.shape.radius_m"));
    let doc = documented();
    let missing: Vec<&String> = keys.difference(&doc).collect();
    assert!(missing.is_empty(), "undocumented plan keys: {missing:#?}");
}
