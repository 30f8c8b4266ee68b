"""The 21 x 11 goal map of the paper hand on a local Ray instance, compared
row for row (but for the two wall-time columns) with the table the CLI's
`wholearm sweep` wrote for the same sweep file.

    cargo run --release -- sweep data/sweeps/goal_map.json --out docs/sweep_goal_map
    python examples/goal_map_ray.py [--cli-table docs/sweep_goal_map] [--workers 2] [--chunk-size 4]

Prints the number of rows, the Ray wall time and points per second, and every
row that differs; exits 1 if any row differs or a row is missing. Needs the
wholearm package and ray installed (tests/all.sh's venv has both).
"""

import argparse
import csv
import pathlib
import sys
import tempfile
import time

import wholearm

ROOT = pathlib.Path(__file__).resolve().parents[1]
TIME_COLUMNS = ("plan_time_s", "verify_time_s")


def table_without_times(folder):
    with open(pathlib.Path(folder) / "results.csv", newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, name in enumerate(rows[0]) if name not in TIME_COLUMNS]
    return [[row[i] for i in keep] for row in rows]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", default=str(ROOT / "data" / "sweeps" / "goal_map.json"))
    parser.add_argument("--cli-table", default=str(ROOT / "docs" / "sweep_goal_map"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--chunk-size", type=int, default=4)
    args = parser.parse_args()

    import ray

    cli = table_without_times(args.cli_table)
    ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
    try:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            result = wholearm.sweep(args.spec, out=out, backend="ray", chunk_size=args.chunk_size)
            wall = time.perf_counter() - start
            ray_table = table_without_times(out)
    finally:
        ray.shutdown()

    print(f"{len(result)} points on Ray ({args.workers} workers, chunks of {args.chunk_size}): "
          f"{wall:.1f} s wall, {len(result) / wall:.3f} points/s")
    differing = 0
    if ray_table[0] != cli[0]:
        print(f"header differs: CLI {cli[0]} vs Ray {ray_table[0]}")
        differing += 1
    for i in range(1, max(len(cli), len(ray_table))):
        a = cli[i] if i < len(cli) else None
        b = ray_table[i] if i < len(ray_table) else None
        if a != b:
            differing += 1
            print(f"row {i - 1} differs:\n  CLI {a}\n  Ray {b}")
    print(f"{len(cli) - 1} CLI rows, {len(ray_table) - 1} Ray rows, {differing} differing")
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
