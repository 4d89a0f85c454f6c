"""Results that can fail and regenerated text that keeps the hand-written text around it.

Used by ``benchmarks/`` and ``experiments/``.

**Targets.** A script lists its targets as :class:`Target` objects and ends with ``return check_targets(targets)``.
That prints a table of every target to stdout and one line per missed target to stderr, with its name and the
shortfall. It returns the exit status: 1 if any target is missed, else 0. A target that was not measured in the
run (``measured=None`` or NaN) counts as missed.

**Generated text.** :func:`write_generated` replaces only the text between the two markers

    <!-- BEGIN GENERATED: name -->
    <!-- END GENERATED: name -->

and leaves everything outside them as it is. A new file is created with the markers. An existing file that lacks
them (or repeats them) is refused with :class:`MissingMarkersError` and left untouched. Every write is atomic:
:func:`write_atomic` writes a temporary file in the same folder and then calls ``os.replace``, so an interrupted
write leaves the old file as it was.
"""

from __future__ import annotations

import math
import operator
import sys
from dataclasses import dataclass
from pathlib import Path

from ._atomic import write_text_atomic
from .errors import FileFormatError

_OPS = {">=": operator.ge, ">": operator.gt, "<=": operator.le, "<": operator.lt}
_SIGNS = {">=": "≥", ">": ">", "<=": "≤", "<": "<"}


def _num(value: float) -> str:
    if value == 0 or 1e-3 <= abs(value) < 1e3:
        return f"{value:.4g}"
    return f"{value:,.0f}" if abs(value) >= 1e3 else f"{value:.3g}"


@dataclass(frozen=True)
class Target:
    """One target: ``measured op bound``, e.g. ``Target("plan speed-up", 16.4, ">=", 10, "×")``.

    ``measured`` is None (or NaN) when the run did not measure it; ``note`` then says why.
    """

    name: str
    measured: float | None
    op: str
    bound: float
    unit: str = ""
    note: str = ""

    def __post_init__(self):
        if self.op not in _OPS:
            raise ValueError(f"target {self.name!r}: op must be one of {', '.join(_OPS)}, not {self.op!r}")

    @property
    def measured_ok(self) -> bool:
        return self.measured is not None and not math.isnan(self.measured)

    @property
    def met(self) -> bool:
        return self.measured_ok and bool(_OPS[self.op](self.measured, self.bound))

    @property
    def required(self) -> str:
        return f"{_SIGNS[self.op]} {_num(self.bound)}{self.unit}"

    def shortfall(self) -> str:
        """How far from the bound a missed target is, e.g. 'short by 0.09 (10 %)'."""
        if not self.measured_ok:
            return "not measured" + (f" ({self.note})" if self.note else "")
        gap = abs(self.bound - self.measured)
        word = "short by" if self.op.startswith(">") else "over by"
        relative = f" ({gap / abs(self.bound):.0%})" if self.bound else ""
        return f"{word} {_num(gap)}{self.unit}{relative}"

    def describe(self) -> str:
        measured = f"measured {_num(self.measured)}{self.unit}, " if self.measured_ok else ""
        return f"{self.name}: {measured}required {self.required}; {self.shortfall()}"


def check_targets(targets, out=None, err=None) -> int:
    """Print the targets' table (stdout) and each missed one (stderr); 1 if any is missed, else 0."""
    out, err = out or sys.stdout, err or sys.stderr
    targets = list(targets)
    print("\n| target | required | measured | met |\n|---|---|---|---|", file=out)
    for t in targets:
        measured = f"{_num(t.measured)}{t.unit}" if t.measured_ok else "not measured"
        print(f"| {t.name} | {t.required} | {measured} | {'yes' if t.met else 'NO'} |", file=out)
    missed = [t for t in targets if not t.met]
    for t in missed:
        print(f"target missed: {t.describe()}", file=err)
    if missed:
        print(f"{len(missed)} of {len(targets)} targets missed", file=err)
    out.flush()
    return 1 if missed else 0


class MissingMarkersError(FileFormatError):
    """A file to regenerate exists but does not have its generated-content markers (once each, in order)."""


def markers(name: str) -> tuple[str, str]:
    """The begin and end markers of the generated block ``name``."""
    return f"<!-- BEGIN GENERATED: {name} -->", f"<!-- END GENERATED: {name} -->"


def replace_generated(text: str, name: str, body: str, where: str = "text") -> str:
    """``text`` with the block ``name`` replaced by ``body``; everything outside the markers is kept."""
    begin, end = markers(name)
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise MissingMarkersError(
            f"{where}: needs exactly one {begin!r} followed by one {end!r}; refusing to overwrite it. Put the "
            f"markers around the generated part (hand-written text stays outside them), or remove the file.")
    head, rest = text.split(begin, 1)
    tail = rest.split(end, 1)[1]
    body = body.strip("\n")
    return f"{head}{begin}\n{body}\n{end}{tail}"


def require_markers(path, name: str) -> None:
    """Raise :class:`MissingMarkersError` if ``path`` exists without the block ``name`` (call before a long run)."""
    path = Path(path)
    if path.exists():
        replace_generated(path.read_text(encoding="utf-8"), name, "", where=str(path))


def write_generated(path, name: str, body: str) -> Path:
    """Replace the block ``name`` of ``path`` by ``body`` (creating the file, with markers, if it is new)."""
    path = Path(path)
    if path.exists():
        text = replace_generated(path.read_text(encoding="utf-8"), name, body, where=str(path))
    else:
        text = replace_generated("\n".join(markers(name)) + "\n", name, body)
    return write_atomic(path, text)


def write_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and ``os.replace``."""
    return write_text_atomic(path, text)


def parse_results_args(parser, argv, paths, block):
    """A results script's command line: ``parser``'s options plus ``--write`` (fill the generated block
    ``block`` of ``paths``), whose markers are checked before the long run. ``block``: the block's name, or a
    function of the parsed options that gives it (a script whose options pick the block). Returns ``(args, argv
    as a list)``."""
    import sys

    parser.add_argument("--write", action="store_true", help="write the table into the docs' generated blocks")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    if args.write:
        name = block(args) if callable(block) else block
        for path in paths:
            require_markers(path, name)
    return args, argv
