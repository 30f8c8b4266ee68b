"""Scenario: loading, validation errors naming the field (the CLI's), round trips."""

import copy
import json

import pytest

import wholearm


def test_paper_round_trips_through_dict_and_json():
    s = wholearm.Scenario.paper()
    assert wholearm.Scenario.from_dict(s.to_dict()) == s
    assert wholearm.Scenario.from_json(s.json()) == s
    assert s.name == "paper_2002"
    assert s.n_joints == 4
    assert s.duration_s == 2.0
    assert list(s.goal) == [0.0, 0.15, 0.0]


def test_paper_is_the_built_in_file(data_dir):
    from_file = wholearm.Scenario.from_file(data_dir / "paper_2002.json")
    assert from_file == wholearm.Scenario.paper()
    assert wholearm.Scenario.from_json(wholearm.paper_scenario_json()) == from_file


def test_every_library_scenario_loads_and_round_trips(data_dir):
    files = sorted(data_dir.glob("*.json"))
    assert len(files) >= 8
    for f in files:
        s = wholearm.Scenario.from_file(f)
        assert wholearm.Scenario.from_dict(s.to_dict()) == s, f


def bad(d, path, value):
    d = copy.deepcopy(d)
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


@pytest.mark.parametrize(
    "path, value, field",
    [
        (["fingers", 0, "links", 0, "mass_kg"], -1.0, "fingers[0].links[0].mass_kg"),
        (["object", "mass_kg"], 0.0, "object.mass_kg"),
        (["friction"], "high", "friction"),
        (["task", "duration_s"], -2.0, "task.duration_s"),
        (["object", "shape", "semi_axes_m"], [0.185, -0.15], "object.shape"),
    ],
)
def test_bad_values_raise_input_error_naming_the_field(path, value, field):
    d = bad(wholearm.Scenario.paper().to_dict(), path, value)
    with pytest.raises(wholearm.InputError) as e:
        wholearm.Scenario.from_dict(d)
    assert e.value.field.startswith(field), (e.value.field, field)
    assert str(e.value).startswith(e.value.field + ": ")
    assert e.value.reason
    assert isinstance(e.value, ValueError)


def test_unknown_field_is_an_input_error():
    d = wholearm.Scenario.paper().to_dict()
    d["object"]["colour"] = "red"
    with pytest.raises(wholearm.InputError) as e:
        wholearm.Scenario.from_dict(d)
    assert "colour" in e.value.reason


def test_non_finite_numbers_are_rejected():
    d = bad(wholearm.Scenario.paper().to_dict(), ["fingers", 1, "links", 0, "length_m"], float("nan"))
    with pytest.raises(wholearm.InputError) as e:
        wholearm.Scenario.from_dict(d)
    assert e.value.field.startswith("fingers[1].links[0].length_m")


def test_file_errors_carry_the_same_message_as_the_cli(tmp_path, cli):
    d = bad(wholearm.Scenario.paper().to_dict(), ["fingers", 0, "links", 1, "inertia_kg_m2"], -3.0)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(wholearm.InputError) as e:
        wholearm.Scenario.from_file(path)
    o = cli("plan", path, "--out", tmp_path / "p.json", "--quiet")
    assert o.returncode == 2
    assert o.stderr.strip() == f"error: {e.value}"
    assert not (tmp_path / "p.json").exists()


def test_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(OSError):
        wholearm.Scenario.from_file(tmp_path / "nope.json")
