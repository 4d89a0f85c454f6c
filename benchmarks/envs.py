"""Env throughput: RoverGrid-v0, the batched vector env and RoverMujoco-v0, against naive references.

    python benchmarks/envs.py [--seconds 3]

References measured in the same run:
* a naive one-env-per-step numpy RoverGrid: the same kinematics and ground truth, but the rotated crop is
  computed every step the obvious way (rotate the 32 × 32 cell centres with cos/sin, floor to map indices,
  bounds-check, gather each channel);
* raw MuJoCo physics (``mj_step`` × 50 per 10 Hz env step) on the same scene.

Targets: RoverGrid-v0 ≥ 20,000 steps/s between scans (one process), the batched env ≥ 100,000 steps/s at 64
rovers, RoverMujoco-v0 ≥ 250 steps/s with one LMS200 line per step. Figures with scans and resets are reported
too (a goal-seeking controller, so episodes last as long as a policy's). Exits 1 if a target is missed.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from terrain_rl.envs import RoverGridEnv, RoverGridVectorEnv
from terrain_rl.envs.base import GOAL_SCALE
from terrain_rl.envs.world import get_world, sample_episode
from terrain_rl.results import Target, check_targets

SEEDS = list(range(8))
TARGET_GRID = 20_000
TARGET_VECTOR = 100_000
TARGET_MUJOCO = 250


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


def seek(env) -> np.ndarray:
    bearing = math.remainder(math.atan2(env.goal[1] - env.y, env.goal[0] - env.x) - env.yaw, 2 * math.pi)
    return np.array([1.0 if abs(bearing) < 0.5 else -1.0, max(-1.0, min(1.0, 2 * bearing))], dtype=np.float32)


def bench_single(seconds: float) -> dict:
    naive = NaiveRoverGrid()
    a = spin_action()
    out = {"naive": rate(lambda: naive.step(a), seconds)}
    env = RoverGridEnv(sensing="oracle", terrain_seeds=SEEDS, max_steps=10**9)
    env.reset(seed=0)
    out["grid_between_scans"] = rate(lambda: env.step(a), seconds)
    lidar = RoverGridEnv(sensing="lidar", terrain_seeds=SEEDS)
    lidar.reset(seed=0)
    for s in SEEDS:
        get_world(s)

    def with_scans():
        _, _, term, trunc, _ = lidar.step(seek(lidar))
        if term or trunc:
            lidar.reset()

    out["grid_with_scans"] = rate(with_scans, seconds)
    return out


def bench_vector(seconds: float, n: int = 64) -> dict:
    env = RoverGridVectorEnv(n, sensing="oracle", terrain_seeds=SEEDS, max_steps=10**9)
    env.reset(seed=0)
    actions = np.tile(spin_action(), (n, 1))
    out = {"vector_between_scans": rate(lambda: env.step(actions), seconds, n)}
    lidar = RoverGridVectorEnv(n, sensing="lidar", terrain_seeds=SEEDS)
    lidar.reset(seed=0)

    def seek_all():
        bearing = np.remainder(np.arctan2(lidar.gy - lidar.y, lidar.gx - lidar.x) - lidar.yaw + np.pi,
                               2 * np.pi) - np.pi
        act = np.stack([np.where(np.abs(bearing) < 0.5, 1.0, -1.0), np.clip(2 * bearing, -1, 1)], axis=1)
        lidar.step(act)

    out["vector_with_scans"] = rate(seek_all, seconds, n)
    return out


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
    args = parser.parse_args(argv)
    for s in SEEDS:
        get_world(s)
    r = {**bench_single(args.seconds), **bench_vector(args.seconds), **bench_mujoco(args.seconds)}
    naive = r["naive"]
    grid = Target("RoverGrid-v0, between scans (1 process)", r["grid_between_scans"], ">=", TARGET_GRID,
                  " steps/s")
    vector = Target("RoverGridVectorEnv × 64, between scans", r["vector_between_scans"], ">=", TARGET_VECTOR,
                    " steps/s")
    mujoco_env = Target("RoverMujoco-v0, 10 Hz, one LMS200 line per step", r["mujoco_env"], ">=", TARGET_MUJOCO,
                        " steps/s")
    rows = [
        ("naive one-env numpy RoverGrid (reference)", r["naive"], "≈ 7,000"),
        (grid.name, grid.measured, grid),
        ("RoverGrid-v0, with scans and resets", r["grid_with_scans"], "reported"),
        (vector.name, vector.measured, vector),
        ("RoverGridVectorEnv × 64, with scans and resets", r["vector_with_scans"], "reported"),
    ]
    print("| env | steps/s | × naive | target | met |")
    print("|---|---|---|---|---|")
    for name, value, target in rows:
        cells = f"{target} | —" if isinstance(target, str) else f"{target.required} | {'yes' if target.met else 'no'}"
        print(f"| {name} | {value:,.0f} | {value / naive:.1f} | {cells} |")
    print()
    print("| env | steps/s | × physics alone | target | met |")
    print("|---|---|---|---|---|")
    phys = r["physics_alone"]
    print(f"| MuJoCo physics alone (50 × mj_step at 2 ms per 10 Hz step, reference) | {phys:,.0f} | 1.0 | "
          f"≈ 440 (22,000 mj_step/s) | — |")
    print(f"| {mujoco_env.name} | {r['mujoco_env']:,.0f} | {r['mujoco_env'] / phys:.2f} | {mujoco_env.required} | "
          f"{'yes' if mujoco_env.met else 'no'} |")
    return check_targets([grid, vector, mujoco_env])


if __name__ == "__main__":
    raise SystemExit(main())
