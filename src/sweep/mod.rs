//! Sweeps: many plan + verify runs over a grid or random samples of scenario
//! fields, summed up as a table (CSV, Parquet) and a feasibility/cost map.
//!
//! Stages, each usable alone (the CLI runs them locally in parallel, the
//! Python package distributes [`run_point`] over a Ray cluster):
//! 1. [`Sweep::from_json`]: parse and validate the sweep file (errors name
//!    the field) and its base scenario;
//! 2. [`Sweep::points`]: the points, each a scenario with the axis values set;
//! 3. [`run_point`]: plan, then verify, one point into a [`PointResult`]
//!    (deterministic but for its two wall times);
//! 4. [`outputs`]: the result files of all rows, in point order.

mod map;
mod point;
mod spec;
mod table;

pub use map::{MapKind, heatmap_svg, map_html};
pub use point::{PointResult, PointStatus, run_point};
pub use spec::{Axis, MAX_POINTS, Point, SWEEP_FORMAT, Sampling, Sweep, SweepError, SweepSpec};
pub use table::{Column, Table};

/// Name of the journal a run appends each finished point to (one JSON
/// [`PointResult`] per line), so that a rerun skips them.
pub const JOURNAL: &str = "points.jsonl";

/// One output file: its name in the results folder and its bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputFile {
    /// File name.
    pub name: String,
    /// Contents.
    pub bytes: Vec<u8>,
}

/// The result files of a finished sweep: `results.csv`, `results.parquet`,
/// and, when the sweep has two axes or more, `map_feasibility.svg`,
/// `map_cost.svg` and `map.html`. `rows` may come in any order; they are
/// written in point order.
pub fn outputs(sweep: &Sweep, rows: &[PointResult]) -> Result<Vec<OutputFile>, String> {
    let mut rows = rows.to_vec();
    rows.sort_by_key(|r| r.index);
    let table = Table::new(&sweep.axis_paths(), &rows);
    let csv = table.to_csv();
    let parquet = table.to_parquet().map_err(|e| format!("cannot write Parquet: {e}"))?;
    let mut files = vec![
        OutputFile {
            name: "results.csv".into(),
            bytes: csv.clone().into_bytes(),
        },
        OutputFile {
            name: "results.parquet".into(),
            bytes: parquet,
        },
    ];
    if let Some((jx, jy)) = sweep.map_axes() {
        let paths = sweep.axis_paths();
        let names = (paths[jx], paths[jy]);
        let title = sweep.spec.name.clone().unwrap_or_else(|| "sweep".into());
        let feasibility = heatmap_svg(
            &format!("{title}: feasibility"),
            &rows,
            (jx, jy),
            names,
            MapKind::Feasibility,
        );
        let cost = heatmap_svg(&format!("{title}: cost (31)"), &rows, (jx, jy), names, MapKind::Cost);
        let html = map_html(&title, &feasibility, &cost, &rows, &csv);
        files.push(OutputFile {
            name: "map_feasibility.svg".into(),
            bytes: feasibility.into_bytes(),
        });
        files.push(OutputFile {
            name: "map_cost.svg".into(),
            bytes: cost.into_bytes(),
        });
        files.push(OutputFile {
            name: "map.html".into(),
            bytes: html.into_bytes(),
        });
    }
    Ok(files)
}
