"""What a policy's crashes hit: for each crash on the held-out episodes, the ground-truth hazard cells within the
rover's inscribed radius and what its own sensed map held them to be at that moment.

    python experiments/crash_cells.py --policy experiments/policies/ppo_rovergrid_v1_route.npz \
        --config experiments/configs/ppo_rovergrid_v1_route.yaml [--episodes 100] [--shield]

Each episode is the evaluation's (terrain ``seeds[k % len]``, ``reset(seed=k)``, the deterministic policy, through
:class:`~terrain_rl.envs.shield.ArcShield` with ``--shield``). For a crash, every ground-truth lethal cell whose
centre lies within the inscribed radius of the centre of the terrain cell the rover ended in (what the crash rule
measures) is looked up in the sensed map: unknown (no scan decided it), passable (the map missed it) or lethal (the
map had it; the rover drove in anyway). A crash is
"missed" if every hit cell was passable or unknown, "seen" if every one was lethal, "part seen" otherwise. The map
does not change on the crash's step (it changes only at a stop), so this is the map the last action was chosen on.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def hit_cells(env) -> tuple[np.ndarray, np.ndarray]:
    """(classes, sensed passable) of the ground-truth lethal cells within the inscribed radius of the centre of
    the terrain cell the rover stands in: the crash rule's own measure (``World.blocked``), which the rover's
    exact position, up to half a cell from that centre, can miss."""
    world = env.world
    _, lethal = world.terrain.hazards(world.profile)
    rows, cols = np.nonzero(lethal)
    x, y = world.fine.cell_to_world(rows, cols)
    row, col, _ = world.fine.world_to_cell(env.x, env.y)
    cx, cy = world.fine.cell_to_world(row, col)
    near = np.hypot(x - cx, y - cy) <= world.profile.inscribed_radius + 1e-9
    r, c, inside = env.sensed.grid.world_to_cell(x[near], y[near])
    return world.terrain.classes[rows[near], cols[near]], np.where(inside, env.sensed.passable[r, c], np.nan)


def main(argv=None) -> int:
    from terrain_rl.classes import CLASS_NAMES
    from terrain_rl.envs import make_env
    from terrain_rl.envs import world as world_mod
    from terrain_rl.envs.shield import ArcShield
    from terrain_rl.rl.config import config_for_model
    from terrain_rl.rl.policy import load_agent

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="a policy weights .npz")
    parser.add_argument("--config", default=None, help="its training config (default: config.yaml beside it)")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes (default 100)")
    parser.add_argument("--shield", action="store_true", help="drive the policy's arcs through the arc shield")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)

    config = config_for_model(args.policy, args.config)
    seeds = world_mod.resolve_seeds("heldout")
    env = make_env(config.env_id, **{**config.env_kwargs_for(config.env_id), "terrain_seeds": seeds}).unwrapped
    policy = load_agent(Path(args.policy), env.observation_space, env.action_space)
    shield = ArcShield.for_env(env) if args.shield else None

    print("| episode | terrain seed | step | hit cells' classes | unknown | passable | lethal | crash |")
    print("|---|---|---|---|---|---|---|---|")
    kinds = {"missed": 0, "part seen": 0, "seen": 0}
    for k in range(args.episodes):
        obs, info = env.reset(seed=k, options={"terrain_seed": seeds[k % len(seeds)]})
        done = False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            if shield is not None:
                action = shield.filter_env(env, action)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        if info["status"] != "crash":
            continue
        classes, passable = hit_cells(env)
        unknown, lethal = int(np.sum(~np.isfinite(passable))), int(np.sum(passable == 0))
        free = len(passable) - unknown - lethal
        kind = "seen" if lethal == len(passable) else "missed" if lethal == 0 else "part seen"
        kinds[kind] += 1
        names = ", ".join(sorted({CLASS_NAMES[int(c)] for c in classes}))
        print(f"| {k} | {info['terrain_seed']} | {env.steps} | {names} | {unknown} | {free} | {lethal} | {kind} |")
    print(f"\n{sum(kinds.values())} crashes in {args.episodes} episodes: "
          + ", ".join(f"{n} {kind}" for kind, n in kinds.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
