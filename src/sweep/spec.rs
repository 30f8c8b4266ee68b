//! The sweep file: a base scenario, axes over numeric scenario fields named by
//! path, grid or seeded random sampling; parsed, then validated once (errors
//! name the field), then expanded into points.

use std::fmt;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

use wholearm_formats::scenario::{PAPER_SCENARIO_JSON, Scenario, parse_json};

/// Version of the sweep file format this build reads.
pub const SWEEP_FORMAT: u32 = 1;

/// A sweep file (`"format": 1`). Unknown fields are rejected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Format version; must equal [`SWEEP_FORMAT`].
    pub format: u32,
    /// A name for the sweep (titles of the map) [the file's stem].
    #[serde(default)]
    pub name: Option<String>,
    /// The base scenario file, relative to the sweep file; the built-in paper
    /// scenario when absent.
    #[serde(default)]
    pub base: Option<String>,
    /// Fields of the base set to fixed values before the axes, by path
    /// (e.g. `{"task.goal.z_m": 0.2}`) [none].
    #[serde(default)]
    pub set: BTreeMap<String, f64>,
    /// The axes, at least one.
    pub axes: Vec<Axis>,
    /// How the axes combine [grid].
    #[serde(default)]
    pub sampling: Sampling,
    /// Verify each plan that was found [true].
    #[serde(default = "default_true")]
    pub verify: bool,
    /// Wall time one point may take (plan and verify) before it is stopped
    /// and recorded as timed out, s [120].
    #[serde(default = "default_time_limit")]
    pub point_time_limit_s: f64,
    /// The two axis paths of the feasibility/cost map [the first two axes].
    #[serde(default)]
    pub map: Option<[String; 2]>,
}

fn default_true() -> bool {
    true
}

fn default_time_limit() -> f64 {
    120.0
}

/// One axis: a numeric scenario field and the values it takes. Exactly one
/// of `values`, `linspace`, `range` is given; `range` only with random
/// sampling (uniform in `[lo, hi]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// The field, as a path into the scenario JSON: `friction`,
    /// `task.goal.x_m`, `object.shape.semi_axes_m[0]`,
    /// `fingers[1].links[0].length_m`.
    pub path: String,
    /// The values, in order.
    #[serde(default)]
    pub values: Option<Vec<f64>>,
    /// `[from, to, count]`: `count` evenly spaced values, both ends included.
    #[serde(default)]
    pub linspace: Option<(f64, f64, usize)>,
    /// `[lo, hi]`, for random sampling.
    #[serde(default)]
    pub range: Option<[f64; 2]>,
}

/// How the axes combine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Sampling {
    /// Every combination; the last axis varies fastest.
    #[default]
    Grid,
    /// `count` points, each axis drawn independently (uniform in a `range`,
    /// uniform among `values`/`linspace`) from a ChaCha8 stream of `seed`.
    Random {
        /// Number of points.
        count: usize,
        /// Seed of the draws.
        seed: u64,
    },
}

/// A sweep file that cannot be run: the field and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct SweepError {
    /// JSON path of the offending field (`axes[1].path`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

fn err(field: impl Into<String>, message: impl fmt::Display) -> SweepError {
    SweepError {
        field: field.into(),
        message: message.to_string(),
    }
}

/// One point of a sweep: its index, the axis values, and the scenario JSON
/// with those values set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Position in the sweep's point list (grid order, or draw order).
    pub index: usize,
    /// One value per axis, in axis order.
    pub params: Vec<f64>,
    /// The base scenario with the values set.
    pub scenario: Value,
}

/// A validated sweep: the spec, its base scenario JSON and its points.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The spec as read.
    pub spec: SweepSpec,
    /// The base scenario's JSON.
    pub base: Value,
    /// The axis paths, parsed.
    paths: Vec<Vec<PathStep>>,
}

/// One step of a field path.
#[derive(Debug, Clone, PartialEq)]
enum PathStep {
    Key(String),
    Index(usize),
}

/// Parse `a.b[0].c` into steps.
fn parse_path(path: &str) -> Result<Vec<PathStep>, String> {
    let mut steps = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!(
                "`{path}`: expected names separated by `.`, each with optional `[index]`"
            ));
        }
        steps.push(PathStep::Key(key.to_string()));
        while !rest.is_empty() {
            let close = rest.find(']').filter(|_| rest.starts_with('['));
            let index = close.and_then(|c| rest[1..c].parse::<usize>().ok());
            let (Some(c), Some(i)) = (close, index) else {
                return Err(format!("`{path}`: bad index in `{part}`"));
            };
            steps.push(PathStep::Index(i));
            rest = &rest[c + 1..];
        }
    }
    Ok(steps)
}

/// A JSON number for `v`: an integer when `v` is whole (so integer fields
/// such as `planner.seed` accept it), else a float.
fn json_number(v: f64) -> Value {
    if v.fract() == 0.0 && v.abs() < 9.0e15 {
        Value::from(v as i64)
    } else {
        Value::from(v)
    }
}

/// Set the field at `steps` of `doc` to `v`. Objects along the way are
/// created when missing (a field the base leaves at its default); array
/// indices must exist.
fn set_path(doc: &mut Value, steps: &[PathStep], v: f64) -> Result<(), String> {
    let mut at = doc;
    for step in steps {
        at = match step {
            PathStep::Key(k) => {
                if at.is_null() {
                    *at = Value::Object(Default::default());
                }
                let obj = at
                    .as_object_mut()
                    .ok_or_else(|| format!("`{k}` is not inside an object"))?;
                obj.entry(k.clone()).or_insert(Value::Null)
            }
            PathStep::Index(i) => {
                let arr = at
                    .as_array_mut()
                    .ok_or_else(|| format!("[{i}] indexes something that is not an array"))?;
                let len = arr.len();
                arr.get_mut(*i)
                    .ok_or_else(|| format!("index {i} out of range (length {len})"))?
            }
        };
    }
    if !(at.is_null() || at.is_number()) {
        return Err("the field is not a number".into());
    }
    *at = json_number(v);
    Ok(())
}

impl Axis {
    /// The axis' listed values (`values` or `linspace`), if any.
    fn listed(&self) -> Option<Vec<f64>> {
        if let Some(v) = &self.values {
            return Some(v.clone());
        }
        self.linspace.map(|(from, to, count)| match count {
            1 => vec![from],
            _ => (0..count)
                .map(|i| from + (to - from) * i as f64 / (count - 1) as f64)
                .collect(),
        })
    }

    fn validate(&self, field: &str, sampling: &Sampling) -> Result<(), SweepError> {
        let given = [self.values.is_some(), self.linspace.is_some(), self.range.is_some()];
        if given.iter().filter(|g| **g).count() != 1 {
            return Err(err(field, "give exactly one of `values`, `linspace`, `range`"));
        }
        if let Some(v) = &self.values {
            if v.is_empty() {
                return Err(err(format!("{field}.values"), "must not be empty"));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(err(format!("{field}.values[{i}]"), "must be a finite number"));
            }
        }
        if let Some((from, to, count)) = self.linspace {
            if !(from.is_finite() && to.is_finite()) {
                return Err(err(format!("{field}.linspace"), "ends must be finite numbers"));
            }
            if count == 0 {
                return Err(err(format!("{field}.linspace"), "count must be at least 1"));
            }
        }
        if let Some([lo, hi]) = self.range {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(err(format!("{field}.range"), "must be [lo, hi] with finite lo ≤ hi"));
            }
            if matches!(sampling, Sampling::Grid) {
                return Err(err(
                    format!("{field}.range"),
                    "a range needs random sampling; a grid needs `values` or `linspace`",
                ));
            }
        }
        Ok(())
    }

    /// Values to check against the scenario's validation one at a time.
    fn probe_values(&self) -> Vec<f64> {
        self.listed()
            .unwrap_or_else(|| self.range.map(|r| r.to_vec()).unwrap_or_default())
    }
}

/// Largest number of points a sweep may have.
pub const MAX_POINTS: usize = 10_000_000;

impl Sweep {
    /// Validate `spec` against its base scenario JSON (`base_json`, the
    /// paper's when `None`). The base with `set` applied must be a valid
    /// scenario. Every axis value is set alone into it and the result parsed
    /// as a scenario, so a typo'd path, a field that is not a number or an
    /// unknown field is an error here, naming the axis. Whether a value makes
    /// sense (a negative friction, a goal inside the palm) is the scenario's
    /// validation, run per point: such points are recorded as `bad_input`
    /// with the scenario's message, a region of the map like any other.
    pub fn new(spec: SweepSpec, base_json: Option<&str>) -> Result<Sweep, SweepError> {
        if spec.format != SWEEP_FORMAT {
            return Err(err("format", format!("must be {SWEEP_FORMAT}, found {}", spec.format)));
        }
        let base_text = base_json.unwrap_or(PAPER_SCENARIO_JSON);
        let mut base: Value = serde_json::from_str(base_text).map_err(|e| err("base", e))?;
        for (path, &v) in &spec.set {
            let field = format!("set.{path}");
            if !v.is_finite() {
                return Err(err(field, "must be a finite number"));
            }
            let steps = parse_path(path).map_err(|m| err(&field, m))?;
            set_path(&mut base, &steps, v).map_err(|m| err(&field, m))?;
        }
        Scenario::from_json(&base.to_string()).map_err(|e| {
            let what = if spec.set.is_empty() {
                "the base scenario"
            } else {
                "the base scenario with `set` applied"
            };
            err(
                if spec.set.is_empty() { "base" } else { "set" },
                format!("{what} is invalid: {e}"),
            )
        })?;
        if spec.axes.is_empty() {
            return Err(err("axes", "give at least one axis"));
        }
        if let Sampling::Random { count: 0, .. } = spec.sampling {
            return Err(err("sampling.count", "must be at least 1"));
        }
        if !(spec.point_time_limit_s > 0.0 && spec.point_time_limit_s.is_finite()) {
            return Err(err("point_time_limit_s", "must be a finite number > 0"));
        }
        let mut paths = Vec::new();
        for (i, axis) in spec.axes.iter().enumerate() {
            let field = format!("axes[{i}]");
            axis.validate(&field, &spec.sampling)?;
            let steps = parse_path(&axis.path).map_err(|m| err(format!("{field}.path"), m))?;
            if spec.axes[..i].iter().any(|a| a.path == axis.path) {
                return Err(err(
                    format!("{field}.path"),
                    format!("`{}` is already an axis", axis.path),
                ));
            }
            for v in axis.probe_values() {
                let mut doc = base.clone();
                set_path(&mut doc, &steps, v)
                    .map_err(|m| err(format!("{field}.path"), format!("`{}`: {m}", axis.path)))?;
                parse_json::<Scenario>(&doc.to_string())
                    .map_err(|e| err(format!("{field}.path"), format!("`{}` = {v}: {e}", axis.path)))?;
            }
            paths.push(steps);
        }
        if let Some(map) = &spec.map {
            for (j, p) in map.iter().enumerate() {
                if !spec.axes.iter().any(|a| &a.path == p) {
                    return Err(err(format!("map[{j}]"), format!("`{p}` is not one of the axes")));
                }
            }
        }
        let sweep = Sweep { spec, base, paths };
        let n = sweep.len();
        if n > MAX_POINTS {
            return Err(err("axes", format!("{n} points exceed the limit of {MAX_POINTS}")));
        }
        Ok(sweep)
    }

    /// Parse a sweep file's text and validate it; `read_base` reads the base
    /// scenario named by the file (the CLI resolves it against the sweep
    /// file's folder).
    pub fn from_json(text: &str, read_base: impl FnOnce(&str) -> Result<String, String>) -> Result<Sweep, SweepError> {
        let spec: SweepSpec = parse_json(text).map_err(|e| err(e.field, e.reason))?;
        let base = match &spec.base {
            Some(p) => Some(read_base(p).map_err(|m| err("base", m))?),
            None => None,
        };
        Sweep::new(spec, base.as_deref())
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        match self.spec.sampling {
            Sampling::Grid => self
                .spec
                .axes
                .iter()
                .map(|a| a.listed().map_or(0, |v| v.len()))
                .fold(1usize, |n, k| n.saturating_mul(k)),
            Sampling::Random { count, .. } => count,
        }
    }

    /// No points (never, for a validated sweep).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The axis paths, in order.
    pub fn axis_paths(&self) -> Vec<&str> {
        self.spec.axes.iter().map(|a| a.path.as_str()).collect()
    }

    /// The axis values of every point, in point order.
    pub fn params(&self) -> Vec<Vec<f64>> {
        match self.spec.sampling {
            Sampling::Grid => {
                let lists: Vec<Vec<f64>> = self.spec.axes.iter().map(|a| a.listed().unwrap_or_default()).collect();
                let n = self.len();
                (0..n)
                    .map(|mut k| {
                        let mut p = vec![0.0; lists.len()];
                        for (j, list) in lists.iter().enumerate().rev() {
                            p[j] = list[k % list.len()];
                            k /= list.len();
                        }
                        p
                    })
                    .collect()
            }
            Sampling::Random { count, seed } => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                (0..count)
                    .map(|_| {
                        self.spec
                            .axes
                            .iter()
                            .map(|a| match (a.range, a.listed()) {
                                (Some([lo, hi]), _) => lo + (hi - lo) * rng.random::<f64>(),
                                (None, Some(list)) => list[rng.random_range(0..list.len())],
                                (None, None) => unreachable!("validated: one of values, linspace, range"),
                            })
                            .collect()
                    })
                    .collect()
            }
        }
    }

    /// Point `index` with `params` set into the base scenario.
    pub fn point(&self, index: usize, params: &[f64]) -> Point {
        let mut scenario = self.base.clone();
        for (steps, &v) in self.paths.iter().zip(params) {
            set_path(&mut scenario, steps, v).expect("validated: the path exists and holds a number");
        }
        Point {
            index,
            params: params.to_vec(),
            scenario,
        }
    }

    /// All points, in order.
    pub fn points(&self) -> Vec<Point> {
        self.params()
            .iter()
            .enumerate()
            .map(|(i, p)| self.point(i, p))
            .collect()
    }

    /// The two axes of the map, as indices into the axes (the first two by
    /// default); `None` with a single axis.
    pub fn map_axes(&self) -> Option<(usize, usize)> {
        let find = |p: &str| self.spec.axes.iter().position(|a| a.path == p);
        match &self.spec.map {
            Some([x, y]) => Some((find(x)?, find(y)?)),
            None if self.spec.axes.len() >= 2 => Some((0, 1)),
            None => None,
        }
    }

    /// A digest of the spec and base that names this sweep in its results
    /// folder (a rerun resumes only the same sweep).
    pub fn digest(&self) -> String {
        let text = serde_json::to_string(&(&self.spec, &self.base)).expect("specs serialise");
        // FNV-1a, 64 bit: a name, not a security measure.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in text.bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
        format!("{h:016x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(axes: &str, sampling: &str) -> String {
        format!(r#"{{"format": 1, "axes": {axes}{sampling}}}"#)
    }

    fn sweep(text: &str) -> Result<Sweep, SweepError> {
        Sweep::from_json(text, |_| Err("no files in this test".into()))
    }

    #[test]
    fn grid_order_last_axis_fastest() {
        let s = sweep(&spec(
            r#"[{"path": "task.goal.x_m", "linspace": [-0.01, 0.01, 3]}, {"path": "friction", "values": [0.2, 0.3]}]"#,
            "",
        ))
        .unwrap();
        assert_eq!(s.len(), 6);
        let p = s.params();
        assert_eq!(p[0], vec![-0.01, 0.2]);
        assert_eq!(p[1], vec![-0.01, 0.3]);
        assert_eq!(p[5], vec![0.01, 0.3]);
        let point = s.point(5, &p[5]);
        assert_eq!(point.scenario["friction"], serde_json::json!(0.3));
        assert_eq!(point.scenario["task"]["goal"]["x_m"], serde_json::json!(0.01));
    }

    #[test]
    fn indexed_paths_and_integer_fields() {
        let s = sweep(&spec(
            r#"[{"path": "object.shape.semi_axes_m[0]", "values": [0.17]}, {"path": "planner.seed", "values": [7]}]"#,
            "",
        ))
        .unwrap();
        let point = &s.points()[0];
        assert_eq!(
            point.scenario["object"]["shape"]["semi_axes_m"][0],
            serde_json::json!(0.17)
        );
        assert_eq!(point.scenario["planner"]["seed"], serde_json::json!(7));
        assert!(Scenario::from_json(&point.scenario.to_string()).is_ok());
    }

    #[test]
    fn values_the_scenario_rejects_are_points_not_errors() {
        // A goal turned by 10° at z = 0.15 m puts the ellipse into the palm:
        // the point is invalid, the sweep is not.
        let s = sweep(&spec(r#"[{"path": "task.goal.angle_deg", "values": [0, 10]}]"#, "")).unwrap();
        let points = s.points();
        assert!(Scenario::from_json(&points[0].scenario.to_string()).is_ok());
        let e = Scenario::from_json(&points[1].scenario.to_string()).unwrap_err();
        assert!(e.to_string().contains("palm"), "{e}");
        // `set` moves the base first.
        let lifted = sweep(&spec(
            r#"[{"path": "task.goal.angle_deg", "values": [10]}]"#,
            r#", "set": {"task.goal.z_m": 0.2}"#,
        ));
        assert!(Scenario::from_json(&lifted.unwrap().points()[0].scenario.to_string()).is_ok());
    }

    #[test]
    fn random_sampling_is_seeded() {
        let text = spec(
            r#"[{"path": "friction", "range": [0.1, 0.3]}, {"path": "task.goal.x_m", "values": [0.0, 0.01]}]"#,
            r#", "sampling": {"type": "random", "count": 5, "seed": 3}"#,
        );
        let a = sweep(&text).unwrap().params();
        assert_eq!(a, sweep(&text).unwrap().params());
        assert_eq!(a.len(), 5);
        assert!(
            a.iter()
                .all(|p| (0.1..=0.3).contains(&p[0]) && (p[1] == 0.0 || p[1] == 0.01))
        );
        let other = text.replace("\"seed\": 3", "\"seed\": 4");
        assert_ne!(a, sweep(&other).unwrap().params());
    }

    #[test]
    fn bad_sweeps_name_the_field() {
        let cases = [
            (
                spec(r#"[{"path": "friction", "values": [0.2]}]"#, "").replace("\"format\": 1", "\"format\": 2"),
                "format",
            ),
            (spec("[]", ""), "axes"),
            (spec(r#"[{"path": "frition", "values": [0.2]}]"#, ""), "axes[0].path"),
            (
                spec(r#"[{"path": "planner.seed", "values": [0.5]}]"#, ""),
                "axes[0].path",
            ),
            (
                spec(
                    r#"[{"path": "friction", "values": [0.2]}]"#,
                    r#", "set": {"friction": -1}"#,
                ),
                "set",
            ),
            (
                spec(
                    r#"[{"path": "friction", "values": [0.2]}]"#,
                    r#", "set": {"task.gaol.x_m": 0}"#,
                ),
                "set",
            ),
            (spec(r#"[{"path": "task..x_m", "values": [0.2]}]"#, ""), "axes[0].path"),
            (
                spec(r#"[{"path": "object.shape.semi_axes_m[5]", "values": [0.2]}]"#, ""),
                "axes[0].path",
            ),
            (spec(r#"[{"path": "task.goal", "values": [0.2]}]"#, ""), "axes[0].path"),
            (spec(r#"[{"path": "friction", "values": []}]"#, ""), "axes[0].values"),
            (spec(r#"[{"path": "friction"}]"#, ""), "axes[0]"),
            (
                spec(r#"[{"path": "friction", "range": [0.1, 0.2]}]"#, ""),
                "axes[0].range",
            ),
            (
                spec(r#"[{"path": "friction", "linspace": [0.1, 0.2, 0]}]"#, ""),
                "axes[0].linspace",
            ),
            (
                spec(r#"[{"path": "friction", "values": [0.2], "step": 1}]"#, ""),
                "axes[0]",
            ),
            (
                spec(
                    r#"[{"path": "friction", "values": [0.2]}, {"path": "friction", "values": [0.3]}]"#,
                    "",
                ),
                "axes[1].path",
            ),
            (
                spec(
                    r#"[{"path": "friction", "values": [0.2]}]"#,
                    r#", "map": ["friction", "task.goal.x_m"]"#,
                ),
                "map[1]",
            ),
            (
                spec(
                    r#"[{"path": "friction", "values": [0.2]}]"#,
                    r#", "point_time_limit_s": 0"#,
                ),
                "point_time_limit_s",
            ),
            (
                spec(r#"[{"path": "friction", "values": [0.2]}]"#, r#", "base": "x.json""#),
                "base",
            ),
        ];
        for (text, field) in cases {
            let e = sweep(&text).expect_err(&text);
            assert!(e.field.starts_with(field), "{text}: expected field {field}, got {e}");
        }
    }
}
