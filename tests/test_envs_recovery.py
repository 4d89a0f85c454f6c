"""The progress checker and planner recovery: when it hands over, for how long, what the planner does, and bad
input."""

import math

import numpy as np
import pytest

from terrain_rl.envs import GRID_ID, make_env
from terrain_rl.envs.recovery import (
    PROGRESS_RADIUS,
    PROGRESS_WINDOW,
    RECOVERY_SHIELD_MARGIN,
    RECOVERY_STEPS,
    ProgressRecovery,
)
from terrain_rl.errors import InputError

GRID_V1_ID = "TerrainRL/RoverGrid-v1"
SPIN, STRAIGHT = 8, 3  # a turn on the spot (left) and the straight arc of the env's arc table


def episode_env():
    """A v1 env on one held-out terrain; ``reset(seed=0)`` places its rover 8–20 m from the goal."""
    return make_env(GRID_V1_ID, action_type="arcs", terrain_seeds=[100000], max_steps=80).unwrapped


def drive(env, recovery, policy_action, steps):
    """(who drove each step: 'policy' or 'planner', the rover's distance to its goal after each step)."""
    who, left = [], []
    for _ in range(steps):
        before = recovery.driven
        action = recovery.act(policy_action)
        who.append("planner" if recovery.driven > before else "policy")
        env.step(action)
        left.append(math.hypot(env.goal[0] - env.x, env.goal[1] - env.y))
    return who, left


def test_a_rover_that_only_turns_on_the_spot_is_driven_by_the_planner_after_the_window_and_for_its_steps():
    env = episode_env()
    env.reset(seed=0)
    recovery = ProgressRecovery(env)
    start_left = math.hypot(env.goal[0] - env.x, env.goal[1] - env.y)
    who, left = drive(env, recovery, SPIN, PROGRESS_WINDOW + RECOVERY_STEPS + PROGRESS_WINDOW + 1)
    # 20 steps standing (the window), then the planner's 10, then the policy's whole window again, then the planner
    assert who == (["policy"] * PROGRESS_WINDOW + ["planner"] * RECOVERY_STEPS + ["policy"] * PROGRESS_WINDOW
                   + ["planner"])
    assert recovery.recoveries == 2
    # standing, the rover came no nearer; the planner drove it toward the goal (at most 0.45 m a step)
    assert left[PROGRESS_WINDOW - 1] == pytest.approx(start_left, abs=1e-9)
    gained = left[PROGRESS_WINDOW - 1] - left[PROGRESS_WINDOW + RECOVERY_STEPS - 1]
    assert 2.0 < gained <= RECOVERY_STEPS * 0.45 + 1e-9


def test_a_rover_that_moves_is_never_handed_over():
    env = make_env(GRID_ID, action_type="arcs", terrain_seeds=[100000], max_steps=40).unwrapped
    for seed in range(3):
        env.reset(seed=seed)
        recovery = ProgressRecovery(env, window=4)
        for _ in range(12):
            assert recovery.act(STRAIGHT) == STRAIGHT  # 0.45 m a step: over 4 steps 1.8 m
            _, _, terminated, truncated, _ = env.step(STRAIGHT)
            if terminated or truncated:
                break
        assert recovery.recoveries == 0 and recovery.driven == 0


def test_a_rover_that_moves_less_than_the_radius_over_the_window_is_handed_over():
    # a spin and a straight arc in turn: 0.45 m every two steps, so 0.9 m over a window of 4, but 0.45 m over 2
    env = episode_env()
    for window, handed_over in ((4, False), (2, True)):
        env.reset(seed=0)
        recovery = ProgressRecovery(env, radius=PROGRESS_RADIUS, window=window)
        for step in range(8):
            asked = SPIN if step % 2 == 0 else STRAIGHT
            env.step(recovery.act(asked))
        assert (recovery.recoveries > 0) is handed_over


def test_after_a_recovery_the_policy_gets_a_whole_window_before_the_next_check():
    # the planner's one step moves the rover at most 0.45 m, under the radius: judged against the poses before the
    # recovery, the check would fail again at once
    env = episode_env()
    env.reset(seed=0)
    recovery = ProgressRecovery(env, recovery_steps=1)
    who, _ = drive(env, recovery, SPIN, 2 * PROGRESS_WINDOW + 2)
    assert who == ["policy"] * PROGRESS_WINDOW + ["planner"] + ["policy"] * PROGRESS_WINDOW + ["planner"]


def test_the_planner_plans_afresh_from_where_the_rover_stands_when_it_takes_over():
    # v0's stops come every 8 steps or 2 m: none between the start and the hand-over, so only a fresh plan moves
    env = make_env(GRID_ID, action_type="arcs", terrain_seeds=[100000]).unwrapped
    env.reset(seed=0)
    recovery = ProgressRecovery(env, window=3)
    recovery.planner.act()  # a plan made at the start, before the rover drove and turned
    first = np.array(recovery.planner.path, copy=True)
    for _ in range(3):
        env.step(recovery.act(STRAIGHT))
    scans = env.sensed.scans
    for _ in range(4):
        env.step(recovery.act(SPIN))
    assert recovery.recovering and env.sensed.scans == scans == 1
    path = np.asarray(recovery.planner.path)
    assert not np.array_equal(path, first)
    assert float(np.min(np.hypot(path[:, 0] - env.x, path[:, 1] - env.y))) < 0.3


def test_a_reset_mid_recovery_gives_the_new_episode_to_the_policy():
    env = episode_env()
    env.reset(seed=0)
    recovery = ProgressRecovery(env)
    for _ in range(PROGRESS_WINDOW + 1):
        env.step(recovery.act(SPIN))
    assert recovery.recovering
    env.reset(seed=1)
    recovery.reset()
    assert not recovery.recovering and recovery.driven == 0
    for _ in range(PROGRESS_WINDOW):
        assert recovery.act(SPIN) == SPIN
        env.step(SPIN)


@pytest.mark.parametrize("kwargs, message", [
    (dict(radius=0.0), "progress radius"),
    (dict(radius=float("nan")), "progress radius"),
    (dict(window=0), "window"),
    (dict(recovery_steps=1.5), "recovery_steps"),
])
def test_bad_arguments_are_refused_by_name(kwargs, message):
    with pytest.raises(InputError, match=message):
        ProgressRecovery(make_env(GRID_ID, action_type="arcs"), **kwargs)


def test_an_env_without_a_sensed_map_or_not_reset_is_refused():
    with pytest.raises(InputError, match="sensing='lidar'"):
        ProgressRecovery(make_env(GRID_ID, action_type="arcs", sensing="oracle"))
    with pytest.raises(InputError, match="grid or MuJoCo env"):
        ProgressRecovery(object())
    with pytest.raises(InputError, match="reset the env"):
        ProgressRecovery(make_env(GRID_ID, action_type="arcs")).act(0)


def test_evaluate_recovers_then_shields_every_action_of_its_recovering_policy(monkeypatch):
    from pathlib import Path

    from terrain_rl.envs.shield import ArcShield
    from terrain_rl.rl.evaluate import RECOVERING, evaluate

    order, margins = [], set()
    original_act, original_filter = ProgressRecovery.act, ArcShield.filter_env

    def act(self, action):
        order.append("recovery")
        return original_act(self, action)

    def filter_env(self, env, action):
        order.append("shield")
        margins.add(self.margin)
        return original_filter(self, env, action)

    monkeypatch.setattr(ProgressRecovery, "act", act)
    monkeypatch.setattr(ArcShield, "filter_env", filter_env)
    policy = Path(__file__).resolve().parents[1] / "experiments" / "policies" / "ppo_rovergrid_v1_route.npz"
    done = evaluate(policy, episodes=2, env_id=GRID_V1_ID, agents=(RECOVERING,),
                    env_kwargs={"action_type": "arcs", "sensing": "lidar", "guidance": "route"})
    results = done["rows"][RECOVERING]["results"]
    steps = sum(r["steps"] for r in results)
    assert order == ["recovery", "shield"] * steps and steps > 0
    assert margins == {RECOVERY_SHIELD_MARGIN}  # the recovery's wider margin, not the shield's own default
    assert all(0 <= r["recovery_steps"] <= r["steps"] for r in results)
