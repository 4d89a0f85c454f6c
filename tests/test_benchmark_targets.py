"""Benchmarks and experiments exit non-zero when a target is missed, and say which one and by how much."""

from __future__ import annotations

import ast
import io
import math
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import load_script

from terrain_rl.results import Target, check_targets

ROOT = Path(__file__).resolve().parents[1]


def run_check(targets):
    out, err = io.StringIO(), io.StringIO()
    status = check_targets(targets, out=out, err=err)
    return status, out.getvalue(), err.getvalue()


def test_all_met_exits_zero_and_prints_every_target():
    status, out, err = run_check([Target("rays/s", 3.8e6, ">=", 5e5), Target("p99 error", 1.8e-15, "<=", 1e-6, " m")])
    assert status == 0
    assert err == ""
    assert "| rays/s | ≥ 500,000 | 3,800,000 | yes |" in out
    assert "| p99 error | ≤ 1e-06 m | 1.8e-15 m | yes |" in out


def test_missed_target_exits_non_zero_and_names_it_with_the_shortfall():
    status, out, err = run_check([Target("plan speed-up", 12.0, ">=", 10, "×"),
                                  Target("policy success", 0.81, ">=", 0.90)])
    assert status == 1
    assert "| policy success | ≥ 0.9 | 0.81 | NO |" in out
    assert "plan speed-up" not in err  # only the missed one is reported
    assert "target missed: policy success: measured 0.81, required ≥ 0.9; short by 0.09 (10%)" in err
    assert "1 of 2 targets missed" in err


def test_upper_bound_missed_says_over_by():
    status, _, err = run_check([Target("median map time", 7.5, "<=", 5.0, " ms")])
    assert status == 1
    assert "median map time: measured 7.5 ms, required ≤ 5 ms; over by 2.5 ms (50%)" in err


@pytest.mark.parametrize(("measured", "op", "bound", "met"), [
    (10.0, ">=", 10.0, True), (9.999, ">=", 10.0, False),
    (5.0, "<=", 5.0, True), (5.001, "<=", 5.0, False),
    (0.0, ">", 0.0, False), (1e-9, ">", 0.0, True),
    (0.0, "<", 0.0, False), (-1e-9, "<", 0.0, True),
])
def test_bounds(measured, op, bound, met):
    assert Target("t", measured, op, bound).met is met
    assert run_check([Target("t", measured, op, bound)])[0] == (0 if met else 1)


@pytest.mark.parametrize("measured", [None, math.nan])
def test_unmeasured_target_is_missed_with_its_reason(measured):
    status, out, err = run_check([Target("features vs pgeof", measured, ">=", 1.0, note="pgeof not installed")])
    assert status == 1
    assert "| features vs pgeof | ≥ 1 | not measured | NO |" in out
    assert "target missed: features vs pgeof: required ≥ 1; not measured (pgeof not installed)" in err


def test_unknown_comparison_is_an_error():
    with pytest.raises(ValueError, match="op must be one of"):
        Target("t", 1.0, "=>", 1.0)


# ------------------------------------------------------------------------------------ the scripts themselves
@pytest.fixture
def planning(monkeypatch):
    module = load_script("benchmarks/planning.py")
    monkeypatch.setattr(module, "TARGET_SIZE", 30)
    return module


def test_planning_benchmark_exits_1_when_its_speed_target_is_missed(planning, monkeypatch, capsys):
    monkeypatch.setattr(planning, "TARGET_SPEEDUP", 1e9)
    assert planning.main(["--sizes", "30", "--repeats", "1"]) == 1
    err = capsys.readouterr().err
    assert "target missed: astar plan vs heapq A*, 30 × 30, slowest of 1 runs" in err
    assert "target missed: mcp plan vs heapq A*, 30 × 30" in err
    assert "short by" in err and "path-cost" not in err


def test_planning_benchmark_exits_0_when_its_targets_are_met(planning, monkeypatch, capsys):
    monkeypatch.setattr(planning, "TARGET_SPEEDUP", 1e-9)
    assert planning.main(["--sizes", "30", "--repeats", "1"]) == 0
    captured = capsys.readouterr()
    assert "target missed" not in captured.err
    assert "| relative path-cost difference, all runs | ≤ 1e-06 | 0 | yes |" in captured.out


def test_planning_benchmark_exits_1_when_its_cost_target_is_missed(planning, monkeypatch, capsys):
    monkeypatch.setattr(planning, "TARGET_SPEEDUP", 1e-9)
    monkeypatch.setattr(planning, "COST_TOLERANCE", -1.0)  # nothing can be that close
    assert planning.main(["--sizes", "30", "--repeats", "1"]) == 1
    assert "target missed: relative path-cost difference, all runs" in capsys.readouterr().err


def test_a_run_without_the_target_map_fails_as_not_measured():
    """As a command: the exit status is the script's, and an unmeasured target is not a met one."""
    done = subprocess.run([sys.executable, "benchmarks/planning.py", "--sizes", "30", "--repeats", "1"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    assert "astar plan vs heapq A*, 1000 × 1000, slowest of 1 runs: required ≥ 10×; not measured (no 1000 × 1000 " \
           "map in --sizes)" in done.stderr


def test_classifier_targets_name_each_miss():
    """The classifier experiment's targets, on a made-up result: the ones missed, and a LAS pair not run."""
    script = load_script("experiments/classifier_vs_threshold.py")
    names = ["smooth", "rough", "rock", "ditch", "slope", "vegetation", "linear"]
    gmm_f1 = [0.9, 0.7, 0.8, 0.05, 0.9, 0.7, 0.8]
    base_f1 = [0.9, 0.0, 0.1, 0.06, 0.0, 0.0, 0.0]
    result = {
        "synthetic": {"class_names": names, "methods": {
            "SaliencyGMMClassifier": {"hazard": {"f1": 0.96}, "macro_f1": 0.84, "classes": {"f1": gmm_f1}},
            "ThresholdBaseline": {"hazard": {"f1": 0.7}, "macro_f1": 0.1, "classes": {"f1": base_f1}}}},
        # the boosted rows are the ones judged: the first pair has only a GMM row, however good
        "las": [{"train": a, "test": b, "accuracy": 0.95, "learner": "BoostedTerrainClassifier"}
                for a, b in script.PAIRS[1:]]
               + [{"train": a, "test": b, "accuracy": 0.99, "learner": "SaliencyGMMClassifier"}
                  for a, b in script.PAIRS[:1]],
    }
    status, _, err = run_check(script.targets(result, Path("/data")))
    assert status == 1
    missed = [line.split(": ")[1] for line in err.splitlines() if line.startswith("target missed")]
    first_train, first_test = script.PAIRS[0]
    assert missed == ["synthetic macro-F1 over terrain types", "ditch",
                      f"LAS {first_train} → {first_test}, overall accuracy (boosted, multiscale)"]
    assert "short by 0.01" in err and "not measured (not both files under /data)" in err


SCRIPTS_WITH_TARGETS = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "benchmarks").glob("*.py")) + [
    "experiments/classifier_vs_threshold.py", "experiments/train_rovergrid.py"]


@pytest.mark.parametrize("relative", SCRIPTS_WITH_TARGETS)
def test_every_script_with_targets_exits_with_their_status(relative):
    """main() ends with ``return check_targets(...)`` and the script exits with main()'s value."""
    tree = ast.parse((ROOT / relative).read_text())
    main = next(node for node in tree.body if isinstance(node, ast.FunctionDef) and node.name == "main")
    last = main.body[-1]
    assert isinstance(last, ast.Return) and isinstance(last.value, ast.Call), relative
    assert getattr(last.value.func, "id", None) == "check_targets", relative
    guard = tree.body[-1]
    assert isinstance(guard, ast.If) and "__main__" in ast.unparse(guard.test)
    assert ast.unparse(guard.body[0]) in ("raise SystemExit(main())", "sys.exit(main())"), relative
