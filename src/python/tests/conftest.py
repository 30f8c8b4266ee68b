"""Shared fixtures: the repository root, the CLI binary and the paper plan."""

import os
import pathlib
import subprocess

import pytest

import wholearm

ROOT = pathlib.Path(__file__).resolve().parents[3]


def cli_binary() -> pathlib.Path:
    """The `wholearm` CLI built by `cargo build --release` (or $WHOLEARM_BIN)."""
    path = pathlib.Path(os.environ.get("WHOLEARM_BIN", ROOT / "target" / "release" / "wholearm"))
    if not path.exists():
        raise FileNotFoundError(f"{path}: build the CLI first (cargo build --release) or set WHOLEARM_BIN")
    return path


@pytest.fixture(scope="session")
def cli():
    """Run the CLI with arguments; returns the CompletedProcess (text mode)."""
    binary = cli_binary()

    def run(*args, cwd=None):
        return subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True, cwd=cwd)

    return run


@pytest.fixture(scope="session")
def data_dir() -> pathlib.Path:
    return ROOT / "data"


@pytest.fixture(scope="session")
def paper_plan() -> wholearm.Plan:
    return wholearm.plan(wholearm.Scenario.paper())


@pytest.fixture(scope="session")
def search_plan() -> wholearm.Plan:
    """The paper task's plan as the search chose it for the exact model: no
    uncertainty block, refinement off (R1R2 x4 -> S1.1S1R2, cost 92.22). The
    MuJoCo envelope was measured on this plan; the default paper plan is now
    refined (R1R2 -> S1.1S1R2 with a 1 s sliding segment) and robust, and its
    MuJoCo agreement has not been measured yet."""
    d = wholearm.Scenario.paper().to_dict()
    d.pop("uncertainty", None)
    d["planner"]["refine_evaluations"] = 0
    return wholearm.plan(wholearm.Scenario.from_dict(d))
