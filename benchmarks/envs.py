"""Env throughput: RoverGrid-v0/-v1 with their LIDAR stops and resets (the headline), between stops, and
RoverMujoco-v0, against references measured in the same run.

    python benchmarks/envs.py [--seconds 3] [--write]

With scans and resets (the headline): a goal-seeking controller that reads only the observation (it turns
towards the goal's bearing and drives when it faces it), so episodes end in goals, crashes and timeouts as a
policy's do, every LIDAR stop runs the whole sense pipeline (simulated LMS200, error model, fusion into the
rover's world map, the decision around the scan) and every reset builds its episode (the terrains are the 8
cached worlds, built before the measurement, as a training run's are after its first episodes). The batched env
runs 64 rovers in this process and over 2 worker processes (``make_vector_env(..., workers=2)``); its reference
is the same env in one process. One more row runs the single v1 env on the shipped saliency classifier's map
(``cost_method="saliency"``) instead of the thresholds'.

Between scans: references are a naive one-env-per-step numpy RoverGrid (the same kinematics and ground truth,
the rotated crop computed every step the obvious way) and raw MuJoCo physics (``mj_step`` × 50 per 10 Hz env
step) on the same scene.

Targets: with scans and resets, RoverGrid-v0 ≥ 5,000 steps/s (one process) and the batched env ≥ 10,000 at 64
rovers (issue 16); between scans ≥ 20,000 and ≥ 100,000; RoverMujoco-v0 ≥ 250 steps/s with one LMS200 line per
step. ``--write`` fills the generated block ``envs`` of docs/results/envs_benchmark.md and the README. Exits 1
if a target is missed.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import shlex
import time
from pathlib import Path

import numpy as np

from terrain_rl.envs import GRID_ID, GRID_V1_ID, RoverGridEnv, RoverGridVectorEnv, make_env, make_vector_env
from terrain_rl.envs.base import GOAL_SCALE
from terrain_rl.envs.sensing import ENV_SCAN_PLAN
from terrain_rl.envs.world import get_world, sample_episode
from terrain_rl.results import Target, check_targets, parse_results_args, write_generated
from terrain_rl.sim.lidar import SimulatedLidar
from terrain_rl.sim.scan_batch import ScanBatch

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results" / "envs_benchmark.md"
README = ROOT / "README.md"
BLOCK = "envs"
SEEDS = list(range(8))
TARGET_GRID = 20_000
TARGET_VECTOR = 100_000
TARGET_MUJOCO = 250
TARGET_GRID_SCANS = 5_000
TARGET_VECTOR_SCANS = 10_000
ROVERS = 64
WORKERS = 2


class NaiveRoverGrid:
    """The reference: a one-env numpy step with the crop rotated from scratch every step."""

    def __init__(self, seed: int = 0, size: int = 32, back: int = 8):
        self.world = get_world(seed)
        self.size, self.back = size, back
        self.channels = self.world.oracle_channels
        rng = np.random.default_rng(seed)
        (self.x, self.y, self.yaw), self.goal = sample_episode(self.world, rng)
        self.v = self.w = 0.0

    def crop(self):
        grid = self.world.map_grid
        res = grid.resolution
        ahead = self.size - self.back
        f = (ahead - np.arange(self.size) - 0.5) * res
        lat = (self.size / 2 - np.arange(self.size) - 0.5) * res
        F, L = np.meshgrid(f, lat, indexing="ij")
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        wx = self.x + F * c - L * s
        wy = self.y + F * s + L * c
        col = np.floor((wx - grid.origin[0]) / res).astype(int)
        row = np.floor((wy - grid.origin[1]) / res).astype(int)
        inside = (row >= 0) & (row < grid.rows) & (col >= 0) & (col < grid.cols)
        row, col = np.clip(row, 0, grid.rows - 1), np.clip(col, 0, grid.cols - 1)
        out = np.empty((3, self.size, self.size), dtype=np.uint8)
        for k, off in enumerate((255, 255, 0)):
            out[k] = np.where(inside, self.channels[k][row, col], off)
        return out

    def step(self, action):
        v, w = (action[0] + 1) * 0.45, action[1] * 1.0
        dt = 0.5
        for k in range(1, 4):
            t = dt * k / 3
            if abs(w) > 1e-9:
                th = self.yaw + w * t
                nx = self.x + v / w * (math.sin(th) - math.sin(self.yaw))
                ny = self.y - v / w * (math.cos(th) - math.cos(self.yaw))
            else:
                th, nx, ny = self.yaw, self.x + v * t * math.cos(self.yaw), self.y + v * t * math.sin(self.yaw)
            blocked = bool(self.world.is_blocked(nx, ny))
            cost = float(self.world.cost_at(nx, ny))
        self.x, self.y, self.yaw = nx, ny, th
        dx, dy = self.goal[0] - nx, self.goal[1] - ny
        bearing = math.atan2(dy, dx) - th
        obs = {"map": self.crop(),
               "goal": np.array([min(math.hypot(dx, dy) / GOAL_SCALE, 1), math.sin(bearing), math.cos(bearing)],
                                np.float32),
               "speed": np.array([v / 0.9, w], np.float32)}
        return obs, -cost, blocked


def rate(step, seconds: float, per_call: int = 1) -> float:
    n, began = 0, time.perf_counter()
    while True:
        for _ in range(50):
            step()
        n += 50
        elapsed = time.perf_counter() - began
        if elapsed >= seconds:
            return n * per_call / elapsed


def spin_action():
    """Turning on the spot: a step without crashes or resets (the between-scan hot path, nothing skipped)."""
    return np.array([-1.0, 0.4], dtype=np.float32)


def seek(obs: dict) -> np.ndarray:
    """Batched goal seeking from the observation alone: turn towards the goal, drive when facing it."""
    goal = np.atleast_2d(obs["goal"])
    bearing = np.arctan2(goal[:, 1], goal[:, 2])
    return np.stack([np.where(np.abs(bearing) < 0.5, 1.0, -1.0), np.clip(2 * bearing, -1, 1)],
                    axis=1).astype(np.float32)


def bench_between_scans(seconds: float) -> dict:
    naive = NaiveRoverGrid()
    a = spin_action()
    out = {"naive": rate(lambda: naive.step(a), seconds)}
    env = RoverGridEnv(sensing="oracle", terrain_seeds=SEEDS, max_steps=10**9)
    env.reset(seed=0)
    out["grid_between_scans"] = rate(lambda: env.step(a), seconds)
    vector = RoverGridVectorEnv(ROVERS, sensing="oracle", terrain_seeds=SEEDS, max_steps=10**9)
    vector.reset(seed=0)
    actions = np.tile(spin_action(), (ROVERS, 1))
    out["vector_between_scans"] = rate(lambda: vector.step(actions), seconds, ROVERS)
    return out


def single_with_scans(env_id: str, seconds: float, **env_kwargs) -> float:
    env = make_env(env_id, terrain_seeds=SEEDS, **env_kwargs).unwrapped
    state = {"obs": env.reset(seed=0)[0]}

    def step():
        obs, _, terminated, truncated, _ = env.step(seek(state["obs"])[0])
        state["obs"] = env.reset()[0] if terminated or truncated else obs

    for _ in range(200):  # every cached world used once, the kernels compiled
        step()
    return rate(step, seconds)


def vector_with_scans(env_id: str, seconds: float, workers: int) -> float:
    env = make_vector_env(env_id, ROVERS, workers=workers, terrain_seeds=SEEDS)
    try:
        state = {"obs": env.reset(seed=0)[0]}

        def step():
            state["obs"] = env.step(seek(state["obs"]))[0]

        for _ in range(30):
            step()
        return rate(step, seconds, ROVERS)
    finally:
        env.close()


def bench_with_scans(seconds: float) -> dict:
    out = {}
    for version, env_id in (("v0", GRID_ID), ("v1", GRID_V1_ID)):
        out[f"{version}_single"] = single_with_scans(env_id, seconds)
        out[f"{version}_vector"] = vector_with_scans(env_id, seconds, 1)
        out[f"{version}_sharded"] = vector_with_scans(env_id, seconds, WORKERS)
    # the shipped cell classifier deciding the map (with the map's step and slope limits) instead of the thresholds
    out["v1_single_saliency"] = single_with_scans(GRID_V1_ID, seconds, cost_method="saliency")
    return out


def bench_scan_batch(seconds: float) -> dict:
    """The LIDAR stops alone: 64 rovers' scans (the envs' plan, on the 8 cached terrains, at sampled starts) cast
    one by one with ``SimulatedLidar`` (the reference: what the envs did before the batch) and as one
    ``ScanBatch`` on one thread and on every core. Scans per second."""
    rng = np.random.default_rng(0)
    worlds = [get_world(s) for s in SEEDS]
    terrains = [worlds[k % len(worlds)].terrain for k in range(ROVERS)]
    poses = [sample_episode(worlds[k % len(worlds)], rng)[0] for k in range(ROVERS)]
    batch_1, batch = ScanBatch(ENV_SCAN_PLAN, threads=1), ScanBatch(ENV_SCAN_PLAN)
    calls = {"scans_one_by_one": lambda: [SimulatedLidar(t, pose=p, seed=rng).scan(ENV_SCAN_PLAN)
                                          for t, p in zip(terrains, poses, strict=True)],
             "scans_batch_1": lambda: batch_1.scan(terrains, poses, rng),
             "scans_batch": lambda: batch.scan(terrains, poses, rng)}
    times: dict[str, list] = {name: [] for name in calls}
    began = time.perf_counter()
    while time.perf_counter() - began < seconds or len(times["scans_batch"]) < 5:  # paired rounds, medians
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    return {name: ROVERS / float(np.median(t)) for name, t in times.items()}


def bench_mujoco(seconds: float) -> dict:
    import mujoco

    from terrain_rl.envs.rover_mujoco import RoverMujocoEnv

    env = RoverMujocoEnv(terrain_seeds=SEEDS, max_steps=10**9)
    env.reset(seed=0)
    a = spin_action()
    for _ in range(10):
        env.step(a)
    out = {"mujoco_env": rate(lambda: env.step(a), seconds)}
    m, d = env.scene.model, env.scene.data

    def physics():
        for _ in range(50):
            mujoco.mj_step(m, d)

    out["physics_alone"] = rate(physics, seconds)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="seconds per measurement")
    args, argv = parse_results_args(parser, argv, (RESULTS, README), BLOCK)
    for version in ({}, {"size_m": 32.0, "preset": "mixed"}):
        for s in SEEDS:
            get_world(s, **version)
    r = {**bench_with_scans(args.seconds), **bench_scan_batch(args.seconds), **bench_between_scans(args.seconds),
         **bench_mujoco(args.seconds)}
    single = Target("RoverGrid-v0 with scans and resets (1 process)", r["v0_single"], ">=", TARGET_GRID_SCANS,
                    " steps/s")
    sharded = Target(f"RoverGrid-v0 × {ROVERS} with scans and resets, {WORKERS} workers", r["v0_sharded"], ">=",
                     TARGET_VECTOR_SCANS, " steps/s")
    grid = Target("RoverGrid-v0, between scans (1 process)", r["grid_between_scans"], ">=", TARGET_GRID,
                  " steps/s")
    vector = Target(f"RoverGridVectorEnv × {ROVERS}, between scans", r["vector_between_scans"], ">=", TARGET_VECTOR,
                    " steps/s")
    mujoco_env = Target("RoverMujoco-v0, 10 Hz, one LMS200 line per step", r["mujoco_env"], ">=", TARGET_MUJOCO,
                        " steps/s")
    lines = [f"`{shlex.join(['python', 'benchmarks/envs.py', *argv])}` on {platform.machine()}, "
             f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start.", "",
             "With scans and resets (goal seeking from the observation; 8 cached terrains):", "",
             "| env | steps/s | × the 1-process batched env | target | met |", "|---|---|---|---|---|"]
    for version in ("v0", "v1"):
        base = r[f"{version}_vector"]
        rows = [(f"RoverGrid-{version}, one env", r[f"{version}_single"], single if version == "v0" else None),
                (f"RoverGrid-{version} × {ROVERS}, one process", base, None),
                (f"RoverGrid-{version} × {ROVERS}, {WORKERS} worker processes", r[f"{version}_sharded"],
                 sharded if version == "v0" else None)]
        if version == "v1":
            rows.append(("RoverGrid-v1, one env, `cost_method=\"saliency\"` (the shipped cell classifier's map)",
                         r["v1_single_saliency"], None))
        for name, value, target in rows:
            cells = f"{target.required} | {'yes' if target.met else 'no'}" if target else "reported | —"
            lines.append(f"| {name} | {value:,.0f} | {value / base:.2f} | {cells} |")
    lines += ["", f"The LIDAR stops alone ({ROVERS} rovers' scans of the envs' plan, paired rounds, medians):", "",
              "| scans | scans/s | × one by one |", "|---|---|---|",
              f"| `SimulatedLidar`, one rover after another (reference) | {r['scans_one_by_one']:,.0f} | 1.00 |",
              f"| `ScanBatch`, one thread | {r['scans_batch_1']:,.0f} | "
              f"{r['scans_batch_1'] / r['scans_one_by_one']:.2f} |",
              f"| `ScanBatch`, {os.cpu_count()} threads (the envs' default) | {r['scans_batch']:,.0f} | "
              f"{r['scans_batch'] / r['scans_one_by_one']:.2f} |"]
    naive = r["naive"]
    lines += ["", "Between scans (no stop, no reset: the rovers turn on the spot):", "",
              "| env | steps/s | × naive | target | met |", "|---|---|---|---|---|",
              f"| naive one-env numpy RoverGrid (reference) | {naive:,.0f} | 1.0 | — | — |"]
    for target in (grid, vector):
        lines.append(f"| {target.name} | {target.measured:,.0f} | {target.measured / naive:.1f} | {target.required} | "
                     f"{'yes' if target.met else 'no'} |")
    phys = r["physics_alone"]
    lines += ["", "| env | steps/s | × physics alone | target | met |", "|---|---|---|---|---|",
              f"| MuJoCo physics alone (50 × mj_step per 10 Hz step, reference) | {phys:,.0f} | 1.0 | — | — |",
              f"| {mujoco_env.name} | {r['mujoco_env']:,.0f} | {r['mujoco_env'] / phys:.2f} | {mujoco_env.required} | "
              f"{'yes' if mujoco_env.met else 'no'} |"]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.write:
        for path in (RESULTS, README):
            write_generated(path, BLOCK, text)
    return check_targets([single, sharded, grid, vector, mujoco_env])


if __name__ == "__main__":
    raise SystemExit(main())
