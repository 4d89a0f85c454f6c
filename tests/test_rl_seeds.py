"""Figures over training seeds: the interquartile mean and its stratified bootstrap interval, episode scores
weighted by the oracle's cost, the spread over seeds and the median seed, on values worked out by hand."""

import math

import numpy as np
import pytest

from terrain_rl.errors import InputError
from terrain_rl.rl.seeds import bootstrap_iqm, episode_scores, interquartile_mean, median_seed, spread


def test_the_interquartile_mean_is_the_mean_of_the_middle_half():
    assert interquartile_mean([7, 0, 5, 1, 6, 2, 4, 3]) == 3.5  # (2 + 3 + 4 + 5) / 4
    assert interquartile_mean([0, 0, 0, 1, 1, 1, 100, -100]) == 0.5  # the outliers are cut
    with pytest.raises(InputError):
        interquartile_mean([])
    with pytest.raises(InputError):
        interquartile_mean([1.0, math.nan])


def test_the_bootstrap_interval_holds_the_iqm_narrows_with_episodes_and_is_seeded():
    rng = np.random.default_rng(0)
    few = [rng.uniform(0, 1, 20) for _ in range(3)]
    many = [rng.uniform(0, 1, 2000) for _ in range(3)]
    iqm, low, high = bootstrap_iqm(few, repetitions=500)
    assert low <= iqm <= high and high - low > 0.05
    _, low_many, high_many = bootstrap_iqm(many, repetitions=500)
    assert high_many - low_many < (high - low) / 4  # 100 × the episodes: about a tenth of the width
    assert 0.45 < low_many < 0.5 < high_many < 0.55  # uniform(0, 1): its middle half's mean is 0.5
    assert bootstrap_iqm(few, repetitions=200, seed=3) == bootstrap_iqm(few, repetitions=200, seed=3)
    assert bootstrap_iqm([[0.7] * 5, [0.7] * 9]) == (0.7, 0.7, 0.7)


def test_the_bootstrap_resamples_within_each_seed():
    # one seed all 0, one all 1: every stratified resample pools half 0s and half 1s, so its IQM is always 0.5;
    # pooling before resampling would let the halves drift and widen the interval
    assert bootstrap_iqm([np.zeros(10), np.ones(10)], repetitions=300) == (0.5, 0.5, 0.5)


def test_episode_scores_weigh_a_reached_goal_by_the_oracles_cost():
    evaluation = {"rows": {"policy": {"results": [
        {"status": "goal", "cost": 12.0}, {"status": "goal", "cost": 9.0}, {"status": "crash", "cost": 3.0},
        {"status": "timeout", "cost": 20.0}, {"status": "goal", "cost": 5.0}]}},
        "oracle": [{"cost": 9.0}, {"cost": 9.0}, {"cost": 8.0}, {"cost": 7.0}, {"cost": math.nan}]}
    np.testing.assert_allclose(episode_scores(evaluation), [0.75, 1.0, 0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="no agent"):
        episode_scores(evaluation, "planner (sensed)")


def test_spread_and_the_median_seed():
    tables = [{"success_rate": 0.8, "cost": 1.2}, {"success_rate": 0.6, "cost": math.nan},
              {"success_rate": 0.7, "cost": 1.4}]
    out = spread(tables, ["success_rate", "cost"])
    assert out["success_rate"][0] == pytest.approx(0.7) and out["success_rate"][1] == pytest.approx(0.1)
    assert out["cost"][0] == pytest.approx(1.3) and out["cost"][1] == pytest.approx(math.sqrt(0.02))
    assert median_seed([0.8, 0.6, 0.7]) == 2
    assert median_seed([0.5, 0.9, 0.1, 0.7]) == 0  # the lower middle of four
    assert median_seed([0.4, 0.4, 0.4]) == 1
