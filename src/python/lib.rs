//! `wholearm._wholearm`: the Python extension module behind the `wholearm`
//! package (PyO3, abi3). It calls the Rust libraries directly: scenarios
//! and plans are `wholearm-formats` values, planning is
//! [`wholearm::pipeline::plan`] (the CLI's own stage, so plans are
//! bit-identical to `wholearm plan`), verification is `wholearm-verify`,
//! rendering and the MuJoCo export are the root crate's. The GIL is released
//! while Rust computes (planning, verification, rollouts, rendering).
//!
//! Arrays handed to Python are numpy `float64` arrays (bool for masks) with
//! the shapes and units given in each getter's docstring and in
//! `python/wholearm/_wholearm.pyi`.
#![warn(missing_docs)]

use std::path::PathBuf;

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1};
use pyo3::create_exception;
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use wholearm::mjcf::{MjcfSettings, mjcf_files};
use wholearm::pipeline::{self, PlanError, PlanRequest};
use wholearm_formats::plan::Plan as PlanData;
use wholearm_formats::scenario::{FieldError, PAPER_SCENARIO_JSON, Scenario as ScenarioData};
use wholearm_reference::{JointReference, Tracking, lemke_rollout};
use wholearm_verify::VerifySettings;
use wholearm_verify::verifier::Trajectory;

mod sweep;

create_exception!(
    _wholearm,
    InputError,
    PyValueError,
    "Bad input: a scenario, plan or option that fails validation. `field` names it (its JSON path, e.g. `fingers[1].links[0].mass_kg`, or the keyword argument), `reason` says why; the CLI exits with code 2 on the same input."
);
create_exception!(
    _wholearm,
    InfeasibleError,
    PyRuntimeError,
    "The planner ran and found no plan (the CLI's exit code 1); the message names the cause and the furthest time reached."
);

/// An [`InputError`] for `e`, with `field` and `reason` attributes; the
/// message is `context: field: reason` (or `field: reason`).
fn input_error(py: Python<'_>, e: &FieldError, context: Option<&str>) -> PyErr {
    let msg = match context {
        Some(c) => format!("{c}: {e}"),
        None => e.to_string(),
    };
    let err = InputError::new_err(msg);
    let value = err.value(py);
    // Setting attributes on a fresh exception instance cannot fail.
    let _ = value.setattr("field", &e.field);
    let _ = value.setattr("reason", &e.reason);
    err
}

fn plan_error(py: Python<'_>, e: PlanError) -> PyErr {
    match &e {
        PlanError::Input(f) => input_error(py, f, None),
        PlanError::Infeasible(_) => InfeasibleError::new_err(e.to_string()),
    }
}

fn read_text(path: &PathBuf) -> PyResult<String> {
    std::fs::read_to_string(path).map_err(|e| PyOSError::new_err(format!("{}: cannot read: {e}", path.display())))
}

/// Parse `text` with `parse`; a bad field raises `InputError`, with `path` as
/// context when the text came from a file.
fn parse_text<T>(
    py: Python<'_>,
    text: &str,
    path: Option<&PathBuf>,
    parse: impl Fn(&str) -> Result<T, FieldError>,
) -> PyResult<T> {
    let context = path.map(|p| p.display().to_string());
    parse(text).map_err(|e| input_error(py, &e, context.as_deref()))
}

/// Read the file at `path` and parse it with `parse` (see [`parse_text`]).
fn parse_file<T>(py: Python<'_>, path: &PathBuf, parse: impl Fn(&str) -> Result<T, FieldError>) -> PyResult<T> {
    parse_text(py, &read_text(path)?, Some(path), parse)
}

/// Write `text` to `path` atomically: a temporary file beside it, then rename.
fn write_atomic(path: &std::path::Path, text: impl AsRef<[u8]>) -> PyResult<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| PyOSError::new_err(format!("{}: not a file path", path.display())))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    std::fs::write(&tmp, text).map_err(|e| PyOSError::new_err(format!("{}: cannot write: {e}", tmp.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        PyOSError::new_err(format!("{}: cannot write: {e}", path.display()))
    })
}

/// `json.loads(text)`.
fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// `json.dumps(value)`: Python's float repr is the shortest round-trip
/// text, and serde_json parses it exactly, so no number changes on the way.
fn json_dumps(value: &Bound<'_, PyAny>) -> PyResult<String> {
    value.py().import("json")?.call_method1("dumps", (value,))?.extract()
}

/// Two numpy matrices (angles and velocities).
type MatrixPair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

fn matrix<'py>(py: Python<'py>, rows: usize, cols: usize, data: Vec<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((rows, cols), data)
        .expect("row-major data of rows × cols")
        .into_pyarray(py)
}

fn vector<'py>(py: Python<'py>, data: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    Array1::from_vec(data).into_pyarray(py)
}

/// A scenario: hand, object, friction, task and planner settings, validated
/// once when made (the same checks and errors as the CLI).
#[pyclass(module = "wholearm", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct Scenario {
    inner: ScenarioData,
}

#[pymethods]
impl Scenario {
    /// The paper's task (Yashima & Yamaguchi, sec. 5), `data/paper_2002.json`.
    #[staticmethod]
    fn paper() -> Self {
        Scenario {
            inner: ScenarioData::paper(),
        }
    }

    /// Parse and validate a scenario JSON text. Raises `InputError` naming the field.
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<Self> {
        parse_text(py, text, None, ScenarioData::from_json).map(|inner| Scenario { inner })
    }

    /// Load a scenario file. Raises `OSError` if it cannot be read,
    /// `InputError` naming the field if it is invalid.
    #[staticmethod]
    fn from_file(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        parse_file(py, &path, ScenarioData::from_json).map(|inner| Scenario { inner })
    }

    /// Build a scenario from a dict of the file's structure (as `to_dict`
    /// returns). Raises `InputError` naming the field.
    #[staticmethod]
    fn from_dict(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<Self> {
        let text = json_dumps(d.as_any())?;
        Self::from_json(py, &text)
    }

    /// The scenario as a dict (every field, defaults filled in).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_loads(py, &self.json())
    }

    /// The scenario as pretty JSON text.
    fn json(&self) -> String {
        serde_json::to_string_pretty(&self.inner).expect("scenarios serialise")
    }

    /// Short name of the scenario.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Number of joints of the hand (all fingers).
    #[getter]
    fn n_joints(&self) -> usize {
        self.inner.n_joints()
    }

    /// Task duration, s.
    #[getter]
    fn duration_s(&self) -> f64 {
        self.inner.task.duration_s
    }

    /// Goal pose `(x m, z m, φ rad)`, shape (3,).
    #[getter]
    fn goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector(py, self.inner.task.goal.to_q().to_vec())
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, joints={}, duration_s={})",
            self.inner.name,
            self.inner.n_joints(),
            self.inner.task.duration_s
        )
    }
}

/// A plan: the joint torque trajectory, contact-mode segments and planned
/// states, exactly the file `wholearm plan` writes. Arrays are numpy float64.
#[pyclass(module = "wholearm", frozen)]
#[derive(Clone)]
pub struct Plan {
    inner: PlanData,
}

impl Plan {
    fn n_joints(&self) -> usize {
        self.inner.scenario.n_joints()
    }

    /// Sample rows as a matrix: `f(sample)` gives `cols` values per sample.
    fn sample_matrix<'py>(
        &self,
        py: Python<'py>,
        cols: usize,
        f: impl Fn(&wholearm_formats::plan::PlannedSample) -> Vec<f64>,
    ) -> Bound<'py, PyArray2<f64>> {
        let s = &self.inner.states;
        matrix(py, s.len(), cols, s.iter().flat_map(f).collect())
    }

    /// Per sample and joint (contact link), `f(contact)` values, `fill` where none.
    fn contact_array<'py>(
        &self,
        py: Python<'py>,
        fill: f64,
        f: impl Fn(&wholearm_formats::plan::PlannedContact) -> [f64; 2],
    ) -> Bound<'py, PyArray3<f64>> {
        let n = self.n_joints();
        let s = &self.inner.states;
        let mut a = Array3::from_elem((s.len(), n, 2), fill);
        for (i, sample) in s.iter().enumerate() {
            // Per link: a palm contact (a goal on the palm) has no joint.
            for c in sample.contacts.iter().filter(|c| !c.is_palm()) {
                let j = self.inner.scenario.joint_offset(c.finger) + c.link;
                let v = f(c);
                a[[i, j, 0]] = v[0];
                a[[i, j, 1]] = v[1];
            }
        }
        a.into_pyarray(py)
    }
}

#[pymethods]
impl Plan {
    /// Parse and validate a plan JSON text. Raises `InputError` naming the field.
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<Self> {
        parse_text(py, text, None, PlanData::from_json).map(|inner| Plan { inner })
    }

    /// Load a plan file (as written by `wholearm plan` or `Plan.save`).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        parse_file(py, &path, PlanData::from_json).map(|inner| Plan { inner })
    }

    /// Write the plan file, byte for byte what `wholearm plan` writes
    /// (atomically: a temporary file, then a rename).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        write_atomic(&path, self.json())
    }

    /// The plan file's text (pretty JSON and a final newline).
    fn json(&self) -> String {
        pipeline::plan_file_text(&self.inner)
    }

    /// The plan as a dict of the file's structure.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_loads(py, &self.json())
    }

    /// The scenario the plan was made for.
    #[getter]
    fn scenario(&self) -> Scenario {
        Scenario {
            inner: self.inner.scenario.clone(),
        }
    }

    /// Torque step `dt`, s.
    #[getter]
    fn dt_s(&self) -> f64 {
        self.inner.dt_s
    }

    /// Seed of the planner's random choices.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// Value of the cost (31), in the unit of its kind (`tau_squared`: N²·m²·s).
    #[getter]
    fn cost(&self) -> f64 {
        self.inner.cost.value
    }

    /// Kind of the cost integrand: `tau_squared` or `abs_power`.
    #[getter]
    fn cost_kind(&self) -> String {
        self.inner.cost.kind.name().to_string()
    }

    /// What produced the plan, e.g. `wholearm 0.1.0 plan (seed 1)`.
    #[getter]
    fn generator(&self) -> String {
        self.inner.generator.clone()
    }

    /// Start time of each torque row, `k·dt`, s; shape (steps,).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let dt = self.inner.dt_s;
        vector(py, (0..self.inner.tau.len()).map(|k| k as f64 * dt).collect())
    }

    /// Joint torques, N·m; shape (steps, joints): row `k` is held over
    /// `[k·dt, (k+1)·dt)`, joints of all fingers in finger order.
    #[getter]
    fn torques<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let t = &self.inner.tau;
        matrix(py, t.len(), self.n_joints(), t.iter().flatten().copied().collect())
    }

    /// Times of the planned samples, s; shape (samples,).
    #[getter]
    fn sample_times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector(py, self.inner.states.iter().map(|s| s.t_s).collect())
    }

    /// Planned object poses `(x m, z m, φ rad)` at the sample times; shape (samples, 3).
    #[getter]
    fn object_poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.sample_matrix(py, 3, |s| s.state.object.to_vec())
    }

    /// Planned object velocities `(ẋ m/s, ż m/s, φ̇ rad/s)`; shape (samples, 3).
    #[getter]
    fn object_velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.sample_matrix(py, 3, |s| s.state.object_velocity.to_vec())
    }

    /// Planned relative joint angles, rad; shape (samples, joints).
    #[getter]
    fn joint_angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.sample_matrix(py, self.n_joints(), |s| s.state.joint_angles_rad.clone())
    }

    /// Planned joint velocities, rad/s; shape (samples, joints).
    #[getter]
    fn joint_velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.sample_matrix(py, self.n_joints(), |s| s.state.joint_velocities_rad_s.clone())
    }

    /// Planned contact forces on the object `(f_N, f_T)`, N, in each
    /// contact's normal/tangent frame, indexed by the touching link's joint
    /// index; 0 where that link carries no planned contact; shape (samples, joints, 2).
    #[getter]
    fn contact_forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.contact_array(py, 0.0, |c| [c.f_n, c.f_t])
    }

    /// Planned contact points on the object, world `(x, z)`, m, indexed as
    /// `contact_forces`; NaN where there is no contact; shape (samples, joints, 2).
    #[getter]
    fn contact_points<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.contact_array(py, f64::NAN, |c| c.point_m)
    }

    /// Which links carry a planned contact at each sample; bool, shape
    /// (samples, joints). A palm contact (in the last sample when the goal
    /// lies on the palm) is not a link's and is left out.
    #[getter]
    fn contact_active<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        let n = self.n_joints();
        let s = &self.inner.states;
        let mut a = Array2::from_elem((s.len(), n), false);
        for (i, sample) in s.iter().enumerate() {
            for c in sample.contacts.iter().filter(|c| !c.is_palm()) {
                a[[i, self.inner.scenario.joint_offset(c.finger) + c.link]] = true;
            }
        }
        a.into_pyarray(py)
    }

    /// The contact-mode segments as `(t0_s, t1_s, mode)` tuples, in time order.
    #[getter]
    fn mode_spans(&self) -> Vec<(f64, f64, String)> {
        self.inner
            .segments
            .iter()
            .map(|s| (s.t0_s, s.t1_s, s.mode.to_string()))
            .collect()
    }

    /// The planned joint trajectory the tracking controller follows (the
    /// piecewise cubic Hermite curve through the samples, as the rapier
    /// comparison uses), at the times `t` (s, shape (T,)): angles (rad) and
    /// velocities (rad/s), each shape (T, joints).
    fn joint_reference<'py>(&self, py: Python<'py>, t: PyReadonlyArray1<'py, f64>) -> PyResult<MatrixPair<'py>> {
        let times = t.as_slice()?.to_vec();
        let reference = JointReference::new(&self.inner);
        let n = self.n_joints();
        let (mut th, mut thd) = (Vec::with_capacity(times.len() * n), Vec::with_capacity(times.len() * n));
        for &ti in &times {
            let (a, b) = reference.at(ti);
            th.extend(a);
            thd.extend(b);
        }
        Ok((matrix(py, times.len(), n, th), matrix(py, times.len(), n, thd)))
    }

    fn __repr__(&self) -> String {
        let modes: Vec<String> = self.inner.segments.iter().map(|s| s.mode.to_string()).collect();
        format!(
            "Plan(scenario={:?}, steps={}, modes={:?}, cost={})",
            self.inner.scenario.name,
            self.inner.tau.len(),
            modes.join(" -> "),
            self.inner.cost.value
        )
    }
}

/// A report: the fields of the JSON the CLI prints, as attributes (numbers,
/// bools, strings, lists and dicts); `to_dict()` and `json()` give it whole.
#[pyclass(module = "wholearm", frozen)]
pub struct Report {
    text: String,
    fields: Py<PyDict>,
}

impl Report {
    fn new(py: Python<'_>, value: &serde_json::Value) -> PyResult<Self> {
        let text = serde_json::to_string_pretty(value).expect("reports serialise");
        let fields = json_loads(py, &text)?.cast_into::<PyDict>()?.unbind();
        Ok(Report { text, fields })
    }
}

#[pymethods]
impl Report {
    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        self.fields
            .bind(py)
            .get_item(name)?
            .ok_or_else(|| pyo3::exceptions::PyAttributeError::new_err(format!("report has no field `{name}`")))
    }

    fn __dir__(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        self.fields.bind(py).keys().extract()
    }

    /// The report as a dict (a copy).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.fields.bind(py).copy()
    }

    /// The report as the CLI prints it with `--json` (without the final newline).
    fn json(&self) -> String {
        self.text.clone()
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let get = |k: &str| {
            self.fields
                .bind(py)
                .get_item(k)
                .ok()
                .flatten()
                .map(|v| v.to_string())
                .unwrap_or_default()
        };
        format!(
            "Report(passed={}, reached={}, final_position_error_m={})",
            get("passed"),
            get("reached"),
            get("final_position_error_m")
        )
    }
}

/// A rollout of the verifier's forward dynamics (Lemke's method every
/// substep), sampled at every plan step `t = k·dt`, `k = 0 … steps`.
#[pyclass(module = "wholearm", frozen)]
pub struct Rollout {
    traj: Trajectory,
}

#[pymethods]
impl Rollout {
    /// Times `k·dt`, s; shape (steps + 1,) (fewer if the state became non-finite).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let dt = self.traj.dt_s;
        vector(py, (0..self.traj.states.len()).map(|k| k as f64 * dt).collect())
    }

    /// Object poses `(x m, z m, φ rad)`; shape (len(times), 3).
    #[getter]
    fn object_poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let s = &self.traj.states;
        matrix(py, s.len(), 3, s.iter().flat_map(|s| s.object).collect())
    }

    /// Object velocities `(ẋ m/s, ż m/s, φ̇ rad/s)`; shape (len(times), 3).
    #[getter]
    fn object_velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let s = &self.traj.states;
        matrix(py, s.len(), 3, s.iter().flat_map(|s| s.object_velocity).collect())
    }

    /// Relative joint angles, rad; shape (len(times), joints).
    #[getter]
    fn joint_angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let s = &self.traj.states;
        let n = s.first().map_or(0, |s| s.joint_angles_rad.len());
        matrix(
            py,
            s.len(),
            n,
            s.iter().flat_map(|s| s.joint_angles_rad.iter().copied()).collect(),
        )
    }

    /// Joint velocities, rad/s; shape (len(times), joints).
    #[getter]
    fn joint_velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let s = &self.traj.states;
        let n = s.first().map_or(0, |s| s.joint_velocities_rad_s.len());
        matrix(
            py,
            s.len(),
            n,
            s.iter()
                .flat_map(|s| s.joint_velocities_rad_s.iter().copied())
                .collect(),
        )
    }

    /// Realised contact-mode spans as `(t0_s, t1_s, mode)` tuples.
    #[getter]
    fn mode_spans(&self) -> Vec<(f64, f64, String)> {
        self.traj
            .modes
            .iter()
            .map(|s| (s.t0_s, s.t1_s, s.mode.to_string()))
            .collect()
    }

    /// Substeps whose LCP was not solved.
    #[getter]
    fn lcp_failures(&self) -> usize {
        self.traj.lcp_failures
    }

    /// Largest penetration seen, m.
    #[getter]
    fn max_penetration_m(&self) -> f64 {
        self.traj.max_penetration_m
    }
}

/// Plan `scenario` as `wholearm plan` does (the GIL is released meanwhile).
///
/// `seed` overrides the scenario's `planner.seed`; `sequence`
/// (`"T0:T1:MODE,..."`) runs that segment sequence from the `grasp`-th
/// initial grasp instead of searching; `grasp_psi` (`"PSI[/EARLIER...],..."`,
/// degrees, as `plan --grasp-psi`) places that grasp's contacts first.
/// Raises `InputError` on bad input (`field` names it), `InfeasibleError`
/// when no plan is found.
#[pyfunction]
#[pyo3(signature = (scenario, seed=None, sequence=None, grasp=0, grasp_psi=None))]
fn plan(
    py: Python<'_>,
    scenario: &Scenario,
    seed: Option<u64>,
    sequence: Option<String>,
    grasp: usize,
    grasp_psi: Option<String>,
) -> PyResult<Plan> {
    let request = PlanRequest {
        seed,
        sequence,
        grasp,
        grasp_psi,
    };
    let scenario = &scenario.inner;
    py.detach(|| pipeline::plan(scenario, &request))
        .map(|inner| Plan { inner })
        .map_err(|e| plan_error(py, e))
}

/// Verify `plan` with the independent forward simulation, as `wholearm
/// verify --json` does (the GIL is released meanwhile); the report has the
/// same fields. `reference="rapier"` adds the rapier2d comparison under
/// `reference` (and the planner's closed loop in rapier under
/// `reference["closed_loop"]`). `substeps` defaults to the CLI's (32,
/// `wholearm_verify::verifier::DEFAULT_SUBSTEPS`). Raises `InputError`
/// naming a bad option.
#[pyfunction]
#[pyo3(signature = (plan, position_tolerance_m=0.002, angle_tolerance_deg=0.5, substeps=None, reference=None))]
fn verify(
    py: Python<'_>,
    plan: &Plan,
    position_tolerance_m: f64,
    angle_tolerance_deg: f64,
    substeps: Option<usize>,
    reference: Option<&str>,
) -> PyResult<Report> {
    let rapier = match reference {
        None => false,
        Some("rapier") => true,
        Some(other) => {
            let e = FieldError::new("reference", format!("{other}: unknown simulator (only `rapier`)"));
            return Err(input_error(py, &e, None));
        }
    };
    let settings = VerifySettings {
        position_tolerance_m,
        angle_tolerance_deg,
        substeps: substeps.unwrap_or(wholearm_verify::verifier::DEFAULT_SUBSTEPS),
        ..VerifySettings::default()
    };
    pipeline::check_verify_settings(&settings).map_err(|e| input_error(py, &e, None))?;
    let data = &plan.inner;
    let value = py.detach(|| pipeline::verify_report_value(data, &settings, rapier));
    Report::new(py, &value)
}

/// Roll out the plan's torques in the verifier's forward dynamics (the GIL
/// is released meanwhile): open loop, or with `tracking=True` the joint PD
/// of the rapier comparison, `τ = τ_plan + kp (θ_ref − θ) + kd (θ̇_ref − θ̇)`
/// evaluated at the start of every substep, `θ_ref` from `Plan.joint_reference`;
/// `substeps` as in [`verify`].
#[pyfunction]
#[pyo3(signature = (plan, tracking=false, kp=None, kd=None, substeps=None))]
fn rollout(
    py: Python<'_>,
    plan: &Plan,
    tracking: bool,
    kp: Option<f64>,
    kd: Option<f64>,
    substeps: Option<usize>,
) -> PyResult<Rollout> {
    let settings = VerifySettings {
        substeps: substeps.unwrap_or(wholearm_verify::verifier::DEFAULT_SUBSTEPS),
        ..VerifySettings::default()
    };
    pipeline::check_verify_settings(&settings).map_err(|e| input_error(py, &e, None))?;
    let defaults = Tracking::default();
    let gains = Tracking {
        kp: kp.unwrap_or(defaults.kp),
        kd: kd.unwrap_or(defaults.kd),
    };
    for (field, v) in [("kp", gains.kp), ("kd", gains.kd)] {
        if !(v >= 0.0 && v.is_finite()) {
            return Err(input_error(
                py,
                &FieldError::new(field, "must be a finite number >= 0"),
                None,
            ));
        }
    }
    let data = &plan.inner;
    let traj = py.detach(|| lemke_rollout(data, &settings, tracking.then_some(&gains)));
    Ok(Rollout { traj })
}

/// Render `plan` into the folder `dir` (created if missing) as `wholearm
/// render` does: snapshots.svg, graph.svg/.dot, plots.svg, index.html.
/// Returns the written paths.
#[pyfunction]
fn render(py: Python<'_>, plan: &Plan, dir: PathBuf) -> PyResult<Vec<PathBuf>> {
    let data = &plan.inner;
    let files = py
        .detach(|| pipeline::render_files(data))
        .map_err(|e| PyRuntimeError::new_err(format!("cannot render: {e}")))?;
    std::fs::create_dir_all(&dir).map_err(|e| PyOSError::new_err(format!("{}: cannot create: {e}", dir.display())))?;
    files
        .iter()
        .map(|f| {
            let p = dir.join(&f.name);
            write_atomic(&p, &f.contents).map(|_| p)
        })
        .collect()
}

fn mjcf_settings(
    capsule_radius_m: Option<f64>,
    substeps: Option<usize>,
    cone: Option<String>,
    impratio: Option<f64>,
    solref: Option<[f64; 2]>,
    solimp: Option<[f64; 5]>,
) -> MjcfSettings {
    let d = MjcfSettings::default();
    MjcfSettings {
        capsule_radius_m: capsule_radius_m.unwrap_or(d.capsule_radius_m),
        substeps: substeps.unwrap_or(d.substeps),
        cone: cone.unwrap_or(d.cone),
        impratio: impratio.unwrap_or(d.impratio),
        solref: solref.unwrap_or(d.solref),
        solimp: solimp.unwrap_or(d.solimp),
    }
}

/// The MuJoCo model of `plan` as `wholearm export --mjcf` writes it: a dict
/// `{"scene.xml": text, "controls.csv": text}`. Options left `None` take the
/// defaults of `mjcf_defaults()`. Raises `InputError` naming a bad option.
#[pyfunction]
#[pyo3(signature = (plan, capsule_radius_m=None, substeps=None, cone=None, impratio=None, solref=None, solimp=None))]
#[allow(clippy::too_many_arguments)]
fn mjcf<'py>(
    py: Python<'py>,
    plan: &Plan,
    capsule_radius_m: Option<f64>,
    substeps: Option<usize>,
    cone: Option<String>,
    impratio: Option<f64>,
    solref: Option<[f64; 2]>,
    solimp: Option<[f64; 5]>,
) -> PyResult<Bound<'py, PyDict>> {
    let settings = mjcf_settings(capsule_radius_m, substeps, cone, impratio, solref, solimp);
    let files = mjcf_files(&plan.inner, &settings).map_err(|e| input_error(py, &e, None))?;
    let d = PyDict::new(py);
    for f in files {
        d.set_item(f.name, f.contents)?;
    }
    Ok(d)
}

/// The default MuJoCo export settings as a dict (capsule_radius_m, substeps,
/// cone, impratio, solref, solimp), and the default tracking gains (kp, kd).
#[pyfunction]
fn mjcf_defaults<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let s = MjcfSettings::default();
    let t = Tracking::default();
    let d = PyDict::new(py);
    d.set_item("capsule_radius_m", s.capsule_radius_m)?;
    d.set_item("substeps", s.substeps)?;
    d.set_item("cone", s.cone)?;
    d.set_item("impratio", s.impratio)?;
    d.set_item("solref", PyList::new(py, s.solref)?)?;
    d.set_item("solimp", PyList::new(py, s.solimp)?)?;
    d.set_item("kp", t.kp)?;
    d.set_item("kd", t.kd)?;
    Ok(d)
}

/// Largest gap, m, between the scenario's ellipse `(a, b)` and the surface
/// MuJoCo's shrunk ellipsoid presents to a capsule of radius `r`.
#[pyfunction]
fn mjcf_offset_error(a: f64, b: f64, r: f64) -> f64 {
    wholearm::mjcf::offset_error(a, b, r)
}

/// The built-in paper scenario's JSON text (`data/paper_2002.json`).
#[pyfunction]
fn paper_scenario_json() -> &'static str {
    PAPER_SCENARIO_JSON
}

/// The extension module `wholearm._wholearm`.
#[pymodule]
fn _wholearm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("InfeasibleError", py.get_type::<InfeasibleError>())?;
    m.add_class::<Scenario>()?;
    m.add_class::<Plan>()?;
    m.add_class::<Report>()?;
    m.add_class::<Rollout>()?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(verify, m)?)?;
    m.add_function(wrap_pyfunction!(rollout, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(mjcf, m)?)?;
    m.add_function(wrap_pyfunction!(mjcf_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(mjcf_offset_error, m)?)?;
    m.add_function(wrap_pyfunction!(paper_scenario_json, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_points, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_run_points, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_failed_row, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_write, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
