"""The MJCF export and the MuJoCo replay of the paper plan against the verifier.

The envelope asserted here is the README's ("MuJoCo"): the measured numbers
(README table, `examples/mujoco_sweep.py`) with a factor of about 2 for
platform and version differences of MuJoCo's floating point.
"""

import numpy as np
import pytest

import wholearm

import mujoco  # required: the test command installs it; never skipped
from wholearm import replay  # noqa: E402

# The envelope (defaults of wholearm.mjcf_defaults(); tracked = joint PD, kp 20, kd 1).
TRACKED_FINAL_POSITION_M = 1e-4  # measured 4.4e-5
TRACKED_FINAL_ANGLE_DEG = 0.02  # measured 0.004
TRACKED_MAX_VS_VERIFIER_POSITION_M = 2.5e-4  # measured 1.0e-4
TRACKED_MAX_VS_VERIFIER_ANGLE_DEG = 0.1  # measured 0.050
TRACKED_MAX_VS_VERIFIER_JOINT_RAD = 2e-3  # measured 5.9e-4
OPEN_FINAL_POSITION_M = 1.5e-3  # measured 6.3e-4
OPEN_FINAL_ANGLE_DEG = 0.2  # measured 0.051
OPEN_MAX_VS_VERIFIER_POSITION_M = 1.5e-3  # measured 8.1e-4
OPEN_MAX_VS_VERIFIER_ANGLE_DEG = 0.4  # measured 0.20
MAX_PENETRATION_M = 5e-5  # measured 1.7e-5


def test_model_has_the_scenarios_masses_inertias_and_initial_state(paper_plan):
    model, data = replay.load(paper_plan)
    s = paper_plan.scenario.to_dict()
    links = [l for f in s["fingers"] for l in f["links"]]
    assert model.nq == model.nv == len(links) + 3
    assert model.nu == len(links)
    for j, link in enumerate(links):
        b = model.joint(j).bodyid[0]
        assert model.body_mass[b] == pytest.approx(link["mass_kg"], rel=1e-12)
        assert model.body_inertia[b][1] == pytest.approx(link["inertia_kg_m2"], rel=1e-12)
        assert model.body_ipos[b][0] == pytest.approx(0.5 * link["length_m"], rel=1e-12)
    ob = model.body("object")
    assert model.body_mass[ob.id] == pytest.approx(s["object"]["mass_kg"])
    assert model.body_inertia[ob.id][1] == pytest.approx(s["object"]["inertia_kg_m2"])
    d = paper_plan.to_dict()["initial_state"]
    np.testing.assert_array_equal(data.qpos, d["joint_angles_rad"] + d["object"])
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -9.81])
    assert model.opt.timestep == pytest.approx(paper_plan.dt_s / 4)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_frame_mapping_puts_the_initial_contacts_where_the_plan_has_them(paper_plan):
    """At t = 0 MuJoCo finds exactly the planned contacts, touching (|dist| well
    below the capsule radius), at the planned points mapped (x, z) -> (x, 0, -z)."""
    model, data = replay.load(paper_plan)
    obj = model.geom("object_geom").id
    planned = {j: paper_plan.contact_points[0, j] for j in np.flatnonzero(paper_plan.contact_active[0])}
    found = {}
    for c in data.contact[: data.ncon]:
        other = c.geom2 if c.geom1 == obj else c.geom1
        j = model.geom(other).name
        found[j] = (c.pos.copy(), c.dist)
    names = {j: f"f{f}_j{k}_geom" for j, (f, k) in enumerate((f, k) for f in range(2) for k in range(2))}
    assert set(found) == {names[j] for j in planned}
    for j, point in planned.items():
        pos, dist = found[names[j]]
        assert abs(dist) < 2e-5
        # Along the tangent MuJoCo's convex-convex contact point of a
        # near-tangent ellipsoid-capsule pair sits up to 0.21 mm (measured)
        # from the exact tangent point; a wrong frame would be centimetres off.
        np.testing.assert_allclose([pos[0], -pos[2]], point, atol=1e-3)
        assert abs(pos[1]) < 1e-9


def test_cli_export_writes_the_same_files(paper_plan, cli, tmp_path):
    plan_path = tmp_path / "plan.json"
    paper_plan.save(plan_path)
    o = cli("export", plan_path, "--mjcf", tmp_path / "mj")
    assert o.returncode == 0, o.stderr
    for name, text in wholearm.mjcf(paper_plan).items():
        assert (tmp_path / "mj" / name).read_text() == text
    rows = (tmp_path / "mj" / "controls.csv").read_text().splitlines()
    assert rows[0] == "t_s,f0_j0_motor,f0_j1_motor,f1_j0_motor,f1_j1_motor"
    np.testing.assert_array_equal(np.loadtxt(rows[1:], delimiter=",")[:, 1:], paper_plan.torques)
    mujoco.MjModel.from_xml_path(str(tmp_path / "mj" / "scene.xml"))


def test_bad_export_settings_name_the_setting(paper_plan):
    for kwargs, field in [
        ({"capsule_radius_m": 0.0}, "capsule_radius_m"),
        ({"cone": "round"}, "cone"),
        ({"solref": [1e-4, 1.0]}, "solref"),
        ({"substeps": 0}, "substeps"),
    ]:
        with pytest.raises(wholearm.InputError) as e:
            wholearm.mjcf(paper_plan, **kwargs)
        assert e.value.field == field


def test_tracked_mujoco_replay_ends_within_the_envelope(search_plan):
    c = replay.compare(search_plan, tracking=True)
    m = c["mujoco"]
    print(c)
    assert c["settings"]["cone"] == "elliptic" and c["settings"]["impratio"] == 10.0
    assert c["settings"]["solref"] == [0.002, 1.0]
    assert m["final_position_error_m"] < TRACKED_FINAL_POSITION_M
    assert m["final_angle_error_deg"] < TRACKED_FINAL_ANGLE_DEG
    assert c["max_mujoco_vs_verifier_position_m"] < TRACKED_MAX_VS_VERIFIER_POSITION_M
    assert c["max_mujoco_vs_verifier_angle_deg"] < TRACKED_MAX_VS_VERIFIER_ANGLE_DEG
    assert c["max_mujoco_vs_verifier_joint_rad"] < TRACKED_MAX_VS_VERIFIER_JOINT_RAD
    assert c["mujoco_max_penetration_m"] < MAX_PENETRATION_M
    # The distal links hold the object throughout, as planned.
    steps = search_plan.torques.shape[0] + 1
    assert c["mujoco_contact_steps"]["f1_j1_geom"] == steps
    assert c["mujoco_contact_steps"]["f0_j1_geom"] >= 0.98 * steps


def test_open_loop_mujoco_replay_ends_within_the_envelope(search_plan):
    c = replay.compare(search_plan, tracking=False)
    m = c["mujoco"]
    print(c)
    assert m["final_position_error_m"] < OPEN_FINAL_POSITION_M
    assert m["final_angle_error_deg"] < OPEN_FINAL_ANGLE_DEG
    assert c["max_mujoco_vs_verifier_position_m"] < OPEN_MAX_VS_VERIFIER_POSITION_M
    assert c["max_mujoco_vs_verifier_angle_deg"] < OPEN_MAX_VS_VERIFIER_ANGLE_DEG
    assert c["mujoco_max_penetration_m"] < MAX_PENETRATION_M


def test_soft_default_contacts_leave_the_envelope(search_plan):
    """The envelope depends on the stiff contact settings: MuJoCo's default
    solref (0.02 s) lets the object sink and creep out of it."""
    c = replay.compare(search_plan, tracking=False, solref=[0.02, 1.0])
    assert c["mujoco"]["final_position_error_m"] > OPEN_FINAL_POSITION_M
    assert c["mujoco_max_penetration_m"] > MAX_PENETRATION_M
