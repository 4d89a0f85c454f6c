"""``terrain-rl serve``: the cost-map service (HTTP/JSON) for a planner in another process."""

from __future__ import annotations

import argparse
import os

from ._common import seed_value


def add_parser(subparsers):
    p = subparsers.add_parser(
        "serve", help="serve cost maps over HTTP: request a scan, fetch the map, plan a path",
        description="Serve cost maps over HTTP/JSON (127.0.0.1 by default). POST /scan scans and builds a map "
        "(one scan at a time; concurrent requests share it); GET /map, /map.npz, /map.yaml, /map.pgm, /map.png "
        "fetch it; POST /plan plans on it. Every map is also written to --maps-dir.",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1; others need a token)")
    p.add_argument("--port", type=int, default=8765, help="port (default 8765; 0 picks a free one)")
    p.add_argument("--source", default="synthetic",
                   help="scan source: synthetic (default), emulator, simulator or file:PATH")
    p.add_argument("--seed", type=seed_value, default=0, help="seed of the synthetic, emulated or simulated scene")
    p.add_argument("--maps-dir", default="served_maps",
                   help="where every served map is written (maps already there are served again)")
    p.add_argument("--keep", type=int, default=None, help="keep only the newest N maps on disk (default all)")
    p.add_argument("--token-file", default=None,
                   help="require 'Authorization: Bearer TOKEN', the token read from this file (default: "
                        "$TERRAIN_RL_TOKEN if set)")
    p.add_argument("--token", default=None, help=argparse.SUPPRESS)  # refused: see run()
    p.add_argument("--cells", type=int, default=100, help="cells per side of each cost map (default 100)")
    p.add_argument("--max-connections", type=int, default=32,
                   help="connections served at once; more get 503 (default 32)")
    p.add_argument("--client-timeout", type=float, default=10.0,
                   help="drop a client silent this long mid-request, s (default 10)")
    p.add_argument("--max-body", type=int, default=64 * 1024, help="largest request body in bytes (default 64 KiB)")
    p.add_argument("--scan-timeout", type=float, default=300.0, help="longest a request waits for a scan, s")
    p.add_argument("--no-inflation", action="store_true", help="plan for a point robot by default")
    p.add_argument("--quiet", action="store_true", help="do not log requests")
    p.set_defaults(func=run)


#: The largest --cells the service accepts: 4 M cells a map, about 300 MB of layers.
MAX_CELLS_PER_SIDE = 2000


def read_token(path) -> str:
    """The token in ``path`` (surrounding white space stripped); the file should be readable by its owner only."""
    import stat
    from pathlib import Path

    from ..errors import InputError

    path = Path(path)
    try:
        token = path.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--token-file {path}: cannot read it ({exc})") from None
    if not token:
        raise InputError(f"--token-file {path} is empty; put the token in it")
    if path.stat().st_mode & (stat.S_IRGRP | stat.S_IROTH):
        import warnings

        warnings.warn(f"{path} is readable by other users; chmod 600 it", stacklevel=2)
    return token


def run(args) -> int:
    from ..errors import InputError
    from ..planning import Inflation
    from ..planning.http import CostMapServer
    from ..planning.service import CostMapService

    if args.token is not None:
        raise InputError("--token puts the token on the command line, where every user of this machine sees it "
                         "(ps); write it to a file only you can read and pass --token-file FILE, or set "
                         "$TERRAIN_RL_TOKEN")
    token = read_token(args.token_file) if args.token_file else os.environ.get("TERRAIN_RL_TOKEN") or None
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0 … 65535 (0 picks a free one), got {args.port}")
    if not 1 <= args.cells <= MAX_CELLS_PER_SIDE:
        raise InputError(f"--cells must be in 1 … {MAX_CELLS_PER_SIDE} cells per side, got {args.cells}")
    service = CostMapService(args.source, maps_dir=args.maps_dir, seed=args.seed,
                             costmap_kwargs={"cells": args.cells}, keep=args.keep,
                             inflation=None if args.no_inflation else Inflation.from_rover())
    try:
        server = CostMapServer(service, args.host, args.port, token=token, max_body=args.max_body,
                               scan_timeout=args.scan_timeout, verbose=not args.quiet,
                               max_connections=args.max_connections, client_timeout=args.client_timeout)
    except BaseException:
        service.close()
        raise
    print(f"serving cost maps from {service.source_name} at {server.url} (maps in {service.maps_dir}); "
          "Ctrl-C stops", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("stopped", flush=True)
    finally:
        server.server_close()
        service.close()  # no queued scan starts after the server is gone
    return 0
