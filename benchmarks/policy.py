"""The deployed policy: one ONNX decision on one core, against the torch policy, on 10,000 recorded observations.

Observations: 10,000 from ``TerrainRL/RoverGrid-v0`` under the shipped policy's own config (LIDAR sensing),
the shipped policy driving (``experiments/policies/ppo_rovergrid.npz``), episodes reset by seed. The policy is
exported with ``terrain_rl.rl.onnx_policy.export_onnx`` and run by ``OnnxPolicy`` (onnxruntime, one thread);
the reference is the same policy in torch (SB3's ``predict``, one thread), in the same run.

Reported: the median time of one decision (one observation at a time, as on the rover) for each, the ratio,
and over all 10,000 observations the largest difference of the action scores and the share of equal actions.
Targets: ≤ 1 ms per ONNX decision; scores to 1e-5 and every action equal.

Run: ``python benchmarks/policy.py [--observations 10000] [--write]``; ``--write`` puts the table into the
generated block ``policy-benchmark`` of docs/results/policy_benchmark.md and the README. Exits 1 if a target is
missed.
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "policy_benchmark.md"
README = ROOT / "README.md"
BLOCK = "policy-benchmark"
SHIPPED = ROOT / "experiments" / "policies" / "ppo_rovergrid.npz"
TARGET_MS = 1.0
TARGET_SCORES = 1e-5


def per_call(fn, observations, repeats=3) -> float:
    """Median seconds of one call, over ``repeats`` passes through the observations."""
    runs = []
    for _ in range(repeats):
        began = time.perf_counter()
        for obs in observations:
            fn(obs)
        runs.append((time.perf_counter() - began) / len(observations))
    return statistics.median(runs)


def main(argv=None) -> int:
    import torch

    from terrain_rl.envs import make_env
    from terrain_rl.results import Target, check_targets, parse_results_args, write_generated
    from terrain_rl.rl.onnx_policy import OnnxPolicy, export_onnx
    from terrain_rl.rl.policy import load_policy, read_policy_config

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--observations", type=int, default=10_000, help="recorded observations (default 10000)")
    args, argv = parse_results_args(parser, argv, (RESULTS, README), BLOCK)
    torch.set_num_threads(1)
    policy = load_policy(SHIPPED)
    env = make_env("TerrainRL/RoverGrid-v0", **read_policy_config(SHIPPED).env_kwargs()).unwrapped
    recorded, episode = [], 0
    obs, _ = env.reset(seed=episode)
    while len(recorded) < args.observations:
        recorded.append(obs)
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            episode += 1
            obs, _ = env.reset(seed=episode)
    with tempfile.TemporaryDirectory() as tmp:
        onnx_policy = OnnxPolicy(export_onnx(SHIPPED, Path(tmp) / "policy.onnx"), env.observation_space,
                                 env.action_space)
        batch = {k: np.stack([o[k] for o in recorded]) for k in recorded[0]}
        actions, scores, _ = onnx_policy.run(batch)
        with torch.no_grad():
            tensors, _ = policy.obs_to_tensor(batch)
            features = policy.extract_features(tensors, policy.pi_features_extractor)
            reference = policy.action_net(policy.mlp_extractor.forward_actor(features)).numpy()
        torch_actions, _ = policy.predict(batch, deterministic=True)
        sample = recorded[:2000]
        onnx_s = per_call(onnx_policy.predict, sample)
        torch_s = per_call(lambda o: policy.predict(o, deterministic=True), sample)
    difference = float(np.abs(scores - reference).max())
    agree = float(np.mean(actions == torch_actions))
    command = shlex.join(["python", "benchmarks/policy.py", *argv])
    text = (f"`{command}` on {platform.machine()}, {os.cpu_count()} cores, one thread each: the shipped policy "
            f"on {len(recorded):,} observations it met driving {episode + 1} episodes of RoverGrid-v0 (LIDAR "
            "sensing), one decision at a time (median over 3 passes through the first 2,000).\n\n"
            "| runtime | one decision (ms) |\n|---|---|\n"
            f"| ONNX, onnxruntime (`OnnxPolicy`, no torch) | {onnx_s * 1e3:.3f} |\n"
            f"| torch, SB3 `predict` | {torch_s * 1e3:.3f} |\n\n"
            f"ONNX is **{torch_s / onnx_s:.1f}×** faster per decision. Over all {len(recorded):,} observations: "
            f"largest action-score difference {difference:.1e} (target ≤ {TARGET_SCORES:g}), equal actions "
            f"{agree:.2%}.\n")
    print(text)
    if args.write:
        for path in (RESULTS, README):
            write_generated(path, BLOCK, text)
    return check_targets([
        Target("one ONNX decision on one core", onnx_s * 1e3, "<=", TARGET_MS, " ms"),
        Target("action scores, ONNX vs torch", difference, "<=", TARGET_SCORES),
        Target("equal actions, ONNX vs torch", agree * 100, ">=", 100.0, " %"),
    ])


if __name__ == "__main__":
    raise SystemExit(main())
