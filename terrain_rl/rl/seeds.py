"""Figures over training seeds, reported as Agarwal et al. (2021, "Deep RL at the edge of the statistical
precipice", the rliable library) recommend: the spread over seeds, and an interquartile mean with a stratified
bootstrap confidence interval over every (seed, episode).

* :func:`episode_scores`: one number per episode in [0, 1], success weighted by cost: the oracle's path cost over
  the agent's for a reached goal (1 when it drove the cheapest crash-free path), 0 for a crash or a timeout (the
  cost analogue of SPL, Anderson et al. 2018);
* :func:`interquartile_mean`: the mean of the middle half (25 % trimmed each side), robust to a few outlier
  episodes yet using more of them than the median;
* :func:`bootstrap_iqm`: its 95 % interval, resampling each seed's episodes with replacement (stratified by seed,
  so every resample keeps every seed's weight);
* :func:`spread`: mean and sample standard deviation over seeds of each figure of a summary table;
* :func:`median_seed`: which seed to ship: the median, not the best (the best is a draw from the tail).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from ..errors import InputError


def episode_scores(evaluation: dict, agent: str = "policy") -> np.ndarray:
    """Per episode of an :func:`~terrain_rl.rl.evaluate.evaluate` result: oracle cost / the agent's path cost for
    a reached goal, else 0."""
    if agent not in evaluation["rows"]:
        raise InputError(f"the evaluation has no agent {agent!r}; it has {', '.join(evaluation['rows'])}")
    oracles = evaluation.get("oracle")
    if oracles is None:
        raise InputError("the evaluation has no oracle paths to weigh costs by; run evaluate() again")
    scores = []
    for result, oracle in zip(evaluation["rows"][agent]["results"], oracles, strict=True):
        if result["status"] != "goal" or not math.isfinite(oracle["cost"]):
            scores.append(0.0)
        else:
            scores.append(oracle["cost"] / max(result["cost"], oracle["cost"]))
    return np.asarray(scores, dtype=np.float64)


def interquartile_mean(scores) -> float:
    """The mean of the middle 50 % of ``scores`` (25 % trimmed from each end)."""
    values = np.asarray(scores, dtype=np.float64).ravel()
    if values.size == 0 or not np.isfinite(values).all():
        raise InputError("the interquartile mean needs at least one score, all finite")
    return float(stats.trim_mean(values, 0.25))


def bootstrap_iqm(per_seed, repetitions: int = 2000, confidence: float = 0.95,
                  seed: int = 0) -> tuple[float, float, float]:
    """(IQM, low, high): the IQM of every seed's episode scores pooled, and its percentile interval over
    ``repetitions`` stratified resamples (each seed's episodes drawn with replacement, as many as it has)."""
    groups = [np.asarray(g, dtype=np.float64).ravel() for g in per_seed]
    if not groups or any(g.size == 0 for g in groups):
        raise InputError("bootstrap_iqm needs one non-empty array of episode scores per seed")
    if not 0 < confidence < 1 or int(repetitions) != repetitions or repetitions < 1:
        raise InputError(f"confidence must lie in (0, 1) and repetitions be ≥ 1, got {confidence}, {repetitions}")
    rng = np.random.default_rng(seed)
    draws = np.empty(int(repetitions))
    for r in range(int(repetitions)):
        draws[r] = stats.trim_mean(np.concatenate([g[rng.integers(0, g.size, g.size)] for g in groups]), 0.25)
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(draws, [tail, 100 - tail])
    return interquartile_mean(np.concatenate(groups)), float(low), float(high)


def spread(tables: list[dict], keys) -> dict[str, tuple[float, float]]:
    """Per key: (mean, sample standard deviation) over the seeds' summary tables (NaN values left out)."""
    out = {}
    for key in keys:
        values = np.array([t[key] for t in tables], dtype=np.float64)
        values = values[np.isfinite(values)]
        mean = float(values.mean()) if values.size else math.nan
        std = float(values.std(ddof=1)) if values.size > 1 else math.nan
        out[key] = (mean, std)
    return out


def median_seed(values) -> int:
    """The index of the median value (the lower of the middle two for an even count; tied values keep the seeds'
    order)."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0 or not np.isfinite(values).all():
        raise InputError("median_seed needs at least one finite value per seed")
    order = np.argsort(values, kind="stable")
    return int(order[(values.size - 1) // 2])
