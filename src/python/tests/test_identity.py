"""Python against the CLI binary: byte-identical plan files and verify reports."""

import json

import pytest

import wholearm


@pytest.mark.parametrize(
    "scenario, args",
    [
        (None, []),
        (None, ["--seed", "3"]),
        ("disk.json", []),
        ("turn_back.json", []),
        ("lift_only.json", ["--sequence", "0:1:R1R2,1:2:R1R2"]),
        (None, ["--sequence", "0:1.088:R1R2,1.088:2:S1.1S1R2", "--grasp", "5", "--grasp-psi", "134,11"]),
    ],
)
def test_plan_file_is_byte_identical_to_the_cli(cli, data_dir, tmp_path, scenario, args):
    out = tmp_path / "cli.json"
    cli_args = ["plan"] + ([data_dir / scenario] if scenario else []) + args + ["--out", out, "--quiet"]
    o = cli(*cli_args)
    assert o.returncode == 0, o.stderr
    s = wholearm.Scenario.from_file(data_dir / scenario) if scenario else wholearm.Scenario.paper()
    kwargs = {}
    if "--seed" in args:
        kwargs["seed"] = int(args[args.index("--seed") + 1])
    if "--sequence" in args:
        kwargs["sequence"] = args[args.index("--sequence") + 1]
    if "--grasp" in args:
        kwargs["grasp"] = int(args[args.index("--grasp") + 1])
    if "--grasp-psi" in args:
        kwargs["grasp_psi"] = args[args.index("--grasp-psi") + 1]
    p = wholearm.plan(s, **kwargs)
    mine = tmp_path / "python.json"
    p.save(mine)
    assert mine.read_bytes() == out.read_bytes()


def test_verify_report_is_the_cli_json(cli, paper_plan, tmp_path):
    path = tmp_path / "plan.json"
    paper_plan.save(path)
    o = cli("verify", path, "--json")
    r = wholearm.verify(paper_plan)
    # Exit 1 exactly when the verdict fails (the paper plan fails the mode
    # verdict today: README "Known failures").
    assert o.returncode == (0 if r.passed else 1), o.stderr
    assert r.json() + "\n" == o.stdout
    assert r.to_dict() == json.loads(o.stdout)
    o = cli("verify", path, "--json", "--substeps", "2", "--position-tolerance-m", "0.001")
    r = wholearm.verify(paper_plan, substeps=2, position_tolerance_m=0.001)
    assert r.json() + "\n" == o.stdout
