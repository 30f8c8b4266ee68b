//! Helpers shared by the root integration tests.

use std::path::Path;

use wholearm_formats::scenario::Scenario;

/// The default (paper) scenario, named `default`, then every `data/*.json`
/// scenario in name order, named by its path.
pub fn data_scenarios() -> Vec<(String, Scenario)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let mut scenarios: Vec<(String, Scenario)> = vec![("default".into(), Scenario::paper())];
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    for p in files {
        let text = std::fs::read_to_string(&p).unwrap();
        scenarios.push((p.display().to_string(), Scenario::from_json(&text).unwrap()));
    }
    scenarios
}
