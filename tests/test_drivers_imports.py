"""The drivers stand alone: nothing under terrain_rl/drivers imports the simulator (an emulator gets its world
through the scene protocol, filled by the caller), and the LMS200 emulator speaks only the byte protocol."""

import ast
from pathlib import Path

DRIVERS = Path(__file__).resolve().parents[1] / "terrain_rl" / "drivers"


def _imports(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved against its package)."""
    package = ["terrain_rl", *path.relative_to(DRIVERS.parent).parent.parts]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            names.add(module)
            names.update(f"{module}.{alias.name}" for alias in node.names)
    return names


def test_the_resolver_sees_relative_imports():
    modules = _imports(DRIVERS / "emulate" / "lms200.py")
    assert "terrain_rl.drivers.lms2xx_protocol" in modules and "terrain_rl.rangeimage" in modules


def test_nothing_under_drivers_imports_the_simulator():
    files = sorted(DRIVERS.rglob("*.py"))
    assert len(files) >= 10
    offenders = {str(f.relative_to(DRIVERS)): sorted(m for m in _imports(f) if m.startswith("terrain_rl.sim"))
                 for f in files}
    assert {f: m for f, m in offenders.items() if m} == {}


def test_the_lms200_emulator_uses_the_protocol_not_the_serial_session():
    modules = _imports(DRIVERS / "emulate" / "lms200.py")
    assert "terrain_rl.drivers.lms2xx" not in modules and "serial" not in modules
