"""Sub-commands of ``terrain-rl``: one module each, with ``add_parser(subparsers)`` and ``run(args)``."""
