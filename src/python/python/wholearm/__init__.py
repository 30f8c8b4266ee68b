"""wholearm: whole-arm grasp planning with switching contact modes.

A Python front end to the Rust planner (Yashima & Yamaguchi's randomized
contact-mode search), the independent verifier (Lemke's method on the
contact LCP every step, P-matrix test of A) and the renderer. Calls go
straight to the Rust libraries (no subprocess); the GIL is released while
they compute. Same scenario and seed give the byte-identical plan the CLI
``wholearm plan`` writes.

Quick start::

    import wholearm
    p = wholearm.plan(wholearm.Scenario.paper())
    print(wholearm.verify(p).reached)        # True
    p.torques.shape                          # (2000, 4): steps x joints, N m

Sweeps: :func:`sweep` runs a sweep file locally or on a Ray cluster and
writes the table and maps ``wholearm sweep`` writes.

MuJoCo: :func:`mjcf` gives the scene as MJCF, :mod:`wholearm.replay` runs
it in the ``mujoco`` package (open loop or with joint PD tracking) and
compares with the verifier's rollout.
"""

from ._wholearm import (
    InfeasibleError,
    InputError,
    Plan,
    Report,
    Rollout,
    Scenario,
    __version__,
    mjcf,
    mjcf_defaults,
    mjcf_offset_error,
    paper_scenario_json,
    plan,
    render,
    rollout,
    verify,
)
from .sweep import SweepResult, sweep


def export_mjcf(plan, dir, **settings):
    """Write the MuJoCo model of ``plan`` (``scene.xml``, ``controls.csv``)
    into the folder ``dir`` (created if missing), as ``wholearm export PLAN
    --mjcf DIR`` does; ``settings`` as for :func:`mjcf`. Returns the paths."""
    import os

    os.makedirs(dir, exist_ok=True)
    paths = []
    for name, text in mjcf(plan, **settings).items():
        path = os.path.join(dir, name)
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
        paths.append(path)
    return paths


__all__ = [
    "InfeasibleError",
    "InputError",
    "Plan",
    "Report",
    "Rollout",
    "Scenario",
    "__version__",
    "export_mjcf",
    "mjcf",
    "mjcf_defaults",
    "mjcf_offset_error",
    "paper_scenario_json",
    "plan",
    "render",
    "rollout",
    "sweep",
    "SweepResult",
    "verify",
]
