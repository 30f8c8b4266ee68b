"""Replay a plan in MuJoCo (the ``mujoco`` package from PyPI) and compare
the rollout with the verifier's.

The model is :func:`wholearm.mjcf` of the plan (frame, capsules and contact
settings documented there and in the README's "MuJoCo" section). A replay
starts from the keyframe ``initial`` (the plan's initial state) and applies,
over plan step ``k`` (``[k·dt, (k+1)·dt)``, ``substeps`` MuJoCo steps):

- open loop: ``ctrl = tau[k]``;
- tracked: ``ctrl = tau[k] + kp (θ_ref − θ) + kd (θ̇_ref − θ̇)``, the PD
  evaluated at the start of the plan step and held over it, ``θ_ref`` the
  planned joint trajectory (:meth:`wholearm.Plan.joint_reference`) — the
  controller of :func:`wholearm.rollout` with ``tracking=True`` (default
  gains ``kp = 20 N·m/rad, kd = 1 N·m·s/rad``, those of the rapier comparison).

:func:`compare` runs MuJoCo and the verifier (``wholearm.rollout``) with
the same controller and reports final errors and trajectory deviations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import wholearm


@dataclass
class MujocoRollout:
    """A MuJoCo replay sampled at every plan step ``t = k·dt``, ``k = 0 … steps``.

    Attributes:
        times: ``k·dt``, s, shape (steps + 1,).
        object_poses: ``(x m, z m, φ rad)`` in the scenario's frame, shape (steps + 1, 3).
        object_velocities: ``(ẋ m/s, ż m/s, φ̇ rad/s)``, shape (steps + 1, 3).
        joint_angles: relative joint angles, rad, shape (steps + 1, joints).
        joint_velocities: rad/s, shape (steps + 1, joints).
        max_penetration_m: deepest object–hand contact seen, m (≥ 0; MuJoCo's
            ``contact.dist`` is negative in penetration).
        contact_steps: per geom name (``f0_j1_geom``, ``palm``), the number of
            plan steps at whose end it touched the object.
        settings: the MJCF settings used (capsule_radius_m, substeps, cone,
            impratio, solref, solimp) and the gains (kp, kd) when tracked.
    """

    times: np.ndarray
    object_poses: np.ndarray
    object_velocities: np.ndarray
    joint_angles: np.ndarray
    joint_velocities: np.ndarray
    max_penetration_m: float
    contact_steps: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)


def load(plan: wholearm.Plan, **settings):
    """The MuJoCo model and data of ``plan`` (``settings`` as for
    :func:`wholearm.mjcf`), the data reset to the keyframe ``initial``."""
    import mujoco

    xml = wholearm.mjcf(plan, **settings)["scene.xml"]
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("initial").id)
    mujoco.mj_forward(model, data)
    return model, data


def replay(
    plan: wholearm.Plan,
    tracking: bool = False,
    kp: float | None = None,
    kd: float | None = None,
    **settings,
) -> MujocoRollout:
    """Replay ``plan``'s torques in MuJoCo, open loop or with joint PD
    tracking (module docstring). ``settings`` as for :func:`wholearm.mjcf`."""
    import mujoco

    defaults = wholearm.mjcf_defaults()
    used = {k: settings.get(k, defaults[k]) for k in ("capsule_radius_m", "substeps", "cone", "impratio", "solref", "solimp")}
    kp = defaults["kp"] if kp is None else kp
    kd = defaults["kd"] if kd is None else kd
    model, data = load(plan, **settings)
    n = plan.scenario.n_joints
    tau = plan.torques
    steps = tau.shape[0]
    dt = plan.dt_s
    sub = int(used["substeps"])
    times = np.arange(steps + 1) * dt
    if tracking:
        ref, ref_dot = plan.joint_reference(times[:-1])
        used.update(kp=kp, kd=kd)
    geom_names = {i: model.geom(i).name for i in range(model.ngeom)}
    object_geom = model.geom("object_geom").id
    contact_steps: dict[str, int] = {}
    q = np.empty((steps + 1, model.nq))
    v = np.empty((steps + 1, model.nv))
    max_pen = 0.0

    def record(k: int) -> None:
        nonlocal max_pen
        q[k] = data.qpos
        v[k] = data.qvel
        touching = set()
        for c in data.contact[: data.ncon]:
            other = c.geom2 if c.geom1 == object_geom else c.geom1
            touching.add(geom_names[other])
            max_pen = max(max_pen, -float(c.dist))
        for name in touching:
            contact_steps[name] = contact_steps.get(name, 0) + 1

    record(0)
    for k in range(steps):
        ctrl = tau[k].copy()
        if tracking:
            ctrl += kp * (ref[k] - data.qpos[:n]) + kd * (ref_dot[k] - data.qvel[:n])
        data.ctrl[:] = ctrl
        for _ in range(sub):
            mujoco.mj_step(model, data)
        record(k + 1)
    return MujocoRollout(
        times=times,
        object_poses=q[:, n : n + 3].copy(),
        object_velocities=v[:, n : n + 3].copy(),
        joint_angles=q[:, :n].copy(),
        joint_velocities=v[:, :n].copy(),
        max_penetration_m=max_pen,
        contact_steps=contact_steps,
        settings=used,
    )


def _errors(poses: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """Final position error (m) and angle error (deg, wrapped to ±180) against ``goal``."""
    d = poses[-1] - goal
    angle = math.degrees(math.remainder(d[2], 2 * math.pi))
    return float(math.hypot(d[0], d[1])), abs(angle)


def compare(plan: wholearm.Plan, tracking: bool = True, kp=None, kd=None, **settings) -> dict:
    """Run ``plan`` in MuJoCo (:func:`replay`) and in the verifier
    (:func:`wholearm.rollout`, one substep, Lemke's method) with the same
    controller, and return a dict:

    - ``mujoco`` / ``verifier``: ``final_position_error_m``, ``final_angle_error_deg``
      (against the goal), ``max_position_deviation_from_plan_m`` and
      ``max_angle_deviation_from_plan_deg`` (over the planned samples);
    - ``final_mujoco_vs_verifier_position_m``, ``..._angle_deg``: at the end;
    - ``max_mujoco_vs_verifier_position_m``, ``..._angle_deg``,
      ``max_mujoco_vs_verifier_joint_rad``: over every plan step;
    - ``mujoco_max_penetration_m``, ``mujoco_contact_steps``;
    - ``settings``: cone, impratio, solref, solimp, capsule radius, substeps
      (and gains when tracked); ``tracking``: bool.
    """
    mj = replay(plan, tracking=tracking, kp=kp, kd=kd, **settings)
    lemke = wholearm.rollout(plan, tracking=tracking, kp=kp, kd=kd)
    goal = plan.scenario.goal
    lp = lemke.object_poses
    m = min(len(lp), len(mj.object_poses))
    pos_dev = np.hypot(*(mj.object_poses[:m, :2] - lp[:m, :2]).T)
    ang_dev = np.degrees(np.abs(mj.object_poses[:m, 2] - lp[:m, 2]))
    joint_dev = np.abs(mj.joint_angles[:m] - lemke.joint_angles[:m])

    def vs_plan(poses: np.ndarray) -> tuple[float, float]:
        idx = np.rint(plan.sample_times / plan.dt_s).astype(int)
        idx = idx[idx < len(poses)]
        planned = plan.object_poses[: len(idx)]
        d = poses[idx] - planned
        return float(np.max(np.hypot(d[:, 0], d[:, 1]))), float(np.degrees(np.max(np.abs(d[:, 2]))))

    def summary(poses: np.ndarray) -> dict:
        pe, ae = _errors(poses, goal)
        dp, da = vs_plan(poses)
        return {
            "final_position_error_m": pe,
            "final_angle_error_deg": ae,
            "max_position_deviation_from_plan_m": dp,
            "max_angle_deviation_from_plan_deg": da,
        }

    return {
        "tracking": tracking,
        "settings": mj.settings,
        "mujoco": summary(mj.object_poses),
        "verifier": summary(lp),
        "final_mujoco_vs_verifier_position_m": float(pos_dev[m - 1]),
        "final_mujoco_vs_verifier_angle_deg": float(ang_dev[m - 1]),
        "max_mujoco_vs_verifier_position_m": float(pos_dev.max()),
        "max_mujoco_vs_verifier_angle_deg": float(ang_dev.max()),
        "max_mujoco_vs_verifier_joint_rad": float(joint_dev.max()),
        "mujoco_max_penetration_m": mj.max_penetration_m,
        "mujoco_contact_steps": mj.contact_steps,
        "verifier_modes": lemke.mode_spans,
    }
