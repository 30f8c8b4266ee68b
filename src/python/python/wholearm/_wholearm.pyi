"""Type stubs of the extension module ``wholearm._wholearm`` (Rust, PyO3).

Arrays are numpy ``float64`` (``bool`` for masks). Shapes: ``steps`` torque
rows (``duration / dt``), ``samples`` planned states (every
``planner.sample_every`` steps, always including 0 and the end),
``joints`` = ``Scenario.n_joints`` (all fingers, finger order).
Units: SI; poses ``(x m, z m, φ rad)`` in the scenario's plane.
"""

from os import PathLike
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]
_F64 = npt.NDArray[np.float64]

__version__: str

class InputError(ValueError):
    """Bad input (the CLI's exit code 2). ``field``: the JSON path or option
    name (e.g. ``fingers[1].links[0].mass_kg``, ``sequence``); ``reason``: why."""

    field: str
    reason: str

class InfeasibleError(RuntimeError):
    """The planner ran and found no plan (the CLI's exit code 1)."""

class Scenario:
    """A validated scenario: hand, object, friction, task, planner settings."""

    @staticmethod
    def paper() -> Scenario:
        """The paper's task (Yashima & Yamaguchi, sec. 5), ``data/paper_2002.json``."""
    @staticmethod
    def from_json(text: str) -> Scenario:
        """Parse and validate JSON text; raises ``InputError`` naming the field."""
    @staticmethod
    def from_file(path: _Path) -> Scenario:
        """Load a scenario file; ``OSError`` if unreadable, ``InputError`` if invalid."""
    @staticmethod
    def from_dict(d: dict[str, Any]) -> Scenario:
        """From a dict of the file's structure; raises ``InputError`` naming the field."""
    def to_dict(self) -> dict[str, Any]:
        """Every field (defaults filled in); ``Scenario.from_dict(s.to_dict()) == s``."""
    def json(self) -> str:
        """Pretty JSON text."""
    @property
    def name(self) -> str: ...
    @property
    def n_joints(self) -> int:
        """Joints of the hand, all fingers."""
    @property
    def duration_s(self) -> float:
        """Task duration, s."""
    @property
    def goal(self) -> _F64:
        """Goal pose ``(x m, z m, φ rad)``, shape (3,)."""
    def __eq__(self, other: object) -> bool: ...

class Plan:
    """A plan, exactly the file ``wholearm plan`` writes."""

    @staticmethod
    def from_json(text: str) -> Plan:
        """Parse and validate plan JSON; raises ``InputError`` naming the field."""
    @staticmethod
    def load(path: _Path) -> Plan:
        """Load a plan file (``wholearm plan`` or ``Plan.save``)."""
    def save(self, path: _Path) -> None:
        """Write the plan file, byte for byte what ``wholearm plan`` writes."""
    def json(self) -> str:
        """The plan file's text (pretty JSON, final newline)."""
    def to_dict(self) -> dict[str, Any]: ...
    @property
    def scenario(self) -> Scenario: ...
    @property
    def dt_s(self) -> float:
        """Torque step, s."""
    @property
    def seed(self) -> int: ...
    @property
    def cost(self) -> float:
        """Cost (31); ``tau_squared``: N²·m²·s."""
    @property
    def cost_kind(self) -> str: ...
    @property
    def generator(self) -> str: ...
    @property
    def times(self) -> _F64:
        """Start time ``k·dt`` of each torque row, s; shape (steps,)."""
    @property
    def torques(self) -> _F64:
        """Joint torques, N·m; shape (steps, joints); row k held over [k·dt, (k+1)·dt)."""
    @property
    def sample_times(self) -> _F64:
        """Times of the planned samples, s; shape (samples,)."""
    @property
    def object_poses(self) -> _F64:
        """Planned ``(x m, z m, φ rad)``; shape (samples, 3)."""
    @property
    def object_velocities(self) -> _F64:
        """Planned ``(ẋ m/s, ż m/s, φ̇ rad/s)``; shape (samples, 3)."""
    @property
    def joint_angles(self) -> _F64:
        """Planned relative joint angles, rad; shape (samples, joints)."""
    @property
    def joint_velocities(self) -> _F64:
        """Planned joint velocities, rad/s; shape (samples, joints)."""
    @property
    def contact_forces(self) -> _F64:
        """Planned ``(f_N, f_T)`` on the object, N, by touching link's joint
        index, 0 without contact; shape (samples, joints, 2)."""
    @property
    def contact_points(self) -> _F64:
        """Planned contact points ``(x, z)``, m, NaN without contact; shape (samples, joints, 2)."""
    @property
    def contact_active(self) -> npt.NDArray[np.bool_]:
        """Links carrying a planned contact; shape (samples, joints)."""
    @property
    def mode_spans(self) -> list[tuple[float, float, str]]:
        """Contact-mode segments ``(t0_s, t1_s, mode)``, e.g. ``(1.667, 2.0, "S1.1S1R2")``."""
    def joint_reference(self, t: npt.ArrayLike) -> tuple[_F64, _F64]:
        """Planned joint angles (rad) and velocities (rad/s) at times ``t``
        (s, shape (T,)), each (T, joints): the tracking reference."""

class Report:
    """The fields of ``wholearm verify --json`` as attributes: ``reached``,
    ``passed``, ``final_position_error_m``, ``final_angle_error_deg``,
    ``pmatrix_held``, ``lcp_failures``, ``max_penetration_m``,
    ``realised_modes``, ``planned_modes``, ``failures``, ... and, with
    ``reference="rapier"``, ``reference`` (the rapier comparison)."""

    reached: bool
    passed: bool
    final_position_error_m: float
    final_angle_error_deg: float
    final_object_speed_m_s: float
    pmatrix_held: bool
    pmatrix_failures: int
    min_principal_minor: Optional[float]
    min_scaled_principal_minor: Optional[float]
    lcp_failures: int
    max_penetration_m: float
    max_closed_gap_m: float
    realised_modes: list[dict[str, Any]]
    planned_modes: list[dict[str, Any]]
    max_object_deviation_m: float
    max_object_angle_deviation_deg: float
    max_joint_deviation_rad: float
    steps: int
    substeps: int
    failures: list[dict[str, Any]]  # each with "kind" and "message"
    def __getattr__(self, name: str) -> Any: ...
    def to_dict(self) -> dict[str, Any]: ...
    def json(self) -> str:
        """The JSON the CLI prints with ``--json`` (no final newline)."""

class Rollout:
    """The verifier's forward dynamics sampled at ``t = k·dt``, k = 0 … steps."""

    @property
    def times(self) -> _F64:
        """s; shape (steps + 1,)."""
    @property
    def object_poses(self) -> _F64:
        """``(x m, z m, φ rad)``; shape (steps + 1, 3)."""
    @property
    def object_velocities(self) -> _F64: ...
    @property
    def joint_angles(self) -> _F64:
        """rad; shape (steps + 1, joints)."""
    @property
    def joint_velocities(self) -> _F64: ...
    @property
    def mode_spans(self) -> list[tuple[float, float, str]]: ...
    @property
    def lcp_failures(self) -> int: ...
    @property
    def max_penetration_m(self) -> float: ...

def plan(
    scenario: Scenario,
    seed: Optional[int] = None,
    sequence: Optional[str] = None,
    grasp: int = 0,
    grasp_psi: Optional[str] = None,
) -> Plan:
    """Plan as ``wholearm plan`` does (GIL released). ``seed`` overrides
    ``planner.seed``; ``sequence`` ``"T0:T1:MODE,..."`` runs that sequence
    from the ``grasp``-th initial grasp, its contacts placed first at
    ``grasp_psi`` ``"PSI[/EARLIER...],..."`` (degrees, as ``--grasp-psi``)
    when given. Raises ``InputError``, ``InfeasibleError``."""

def verify(
    plan: Plan,
    position_tolerance_m: float = 0.002,
    angle_tolerance_deg: float = 0.5,
    substeps: Optional[int] = None,
    reference: Optional[str] = None,
) -> Report:
    """Verify as ``wholearm verify --json`` does (GIL released); ``reference="rapier"``
    adds the rapier2d comparison. ``substeps`` defaults to the CLI's, 32."""

def rollout(
    plan: Plan,
    tracking: bool = False,
    kp: Optional[float] = None,
    kd: Optional[float] = None,
    substeps: Optional[int] = None,
) -> Rollout:
    """The verifier's rollout, open loop or with joint PD tracking
    (defaults kp = 20 N·m/rad, kd = 1 N·m·s/rad; substeps as verify's, 32). GIL released."""

def render(plan: Plan, dir: _Path) -> list[Path]:
    """Render into ``dir`` as ``wholearm render`` does; returns the paths."""

def mjcf(
    plan: Plan,
    capsule_radius_m: Optional[float] = None,
    substeps: Optional[int] = None,
    cone: Optional[str] = None,
    impratio: Optional[float] = None,
    solref: Optional[Sequence[float]] = None,
    solimp: Optional[Sequence[float]] = None,
) -> dict[str, str]:
    """``{"scene.xml": ..., "controls.csv": ...}`` as ``wholearm export --mjcf`` writes."""

def mjcf_defaults() -> dict[str, Any]:
    """Default export settings and tracking gains."""

def mjcf_offset_error(a: float, b: float, r: float) -> float:
    """Largest gap, m, between ellipse (a, b) and the offset by r of ellipse (a − r, b − r)."""

def paper_scenario_json() -> str:
    """The built-in paper scenario's JSON text."""

def sweep_points(path: _Path) -> tuple[str, list[str], list[str], bool, float]:
    """The sweep file at ``path``: (digest, axis paths, points as JSON,
    verify, point_time_limit_s). Raises ``InputError`` naming the field of a
    bad file. Used by :func:`wholearm.sweep`."""

def sweep_run_points(points: list[str], verify: bool) -> list[str]:
    """Plan (and verify) each point given as JSON, in order, with the GIL
    released; each table row as JSON."""

def sweep_failed_row(point: str, status: str, message: str) -> str:
    """The row (JSON) of a point that did not finish; ``status`` is
    ``"panicked"`` or ``"timed_out"``."""

def sweep_write(path: _Path, rows: list[str], out: _Path) -> list[str]:
    """Write the result files of the sweep at ``path`` from ``rows`` (JSON,
    any order) into the folder ``out``, as ``wholearm sweep`` does; returns
    the paths."""
