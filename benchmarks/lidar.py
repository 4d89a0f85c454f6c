"""Simulated-LIDAR benchmark: terrain_rl's ray caster against MuJoCo's ``mj_multiRay``, in the same run.

Scenes: the ``lunar`` preset on a 256 × 256 heightfield (12.8 m at 5 cm, the issue's reference case), the
same preset at 400 × 400 (20 m), and the ``field`` preset at 20 m (about 500 obstacle geoms: vegetation
spheres, a wire capsule, post cylinders). The rover stands at the start; rays come from its ``lidar`` site
along the LMS200's beams (``sensor_rays``), for one 90 × 101 volume (100° at 1°, 90 lines over −75° … +15°)
and one 180 × 201 volume (100° at 0.5°, 180 lines). MuJoCo is called as the issue prescribes: ``mj_forward``
first, ``flg_static=1``, the rover's geoms excluded by geom group (``bodyexclude=-1``), one ``mj_multiRay`` per
volume (all rays share the pivot). Our caster runs single-threaded.

Figures: rays per second; time per volume; speed-up over MuJoCo; hit-distance error against MuJoCo (p99 and
max) over rays both hit; hit/miss disagreements; hits on the rover's geometry (ours, and MuJoCo's with the
group filter; MuJoCo without it, for contrast, hits the scanner housing it starts inside); and the full
``SimulatedLidar.scan`` (caster + error model + labels) of each volume.

Run: ``python benchmarks/lidar.py [--repeats 20]``. Prints a Markdown table and the targets; exits 1 if one is
missed.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import mujoco
import numpy as np

from terrain_rl.rangeimage import Mount, ScanPlan, sensor_rays
from terrain_rl.results import Target, check_targets
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.presets import generate_terrain
from terrain_rl.sim.scene import build_scene

TARGET_RAYS_PER_S = 500_000
TARGET_90_MS = 20.0
TARGET_180_MS = 100.0
TARGET_SPEEDUP = 25.0
TARGET_P99 = 1e-6
TARGET_DISAGREE = 1e-4


def timed(fn, repeats):
    times = []
    out = None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def volume_rays(plan: ScanPlan):
    _, directions = sensor_rays(Mount(), np.radians(plan.beam_angles_deg()), np.radians(plan.tilt_angles_deg()))
    return np.ascontiguousarray(directions.reshape(-1, 3))


def rover_hits_unfiltered(scene, origin, dirs):
    n = dirs.shape[0]
    geomid = np.zeros(n, np.int32)
    dist = np.zeros(n)
    mujoco.mj_multiRay(scene.model, scene.data, origin, dirs.ravel(), None, 1, -1, geomid, dist, None, n, 1e6)
    return int(np.count_nonzero(scene.target_of_geom(geomid) == -2))


def run_case(name, terrain, plans, repeats, mj_repeats):
    scene = build_scene(terrain)
    mujoco.mj_forward(scene.model, scene.data)
    origin = scene.site_pos("lidar")
    lidar = SimulatedLidar(terrain, pose=(*terrain.start[:2], float(origin[2] - Mount().pivot[2]),
                                          terrain.start[2]), seed=0)
    rows = []
    for label, plan in plans:
        dirs = volume_rays(plan)
        terrain.cast_rays(origin, dirs[:16])  # compiled kernels loaded
        ours_s, (dist, target) = timed(lambda d=dirs: terrain.cast_rays(origin, d), repeats)
        mj_s, (mdist, mgeom) = timed(lambda d=dirs: scene.multi_ray(origin, d), mj_repeats)
        scan_s, _ = timed(lambda p=plan: lidar.scan(p), max(3, repeats // 4))
        theirs = scene.target_of_geom(mgeom)
        hit_ours, hit_theirs = np.isfinite(dist), mgeom >= 0
        both = hit_ours & hit_theirs
        err = np.abs(dist[both] - mdist[both])
        rows.append({
            "scene": name, "volume": label, "rays": dirs.shape[0],
            "ours_ms": ours_s * 1e3, "mj_ms": mj_s * 1e3,
            "ours_rps": dirs.shape[0] / ours_s, "mj_rps": dirs.shape[0] / mj_s, "speedup": mj_s / ours_s,
            "p99": float(np.percentile(err, 99)) if err.size else float("nan"),
            "max": float(err.max()) if err.size else float("nan"),
            "disagree": int(np.count_nonzero(hit_ours != hit_theirs)),
            "target_mismatch": int(np.count_nonzero(target[both] != theirs[both])),
            "rover_ours": int(np.count_nonzero(target < 0) - np.count_nonzero(~hit_ours)),
            "rover_mj": int(np.count_nonzero(theirs == -2)),
            "rover_mj_unfiltered": rover_hits_unfiltered(scene, origin, dirs),
            "scan_ms": scan_s * 1e3,
        })
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed repeats of our caster (median)")
    parser.add_argument("--mj-repeats", type=int, default=3, help="timed repeats of mj_multiRay (median)")
    args = parser.parse_args(argv)
    plans = [("90 × 101", ScanPlan(lines=90, fov_deg=100, resolution_deg=1.0)),
             ("180 × 201", ScanPlan(lines=180, fov_deg=100, resolution_deg=0.5))]
    rows = []
    rows += run_case("lunar 256²", generate_terrain(3, size_m=12.8, preset="lunar"), plans, args.repeats,
                     args.mj_repeats)
    rows += run_case("lunar 400²", generate_terrain(3, size_m=20.0, preset="lunar"), plans, args.repeats,
                     args.mj_repeats)
    rows += run_case("field 400²", generate_terrain(3, size_m=20.0, preset="field"), plans, args.repeats,
                     args.mj_repeats)

    print(f"# Simulated LIDAR ray casting — {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, mujoco {mujoco.__version__}, numba caster single-threaded\n")
    print("| scene | volume | rays | ours ms | mj_multiRay ms | ours rays/s | mj rays/s | speed-up | "
          "p99 |Δd| m | max |Δd| m | hit/miss disagree | class mismatch | rover hits (ours / mj / mj no group) "
          "| full scan ms |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    for r in rows:
        print(f"| {r['scene']} | {r['volume']} | {r['rays']} | {r['ours_ms']:.2f} | {r['mj_ms']:.1f} | "
              f"{r['ours_rps']:,.0f} | {r['mj_rps']:,.0f} | {r['speedup']:.0f}× | {r['p99']:.1e} | "
              f"{r['max']:.1e} | {r['disagree']} ({r['disagree'] / r['rays']:.1e}) | {r['target_mismatch']} | "
              f"{r['rover_ours']} / {r['rover_mj']} / {r['rover_mj_unfiltered']} | {r['scan_ms']:.1f} |")

    ref = [r for r in rows if r["scene"] == "lunar 256²"]
    v90 = next(r for r in ref if r["volume"] == "90 × 101")
    v180 = next(r for r in ref if r["volume"] == "180 × 201")
    total_rays = sum(r["rays"] for r in rows)
    total_disagree = sum(r["disagree"] for r in rows)
    rover_hits = sum(r["rover_ours"] + r["rover_mj"] for r in rows)
    return check_targets([
        Target("rays/s (lunar 256², 180 × 201)", v180["ours_rps"], ">=", TARGET_RAYS_PER_S),
        Target("90 × 101 volume, time", v90["ours_ms"], "<=", TARGET_90_MS, " ms"),
        Target("90 × 101 volume, speed-up over mj_multiRay", v90["speedup"], ">=", TARGET_SPEEDUP, "×"),
        Target("180 × 201 volume, time", v180["ours_ms"], "<=", TARGET_180_MS, " ms"),
        Target("p99 hit-distance error, all scenes", float(np.max([r["p99"] for r in rows])), "<=",
               TARGET_P99, " m"),
        Target(f"hit/miss disagreement, all scenes ({total_disagree} of {total_rays} rays)",
               total_disagree / total_rays, "<=", TARGET_DISAGREE),
        Target("hits on the rover (ours, mj with group filter)", rover_hits, "<=", 0),
    ])


if __name__ == "__main__":
    raise SystemExit(main())
