"""The house's rooms hold: every import under terrain_rl, read with ``ast``, follows the rooms table of
docs/design-notes.md (the test reads the table from there, so the doc and the test cannot drift), no two
subpackages import each other, and nothing but the command line imports ``terrain_rl.commands``.

Every import counts: module level, inside functions (the lazy ones), under ``if TYPE_CHECKING``. A package's
``__init__`` that Python runs on the way to a submodule is not an import of that package's room.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "terrain_rl"
NOTES = ROOT / "docs" / "design-notes.md"
TABLE_HEADING = "## Rooms"


@dataclass(frozen=True)
class Import:
    source: str  # the importing module's path under terrain_rl/, e.g. "sim/lidar.py"
    line: int
    target: str  # dotted module name, e.g. "terrain_rl.rangeimage"


@dataclass(frozen=True)
class Room:
    name: str
    members: tuple[str, ...]  # "cli.py" (a module) or "commands/" (a subpackage)
    may_import: tuple[str, ...]


# ---------------------------------------------------------------------------------------------- the table
def read_rooms(text: str) -> dict[str, Room]:
    """The rooms table: the first Markdown table after the heading ``## Rooms``, with the columns room,
    members and may import; members and imports are `code` spans, and "—" means none."""
    if TABLE_HEADING not in text:
        raise AssertionError(f"docs/design-notes.md has no '{TABLE_HEADING}' section")
    lines = text[text.index(TABLE_HEADING):].splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[first:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
    header, rule, *body = rows
    assert [h.lower() for h in header] == ["room", "members", "may import"], header
    assert all(set(cell) <= set("-: ") for cell in rule), rule
    rooms = {}
    for cells in body:
        assert len(cells) == 3, cells
        name = cells[0].strip("`")
        members = tuple(re.findall(r"`([^`]+)`", cells[1]))
        may_import = tuple(re.findall(r"`([^`]+)`", cells[2]))
        assert name not in rooms, f"room {name!r} appears twice in the table"
        assert members, f"room {name!r} has no members"
        rooms[name] = Room(name, members, may_import)
    return rooms


def room_of(module: str, rooms: dict[str, Room]) -> str | None:
    """The room whose member holds ``module`` (a path under terrain_rl/): "sim/lidar.py" is in the room with
    member "sim/", "cli.py" in the one with member "cli.py"."""
    found = [room.name for room in rooms.values() for member in room.members
             if module == member or (member.endswith("/") and module.startswith(member))]
    return found[0] if len(found) == 1 else None


# -------------------------------------------------------------------------------------------- the imports
def module_name(path: str) -> str:
    parts = ["terrain_rl", *Path(path).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(root: Path, dotted: str) -> bool:
    rel = Path(*dotted.split(".")[1:])
    return (root / rel).with_suffix(".py").is_file() or (root / rel / "__init__.py").is_file()


def imports_of(root: Path, path: str) -> list[Import]:
    """Every terrain_rl module that ``root/path`` imports; ``from pkg import name`` counts as an import of
    ``pkg.name`` where that is a module, else of ``pkg``."""
    source = (root / path).read_text()
    package = module_name(path) if path.endswith("__init__.py") else module_name(path).rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(source, filename=path)):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = []
            for alias in node.names:
                name = f"{module}.{alias.name}"
                targets.append(name if module.startswith("terrain_rl") and _is_module(root, name) else module)
        else:
            continue
        found += [Import(path, node.lineno, t) for t in dict.fromkeys(targets)
                  if t == "terrain_rl" or t.startswith("terrain_rl.")]
    return found


def target_path(root: Path, dotted: str) -> str:
    """The path under terrain_rl/ of a dotted module name ("terrain_rl.sim" → "sim/__init__.py")."""
    rel = Path(*dotted.split(".")[1:])
    if (root / rel / "__init__.py").is_file() or not rel.parts:
        return str(rel / "__init__.py")
    return str(rel.with_suffix(".py"))


def node_of(path: str) -> str:
    """The subpackage ("sim") or top-level module ("grid.py") a path belongs to."""
    return Path(path).parts[0]


def all_imports(root: Path) -> list[Import]:
    return [imp for f in sorted(root.rglob("*.py")) for imp in imports_of(root, str(f.relative_to(root)))]


# ------------------------------------------------------------------------------------------- the checks
def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph, as [a, b, …, a], or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def violations(root: Path, rooms: dict[str, Room]) -> list[str]:
    """Everything wrong with the imports under ``root`` against ``rooms``, one line each (empty: all well)."""
    problems = []
    modules = sorted(str(f.relative_to(root)) for f in root.rglob("*.py"))
    for module in modules:
        if room_of(module, rooms) is None:
            problems.append(f"{module} belongs to no room (or to several) of the rooms table")
    for room in rooms.values():
        for other in room.may_import:
            if other not in rooms:
                problems.append(f"room {room.name!r} may import {other!r}, which is not a room of the table")
        for member in room.members:
            if not (root / member).exists():
                problems.append(f"room {room.name!r} names {member!r}, which is not in terrain_rl/")
    table_cycle = find_cycle({r.name: set(r.may_import) - {r.name} for r in rooms.values()})
    if table_cycle:
        problems.append(f"the rooms table itself allows a cycle: {' → '.join(table_cycle)}")
    nodes: dict[str, set[str]] = {}
    for imp in all_imports(root):
        where = f"{imp.source}:{imp.line} imports {imp.target}"
        target = target_path(root, imp.target)
        if (imp.target == "terrain_rl.commands" or imp.target.startswith("terrain_rl.commands.")) and not (
                imp.source == "cli.py" or imp.source.startswith("commands/")):
            problems.append(f"{where}: only cli.py and commands/ may import terrain_rl.commands")
        src_node, dst_node = node_of(imp.source), node_of(target)
        if src_node != dst_node:
            nodes.setdefault(src_node, set()).add(dst_node)
        src_room, dst_room = room_of(imp.source, rooms), room_of(target, rooms)
        if src_room and dst_room and src_room != dst_room and dst_room not in rooms[src_room].may_import:
            problems.append(f"{where}: room {src_room!r} may not import room {dst_room!r} (rooms table)")
    cycle = find_cycle(nodes)
    if cycle:
        problems.append(f"import cycle between subpackages/modules: {' → '.join(cycle)}")
    return problems


# -------------------------------------------------------------------------------------------- the tests
def test_terrain_rl_keeps_to_the_rooms_table():
    rooms = read_rooms(NOTES.read_text())
    assert len(rooms) >= 10
    problems = violations(PACKAGE, rooms)
    assert not problems, "\n".join(problems)


def test_the_reader_sees_every_kind_of_import():
    found = {(i.source, i.target) for i in all_imports(PACKAGE)}
    # module level, relative, ``from . import module``, and lazy imports inside a function all count
    assert ("sim/lidar.py", "terrain_rl.rangeimage") in found
    assert ("cli.py", "terrain_rl.commands") in found and ("cli.py", "terrain_rl") in found
    assert ("commands/costmap.py", "terrain_rl.decision") in found  # inside run()
    assert ("features/grid.py", "terrain_rl.grid") in found
    assert ("features/grid.py", "terrain_rl.features._binning") in found


# --- the checker catches what it is there to catch, on small fake packages
ROOMS = """## Rooms
| room | members | may import |
|---|---|---|
| `cli` | `cli.py` `commands/` | `app` `core` |
| `app` | `app/` | `core` |
| `core` | `core.py` `__init__.py` | — |
"""


def _tree(tmp_path, files: dict[str, str]) -> Path:
    root = tmp_path / "terrain_rl"
    for name, text in {"__init__.py": "", "cli.py": "from . import commands\n", "commands/__init__.py": "",
                       "commands/run.py": "from ..app import thing\n", "app/__init__.py": "",
                       "app/thing.py": "from ..core import x\n", "core.py": "x = 1\n", **files}.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_a_clean_fake_package_passes(tmp_path):
    assert violations(_tree(tmp_path, {}), read_rooms(ROOMS)) == []


@pytest.mark.parametrize("files, message", [
    ({"core.py": "def f():\n    from .app import thing\n"}, "room 'core' may not import room 'app'"),
    ({"app/thing.py": "import terrain_rl.commands.run\n"}, "only cli.py and commands/ may import terrain_rl.commands"),
    ({"app/other.py": "from terrain_rl.commands import run\n"}, "only cli.py and commands/ may import"),
    ({"core.py": "from terrain_rl import app\n"}, "import cycle between subpackages/modules: app → core.py → app"),
    ({"extra.py": "x = 2\n"}, "extra.py belongs to no room"),
])
def test_a_bad_import_fails(tmp_path, files, message):
    problems = violations(_tree(tmp_path, files), read_rooms(ROOMS))
    assert any(message in p for p in problems), problems


def test_a_table_that_allows_a_cycle_fails(tmp_path):
    rooms = read_rooms(ROOMS.replace("| `core.py` `__init__.py` | — |", "| `core.py` `__init__.py` | `app` |"))
    problems = violations(_tree(tmp_path, {}), rooms)
    assert any("the rooms table itself allows a cycle" in p for p in problems), problems
