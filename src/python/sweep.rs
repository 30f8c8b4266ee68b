//! Sweeps from Python: the stages of `wholearm::sweep` (the sweep file's
//! points, one point's run, the result files), so that `wholearm.sweep`
//! can run the points in threads or as Ray tasks and still write the table
//! `wholearm sweep` writes, row for row.

use std::path::{Path, PathBuf};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use wholearm::sweep::{Point, PointResult, PointStatus, Sweep, outputs, run_point};
use wholearm_formats::scenario::FieldError;

use crate::{input_error, read_text, write_atomic};

/// Read and validate the sweep file at `path` (its `base` relative to it).
fn load(py: Python<'_>, path: &Path) -> PyResult<Sweep> {
    let text = read_text(&path.to_path_buf())?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    Sweep::from_json(&text, |base| {
        let p = dir.join(base);
        std::fs::read_to_string(&p).map_err(|e| format!("{}: cannot read: {e}", p.display()))
    })
    .map_err(|e| {
        input_error(
            py,
            &FieldError::new(e.field, e.message),
            Some(&path.display().to_string()),
        )
    })
}

/// The sweep file at `path`: `(digest, axis paths, points as JSON, verify,
/// point_time_limit_s)`. Raises `InputError` naming the field of a bad file.
#[pyfunction]
#[allow(clippy::type_complexity)]
pub fn sweep_points(py: Python<'_>, path: PathBuf) -> PyResult<(String, Vec<String>, Vec<String>, bool, f64)> {
    let sweep = load(py, &path)?;
    let points = sweep
        .points()
        .iter()
        .map(|p| serde_json::to_string(p).expect("points serialise"))
        .collect();
    let axes = sweep.axis_paths().iter().map(|s| s.to_string()).collect();
    Ok((
        sweep.digest(),
        axes,
        points,
        sweep.spec.verify,
        sweep.spec.point_time_limit_s,
    ))
}

fn parse_point(text: &str) -> PyResult<Point> {
    serde_json::from_str(text).map_err(|e| PyValueError::new_err(format!("not a sweep point: {e}")))
}

/// Plan and verify each point (JSON from `sweep_points`), in order, with the
/// GIL released; each row as JSON.
#[pyfunction]
pub fn sweep_run_points(py: Python<'_>, points: Vec<String>, verify: bool) -> PyResult<Vec<String>> {
    let points: Vec<Point> = points.iter().map(|p| parse_point(p)).collect::<PyResult<_>>()?;
    Ok(py.detach(|| {
        points
            .iter()
            .map(|p| serde_json::to_string(&run_point(p, verify)).expect("rows serialise"))
            .collect()
    }))
}

/// The row of a point that did not finish: `status` is `panicked` or
/// `timed_out`, `message` says why.
#[pyfunction]
pub fn sweep_failed_row(point: &str, status: &str, message: &str) -> PyResult<String> {
    let status = match status {
        "panicked" => PointStatus::Panicked,
        "timed_out" => PointStatus::TimedOut,
        other => {
            return Err(PyValueError::new_err(format!(
                "status: `{other}` is not panicked or timed_out"
            )));
        }
    };
    let row = PointResult::failed(&parse_point(point)?, status, message);
    Ok(serde_json::to_string(&row).expect("rows serialise"))
}

/// Write the result files of the sweep at `path` from `rows` (JSON, any
/// order) into the folder `out` (created): results.csv, results.parquet and
/// the maps, as `wholearm sweep` writes them. Returns the paths.
#[pyfunction]
pub fn sweep_write(py: Python<'_>, path: PathBuf, rows: Vec<String>, out: PathBuf) -> PyResult<Vec<PathBuf>> {
    let sweep = load(py, &path)?;
    let rows: Vec<PointResult> = rows
        .iter()
        .map(|r| serde_json::from_str(r).map_err(|e| PyValueError::new_err(format!("not a sweep row: {e}"))))
        .collect::<PyResult<_>>()?;
    let files = outputs(&sweep, &rows).map_err(PyValueError::new_err)?;
    std::fs::create_dir_all(&out)
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: cannot create: {e}", out.display())))?;
    files
        .iter()
        .map(|f| {
            let p = out.join(&f.name);
            write_atomic(&p, &f.bytes).map(|_| p)
        })
        .collect()
}
