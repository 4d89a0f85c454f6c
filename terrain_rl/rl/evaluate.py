"""Evaluation of a trained policy against the planner baselines on held-out terrains, and its numbers.

:func:`evaluate` runs every agent on the same episodes (terrain ``seeds[k % len]``, start and goal from
``reset(seed=k)``); :func:`summarise` turns the per-episode results into each agent's rates and means.
:mod:`terrain_rl.rl.report` writes them as a table and figures.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from ..errors import InputError
from .config import ENV_ID, TRAIN_ENV_IDS

AGENTS = ("policy", "planner (sensed)", "planner (oracle)")
#: The envs an evaluation may run in: the grid envs policies train in, and the physics rover.
ENV_IDS = TRAIN_ENV_IDS + ("TerrainRL/RoverMujoco-v0",)
#: Also available: "policy (stochastic)", the policy sampling its actions instead of taking the most likely;
#: "policy (shielded)", the policy's arcs through :class:`~terrain_rl.envs.shield.ArcShield` on its sensed map; and
#: "policy (shield + recovery)", its arcs with :class:`~terrain_rl.envs.recovery.ProgressRecovery` before the
#: shield (margin ``RECOVERY_SHIELD_MARGIN``, 0.1 m): when the rover has not moved 0.5 m in 10 s the planner agent
#: drives for 5 s, its arcs shielded too.
SHIELDED, RECOVERING = "policy (shielded)", "policy (shield + recovery)"


def evaluate(model_path, episodes: int = 100, seeds="heldout", env_kwargs: dict | None = None,
             agents=AGENTS, record: int = 6, *, trust_pickle: bool = False, progress: bool = False,
             workers: int | None = None, env_id: str = ENV_ID, allow_training_seeds: bool = False) -> dict:
    """Run ``episodes`` episodes (terrain ``seeds[k % len]``, start and goal from ``reset(seed=k)``) for each
    agent on the same episodes. Returns ``{"rows": {agent: metrics}, "trajectories": [...], ...}``.

    ``model_path`` is a policy weights ``.npz`` (what ``terrain-rl train`` writes as ``best_policy.npz``), or
    an SB3 ``.zip`` with ``trust_pickle=True`` (it is unpickled: see :mod:`terrain_rl.rl.policy`). ``progress``
    shows a bar of the episodes on stderr. ``workers`` > 1 splits the episodes into that many contiguous
    blocks, each run in its own process: every episode is seeded by its own index, so the results are those of
    one process (only the decision times differ). ``env_id`` may be ``TerrainRL/RoverMujoco-v0``: the same
    terrains, starts and goals driven by the physics rover (a grid-trained policy's transfer). Seeds of the
    training terrains are refused unless ``allow_training_seeds``."""
    from ..envs import make_env
    from ..envs import world as world_mod

    seed_list = world_mod.resolve_seeds(seeds)
    overlap = sorted(set(seed_list) & set(world_mod.POLICY_TRAIN_SEEDS))
    if overlap and not allow_training_seeds:
        raise InputError(f"{len(overlap)} of the terrain seeds (e.g. {overlap[:3]}) are training terrains: a policy "
                         "tested on them is not tested on ground it has not seen; evaluate on heldout or "
                         "validation, or pass --allow-training-seeds to measure it on its training set on purpose")
    if overlap:
        warnings.warn(f"evaluating on {len(overlap)} terrain seed(s) that are in the training set (e.g. "
                      f"{overlap[:3]}); the figures will not measure generalisation", stacklevel=2)
    if int(episodes) != episodes or episodes < 1:
        raise InputError(f"episodes must be a whole number ≥ 1, got {episodes!r}")
    if workers is not None and (int(workers) != workers or workers < 1):
        raise InputError(f"workers must be a whole number ≥ 1, got {workers!r}")
    if env_id not in ENV_IDS:
        raise InputError(f"env_id must be one of {', '.join(ENV_IDS)}, got {env_id!r}")
    env_kwargs = {**(env_kwargs or {}), "terrain_seeds": list(seed_list)}
    episodes = int(episodes)
    if not workers or workers == 1:
        rows, trajectories = run_episodes(model_path, range(episodes), env_kwargs, agents, record,
                                          trust_pickle=trust_pickle, progress=progress, env_id=env_id)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        blocks = [b.tolist() for b in np.array_split(np.arange(episodes), int(workers)) if len(b)]
        # spawn: torch and numba are not fork-safe once loaded
        with ProcessPoolExecutor(len(blocks), mp_context=multiprocessing.get_context("spawn")) as pool:
            parts = list(pool.map(_run_block, [(model_path, block, env_kwargs, tuple(agents), record, trust_pickle,
                                                env_id) for block in blocks]))
        rows, trajectories = merge_parts(parts, agents)
    cfg = make_env(env_id, **env_kwargs).unwrapped.cfg
    return {"rows": rows, "trajectories": trajectories, "episodes": episodes, "seeds": list(seed_list),
            "oracle": episode_oracles(cfg, rows, episodes),
            "dt": cfg.dt, "env_kwargs": {k: v for k, v in env_kwargs.items() if k != "terrain_seeds"},
            "workers": int(workers or 1), "env_id": env_id}


def _run_block(job):
    model_path, block, env_kwargs, agents, record, trust_pickle, env_id = job
    return run_episodes(model_path, block, env_kwargs, agents, record, trust_pickle=trust_pickle, env_id=env_id)


def merge_parts(parts, agents) -> tuple[dict, list]:
    """The rows and trajectories of episode blocks run apart, as one run over all of them gives."""
    rows = {}
    for agent in agents:
        blocks = [part[0][agent] for part in parts]
        perception = [b["perception"] for b in blocks if b["perception"] is not None]
        rows[agent] = {"results": [r for b in blocks for r in b["results"]],
                       "decide_seconds": sum(b["decide_seconds"] for b in blocks),
                       "perception": [sum(v) for v in zip(*perception, strict=True)] if perception else None}
    order = {agent: i for i, agent in enumerate(agents)}
    trajectories = sorted((t for part in parts for t in part[1]), key=lambda t: (order[t["agent"]], t["episode"]))
    return rows, trajectories


def run_episodes(model_path, indices, env_kwargs: dict, agents, record: int = 6, *, trust_pickle: bool = False,
                 progress: bool = False, env_id: str = ENV_ID) -> tuple[dict, list]:
    """Every agent on the episodes ``indices`` (episode k: terrain ``seeds[k % len]``, ``reset(seed=k)``):
    ``(rows, trajectories)`` as :func:`evaluate` returns them, for those episodes."""
    import sys

    import torch
    from tqdm import tqdm

    from ..envs import make_env
    from ..envs.baselines import PlannerAgent
    from ..envs.perception import PerceptionCounts, PerceptionTracker
    from ..envs.recovery import RECOVERY_SHIELD_MARGIN, ProgressRecovery
    from ..envs.shield import ArcShield
    from .policy import load_agent

    seed_list = env_kwargs["terrain_seeds"]
    indices = list(indices)
    policy_env = make_env(env_id, **env_kwargs).unwrapped
    # the planners drive as they are: an env made with the shield would put their arcs through it too
    planner_env = (make_env(env_id, **{**env_kwargs, "shield": False}).unwrapped if policy_env.cfg.shield
                   else policy_env)
    torch.set_num_threads(1)  # one observation at a time: threads only add overhead
    model = None
    if any(a.startswith("policy") for a in agents):
        model = load_agent(model_path, policy_env.observation_space, policy_env.action_space,
                           trust_pickle=trust_pickle)
    rows, trajectories = {}, []
    bar = tqdm(total=len(agents) * len(indices), unit="episode", desc="evaluate", file=sys.stderr,
               disable=not progress)
    for agent in agents:
        results = []
        learned = agent.startswith("policy")
        env = policy_env if learned else planner_env
        planner = None if learned else PlannerAgent(env, "sensed" if "sensed" in agent else "oracle")
        deterministic = agent != "policy (stochastic)"
        shield = (ArcShield.for_env(env) if agent == SHIELDED else
                  ArcShield.for_env(env, RECOVERY_SHIELD_MARGIN) if agent == RECOVERING else None)
        recovery = ProgressRecovery(env) if agent == RECOVERING else None
        decide = 0.0
        perception = PerceptionCounts()
        for k in indices:
            obs, info = env.reset(seed=k, options={"terrain_seed": seed_list[k % len(seed_list)]})
            start, goal = (float(env.x), float(env.y)), (float(env.goal[0]), float(env.goal[1]))
            if planner is not None:
                planner.reset()
            if recovery is not None:
                recovery.reset()
            tracker = None if env.sensed is None else PerceptionTracker(env.world, env.sensed)
            done = False
            while not done:
                if tracker is not None:
                    tracker.update(env.x, env.y)
                t0 = time.perf_counter()
                if planner is None:
                    action, _ = model.predict(obs, deterministic=deterministic)
                    if recovery is not None:
                        action = recovery.act(action)
                    if shield is not None:
                        action = shield.filter_env(env, action)
                else:
                    action = planner.act(obs)
                decide += time.perf_counter() - t0
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            if tracker is not None:
                tracker.update(env.x, env.y)
                perception = perception.add(tracker.counts())
            results.append({"status": info["status"], "cost": info["path_cost"], "length": info["path_length"],
                            "steps": info["steps"], "scans": info["scans"], "terrain_seed": info["terrain_seed"],
                            "start": start, "goal": goal,
                            **({} if recovery is None else {"recovery_steps": recovery.driven})})
            bar.update(1)
            if k < record:
                trajectories.append({"agent": agent, "episode": k, "terrain_seed": info["terrain_seed"],
                                     "path": np.asarray(env.path).tolist(), "goal": list(env.goal),
                                     "status": info["status"]})
        rows[agent] = {"results": results, "decide_seconds": decide,
                       "perception": list(perception.as_tuple()) if any(perception.as_tuple()) else None}
    bar.close()
    return rows, trajectories


def episode_oracles(cfg, rows: dict, episodes: int) -> list[dict]:
    """Each episode's oracle: the lowest-cost crash-free path (:mod:`terrain_rl.envs.oracle`)."""
    from ..envs.oracle import episode_oracle, optimal_path
    from ..envs.world import get_world

    first = next(iter(rows.values()))["results"]
    oracles = []
    for k in range(episodes):
        episode = first[k]
        world = get_world(episode["terrain_seed"], **cfg.world_kwargs())
        planned = optimal_path(world, episode["start"], episode["goal"], cfg.goal_radius)
        driven = {agent: (row["results"][k]["cost"], row["results"][k]["length"]) for agent, row in rows.items()
                  if row["results"][k]["status"] == "goal"}
        oracles.append(episode_oracle(planned, driven))
    return oracles


def summarise(evaluation: dict) -> dict:
    """Per agent: success and crash rates, mean path length and cost (successful episodes), the cost ratio to
    the oracle on the episodes both reached, mean episode time and decision time per step, LIDAR stops per
    metre driven, and where the env sensed, the map's hazard recall at decision time and false-lethal rate
    (:mod:`terrain_rl.envs.perception`)."""
    from ..envs.perception import PerceptionCounts

    rows = evaluation["rows"]
    oracle = rows.get("planner (oracle)")
    table = {}
    for agent, row in rows.items():
        res = row["results"]
        n = len(res)
        ok = [r for r in res if r["status"] == "goal"]
        # every end but the goal and the clock is a crash: the grid's crash and off_map, and the physics rover's
        # tipped, stuck and collision
        crash = [r for r in res if r["status"] not in ("goal", "timeout")]
        steps = sum(r["steps"] for r in res)
        entry = {
            "success_rate": len(ok) / n, "crash_rate": len(crash) / n,
            "timeout_rate": sum(r["status"] == "timeout" for r in res) / n,
            "mean_length": float(np.mean([r["length"] for r in ok])) if ok else math.nan,
            "mean_cost": float(np.mean([r["cost"] for r in ok])) if ok else math.nan,
            "mean_time_s": float(np.mean([r["steps"] for r in ok]) * evaluation["dt"]) if ok else math.nan,
            "decide_ms_per_step": 1000.0 * row["decide_seconds"] / max(steps, 1),
            "scans_per_m": (sum(r.get("scans", 0) for r in res) / total_length) if (
                total_length := sum(r["length"] for r in res)) > 0 else math.nan,
        }
        counts = PerceptionCounts(*row["perception"]) if row.get("perception") else None
        entry["hazard_recall"] = counts.hazard_recall if counts else math.nan
        entry["false_lethal_rate"] = counts.false_lethal_rate if counts else math.nan
        entry["hazards_met"] = counts.hazards_met if counts else 0
        entry["hazards_at_start"] = counts.hazards_at_start if counts else 0
        # The reference of each episode: its lowest-cost crash-free path (≥ 1 by construction); an evaluation
        # from before the oracle paths falls back on the ground-truth planner's row.
        reference = evaluation.get("oracle")
        if reference is None and oracle is not None:
            reference = [b if b["status"] == "goal" else {"cost": math.nan} for b in oracle["results"]]
        if reference is not None:
            both = [(a["cost"], b["cost"]) for a, b in zip(res, reference, strict=True)
                    if a["status"] == "goal" and math.isfinite(b["cost"])]
            entry["cost_vs_oracle"] = float(np.mean([a for a, _ in both]) / np.mean([b for _, b in both])) \
                if both else math.nan
        table[agent] = entry
    return table
