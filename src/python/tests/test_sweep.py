"""wholearm.sweep: the local and the Ray backend write the table the CLI's
`wholearm sweep` writes, row for row (but for the two wall-time columns),
and bad sweep files raise InputError naming the field."""

import csv
import json

import pytest

import wholearm

TIME_COLUMNS = ("plan_time_s", "verify_time_s")


def table_without_times(folder):
    with open(folder / "results.csv", newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, name in enumerate(rows[0]) if name not in TIME_COLUMNS]
    return [[row[i] for i in keep] for row in rows]


@pytest.fixture(scope="module")
def lift_sweep(data_dir):
    return data_dir / "sweeps" / "lift_friction.json"


@pytest.fixture(scope="module")
def cli_table(cli, lift_sweep, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "out"
    done = cli("sweep", lift_sweep, "--out", out, "-j", "2", "-q")
    assert done.returncode == 0, done.stderr
    return table_without_times(out)


def test_local_backend_matches_the_cli(lift_sweep, cli_table, tmp_path):
    result = wholearm.sweep(lift_sweep, out=tmp_path, backend="local", jobs=2, chunk_size=1)
    assert len(result) == 4
    assert result.axes == ["task.goal.z_m", "friction"]
    assert [r["index"] for r in result.rows] == [0, 1, 2, 3]
    assert all(r["status"] == "planned" for r in result.rows), result
    assert table_without_times(tmp_path) == cli_table
    assert (tmp_path / "results.parquet").exists() and (tmp_path / "map.html").exists()


def test_ray_backend_matches_the_local_one(lift_sweep, cli_table, tmp_path):
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=100 * 1024 * 1024)
    try:
        result = wholearm.sweep(lift_sweep, out=tmp_path, backend="ray", chunk_size=2)
    finally:
        ray.shutdown()
    assert len(result) == 4
    assert table_without_times(tmp_path) == cli_table


def test_a_bad_point_is_a_row_and_its_chunk_goes_on(lift_sweep):
    from wholearm.sweep import _run_chunk_guarded

    _, _, points, _, _ = wholearm._wholearm.sweep_points(str(lift_sweep))
    bad = json.loads(points[0])
    bad["scenario"] = "not a scenario object"
    rows = _run_chunk_guarded([json.dumps(bad), points[1]], True)
    first, second = (json.loads(r) for r in rows)
    assert first["status"] == "bad_input" and "invalid type" in first["failure"]
    assert second["status"] == "planned"


def test_bad_sweep_files_raise_input_error_naming_the_field(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"format": 1, "axes": [{"path": "frition", "values": [0.2]}]}')
    with pytest.raises(wholearm.InputError) as e:
        wholearm.sweep(path)
    assert e.value.field == "axes[0].path"
    with pytest.raises(ValueError, match="backend"):
        wholearm.sweep(path, backend="slurm")
