"""Drivers benchmark: B0 parsing speed, a 90-line emulated acquisition, and modelled real-time scan durations.

    python benchmarks/drivers.py

Targets (issue 4): B0 parsing of 361-value frames ≥ 20,000 frames/s; a 90-line emulated acquisition with
realtime=False ≤ 2 s wall; the modelled duration of the paper's configurations (≥ 1.2 s for 90 lines at 1°,
4.8 s at 0.25°). References measured in the same run: a straightforward per-value Python parser (per-byte
CRC loop and struct per value) and the simulator's direct scan of the same plan. Exits 1 if the parsing or the
acquisition target is missed; the modelled durations are printed beside the paper's figures for comparison.
"""

from __future__ import annotations

import struct
import sys
import time

import numpy as np

from terrain_rl.drivers import lms2xx_protocol as P
from terrain_rl.drivers.acquisition import modelled_scan_time
from terrain_rl.drivers.emulate import FlatGround, emulated_scan
from terrain_rl.rangeimage import ScanPlan
from terrain_rl.results import Target, check_targets
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.presets import generate_terrain

TARGET_FRAMES_PER_S = 20_000
TARGET_ACQUISITION_S = 2.0


def office_scene() -> SimulatedLidar:
    """The simulated office the emulated LMS200 looks at (built inside the timing, as the demo builds it)."""
    return SimulatedLidar(generate_terrain(0, preset="office"), seed=0)


def reference_parse(frame: bytes):
    """Per-byte checksum and per-value decoding in plain Python: the obvious implementation."""
    if frame[0] != 0x02 or P.crc16_reference(frame[:-2]) != frame[-2] | (frame[-1] << 8):
        raise ValueError("bad frame")
    word_a = frame[5] | (frame[6] << 8)
    count = word_a & 0x3FF
    scale = 0.001 if (word_a >> 14) == 1 else 0.01
    ranges, reasons = [], []
    for i in range(count):
        (value,) = struct.unpack_from("<H", frame, 7 + 2 * i)
        code = value & 0x1FFF
        if value & 0x8000:
            ranges.append(float("nan"))
            reasons.append(2)
        elif code >= 0x1FF7:
            ranges.append(float("nan"))
            reasons.append(1)
        else:
            ranges.append(code * scale)
            reasons.append(0)
    return ranges, reasons


def rate(fn, frames, min_time=1.0):
    n = 0
    start = time.perf_counter()
    while True:
        for f in frames:
            fn(f)
        n += len(frames)
        elapsed = time.perf_counter() - start
        if elapsed >= min_time:
            return n / elapsed


def main() -> int:
    rng = np.random.default_rng(0)
    frames = [P.encode_b0(rng.integers(0, 8183, 361)) for _ in range(64)]
    fast = rate(lambda f: P.parse_b0(P.parse_telegram(f)), frames)
    ref = rate(reference_parse, frames, min_time=0.5)
    a, b = P.parse_b0(P.parse_telegram(frames[0])), reference_parse(frames[0])
    assert np.allclose(a.ranges, b[0], equal_nan=True)

    print("## LMS2xx drivers\n")
    print("| measure | this | reference | ratio | target | met |")
    print("|---|---|---|---|---|---|")
    targets = [Target("B0 parse, 361-value frames", fast, ">=", TARGET_FRAMES_PER_S, " frames/s")]
    print(f"| B0 parse, 361 values (732-byte frames), frames/s | {fast:,.0f} | {ref:,.0f} (per-value Python) "
          f"| {fast / ref:.1f}× | {targets[0].required} | {'yes' if targets[0].met else 'NO'} |")

    plan = ScanPlan.paper_default()
    for name, scene_factory in (("flat ground", FlatGround), ("office (simulator)", office_scene)):
        walls = []
        for _ in range(3):
            start = time.perf_counter()
            image = emulated_scan(plan, scene_factory(), seed=0, realtime=False)
            walls.append(time.perf_counter() - start)
        wall = min(walls)
        if scene_factory is office_scene:
            start = time.perf_counter()
            office_scene().scan(plan)
            direct = time.perf_counter() - start
            reference = f"{direct:.3f} s (simulator's direct scan)"
            ratio = f"{wall / direct:.0f}×"
        else:
            reference, ratio = "—", "—"
        assert image.meta["lines_missing"] == 0
        targets.append(Target(f"90-line emulated acquisition, {name}, realtime=False (best of 3)", wall, "<=",
                              TARGET_ACQUISITION_S, " s"))
        print(f"| 90-line emulated acquisition, {name}, realtime=False, s wall (best of 3) | {wall:.3f} | "
              f"{reference} | {ratio} | {targets[-1].required} | {'yes' if targets[-1].met else 'NO'} |")

    print("\n## Modelled real-time scan duration (stop-and-go: mirror turns + transmit + tilt travel at 75 °/s)\n")
    print("| configuration | baud | mirror bound s | transmit s | motion s | total s | paper |")
    print("|---|---|---|---|---|---|---|")
    configs = [
        ("90 lines, 100° at 1°", ScanPlan(), "≥ 1.2 s"),
        ("90 lines, 100° at 0.5°", ScanPlan(resolution_deg=0.5), ""),
        ("90 lines, 100° at 0.25°", ScanPlan(resolution_deg=0.25), "4.8 s"),
        ("2 × 180 lines interlaced, 180° at 0.5°", ScanPlan.paper_interlaced(), ""),
    ]
    for name, cfg, paper in configs:
        for baud in (500000, 38400):
            m = modelled_scan_time(cfg, baud)
            print(f"| {name} | {baud} | {m['mirror_s']:.2f} | {m['transmit_s']:.2f} | {m['motion_s']:.2f} | "
                  f"{m['total_s']:.2f} | {paper if baud == 500000 else ''} |")
    return check_targets(targets)


if __name__ == "__main__":
    sys.exit(main())
