"""Throughput of a sweep on this machine: the CLI's local backend (child
processes), the Python local backend (threads) and a local Ray instance,
on the same points; prints points per second, the mean compute time per
point (plan + verify, as the rows record it) and each backend's overhead per
point (wall time × workers / points − mean compute time).

    python examples/sweep_throughput.py [--points 16] [--workers 2]

Needs the wholearm package and ray installed (tests/all.sh's venv has both)
and the CLI built (cargo build --release), or WHOLEARM_BIN set.
"""

import argparse
import json
import os
import pathlib
import subprocess
import tempfile
import time

import wholearm

ROOT = pathlib.Path(__file__).resolve().parents[1]


def sweep_file(folder, points):
    # lift_only (one rolling segment, ~0.3 s a point) over goal height x friction.
    heights = [0.18 + 0.01 * i for i in range(max(1, points // 4))]
    spec = {
        "format": 1,
        "name": "throughput",
        "base": str(ROOT / "data" / "lift_only.json"),
        "axes": [
            {"path": "task.goal.z_m", "values": heights},
            {"path": "friction", "values": [0.2, 0.25, 0.3, 0.35]},
        ],
    }
    path = pathlib.Path(folder) / "sweep.json"
    path.write_text(json.dumps(spec))
    return path


def report(name, wall, rows, workers):
    compute = sum(r["plan_time_s"] + r["verify_time_s"] for r in rows) / len(rows)
    overhead = wall * workers / len(rows) - compute
    print(f"{name:<22} {len(rows)} points in {wall:6.2f} s: {len(rows) / wall:5.2f} points/s; "
          f"compute {compute * 1e3:6.0f} ms/point; overhead {overhead * 1e3:6.0f} ms/point")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    binary = os.environ.get("WHOLEARM_BIN", str(ROOT / "target" / "release" / "wholearm"))
    with tempfile.TemporaryDirectory() as tmp:
        spec = sweep_file(tmp, args.points)
        out = pathlib.Path(tmp) / "cli"
        t = time.perf_counter()
        subprocess.run([binary, "sweep", str(spec), "--out", str(out), "-j", str(args.workers), "-q"], check=True)
        wall = time.perf_counter() - t
        rows = [json.loads(l) for l in (out / "points.jsonl").read_text().splitlines()]
        report("CLI (processes)", wall, rows, args.workers)

        t = time.perf_counter()
        result = wholearm.sweep(spec, backend="local", jobs=args.workers, chunk_size=1)
        report("Python (threads)", time.perf_counter() - t, result.rows, args.workers)

        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False,
                 object_store_memory=100 * 1024 * 1024)
        print(f"ray.init: {time.perf_counter() - t0:.2f} s (not counted below)")
        try:
            for chunk in (1, 4):
                t = time.perf_counter()
                result = wholearm.sweep(spec, backend="ray", chunk_size=chunk)
                report(f"Ray, chunks of {chunk}", time.perf_counter() - t, result.rows, args.workers)
        finally:
            ray.shutdown()


if __name__ == "__main__":
    main()
