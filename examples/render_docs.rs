//! Regenerate the README's pictures in `docs/`: plan the built-in paper task
//! (seed 1, as `wholearm plan` does), roll its torques out in the verifier,
//! and render everything.
//!
//! ```sh
//! cargo run --release --example render_docs                 # plan the paper task, write docs/
//! cargo run --release --example render_docs -- plan.json out # render a given plan into out/
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result};
use wholearm::render::{RenderOptions, render};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Scenario;
use wholearm_planner::pipeline::{PlanRequest, plan_scenario};
use wholearm_verify::verifier::rollout;
use wholearm_verify::{VerifySettings, verify_plan};

fn paper_plan() -> Result<Plan> {
    // The CLI's own pipeline (search, refinement, the continuous grasp move).
    plan_scenario(&Scenario::paper(), PlanRequest::Search, |_| {})
        .map(|planned| planned.plan)
        .map_err(|e| anyhow::anyhow!("the paper task: {e}"))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let plan = match args.first() {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("{path}: cannot read"))?;
            Plan::from_json(&text).map_err(|e| anyhow::anyhow!("{path}: {e}"))?
        }
        None => paper_plan()?,
    };
    let out = PathBuf::from(args.get(1).map_or("docs", String::as_str));
    let settings = VerifySettings::default();
    let report = verify_plan(&plan, &settings);
    let lemke = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, &settings);
    let files = render(&plan, Some(&report), &[("lemke", &lemke)], &RenderOptions::default())?;
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    for f in files {
        let path = out.join(&f.name);
        std::fs::write(&path, &f.contents).with_context(|| format!("{}: cannot write", path.display()))?;
        println!("wrote {} ({} bytes)", path.display(), f.contents.len());
    }
    println!("verification: {}", if report.passed { "passed" } else { "FAILED" });
    Ok(())
}
