"""``terrain-rl scan``: a tilting scan from the real LMS200 + tilt unit, or the same code path on emulators."""

from __future__ import annotations

import sys
import time
from pathlib import Path


def add_parser(subparsers):
    p = subparsers.add_parser(
        "scan", help="acquire a range image from the LMS200 on the tilt unit (or from the device emulators)",
        description="Run the paper's acquisition sequence (home, then move / ACK / read scan per line) and write "
                    "the range image. Each line is appended to OUTPUT.lines as it arrives, so an interrupted "
                    "scan can be resumed with --resume.",
    )
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--lms", metavar="PORT", help="LMS200 serial port (device path or pyserial URL)")
    source.add_argument("--emulate", action="store_true",
                        help="run against byte-exact LMS200 and tilt-unit emulators on pseudo-terminals")
    p.add_argument("--tilt", metavar="PORT", help="tilt unit serial port (required with --lms)")
    p.add_argument("--lines", type=int, default=90, help="tilt lines (default 90)")
    p.add_argument("--tilt-start", type=float, default=-75.0, help="first tilt angle, degrees (default -75)")
    p.add_argument("--tilt-end", type=float, default=15.0, help="last tilt angle, degrees (default 15)")
    p.add_argument("--fov", type=float, default=100.0, help="field of view, 100 or 180 degrees (default 100)")
    p.add_argument("--resolution", type=float, default=1.0, help="beam resolution 1, 0.5 or 0.25° (default 1)")
    p.add_argument("--interlaced", action="store_true", help="a second pass offset by half a tilt step")
    p.add_argument("--units", choices=("mm", "cm"), default="mm", help="LMS200 range unit (default mm)")
    p.add_argument("--baud", type=int, default=38400, help="LMS200 line rate to switch to (default 38400)")
    p.add_argument("--tilt-baud", type=int, default=19200, help="tilt unit line rate (default 19200)")
    p.add_argument("--preset", default="office", help="emulated scene preset (default office)")
    p.add_argument("--seed", type=int, default=0, help="emulated scene seed (default 0)")
    p.add_argument("--realtime", action="store_true", help="emulators keep real device timing")
    p.add_argument("--resume", action="store_true", help="continue the line record OUTPUT.lines")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("-o", "--output", required=True, help="range image to write (.npz)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..errors import InputError
    from ..rangeimage import ScanPlan

    plan = ScanPlan(lines=args.lines, tilt_start_deg=args.tilt_start, tilt_end_deg=args.tilt_end,
                    fov_deg=args.fov, resolution_deg=args.resolution, interlaced=args.interlaced, units=args.units)
    output = Path(args.output)
    record = output.with_name(output.name + ".lines")
    progress = not args.no_progress and sys.stderr.isatty()
    start = time.perf_counter()
    if args.emulate:
        from ..drivers.emulate import emulated_scan

        record.parent.mkdir(parents=True, exist_ok=True)
        image = emulated_scan(plan, seed=args.seed, preset=args.preset, realtime=args.realtime,
                              record_path=record, progress=progress, lms_baud=args.baud, resume=args.resume)
        source = f"emulators ({args.preset}, seed {args.seed})"
    else:
        if not args.tilt:
            raise InputError("--lms needs --tilt PORT as well (the tilt unit's serial port)")
        from ..drivers.acquisition import TiltingScanner

        with TiltingScanner.open(args.lms, args.tilt, lms_baud=args.baud, tilt_baud=args.tilt_baud,
                                 record_path=record, progress=progress) as scanner:
            image = scanner.scan(plan, resume=args.resume)
        source = f"LMS200 {args.lms}, tilt unit {args.tilt}"
    output.parent.mkdir(parents=True, exist_ok=True)
    image.save(output)
    timing = image.meta.get("timing", {})
    modelled = timing.get("modelled", {})
    print(f"wrote {output}: {image.shape[0]} lines × {image.shape[1]} beams from {source}")
    print(f"valid       {int(image.valid.sum())} of {image.ranges.size} samples")
    print(f"time        {time.perf_counter() - start:.2f} s wall, {timing.get('measured_s', 0.0):.2f} s scan; "
          f"modelled on hardware {modelled.get('total_s', 0.0):.2f} s at {modelled.get('baud', 0)} Bd "
          f"(mirror bound {modelled.get('mirror_s', 0.0):.2f} s)")
    return 0

