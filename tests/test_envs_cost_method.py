"""An env's sensed map decided by a named cost method: from a YAML config, across processes."""

import numpy as np
import pytest

from terrain_rl.classify import DEFAULT_MODEL, ClassifierCostMethod, default_model
from terrain_rl.decision import ThresholdBaseline
from terrain_rl.envs import RoverGridEnv, RoverGridVectorEnv
from terrain_rl.errors import InputError
from terrain_rl.mapping import map_cost_method
from terrain_rl.rl.config import config_from_dict
from terrain_rl.rover import K10, RoverProfile


def test_a_named_cost_method_decides_the_sensed_map():
    thresholds = RoverGridEnv(cost_method="thresholds", terrain_seeds=[3])
    saliency = RoverGridEnv(cost_method="saliency", terrain_seeds=[3])
    from_file = RoverGridEnv(cost_method=str(DEFAULT_MODEL), terrain_seeds=[3])
    assert isinstance(thresholds.cost_method, ThresholdBaseline)
    assert isinstance(saliency.cost_method, ClassifierCostMethod)
    assert isinstance(from_file.cost_method, ClassifierCostMethod)
    for env in (thresholds, saliency, from_file):
        env.reset(seed=0)
        assert env.sensed.method is env.cost_method
    # the classifier's map is its own, and the same whether named or loaded from its file
    assert not np.array_equal(np.nan_to_num(thresholds.sensed.passable, nan=-1),
                              np.nan_to_num(saliency.sensed.passable, nan=-1))
    assert np.array_equal(np.nan_to_num(saliency.sensed.passable, nan=-1),
                          np.nan_to_num(from_file.sensed.passable, nan=-1))
    reference = RoverGridEnv(cost_method=default_model(geometry=map_cost_method()), terrain_seeds=[3])
    reference.reset(seed=0)
    assert np.array_equal(np.nan_to_num(reference.sensed.passable, nan=-1),
                          np.nan_to_num(saliency.sensed.passable, nan=-1))


def test_a_named_classifier_keeps_every_step_and_slope_the_thresholds_find_lethal():
    thresholds = RoverGridEnv(cost_method="thresholds", terrain_seeds=[3], preset="field")
    saliency = RoverGridEnv(cost_method="saliency", terrain_seeds=[3], preset="field")
    bare = RoverGridEnv(cost_method=default_model(), terrain_seeds=[3], preset="field")
    for env in (thresholds, saliency, bare):
        env.reset(seed=0)  # the same stop, the same scan: the same fused statistics
    layers = thresholds.sensed.terrain_map.cost_map(thresholds.cost_method)
    geometric = (layers["hazard_continuity"] == 1) | (layers["hazard_slope"] == 1)
    assert geometric.sum() > 20
    assert (saliency.sensed.passable[geometric] == 0).all()
    # the classifier on its own (the paper's continuity as its only limit) lets some of them through
    assert (bare.sensed.passable[geometric] == 1).any()


def test_the_thresholds_are_the_configured_rovers():
    tall = RoverProfile(max_step=0.25)
    env = RoverGridEnv(cost_method="thresholds", profile=tall, terrain_seeds=[3])
    assert env.cost_method.continuity_threshold == 0.25
    assert RoverGridEnv(terrain_seeds=[3]).cost_method.continuity_threshold == K10.max_step


def test_the_batched_env_takes_the_name_too():
    env = RoverGridVectorEnv(2, cost_method="saliency", terrain_seeds=[3, 4])
    env.reset(seed=0)
    assert all(s.method is env.cost_method for s in env.sensed)
    assert isinstance(env.cost_method, ClassifierCostMethod)


@pytest.mark.parametrize("value, message", [
    ("classifier", "neither a name"),
    ("missing_model.npz", "no model file"),
    (3, "cost_method must be one of"),
])
def test_a_cost_method_the_env_cannot_use_is_refused_with_the_choices(value, message):
    with pytest.raises(InputError, match=message):
        RoverGridEnv(cost_method=value)


def test_a_training_config_names_the_cost_method_and_a_bad_one_is_refused_when_read():
    config = config_from_dict({"TerrainRL/RoverGrid-v0": {"env_kwargs": {"cost_method": "saliency"}}})
    assert config.env_kwargs()["cost_method"] == "saliency"
    with pytest.raises(InputError, match="env_kwargs: cost_method"):
        config_from_dict({"TerrainRL/RoverGrid-v0": {"env_kwargs": {"cost_method": "boosted"}}}, "cfg.yaml")


def test_worker_processes_decide_with_the_named_cost_method_as_this_process_does():
    from terrain_rl.envs import GRID_ID, make_vector_env

    kwargs = dict(terrain_seeds=[3, 4], max_steps=20)
    sharded = make_vector_env(GRID_ID, 2, workers=2, cost_method="saliency", **kwargs)
    try:
        observations, _ = sharded.reset(seed=5)
        blocks = sharded.blocks
    finally:
        sharded.close()
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(5).spawn(len(blocks))]

    def maps_here(method):
        envs = [make_vector_env(GRID_ID, hi - lo, cost_method=method, **kwargs) for lo, hi in blocks]
        return np.concatenate([env.reset(seed=s)[0]["map"] for env, s in zip(envs, seeds, strict=True)])

    assert np.array_equal(observations["map"], maps_here("saliency"))
    assert not np.array_equal(observations["map"], maps_here("thresholds"))
    with pytest.raises(InputError, match="neither a name"):
        make_vector_env(GRID_ID, 2, workers=2, terrain_seeds=[3], cost_method="svm")
