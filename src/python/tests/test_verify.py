"""verify(), rollout(), render(): fields, options, and the GIL released while Rust runs."""

import threading
import time

import numpy as np
import pytest

import wholearm


def test_paper_plan_verifies(paper_plan):
    r = wholearm.verify(paper_plan)
    # Every check, the mode verdict included, at the CLI's default substeps.
    assert r.reached is True and r.pmatrix_held is True
    assert r.passed is True and r.failures == [], r.failures
    assert r.lcp_failures == 0
    assert r.steps == 2000 and r.substeps == 32
    assert set(dir(r)) >= {"reached", "passed", "realised_modes", "planned_modes", "failures"}
    with pytest.raises(AttributeError):
        r.no_such_field


def test_search_plan_verifies_to_a_tenth_of_a_millimetre(search_plan):
    r = wholearm.verify(search_plan)
    assert r.reached is True
    assert r.passed is True and r.failures == [], r.failures
    assert r.final_position_error_m < 1e-4


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"position_tolerance_m": 0.0}, "position_tolerance_m"),
        ({"angle_tolerance_deg": float("nan")}, "angle_tolerance_deg"),
        ({"substeps": 0}, "substeps"),
        ({"reference": "bullet"}, "reference"),
    ],
)
def test_bad_verify_options_name_the_option(paper_plan, kwargs, field):
    with pytest.raises(wholearm.InputError) as e:
        wholearm.verify(paper_plan, **kwargs)
    assert e.value.field == field


def test_rapier_reference_is_reported(paper_plan):
    r = wholearm.verify(paper_plan, reference="rapier")
    ref = r.reference
    assert set(ref) >= {"settings", "open_loop", "tracked", "goal"}
    assert ref["tracked"]["rapier"]["completed"] is True
    assert ref["tracked"]["rapier"]["final_position_error_m"] < 1e-3
    # The planner's closed loop in rapier, reported beside the replay.
    closed = ref["closed_loop"]
    assert closed["success"] is True
    assert 0.98 < closed["report"]["mode_agreement"] <= 1.0
    assert closed["report"]["realised_modes"]


def test_open_loop_rollout_ends_where_the_verifier_says(paper_plan):
    r = wholearm.verify(paper_plan)
    t = wholearm.rollout(paper_plan)
    assert t.object_poses.shape == (2001, 3)
    assert t.joint_angles.shape == (2001, 4)
    np.testing.assert_allclose(t.times[-1], 2.0)
    err = np.hypot(*(t.object_poses[-1, :2] - paper_plan.scenario.goal[:2]))
    assert err == pytest.approx(r.final_position_error_m, rel=1e-12, abs=1e-15)
    assert [m for _, _, m in t.mode_spans] == [m["mode"] for m in r.realised_modes]
    # Tracking changes the rollout, and keeps it near the plan.
    tr = wholearm.rollout(paper_plan, tracking=True)
    assert not np.array_equal(tr.object_poses, t.object_poses)
    assert np.hypot(*(tr.object_poses[-1, :2] - paper_plan.scenario.goal[:2])) < 1e-4
    with pytest.raises(wholearm.InputError):
        wholearm.rollout(paper_plan, tracking=True, kp=-1.0)


def test_render_writes_the_cli_files(paper_plan, tmp_path):
    paths = wholearm.render(paper_plan, tmp_path / "out")
    names = sorted(p.name for p in paths)
    # robust.svg: the paper plan declares an uncertainty (Monte Carlo pictures).
    assert names == ["graph.dot", "graph.svg", "index.html", "plots.svg", "robust.svg", "snapshots.svg"]
    for p in paths:
        assert p.stat().st_size > 100


def test_planning_and_verification_release_the_gil(paper_plan):
    """While plan() or verify() runs in a thread, Python code keeps running in
    this one: the counter advances many times during the call."""
    for work in (lambda: wholearm.plan(wholearm.Scenario.paper()), lambda: wholearm.verify(paper_plan, substeps=20)):
        done = threading.Event()
        started = time.perf_counter()

        def run():
            work()
            done.set()

        th = threading.Thread(target=run)
        th.start()
        ticks = 0
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)
        th.join()
        elapsed = time.perf_counter() - started
        # With the GIL held for the whole call the loop would tick about
        # once; released, about once per 1.1 ms.
        assert elapsed > 0.05, elapsed
        assert ticks > 0.25 * elapsed / 0.001, (ticks, elapsed)
