"""The arc shield: which arcs keep a rover clear of its map's lethal cells, against hand-worked scenes, the env's
own dynamics and real episodes; and bad input."""

import math

import numpy as np
import pytest

from terrain_rl.envs import GRID_ID, make_env, make_vector_env
from terrain_rl.envs.base import arc_table
from terrain_rl.envs.shield import SHIELD_MARGIN, ArcShield
from terrain_rl.errors import InputError
from terrain_rl.grid import GridSpec
from terrain_rl.rover import K10

RES = 0.25
DT = 0.5
ARCS = arc_table(K10)  # seven arcs at 0.9 m/s, ω from −1 to 1 rad/s, then turns on the spot (ω −1, +1)
STRAIGHT, LEFT_TURNS, RIGHT_TURNS, SPOT = 3, (4, 5, 6), (0, 1, 2), (7, 8)


def scene(lethal=()):
    """A 40 × 40 map of 0.25 m cells from (0, 0): cell (r, c) has its centre at ((c + ½) · 0.25, (r + ½) · 0.25)."""
    passable = np.ones((40, 40), np.float32)
    for r, c in lethal:
        passable[r, c] = 0.0
    return passable, GridSpec(origin=(0.0, 0.0), resolution=RES, shape=(40, 40))


def shield(margin=SHIELD_MARGIN):
    return ArcShield(K10, ARCS, DT, margin)


def test_on_open_ground_every_arc_is_driven_as_asked():
    passable, grid = scene()
    s = shield()
    for arc in range(len(ARCS)):
        assert s.filter(arc, passable, grid, 5.0, 5.0, 0.3) == arc
    assert s.overrides == 0


def test_a_wall_ahead_leaves_only_the_turns_on_the_spot():
    # a wall along x = 5.125 m, the rover 0.85 m before it facing it: in 0.5 s the straight arc ends 0.40 m from
    # it, the sharpest turns (ω ±1, 0.9 m/s) 0.9 · sin 0.5 = 0.43 m along, so 0.42 m from it: all within 0.45 + 0.05
    passable, grid = scene([(r, 20) for r in range(40)])
    s = shield()
    safe = s.safe_arcs(passable, grid, 4.275, 5.0, 0.0)
    assert safe.tolist() == [False] * 7 + [True, True]
    assert s.filter(STRAIGHT, passable, grid, 4.275, 5.0, 0.0) in SPOT
    assert s.overrides == 1


def test_far_from_the_wall_the_straight_arc_is_safe():
    # 1.2 m before the wall: the straight arc ends 0.75 m from it
    passable, grid = scene([(r, 20) for r in range(40)])
    assert shield().filter(STRAIGHT, passable, grid, 3.925, 5.0, 0.0) == STRAIGHT


def test_a_rover_inside_the_margin_may_draw_away_but_not_come_nearer():
    # a lethal cell centred (5.125, 5.125), 0.10 m ahead and √0.15 = 0.387 m to the left: 0.40 m, inside 0.45 + 0.05.
    # After a sixth of a second the straight arc is 0.05 m past it (0.390 m), ω −2/3 at (0.150, −0.008) (0.399 m),
    # both nearer; ω −1 at (0.149, −0.012) is 0.403 m away and draws away after; the left arcs come nearer still
    passable, grid = scene([(20, 20)])
    s = shield()
    safe = s.safe_arcs(passable, grid, 5.025, 5.125 - math.sqrt(0.15), 0.0)
    assert safe.tolist() == [True] + [False] * 6 + [True, True]
    # and of the safe arcs, one that moves is driven before a turn on the spot, even one nearer in turn rate
    assert s.filter(STRAIGHT, passable, grid, 5.025, 5.125 - math.sqrt(0.15), 0.0) == 0
    assert s.filter(6, passable, grid, 5.025, 5.125 - math.sqrt(0.15), 0.0) == 0


def test_an_unsafe_arc_becomes_the_safe_arc_nearest_in_turn_rate():
    # the cell 0.85 m ahead and 0.25 m to the left: after 0.5 s the straight arc ends 0.47 m from it, ω −1/3 at
    # (0.448, −0.037) 0.49 m, ω −2/3 at (0.442, −0.074) 0.52 m and ω −1 0.55 m; the left arcs nearer
    passable, grid = scene([(20, 20)])
    s = shield()
    safe = s.safe_arcs(passable, grid, 4.275, 4.875, 0.0)
    assert safe.tolist() == [True, True] + [False] * 5 + [True, True]
    assert s.filter(STRAIGHT, passable, grid, 4.275, 4.875, 0.0) == 1
    assert s.filter(6, passable, grid, 4.275, 4.875, 0.0) == 1


def test_the_shields_poses_are_where_the_envs_dynamics_take_the_rover():
    env = make_env(GRID_ID, terrain_seeds=[100000], scan_policy="on_demand", action_type="arcs").unwrapped
    s = ArcShield.for_env(env)
    for arc in range(len(ARCS)):
        env.reset(seed=arc)
        x, y, yaw = env.x, env.y, env.yaw
        env.step(arc)
        np.testing.assert_allclose(s.poses(arc, x, y, yaw)[-1], (env.x, env.y), atol=1e-9)


def test_with_the_shield_a_random_driver_never_comes_within_the_clearance_of_what_its_map_holds_lethal():
    env = make_env(GRID_ID, terrain_seeds=[100000, 100002, 100004], scan_policy="on_demand",
                   action_type="arcs").unwrapped
    s = ArcShield.for_env(env)
    clearance = K10.inscribed_radius + SHIELD_MARGIN
    rng = np.random.default_rng(7)
    checked = 0
    for episode in range(6):
        env.reset(seed=episode)
        done = False
        while not done:
            xs, ys = env.sensed.grid.cell_centers()
            r, c = np.nonzero(env.sensed.passable == 0)
            lethal = np.column_stack([xs[c], ys[r]])
            before = np.min(np.hypot(lethal[:, 0] - env.x, lethal[:, 1] - env.y)) if len(lethal) else math.inf
            action = s.filter_env(env, int(rng.integers(len(ARCS))))
            _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            if len(lethal):
                after = np.min(np.hypot(lethal[:, 0] - env.x, lethal[:, 1] - env.y))
                assert after >= min(clearance, before) - 1e-9
                checked += 1
    assert checked > 100 and s.overrides > 10  # the random driver did ask for unsafe arcs


def test_bad_input_is_refused_by_name():
    with pytest.raises(InputError, match="margin"):
        ArcShield(K10, ARCS, DT, margin=-0.1)
    with pytest.raises(InputError, match="margin"):
        ArcShield(K10, ARCS, DT, margin=float("nan"))
    with pytest.raises(InputError, match="arc table"):
        ArcShield(K10, np.zeros(3), DT)
    passable, grid = scene()
    with pytest.raises(InputError, match="arc index"):
        shield().filter(9, passable, grid, 5.0, 5.0, 0.0)
    with pytest.raises(InputError, match="action_type='arcs'"):
        ArcShield.for_env(make_env(GRID_ID, action_type="continuous"))
    with pytest.raises(InputError, match="sensing='lidar'"):
        ArcShield.for_env(make_env(GRID_ID, action_type="arcs", sensing="oracle"))
    with pytest.raises(InputError, match="grid env"):
        ArcShield.for_env(object())
    with pytest.raises(InputError, match="reset the env"):
        ArcShield.for_env(make_env(GRID_ID, action_type="arcs")).filter_env(make_env(GRID_ID, action_type="arcs"), 0)


def test_evaluate_puts_every_action_of_the_shielded_policy_and_only_its_through_the_shield(monkeypatch):
    from pathlib import Path

    from terrain_rl.envs.shield import ArcShield as Shield
    from terrain_rl.rl.evaluate import evaluate

    calls = []
    original = Shield.filter_env

    def spy(self, env, action):
        calls.append(int(np.asarray(action).reshape(-1)[0]))
        return original(self, env, action)

    monkeypatch.setattr(Shield, "filter_env", spy)
    policy = Path(__file__).resolve().parents[1] / "experiments" / "policies" / "ppo_rovergrid_v1_route.npz"
    done = evaluate(policy, episodes=2, env_id="TerrainRL/RoverGrid-v1", agents=("policy", "policy (shielded)"),
                    env_kwargs={"action_type": "arcs", "sensing": "lidar", "guidance": "route"})
    shielded_steps = sum(r["steps"] for r in done["rows"]["policy (shielded)"]["results"])
    assert len(calls) == shielded_steps > 0


GRID_V1_ID = "TerrainRL/RoverGrid-v1"
SHIELDED = dict(terrain_seeds=[0, 1, 2], action_type="arcs", guidance="route")


def test_an_env_made_with_the_shield_drives_what_the_shield_outside_it_lets_through():
    inside = make_env(GRID_V1_ID, shield=True, max_steps=50, **SHIELDED).unwrapped
    outside = make_env(GRID_V1_ID, max_steps=50, **SHIELDED).unwrapped
    s = ArcShield.for_env(outside)
    inside.reset(seed=3)
    outside.reset(seed=3)
    rng = np.random.default_rng(0)
    overridden, ends = 0, []
    for step in range(200):
        asked = int(rng.integers(len(ARCS)))
        driven = s.filter_env(outside, asked)
        overridden += driven != asked
        obs, reward, terminated, truncated, info = inside.step(asked)
        o_obs, o_reward, o_terminated, o_truncated, o_info = outside.step(driven)
        assert (reward, terminated, truncated) == (o_reward, o_terminated, o_truncated), step
        for key in obs:
            np.testing.assert_array_equal(obs[key], o_obs[key], err_msg=f"{key} at step {step}")
        assert info["shielded"] == overridden and o_info["shielded"] == 0
        if terminated or truncated:
            ends.append(overridden)
            inside.reset()
            outside.reset()
            overridden = 0
    assert any(ends[:-1])  # an episode in which the driver asked for unsafe arcs ended, and another began


def test_each_rover_of_a_shielded_vector_env_is_shielded_on_its_own_map():
    inside = make_vector_env(GRID_V1_ID, 3, shield=True, **SHIELDED)
    outside = make_vector_env(GRID_V1_ID, 3, **SHIELDED)
    s = ArcShield(K10, ARCS, DT)
    inside.reset(seed=5)
    outside.reset(seed=5)
    rng = np.random.default_rng(1)
    overridden = np.zeros(3, dtype=int)
    for step in range(120):
        asked = rng.integers(len(ARCS), size=3)
        driven = np.array([s.filter(a, m.passable, m.grid, x, y, yaw) for a, m, x, y, yaw
                           in zip(asked, outside.sensed, outside.x, outside.y, outside.yaw, strict=True)])
        overridden += driven != asked
        obs, reward, terminated, truncated, info = inside.step(asked)
        o_obs, o_reward, *_ = outside.step(driven)
        np.testing.assert_array_equal(reward, o_reward, err_msg=f"step {step}")
        for key in obs:
            np.testing.assert_array_equal(obs[key], o_obs[key], err_msg=f"{key} at step {step}")
        # the episode's count of shielded steps, the step's own included (an ended episode's before its reset)
        np.testing.assert_array_equal(info["shielded"], overridden, err_msg=f"step {step}")
        overridden[terminated | truncated] = 0
    assert s.overrides > 20


@pytest.mark.parametrize("kwargs, message", [
    (dict(shield="yes"), "shield must be true or false"),
    (dict(shield=True, action_type="continuous"), "action_type='arcs'"),
    (dict(shield=True, action_type="arcs", sensing="oracle"), "sensing='lidar'"),
    (dict(shield=True, action_type="arcs", shield_margin=-0.1), "shield_margin"),
    (dict(shield=True, action_type="arcs", shield_margin=float("nan")), "shield_margin"),
])
def test_a_bad_shield_argument_is_refused_by_name(kwargs, message):
    with pytest.raises(InputError, match=message):
        make_env(GRID_V1_ID, **kwargs)
    with pytest.raises(InputError, match=message):
        make_vector_env(GRID_V1_ID, 2, **kwargs)


def test_evaluate_drives_the_planners_unshielded_in_an_env_made_with_the_shield(monkeypatch):
    from pathlib import Path

    from terrain_rl.envs.shield import ArcShield as Shield
    from terrain_rl.rl.evaluate import evaluate

    calls = {"n": 0}
    original = Shield.filter_env

    def spy(self, env, action):
        calls["n"] += 1
        return original(self, env, action)

    monkeypatch.setattr(Shield, "filter_env", spy)
    policy = Path(__file__).resolve().parents[1] / "experiments" / "policies" / "ppo_rovergrid_v1_route.npz"
    kwargs = {"action_type": "arcs", "sensing": "lidar", "guidance": "route", "shield": True}
    done = evaluate(policy, episodes=1, env_id=GRID_V1_ID, agents=("planner (sensed)",), env_kwargs=kwargs)
    assert calls["n"] == 0 and done["rows"]["planner (sensed)"]["results"][0]["steps"] > 0
    done = evaluate(policy, episodes=1, env_id=GRID_V1_ID, agents=("policy",), env_kwargs=kwargs)
    assert calls["n"] == done["rows"]["policy"]["results"][0]["steps"] > 0


def test_the_physics_rover_made_with_the_shield_drives_what_the_shield_outside_it_lets_through():
    kwargs = dict(action_type="arcs", terrain_seeds=[100000, 100002], max_steps=60)
    inside = make_env("TerrainRL/RoverMujoco-v0", shield=True, **kwargs).unwrapped
    outside = make_env("TerrainRL/RoverMujoco-v0", **kwargs).unwrapped
    s = ArcShield.for_env(outside)
    inside.reset(seed=6)
    outside.reset(seed=6)
    rng = np.random.default_rng(3)
    for step in range(60):
        asked = int(rng.integers(len(ARCS)))
        obs, reward, terminated, truncated, info = inside.step(asked)
        o_obs, o_reward, *_ = outside.step(s.filter_env(outside, asked))
        assert reward == o_reward and info["shielded"] == s.overrides, step
        if terminated or truncated:
            break
    assert s.overrides > 0


def test_a_sharded_env_made_with_the_shield_shields_in_its_workers_as_the_env_here_does():
    sharded = make_vector_env(GRID_V1_ID, 4, workers=2, shield=True, **SHIELDED)
    try:
        seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(9).spawn(2)]
        here = [make_vector_env(GRID_V1_ID, hi - lo, shield=True, **SHIELDED) for lo, hi in sharded.blocks]
        sharded.reset(seed=9)
        for env, seed in zip(here, seeds, strict=True):
            env.reset(seed=seed)
        rng = np.random.default_rng(4)
        for step in range(60):
            actions = rng.integers(len(ARCS), size=4)
            _, reward, _, _, info = sharded.step(actions)
            outs = [env.step(actions[lo:hi]) for env, (lo, hi) in zip(here, sharded.blocks, strict=True)]
            np.testing.assert_array_equal(reward, np.concatenate([o[1] for o in outs]), err_msg=f"step {step}")
            np.testing.assert_array_equal(info["shielded"], np.concatenate([o[4]["shielded"] for o in outs]))
        assert info["shielded"].sum() > 0
    finally:
        sharded.close()
