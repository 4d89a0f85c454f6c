"""The ``terrain-rl`` command.

Each sub-command lives in its own module under :mod:`terrain_rl.commands` with two functions,
``add_parser(subparsers)`` and ``run(args) -> int``; modules are discovered, so adding a command touches
nothing here. Heavy imports (torch, mujoco) stay inside ``run`` to keep ``--help`` fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import warnings

from . import __version__, commands
from .errors import TerrainRLError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="terrain-rl",
        description="Tilting 2-D LIDAR terrain analysis: scans, cost maps, classification, planning, RL.",
    )
    parser.add_argument("--version", action="version", version=f"terrain-rl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.add_parser(sub)
    parser.subcommands = sub.choices
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # name the sub-command's own usage, not the top level's
        parser.subcommands[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    warnings.showwarning = _show_warning
    try:
        return int(args.func(args) or 0)
    except (TerrainRLError, ValueError, OSError) as exc:
        print(f"terrain-rl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        detail = f": {exc}" if str(exc) else ""
        print(f"terrain-rl {args.command}: interrupted{detail}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
