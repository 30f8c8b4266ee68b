"""Sweeps from Python, on this machine or on a Ray cluster.

``wholearm.sweep(spec, out=..., backend="local" | "ray")`` runs every point
of a sweep file (the format of ``wholearm sweep``, see the README's
"Sweeps") as plan, then verify, and writes the same files the CLI writes
(``results.csv``, ``results.parquet``, ``map.html`` and its SVGs): the table
is the CLI's, row for row, whatever the backend, but for the two wall-time
columns.

Backends:

- ``"local"``: chunks of points in threads of this process (the GIL is
  released while Rust plans and verifies); ``jobs`` threads.
- ``"ray"``: one Ray task per chunk of ``chunk_size`` points. The cluster is
  Ray's own: with ``address=None`` an already initialised Ray is used, or a
  local instance is started (``ray.init()``); give ``address="auto"`` or
  ``"ray://head:10001"`` to join a cluster started by ``ray start``. A task
  whose point panics records it as ``panicked``; a chunk that outlives
  ``point_time_limit_s`` per point is cancelled and its unfinished points
  are recorded as ``timed_out``.

Unlike the CLI's local backend, neither backend here journals points for
resuming: an interrupted call starts again.
"""

import json
import os
from concurrent.futures import ThreadPoolExecutor

from . import _wholearm


class SweepResult:
    """The rows of a sweep (dicts with the table's fields; ``params`` holds
    the axis values in axis order), its axis paths and the written files."""

    def __init__(self, axes, rows, files):
        self.axes = axes
        self.rows = rows
        self.files = files

    def __len__(self):
        return len(self.rows)

    def __repr__(self):
        counts = {}
        for r in self.rows:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        return f"SweepResult({len(self.rows)} points over {self.axes}: {counts})"


def _chunks(items, size):
    return [items[i : i + size] for i in range(0, len(items), size)]


def _run_chunk_guarded(points, verify):
    """Run the points one by one; a panic (PyO3's PanicException derives from
    BaseException) becomes a ``panicked`` row and the rest go on."""
    rows = []
    for p in points:
        try:
            rows.extend(_wholearm.sweep_run_points([p], verify))
        except BaseException as e:  # noqa: BLE001 - a panic is a row, not a crash
            if isinstance(e, (KeyboardInterrupt, SystemExit)):
                raise
            rows.append(_wholearm.sweep_failed_row(p, "panicked", f"{type(e).__name__}: {e}"))
    return rows


def _run_local(points, verify, jobs, chunk_size):
    jobs = jobs or os.cpu_count() or 1
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        parts = pool.map(lambda c: _run_chunk_guarded(c, verify), _chunks(points, chunk_size))
        return [row for part in parts for row in part]


def _run_ray(points, verify, chunk_size, address, limit_s):
    import ray

    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)

    @ray.remote
    def run_chunk(chunk, verify):
        from wholearm.sweep import _run_chunk_guarded

        return _run_chunk_guarded(chunk, verify)

    chunks = _chunks(points, chunk_size)
    refs = [run_chunk.remote(c, verify) for c in chunks]
    rows = []
    for ref, chunk in zip(refs, chunks):
        try:
            rows.extend(ray.get(ref, timeout=limit_s * len(chunk)))
        except ray.exceptions.GetTimeoutError:
            ray.cancel(ref, force=True)
            msg = f"stopped after the point time limit of {limit_s:.1f} s (whole chunk cancelled)"
            rows.extend(_wholearm.sweep_failed_row(p, "timed_out", msg) for p in chunk)
        except ray.exceptions.RayError as e:
            msg = f"Ray task failed: {type(e).__name__}: {e}".splitlines()[0]
            rows.extend(_wholearm.sweep_failed_row(p, "panicked", msg) for p in chunk)
    return rows


def sweep(spec, out=None, backend="local", jobs=None, chunk_size=4, address=None):
    """Run the sweep file ``spec`` (a path) and return a :class:`SweepResult`.

    ``out``: folder for the result files (as ``wholearm sweep --out``), or
    None to write nothing. ``backend``: ``"local"`` (``jobs`` threads,
    default the number of cores) or ``"ray"`` (one task per ``chunk_size``
    points; ``address`` as for ``ray.init``). Raises ``InputError`` naming
    the field of a bad sweep file, ``ValueError`` for a bad option.
    """
    spec = os.fspath(spec)
    if backend not in ("local", "ray"):
        raise ValueError(f"backend: {backend!r} is not 'local' or 'ray'")
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ValueError("chunk_size: must be an integer >= 1")
    if jobs is not None and not (isinstance(jobs, int) and jobs >= 1):
        raise ValueError("jobs: must be an integer >= 1")
    _digest, axes, points, verify, limit_s = _wholearm.sweep_points(spec)
    if backend == "local":
        rows = _run_local(points, verify, jobs, chunk_size)
    else:
        rows = _run_ray(points, verify, chunk_size, address, limit_s)
    files = [str(p) for p in _wholearm.sweep_write(spec, rows, os.fspath(out))] if out is not None else []
    parsed = sorted((json.loads(r) for r in rows), key=lambda r: r["index"])
    return SweepResult(axes, parsed, files)
