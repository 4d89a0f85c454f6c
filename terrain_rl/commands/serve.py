"""``terrain-rl serve``: the cost-map service (HTTP/JSON) for a planner in another process."""

from __future__ import annotations

import os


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
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic, emulated or simulated scene")
    p.add_argument("--maps-dir", default="served_maps", help="where every served map is written")
    p.add_argument("--token", default=None,
                   help="require 'Authorization: Bearer TOKEN' (default: $TERRAIN_RL_TOKEN if set)")
    p.add_argument("--cells", type=int, default=100, help="cells per side of each cost map (default 100)")
    p.add_argument("--max-body", type=int, default=64 * 1024, help="largest request body in bytes (default 64 KiB)")
    p.add_argument("--scan-timeout", type=float, default=300.0, help="longest a request waits for a scan, s")
    p.add_argument("--no-inflation", action="store_true", help="plan for a point robot by default")
    p.add_argument("--quiet", action="store_true", help="do not log requests")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..planning import Inflation
    from ..planning.http import CostMapServer
    from ..planning.service import CostMapService

    token = args.token if args.token is not None else os.environ.get("TERRAIN_RL_TOKEN") or None
    service = CostMapService(args.source, maps_dir=args.maps_dir, seed=args.seed,
                             costmap_kwargs={"cells": args.cells},
                             inflation=None if args.no_inflation else Inflation.from_rover())
    try:
        server = CostMapServer(service, args.host, args.port, token=token, max_body=args.max_body,
                               scan_timeout=args.scan_timeout, verbose=not args.quiet)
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
    return 0
