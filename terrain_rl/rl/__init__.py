"""Reinforcement learning of rover policies (stable-baselines3 PPO on ``TerrainRL/RoverGrid-v0`` and ``-v1``).

One job per module: :mod:`~terrain_rl.rl.config` (Zoo-style YAML configs), :mod:`~terrain_rl.rl.train`
(training, top to bottom), :mod:`~terrain_rl.rl.evaluate` (the policy against the planner baselines, and the
numbers), :mod:`~terrain_rl.rl.report` (the table and the figures), :mod:`~terrain_rl.rl.seeds` (figures over
training seeds: spread, interquartile mean and its bootstrap interval) and :mod:`~terrain_rl.rl.policy` (the CNN
features extractor and model loading; the only one that imports torch on import), and
:mod:`~terrain_rl.rl.onnx_policy` (:class:`OnnxPolicy`: an exported policy on onnxruntime, no torch).
"""

from .onnx_policy import OnnxPolicy

__all__ = ["OnnxPolicy"]
