"""plan(): the Plan's arrays (shapes, units, consistency with the file), save/load, errors."""

import numpy as np
import pytest

import wholearm


def test_arrays_have_the_documented_shapes(paper_plan):
    p = paper_plan
    n = p.scenario.n_joints
    steps = round(p.scenario.duration_s / p.dt_s)
    samples = len(p.to_dict()["states"])
    assert p.times.shape == (steps,)
    assert p.torques.shape == (steps, n)
    assert p.sample_times.shape == (samples,)
    assert p.object_poses.shape == (samples, 3)
    assert p.object_velocities.shape == (samples, 3)
    assert p.joint_angles.shape == (samples, n)
    assert p.joint_velocities.shape == (samples, n)
    assert p.contact_forces.shape == (samples, n, 2)
    assert p.contact_points.shape == (samples, n, 2)
    assert p.contact_active.shape == (samples, n)
    assert p.contact_active.dtype == np.bool_
    for a in (p.times, p.torques, p.object_poses, p.contact_forces):
        assert a.dtype == np.float64


def test_arrays_hold_the_plan_files_numbers(paper_plan):
    p = paper_plan
    d = p.to_dict()
    np.testing.assert_array_equal(p.torques, np.array(d["tau"]))
    np.testing.assert_array_equal(p.times, np.arange(len(d["tau"])) * d["dt_s"])
    np.testing.assert_array_equal(p.sample_times, [s["t_s"] for s in d["states"]])
    np.testing.assert_array_equal(p.object_poses, [s["state"]["object"] for s in d["states"]])
    np.testing.assert_array_equal(p.joint_angles, [s["state"]["joint_angles_rad"] for s in d["states"]])
    offsets = np.cumsum([0] + [len(f["links"]) for f in d["scenario"]["fingers"]])
    for i, s in enumerate(d["states"]):
        active = np.zeros(p.scenario.n_joints, bool)
        for c in s["contacts"]:
            if c.get("body") == "palm":
                continue  # a goal on the palm: not a link's contact
            j = offsets[c["finger"]] + c["link"]
            active[j] = True
            assert p.contact_forces[i, j, 0] == c["f_n"]
            assert p.contact_forces[i, j, 1] == c["f_t"]
            assert list(p.contact_points[i, j]) == c["point_m"]
        np.testing.assert_array_equal(p.contact_active[i], active)
        assert np.all(p.contact_forces[i, ~active] == 0.0)
        assert np.all(np.isnan(p.contact_points[i, ~active]))
    assert p.mode_spans == [(s["t0_s"], s["t1_s"], s["mode"]) for s in d["segments"]]


def test_paper_plan_is_the_readme_one(paper_plan):
    p = paper_plan
    # The search's choice refined (README): one rolling segment, then the
    # whole-arm contact of link 1.1 from the touch (1.137 s from the moved grasp).
    assert [m for _, _, m in p.mode_spans] == ["R1R2", "S1.1S1R2"]
    assert p.mode_spans[0][0] == 0.0 and p.mode_spans[-1][1] == pytest.approx(2.0)
    assert p.seed == 1 and p.cost_kind == "tau_squared"
    assert 85.0 < p.cost < 100.0
    # Planned normal forces are non-negative (the plan pushes, never pulls).
    assert np.all(p.contact_forces[..., 0] >= 0.0)
    # The object starts at the task's start and ends at its goal.
    np.testing.assert_allclose(p.object_poses[0], [0.0, 0.30, np.radians(20.0)], atol=1e-12)
    np.testing.assert_allclose(p.object_poses[-1], p.scenario.goal, atol=1e-6)


def test_joint_reference_passes_through_the_samples(paper_plan):
    p = paper_plan
    th, thd = p.joint_reference(p.sample_times)
    np.testing.assert_allclose(th, p.joint_angles, atol=1e-12)
    np.testing.assert_allclose(thd, p.joint_velocities, atol=1e-12)
    # Between samples the velocity is the derivative of the angle (central difference).
    t = np.array([0.5, 1.0, 1.7])
    h = 1e-6
    th_p, _ = p.joint_reference(t + h)
    th_m, _ = p.joint_reference(t - h)
    _, thd_t = p.joint_reference(t)
    np.testing.assert_allclose((th_p - th_m) / (2 * h), thd_t, rtol=1e-5, atol=1e-7)


def test_save_and_load_round_trip(paper_plan, tmp_path):
    path = tmp_path / "plan.json"
    paper_plan.save(path)
    assert path.read_text() == paper_plan.json()
    q = wholearm.Plan.load(path)
    assert q.json() == paper_plan.json()
    np.testing.assert_array_equal(q.torques, paper_plan.torques)
    assert [f.name for f in tmp_path.iterdir()] == ["plan.json"]


def test_seed_changes_the_search_deterministically():
    s = wholearm.Scenario.paper()
    a, b = wholearm.plan(s, seed=7), wholearm.plan(s, seed=7)
    assert a.json() == b.json()
    assert a.seed == 7


def test_a_given_sequence_is_run(data_dir):
    s = wholearm.Scenario.from_file(data_dir / "lift_only.json")
    p = wholearm.plan(s, sequence="0:1:R1R2,1:2:R1R2")
    assert p.mode_spans == [(0.0, 1.0, "R1R2"), (1.0, 2.0, "R1R2")]
    assert "--sequence" in p.generator


def test_bad_sequence_and_grasp_name_the_option():
    s = wholearm.Scenario.paper()
    with pytest.raises(wholearm.InputError) as e:
        wholearm.plan(s, sequence="0:1:X9")
    assert e.value.field == "sequence"
    with pytest.raises(wholearm.InputError) as e:
        wholearm.plan(s, sequence="0:2:R1R2", grasp=10_000)
    assert e.value.field == "grasp"


REFINED = "0:1.088:R1R2,1.088:2:S1.1S1R2"


def test_grasp_psi_places_the_grasp_the_sequence_starts_from():
    # The refined paper sequence runs from grasp 5 placed at ψ 134°, 11°
    # (where refinement moved it), not from grasp 5 as ranked.
    p = wholearm.plan(wholearm.Scenario.paper(), sequence=REFINED, grasp=5, grasp_psi="134,11")
    criterion = p.to_dict()["initial_grasp"]["criterion"]
    assert criterion.endswith("placed by --grasp-psi at ψ [134.00, 11.00] deg"), criterion
    with pytest.raises(wholearm.InfeasibleError):
        wholearm.plan(wholearm.Scenario.paper(), sequence=REFINED, grasp=5)


@pytest.mark.parametrize(
    "kwargs, reason",
    [
        ({"sequence": REFINED, "grasp": 5, "grasp_psi": "134"}, "gives 1 contacts, the grasp has 2"),
        ({"sequence": REFINED, "grasp": 5, "grasp_psi": "x,11"}, "'x' is not a finite angle"),
        ({"sequence": REFINED, "grasp": 5, "grasp_psi": "inf,11"}, "'inf' is not a finite angle"),
        ({"sequence": REFINED, "grasp": 5, "grasp_psi": "134/5,11"}, "gives 2 angles, its placement has 1"),
        ({"sequence": REFINED, "grasp": 5, "grasp_psi": "0,0"}, "fails the initial grasp's checks"),
        ({"grasp_psi": "134,11"}, "give sequence too"),
    ],
)
def test_bad_grasp_psi_is_a_value_error_naming_it(cli, tmp_path, kwargs, reason):
    with pytest.raises(ValueError) as e:
        wholearm.plan(wholearm.Scenario.paper(), **kwargs)
    assert isinstance(e.value, wholearm.InputError)
    assert e.value.field == "grasp_psi"
    assert reason in str(e.value)
    # The CLI refuses the same value as bad input (exit 2).
    args = ["plan", "--grasp-psi", kwargs["grasp_psi"], "--out", tmp_path / "p.json", "--quiet"]
    if "sequence" in kwargs:
        args += ["--sequence", kwargs["sequence"], "--grasp", kwargs["grasp"]]
    assert cli(*args).returncode == 2


def test_infeasible_plan_raises_infeasible_error_with_the_clis_message(cli, tmp_path):
    # Rolling both distal links for the whole task: finger 2's first link
    # runs into the object (the CLI test infeasible_sequence_exits_1...).
    with pytest.raises(wholearm.InfeasibleError) as e:
        wholearm.plan(wholearm.Scenario.paper(), sequence="0:2:R1R2")
    o = cli("plan", "--sequence", "0:2:R1R2", "--out", tmp_path / "p.json", "--quiet")
    assert o.returncode == 1
    assert o.stderr.strip() == str(e.value)
    assert "fails" in str(e.value)


def test_bad_plan_file_names_the_field(paper_plan, tmp_path):
    d = paper_plan.to_dict()
    d["tau"][3][1] = "x"
    import json

    with pytest.raises(wholearm.InputError) as e:
        wholearm.Plan.from_json(json.dumps(d))
    assert e.value.field == "tau[3][1]"
    d = paper_plan.to_dict()
    d["scenario"]["friction"] = 0.3
    with pytest.raises(wholearm.InputError) as e:
        wholearm.Plan.from_json(json.dumps(d))
    assert e.value.field == "scenario_digest"
