"""Plan, verify, plot and replay in MuJoCo, from Python.

    python examples/python_quickstart.py [--out DIR] [--view]

Plans the paper's task, verifies it with the independent verifier, plots the
joint torques and the object's path with matplotlib (DIR/torques.png),
exports the MuJoCo model (DIR/mujoco/scene.xml, controls.csv), replays it in
MuJoCo with joint PD tracking and prints how far MuJoCo's rollout is from
the verifier's. With --view it opens MuJoCo's viewer and plays the tracked
replay (needs a display). CI runs it without --view.
"""

import argparse
import os
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import wholearm  # noqa: E402
from wholearm import replay  # noqa: E402


def plot(plan: wholearm.Plan, path: str) -> None:
    fig, (ax_tau, ax_obj) = plt.subplots(1, 2, figsize=(11, 4))
    for j in range(plan.torques.shape[1]):
        ax_tau.plot(plan.times, plan.torques[:, j], label=f"joint {j}")
    for t0, _, mode in plan.mode_spans[1:]:
        ax_tau.axvline(t0, color="0.8", lw=0.8)
    ax_tau.set(xlabel="t [s]", ylabel="torque [N m]", title="planned joint torques")
    ax_tau.legend()
    poses = plan.object_poses
    ax_obj.plot(plan.sample_times, poses[:, 1] * 1e3, color="C0")
    ax_obj.set(xlabel="t [s]", title="planned object pose")
    ax_obj.set_ylabel("height z [mm]", color="C0")
    ax_ang = ax_obj.twinx()
    ax_ang.plot(plan.sample_times, np.degrees(poses[:, 2]), color="C1")
    ax_ang.set_ylabel("angle φ [deg]", color="C1")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def view(plan: wholearm.Plan) -> None:
    """Play the tracked replay in MuJoCo's passive viewer, in real time."""
    import mujoco
    import mujoco.viewer

    model, data = replay.load(plan)
    n = plan.scenario.n_joints
    ref, ref_dot = plan.joint_reference(plan.times)
    gains = wholearm.mjcf_defaults()
    sub = gains["substeps"]
    with mujoco.viewer.launch_passive(model, data) as v:
        for k, tau in enumerate(plan.torques):
            started = time.perf_counter()
            data.ctrl[:] = tau + gains["kp"] * (ref[k] - data.qpos[:n]) + gains["kd"] * (ref_dot[k] - data.qvel[:n])
            for _ in range(sub):
                mujoco.mj_step(model, data)
            v.sync()
            time.sleep(max(0.0, plan.dt_s - (time.perf_counter() - started)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="wholearm-example", help="output folder")
    ap.add_argument("--view", action="store_true", help="open MuJoCo's viewer")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)

    scenario = wholearm.Scenario.paper()
    plan = wholearm.plan(scenario, seed=1)
    print(plan)
    report = wholearm.verify(plan)
    print(f"verified: reached={report.reached} passed={report.passed} "
          f"final error {report.final_position_error_m:.2e} m, {report.final_angle_error_deg:.3f} deg")
    plan.save(os.path.join(args.out, "plan.json"))
    plot(plan, os.path.join(args.out, "torques.png"))
    files = wholearm.export_mjcf(plan, os.path.join(args.out, "mujoco"))
    print("MuJoCo model:", ", ".join(files))
    c = replay.compare(plan, tracking=True)
    m = c["mujoco"]
    print(f"MuJoCo tracked replay: final error {m['final_position_error_m']:.2e} m, "
          f"{m['final_angle_error_deg']:.3f} deg; largest distance from the verifier's rollout "
          f"{c['max_mujoco_vs_verifier_position_m']:.2e} m, {c['max_mujoco_vs_verifier_angle_deg']:.3f} deg "
          f"(cone {c['settings']['cone']}, impratio {c['settings']['impratio']}, solref {c['settings']['solref']})")
    if not (report.reached and np.isfinite(m["final_position_error_m"]) and m["final_position_error_m"] < 1e-3):
        raise SystemExit("the example's plan did not verify or replay")
    if args.view:
        view(plan)


if __name__ == "__main__":
    main()
