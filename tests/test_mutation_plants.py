"""The mutation set-up stays in step with the code it mutates (the mutation runs themselves are `make mutation`)."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "mutation"))

import planted  # noqa: E402
import run  # noqa: E402


@pytest.mark.parametrize("plant", planted.PLANTS, ids=lambda p: p.name)
def test_every_planted_bug_still_has_its_place(plant):
    # a refactor that moves the code must move the plant with it, or the planted-bug run would test nothing
    source = (ROOT / plant.path).read_text()
    assert source.count(plant.old) == 1, f"{plant.path} no longer has exactly one {plant.old!r}"
    assert plant.old != plant.new
    for test in plant.tests:
        assert (ROOT / test).is_file(), test


@pytest.mark.parametrize("target", run.load_targets(), ids=lambda t: t["name"])
def test_every_mutation_target_names_real_code_and_tests(target):
    source = (ROOT / target["module"]).read_text()
    if target.get("functions"):
        ranges = run.function_lines(source, target["functions"])
        assert len(ranges) == len(target["functions"])
    for test in target["tests"]:
        if test.startswith("--"):
            continue
        path, _, function = test.partition("::")  # a file, or one test of it
        assert (ROOT / path).is_file(), test
        assert not function or f"def {function.split('[')[0]}(" in (ROOT / path).read_text(), test


def test_equivalent_mutants_each_give_a_reason_and_a_line_that_exists_in_their_function():
    for entry in run.load_equivalents():
        assert len(entry["reason"]) > 20, entry
        source = (ROOT / entry["module"]).read_text()
        found = run.definitions(source)
        holders = {run.enclosing(found, number) for number, line in enumerate(source.splitlines(), 1)
                   if line.strip() == entry["line"].strip()}
        assert entry["function"] in holders, entry


def test_an_equivalent_line_counts_only_in_the_function_it_names(tmp_path):
    # the same text in two kernels: listed as equivalent in one, a survivor in the other is still a survivor
    module = "pkg/kernels.py"
    (tmp_path / "pkg").mkdir()
    (tmp_path / module).write_text("def first(c, dc):\n    cc = c + dc\n    return cc\n\n\n"
                                   "class Grid:\n    def second(self, c, dc):\n"
                                   "        cc = c + dc\n        return cc\n")
    operator = "core/ReplaceBinaryOperator_Add_Sub"
    diff = "--- a\n+++ b\n-    cc = c + dc\n+    cc = c - dc\n"

    def survived(line):
        item = {"mutations": [{"start_pos": [line, 9], "operator_name": operator, "occurrence": 0}]}
        return json.dumps([item, {"test_outcome": "survived", "worker_outcome": "normal", "diff": diff}])

    listed = [{"module": module, "function": "first", "operator": operator, "line": "cc = c + dc",
               "reason": "a reason long enough to be one"}]
    result = run.classify({"name": "demo", "module": module}, tmp_path, "\n".join([survived(2), survived(8)]),
                          listed)
    assert result["equivalent"] == 1 and result["equivalent_items"][0]["function"] == "first"
    assert [(s["line"], s["function"]) for s in result["survivors"]] == [(8, "Grid.second")]


def test_an_equivalent_entry_without_its_function_is_refused(tmp_path):
    path = tmp_path / "equivalent.toml"
    path.write_text('[[equivalent]]\nmodule = "m.py"\noperator = "core/X"\nline = "x = 1"\nreason = "r"\n')
    with pytest.raises(SystemExit, match="lacks function"):
        run.load_equivalents(path)


def test_function_lines_start_at_the_def_not_the_decorator():
    source = ("import numba\n\n\n@numba.njit(cache=True)\ndef f(x):\n    return x + 1\n\n\n"
              "class A:\n    def g(self):\n        return 2\n")
    assert run.function_lines(source, ["f", "A.g", "A"]) == ["5-6", "10-11", "9-11"]
    # decorators are never mutated, whether a target names functions or takes the whole module
    assert run.mutated_lines(source, None) == ["1-3", "5-11"]
    assert run.mutated_lines(source, ["A.g", "f"]) == ["5-6", "10-11"]


def test_a_report_rewritten_on_a_machine_without_sessions_keeps_the_other_targets_rows(tmp_path):
    # a fresh machine has no cosmic-ray sessions: a run of some targets must keep every other target's row
    row = "| {0} | `{1}` | 10 | 9 | 0 | 1 | 0 | 90.0% | — | yes |"
    report = tmp_path / "report.md"
    report.write_text("\n".join([
        "# Mutation testing report", "", "| target | module | mutants run | killed | timeouts | survived | "
        "equivalent | score | minutes | met |", "|---|---|---|---|---|---|---|---|---|---|",
        row.format("alpha", "a.py"), row.format("beta", "b.py").replace("90.0%", "80.0%"),
        row.format("gamma", "c.py"), "", "## Survivors: alpha", "", "- line 3, `core/X` #0: `x = 1`", "",
        "## Equivalent: gamma", "", "- line 9, `core/Y`: `y = 2` — why", ""]))
    readme = tmp_path / "README.md"
    readme.write_text("\n".join([
        "intro", "<!-- BEGIN GENERATED: mutation-scores -->", "| target | mutants run | killed | timeouts | "
        "survived | equivalent | score | minutes | met |", "|---|---|---|---|---|---|---|---|---|",
        "| alpha | 10 | 9 | 0 | 1 | 0 | 90.0% | — | yes |",  # the same run as the report's
        "| gamma | 20 | 20 | 0 | 0 | 1 | 100.0% | 3 | yes |",  # a newer run than the report's
        "| delta | 5 | 5 | 0 | 0 | 0 | 100.0% | — | yes |",  # only the README has it
        "<!-- END GENERATED: mutation-scores -->", ""]))
    targets = [{"name": n, "module": m} for n, m in (("alpha", "a.py"), ("beta", "b.py"), ("gamma", "c.py"),
                                                   ("delta", "d.py"))]
    kept = run.kept_rows(report, readme, targets)
    assert kept["alpha"]["row"] == row.format("alpha", "a.py") and kept["alpha"]["sections"] == [
        ["## Survivors: alpha", "", "- line 3, `core/X` #0: `x = 1`", ""]]
    assert kept["beta"]["score"] == 0.8  # the report's own
    assert kept["gamma"]["row"] == "| gamma | `c.py` | 20 | 20 | 0 | 0 | 1 | 100.0% | 3 | yes |"
    assert kept["gamma"]["sections"] == []  # the report's equivalents were another run's
    assert kept["delta"]["row"] == "| delta | `d.py` | 5 | 5 | 0 | 0 | 0 | 100.0% | — | yes |"


def test_a_session_of_code_that_has_changed_since_is_not_read_back(tmp_path, monkeypatch):
    """Its mutants of old lines would be judged against equivalent entries that follow today's code."""
    root, work = tmp_path / "repo", tmp_path / "work"
    (root / "pkg").mkdir(parents=True)
    (root / "pkg" / "m.py").write_text("x = 1\n")
    monkeypatch.setattr(run, "ROOT", root)
    monkeypatch.setattr(run, "WORK", work)
    target = {"name": "t", "module": "pkg/m.py"}
    assert not run.current_session(target)  # no session at all
    (work / "t" / "pkg").mkdir(parents=True)
    (work / "t" / "session.sqlite").write_bytes(b"")
    (work / "t" / "pkg" / "m.py").write_text("x = 1\n")
    assert run.current_session(target)
    (root / "pkg" / "m.py").write_text("x = 2\n")  # the code changed after the run
    assert not run.current_session(target)
