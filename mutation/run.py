"""``make mutation``: cosmic-ray over the core modules, a score per module, the survivors in a report.

Why cosmic-ray and not mutmut: mutmut 3 rewrites every function into a trampoline that picks the mutant from an
environment variable at call time; numba cannot compile such a function, so the compiled kernels (binning, the
eigen-solver, continuity) could not be mutated at all. cosmic-ray writes each mutant into the source file and runs
the tests in a fresh process, so numba compiles the mutant itself: the compiled code is what gets tested.

Each target (``targets.toml``) runs in its own copy of the working tree (tracked and untracked-but-not-ignored
files), so mutants never touch the checkout, and two targets run at once on a 2-core machine. Each copy keeps its
own numba cache: only the mutated file's kernels are recompiled per mutant (which is why the kernels live in three
files, binning, eigen and layers: a mutant recompiles a third of them).

Outcome per mutant: *killed* (a test failed, or the run timed out), *survived*, *equivalent* (listed with a reason
in ``equivalent.toml``) or *incompetent* (cosmic-ray could not run it). Score = killed / (killed + survived).

Run: ``python mutation/run.py [--only NAME ...] [--jobs 2] [--survivors]``. Writes ``mutation/report.md`` and exits
1 when any target scores below ``--target`` (0.85).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
HERE = ROOT / "mutation"
sys.path.insert(0, str(ROOT))
from terrain_rl.results import markers, write_generated  # noqa: E402

WORK = Path(os.environ.get("MUTATION_WORKDIR", "/tmp/terrain_rl_mutation"))
#: The README's generated block that quotes the score table.
SCORES_BLOCK = "mutation-scores"

#: Operators left out, with the reason. cosmic-ray's core set replaces every binary operator by all eleven
#: others and every comparison by all seven; most of those (a float ``>>``, ``a is b`` for numbers) only raise
#: TypeError and say nothing about the tests. What remains is mutmut's classic set: + ↔ −, * ↔ /, // → /,
#: < ↔ <=, > ↔ >=, each comparison negated, == ↔ !=, and/or, not, True/False, numbers, break/continue, the
#: loop that never runs, unary minus dropped, and the exception caught.
EXCLUDED_OPERATORS = [
    r"core/ReplaceBinaryOperator_\w+_(Mod|Pow|RShift|LShift|BitOr|BitAnd|BitXor|FloorDiv)$",
    r"core/ReplaceBinaryOperator_(Add|Sub)_(Mul|Div)$",
    r"core/ReplaceBinaryOperator_(Mul|Div)_(Add|Sub)$",
    r"core/ReplaceBinaryOperator_FloorDiv_(Add|Sub|Mul)$",
    r"core/ReplaceBinaryOperator_(Mod|Pow|RShift|LShift|BitOr|BitAnd|BitXor)_\w+$",
    r"core/ReplaceComparisonOperator_\w+_(Is|IsNot)$",
    r"core/ReplaceComparisonOperator_(Is|IsNot)_(Lt|LtE|Gt|GtE|Eq|NotEq)$",
    r"core/ReplaceComparisonOperator_(Eq|NotEq)_(Lt|LtE|Gt|GtE)$",
    r"core/ReplaceComparisonOperator_(Lt|LtE|Gt|GtE)_(Eq|NotEq)$",
    r"core/ReplaceComparisonOperator_Lt_Gt$", r"core/ReplaceComparisonOperator_Gt_Lt$",
    r"core/ReplaceComparisonOperator_LtE_GtE$", r"core/ReplaceComparisonOperator_GtE_LtE$",
    r"core/ReplaceUnaryOperator_\w+_(Invert|UAdd|USub)$",
    r"core/ReplaceUnaryOperator_(Invert|UAdd)_\w+$",
    # Deleting @numba.njit leaves the same function in Python: equivalent by design.
    r"core/RemoveDecorator$",
    # Swapping or inserting arbitrary variable names: thousands of mutants, mostly NameErrors.
    r"core/VariableReplacer$", r"core/VariableInserter$",
]


def load_targets() -> list[dict]:
    return tomllib.loads((HERE / "targets.toml").read_text())["target"]


EQUIVALENT_KEYS = ("module", "function", "operator", "line", "reason")


def load_equivalents(path: Path = HERE / "equivalent.toml") -> list[dict]:
    """The listed equivalent mutants. Each names its function (``Class.method``, ``outer.inner`` or
    ``<module>``) besides its line: the same text in another function (``cc = c + dc`` in two kernels) is another
    mutant, which may well change a result."""
    entries = tomllib.loads(path.read_text()).get("equivalent", []) if path.exists() else []
    for entry in entries:
        missing = [key for key in EQUIVALENT_KEYS if key not in entry]
        if missing:
            raise SystemExit(f"{path.name}: the entry for {entry.get('line')!r} in {entry.get('module')} lacks "
                             f"{', '.join(missing)}; every entry names {', '.join(EQUIVALENT_KEYS)}")
    return entries


def definitions(source: str) -> dict[str, tuple[int, int]]:
    """Every function, method ("Class.method"), nested function ("outer.inner") and class of a module, with the
    lines it spans, from its def line (a decorator's arguments, numba's cache=True, are not its logic)."""
    found: dict[str, tuple[int, int]] = {}

    def visit(node, prefix=""):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = prefix + child.name
                found[name] = (child.lineno, child.end_lineno)
                visit(child, name + ".")

    visit(ast.parse(source))
    return found


def enclosing(found: dict[str, tuple[int, int]], line: int) -> str:
    """The innermost of ``found`` (:func:`definitions`) that holds ``line``, or ``<module>``."""
    holders = [(last - first, name) for name, (first, last) in found.items() if first <= line <= last]
    return min(holders)[1] if holders else "<module>"


def function_lines(source: str, names: list[str]) -> list[str]:
    """Line ranges ("first-last") of the named functions, methods ("Class.method") or classes in a module."""
    found = definitions(source)
    missing = [n for n in names if n not in found]
    if missing:
        raise SystemExit(f"mutation/targets.toml names {missing}, which the module does not define")
    return [f"{found[n][0]}-{found[n][1]}" for n in names]


def copy_tree(destination: Path) -> None:
    """The working tree as git sees it (tracked + untracked, not ignored) into ``destination``."""
    if destination.exists():
        shutil.rmtree(destination)
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            check=True, capture_output=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file():
            target = destination / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)


def environment(copy: Path) -> dict:
    # Bounds checks on: a mutant indexing past an array fails cleanly instead of reading whatever memory is there.
    env = dict(os.environ, PYTHONPATH=str(copy), NUMBA_CACHE_DIR=str(copy / ".numba_cache"), NUMBA_BOUNDSCHECK="1",
               MPLBACKEND="Agg",
               OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
    env.pop("PYTEST_ADDOPTS", None)
    return env


def test_command(target: dict) -> list[str]:
    return [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *target["tests"]]


def decorator_lines(source: str) -> set[int]:
    """Lines of decorators: ``@numba.njit(cache=True, nogil=True)`` changes where code is cached, not what it does."""
    lines: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        for decorator in getattr(node, "decorator_list", []):
            lines.update(range(decorator.lineno, decorator.end_lineno + 1))
    return lines


def mutated_lines(source: str, functions: list[str] | None) -> list[str]:
    """Line ranges to mutate: the named functions (or the whole module), less decorator lines."""
    spans = function_lines(source, functions) if functions else [f"1-{len(source.splitlines())}"]
    skip = decorator_lines(source)
    keep = sorted({line for span in spans for line in range(int(span.split("-")[0]), int(span.split("-")[1]) + 1)}
                  - skip)
    runs: list[list[int]] = []
    for line in keep:
        if runs and line == runs[-1][1] + 1:
            runs[-1][1] = line
        else:
            runs.append([line, line])
    return [f"{first}-{last}" for first, last in runs]


def write_config(target: dict, copy: Path, timeout: float) -> Path:
    module = target["module"]
    ranges = mutated_lines((copy / module).read_text(), target.get("functions"))
    lines = f'[cosmic-ray.filters.line-filter]\nlines = {{ "{module}" = {json.dumps(ranges)} }}\n'
    command = " ".join(test_command(target))
    config = (f'[cosmic-ray]\nmodule-path = "{module}"\ntimeout = {timeout}\nexcluded-modules = []\n'
              f'test-command = {json.dumps(command)}\n\n[cosmic-ray.distributor]\nname = "local"\n\n'
              f"[cosmic-ray.filters.operators-filter]\nexclude-operators = {json.dumps(EXCLUDED_OPERATORS)}\n\n"
              f"{lines}")
    path = copy / "mutation.toml"
    path.write_text(config)
    return path


def run_target(target: dict, timeout: float, log, survivors_only: bool = False) -> dict:
    """One target's session. ``survivors_only``: keep the last session's verdicts and retest only the mutants
    that survived it (and any not yet run), against the current tests; the module itself must be unchanged."""
    name = target["name"]
    copy = WORK / name
    session = copy / "session.sqlite"
    kept = WORK / f"{name}.session.sqlite"
    previous_seconds = 0.0
    if survivors_only:
        if (copy / "run.json").exists():
            previous_seconds = json.loads((copy / "run.json").read_text())["seconds"]
        if not session.exists():
            raise SystemExit(f"{name}: no earlier session to retest; run without --survivors first")
        if (copy / target["module"]).read_bytes() != (ROOT / target["module"]).read_bytes():
            raise SystemExit(f"{name}: {target['module']} changed since the last session; run without --survivors")
        shutil.copy2(session, kept)
    copy_tree(copy)
    env = environment(copy)
    config = write_config(target, copy, timeout)
    bin_dir = Path(sys.executable).parent
    start = time.perf_counter()

    def call(*args):
        subprocess.run([str(a) for a in args], cwd=copy, env=env, check=True, capture_output=True)

    baseline = subprocess.run(test_command(target), cwd=copy, env=env, capture_output=True, text=True)
    if baseline.returncode != 0:
        raise SystemExit(f"the tests fail before any mutation; nothing mutated:\n{baseline.stdout[-3000:]}")
    if survivors_only:
        shutil.move(kept, session)
        with sqlite3.connect(session) as db:
            db.execute("DELETE FROM work_results WHERE test_outcome = 'SURVIVED'")
    else:
        call(bin_dir / "cosmic-ray", "init", config, session)
    call(bin_dir / "cr-filter-operators", session, config)
    call(bin_dir / "cr-filter-lines", "--config", config, session)
    call(bin_dir / "cr-filter-pragma", session)
    log(f"{name}: mutating {target['module']}")
    call(bin_dir / "cosmic-ray", "exec", config, session)
    dump = subprocess.run([bin_dir / "cosmic-ray", "dump", session], cwd=copy, env=env, check=True,
                          capture_output=True, text=True).stdout
    result = classify(target, copy, dump)
    result["seconds"] = time.perf_counter() - start + (previous_seconds if survivors_only else 0.0)
    (copy / "run.json").write_text(json.dumps({"seconds": result["seconds"], "finished": time.time()}))
    log(f"{name}: {result['killed']} killed, {len(result['survivors'])} survived, "
        f"{result['equivalent']} equivalent in {result['seconds']:.0f} s")
    return result


def guarded(target: dict, timeout: float, survivors_only: bool) -> dict:
    """run_target, with a failure reported as that target's result instead of ending the other targets' runs."""
    try:
        return run_target(target, timeout, lambda message: print(message, flush=True), survivors_only)
    except (OSError, subprocess.CalledProcessError, SystemExit) as exc:
        detail = getattr(exc, "stderr", b"") or b""
        print(f"{target['name']}: failed: {exc} {detail[-2000:]!r}", flush=True)
        return {"name": target["name"], "module": target["module"], "killed": 0, "equivalent": 0,
                "incompetent": 0, "survivors": [], "equivalent_items": [], "score": 0.0, "seconds": 0.0,
                "error": str(exc)}


def current_session(target: dict) -> bool:
    """Is there a session of ``target`` on disk, run on the module as it is now?"""
    copy = WORK / target["name"]
    return (copy / "session.sqlite").exists() and (copy / target["module"]).is_file() and \
        (copy / target["module"]).read_text() == (ROOT / target["module"]).read_text()


def reported(target: dict) -> dict:
    """A target's result read back from its last session, without running anything."""
    copy = WORK / target["name"]
    dump = subprocess.run([Path(sys.executable).parent / "cosmic-ray", "dump", copy / "session.sqlite"], cwd=copy,
                          check=True, capture_output=True, text=True).stdout
    result = classify(target, copy, dump)
    run = copy / "run.json"
    result["seconds"] = json.loads(run.read_text())["seconds"] if run.exists() else float("nan")
    return result


def classify(target: dict, copy: Path, dump: str, equivalents: list[dict] | None = None) -> dict:
    """Each mutant of cosmic-ray's ``dump`` of ``target`` (run on the tree at ``copy``) killed, survived,
    incompetent or equivalent (an entry of ``equivalents``, default :func:`load_equivalents`, for its module,
    function, operator and line)."""
    source = (copy / target["module"]).read_text()
    source_lines, found = source.splitlines(), definitions(source)
    equivalents = [e for e in (load_equivalents() if equivalents is None else equivalents)
                   if e["module"] == target["module"]]
    out = {"name": target["name"], "module": target["module"], "killed": 0, "timeouts": 0, "equivalent": 0,
           "incompetent": 0, "survivors": [], "equivalent_items": []}
    out["pending"] = 0
    for line in filter(None, dump.splitlines()):
        item, result = json.loads(line)
        if result is None:
            out["pending"] += 1  # not run yet: the session was stopped (or is still running)
            continue
        if result.get("worker_outcome") == "skipped":
            continue
        mutation = item["mutations"][0]
        line_no = mutation["start_pos"][0]
        text = source_lines[line_no - 1].strip()
        record = {"line": line_no, "operator": mutation["operator_name"], "occurrence": mutation["occurrence"],
                  "source": text, "function": enclosing(found, line_no), "diff": result.get("diff") or ""}
        outcome = result.get("test_outcome")
        mutant = next((d[1:].strip() for d in record["diff"].splitlines() if d.startswith("+")
                       and not d.startswith("+++")), "")
        match = next((e for e in equivalents if e["operator"] == record["operator"] and e["line"].strip() == text
                      and e["function"] == record["function"] and e.get("mutant", mutant).strip() == mutant), None)
        if outcome == "killed":
            out["killed"] += 1
            out["timeouts"] += (result.get("output") or "").strip() == "timeout"
        elif outcome == "incompetent":
            out["incompetent"] += 1
        elif match is not None:
            out["equivalent"] += 1
            out["equivalent_items"].append({**record, "reason": match["reason"]})
        else:
            out["survivors"].append(record)
    tested = out["killed"] + len(out["survivors"])
    out["score"] = out["killed"] / tested if tested else 1.0
    return out


def _kept(name: str, row: str, score: str) -> dict:
    """A kept row as :func:`write_report` takes it: the row's text, its score cell read back, no sections yet."""
    value = float(score.rstrip("%")) / 100 if score.endswith("%") else float("nan")
    return {"name": name, "row": row, "sections": [], "score": value, "seconds": float("nan")}


def kept_from_report(path: Path) -> dict[str, dict]:
    """Each target's row and sections as the report at ``path`` has them, for the targets this machine holds no
    session of (a fresh machine keeps only what the repository does): ``{name: {"name", "row", "sections",
    "score", "seconds"}}``, written back unchanged by :func:`write_report`."""
    if not path.exists():
        return {}
    kept, section = {}, None
    for line in path.read_text().splitlines():
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        if line.startswith("| ") and len(cells) == 10 and cells[1].startswith("`"):
            kept[cells[0]] = _kept(cells[0], line, cells[7])
        elif line.startswith(("## Survivors: ", "## Equivalent: ")):
            section = kept.get(line.split(": ", 1)[1].strip())
            if section is not None:
                section["sections"].append([line])
        elif line.startswith("## "):
            section = None
        elif section is not None:
            section["sections"][-1].append(line)
    return kept


def kept_from_readme(path: Path, targets: list[dict]) -> dict[str, dict]:
    """The rows of the README's score table (which leaves out the module), as :func:`kept_from_report` gives
    them, for targets that the report itself no longer lists; their survivors are not kept anywhere else."""
    modules = {t["name"]: t["module"] for t in targets}
    text = path.read_text() if path.exists() else ""
    begin, end = markers(SCORES_BLOCK)
    if begin not in text or end not in text:
        return {}
    kept = {}
    for line in text.split(begin, 1)[1].split(end, 1)[0].splitlines():
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        if line.startswith("| ") and len(cells) == 9 and cells[0] in modules:
            row = "| " + " | ".join([cells[0], f"`{modules[cells[0]]}`", *cells[1:]]) + " |"
            kept[cells[0]] = _kept(cells[0], row, cells[6])
    return kept


def kept_rows(report: Path, readme: Path, targets: list[dict]) -> dict[str, dict]:
    """The rows to keep for targets without a session here: the README's (a run of some targets rewrites its
    table too, so it is the newer where the two differ), with the report's survivors and equivalents where the
    report's row is the same run's."""
    rows, in_report = kept_from_readme(readme, targets), kept_from_report(report)
    for name, row in in_report.items():
        if name not in rows:
            rows[name] = row
        elif rows[name]["row"] == row["row"]:
            rows[name]["sections"] = row["sections"]
    return rows


def write_report(results: list[dict], threshold: float, total_seconds: float) -> Path:
    lines = ["# Mutation testing report", "",
             "Generated by `make mutation` (`python mutation/run.py`); do not edit by hand. Operators, targets and",
             "the reasons for equivalent mutants: `mutation/run.py`, `mutation/targets.toml`, "
             "`mutation/equivalent.toml`.", "",
             (f"Time: {total_seconds / 60:.0f} min of target runs in all (two or more run at once on "
              f"{os.cpu_count()} cores; a survivors retest adds to its target's time)."
              if all(r["seconds"] == r["seconds"] for r in results) else
              "Time: minutes per target where this run recorded them (— where a session predates the record)."), "",
             "Killed includes mutants whose tests ran past the per-mutant timeout (a hang counts as caught);",
             "the timeouts column says how many.", "",
             "| target | module | mutants run | killed | timeouts | survived | equivalent | score | minutes | met |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        if "row" in r:  # kept from the report as it stood: no session of it on this machine
            lines.append(r["row"])
            continue
        run = r["killed"] + len(r["survivors"]) + r["equivalent"]
        met = "not run: " + r["error"] if r.get("error") else "yes" if r["score"] >= threshold else "NO"
        if r.get("pending"):
            met += f" (partial: {r['pending']} mutants not yet run)"
        minutes = "—" if r["seconds"] != r["seconds"] else f"{r['seconds'] / 60:.0f}"
        lines.append(f"| {r['name']} | `{r['module']}` | {run} | {r['killed']} | {r.get('timeouts', 0)} | "
                     f"{len(r['survivors'])} | {r['equivalent']} | {r['score']:.1%} | {minutes} | {met} |")
    for r in results:
        if "row" in r:
            for section in r["sections"]:
                while section and not section[-1].strip():
                    section = section[:-1]
                lines += [""] + section
            continue
        if r["survivors"]:
            lines += ["", f"## Survivors: {r['name']}", ""]
            for s in r["survivors"]:
                lines += [f"- line {s['line']}, `{s['operator']}` #{s['occurrence']}: `{s['source']}`"]
                diff = [d for d in s["diff"].splitlines() if d.startswith(("+", "-")) and not d.startswith(("+++",
                                                                                                               "---"))]
                lines += [f"  - `{d}`" for d in diff[:4]]
        if r["equivalent_items"]:
            lines += ["", f"## Equivalent: {r['name']}", ""]
            lines += [f"- line {e['line']}, `{e['operator']}`: `{e['source']}` — {e['reason']}"
                      for e in r["equivalent_items"]]
    path = HERE / "report.md"
    temporary = path.with_suffix(".md.tmp")
    temporary.write_text("\n".join(lines) + "\n")
    os.replace(temporary, path)
    # The README quotes the score table (between its markers, so the text around it is never touched).
    table = [line for line in lines if line.startswith("|")]
    table = ["|" + "|".join(cell for i, cell in enumerate(row.strip("|").split("|")) if i != 1) + "|"
             for row in table]
    write_generated(ROOT / "README.md", SCORES_BLOCK,
                    "Scores per target (`python mutation/run.py`; survivors in mutation/report.md):\n\n"
                    + "\n".join(table) + "\n")
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="*", help="target names (default: all)")
    parser.add_argument("--jobs", type=int, default=2, help="targets run at once (default 2)")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per mutant before it counts killed")
    parser.add_argument("--target", type=float, default=0.85, help="required score per target")
    parser.add_argument("--report-only", action="store_true",
                        help="rebuild the report from the targets' last sessions without running anything")
    parser.add_argument("--survivors", action="store_true",
                        help="retest only the last session's survivors against the current tests (fast)")
    args = parser.parse_args()
    targets = load_targets()
    if args.only:
        unknown = set(args.only) - {t["name"] for t in targets}
        if unknown:
            raise SystemExit(f"unknown targets {sorted(unknown)}; targets.toml has {[t['name'] for t in targets]}")
        targets = [t for t in targets if t["name"] in args.only]
    WORK.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    if args.report_only:
        results = [reported(t) for t in targets if (WORK / t["name"] / "session.sqlite").exists()]
    else:
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            results = list(pool.map(lambda t: guarded(t, args.timeout, args.survivors), targets))
    total = time.perf_counter() - start
    # The report covers every target: this run's results and the others' read back from their last sessions, so
    # `--only NAME` updates its own rows and no run can overwrite a newer result with an older copy.
    # A session of code that has changed since is not read back: the equivalent entries follow today's code, so
    # its mutants of the old lines would no longer match them; that target keeps the row its run recorded.
    fresh = {r["name"]: r for r in results}
    kept = kept_rows(HERE / "report.md", ROOT / "README.md", load_targets())
    ordered = [fresh.get(t["name"]) or (reported(t) if current_session(t) or t["name"] not in kept
                                        else kept[t["name"]])
               for t in load_targets()
               if t["name"] in fresh or (WORK / t["name"] / "session.sqlite").exists() or t["name"] in kept]
    report = write_report(ordered, args.target, sum(r["seconds"] for r in ordered if r["seconds"] == r["seconds"]))
    print(f"\n{'target':24} {'score':>7}  killed/tested")
    for r in results:
        tested = r["killed"] + len(r["survivors"])
        print(f"{r['name']:24} {r['score']:7.1%}  {r['killed']}/{tested}")
    print(f"report: {report.relative_to(ROOT)}; {total / 60:.1f} min")
    missed = [r["name"] for r in results if r["score"] < args.target]
    if missed:
        print(f"below the {args.target:.0%} target: {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
