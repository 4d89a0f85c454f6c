"""`evaluate-policy --workers N`: the held-out episodes split over processes give the table of one process.

Every episode is seeded by its own index, so a block of episodes run in another process must give exactly the
results, perception counts and oracle paths that the same episodes give in one run; only the decision times
(wall clock) may differ. The agents are the two planners (no trained policy needed), on the sensed map.
"""

import pytest

from terrain_rl.errors import InputError
from terrain_rl.rl.evaluate import evaluate, summarise

AGENTS = ("planner (sensed)", "planner (oracle)")


def test_episodes_split_over_processes_give_the_one_process_table():
    kwargs = dict(episodes=5, seeds="heldout", env_kwargs={"scan_policy": "on_demand"}, agents=AGENTS, record=3)
    one = evaluate(None, **kwargs)
    split = evaluate(None, workers=2, **kwargs)
    assert split["workers"] == 2
    for agent in AGENTS:
        assert split["rows"][agent]["results"] == one["rows"][agent]["results"]
        assert split["rows"][agent]["perception"] == one["rows"][agent]["perception"]
    assert split["oracle"] == one["oracle"]
    assert [(t["agent"], t["episode"]) for t in split["trajectories"]] == \
        [(t["agent"], t["episode"]) for t in one["trajectories"]]
    a, b = summarise(one), summarise(split)
    for agent in AGENTS:
        for key, value in a[agent].items():
            if key != "decide_ms_per_step":
                assert b[agent][key] == pytest.approx(value, nan_ok=True), (agent, key)


def test_workers_must_be_a_whole_number():
    with pytest.raises(InputError, match="workers"):
        evaluate(None, episodes=2, agents=AGENTS, workers=0)


def test_the_same_episodes_can_be_driven_by_the_physics_rover():
    """`evaluate-policy --env TerrainRL/RoverMujoco-v0`: the same terrains, starts and goals, driven by MuJoCo's
    rover (wheel speeds under the (v, ω) commands), so the paths differ from the grid's kinematics."""
    kwargs = dict(episodes=1, seeds="heldout", agents=("planner (oracle)",), env_kwargs={"max_steps": 80})
    grid = evaluate(None, **kwargs)
    physics = evaluate(None, env_id="TerrainRL/RoverMujoco-v0", **kwargs)
    assert physics["env_id"] == "TerrainRL/RoverMujoco-v0"
    a, b = grid["rows"]["planner (oracle)"]["results"][0], physics["rows"]["planner (oracle)"]["results"][0]
    assert a["goal"] == b["goal"]
    assert abs(a["start"][0] - b["start"][0]) < 0.05 and abs(a["start"][1] - b["start"][1]) < 0.05  # it settles
    assert a["length"] != b["length"]
    with pytest.raises(InputError, match="env_id"):
        evaluate(None, env_id="CartPole-v1", **kwargs)


def test_the_physics_rovers_ends_count_as_crashes():
    results = [{"status": s, "cost": 1.0, "length": 1.0, "steps": 10, "scans": 1} for s in
               ("goal", "timeout", "crash", "off_map", "tipped", "stuck", "collision", "goal")]
    evaluation = {"rows": {"policy": {"results": results, "decide_seconds": 0.1, "perception": None}},
                  "dt": 0.1, "episodes": len(results)}
    row = summarise(evaluation)["policy"]
    assert (row["success_rate"], row["crash_rate"], row["timeout_rate"]) == (2 / 8, 5 / 8, 1 / 8)


def test_training_terrains_are_refused_unless_asked_for():
    import subprocess
    import sys

    with pytest.raises(InputError, match="training terrains"):
        evaluate(None, episodes=1, seeds="train", agents=("planner (oracle)",))
    with pytest.warns(UserWarning, match="training set"):
        done = evaluate(None, episodes=1, seeds="train", agents=("planner (oracle)",), allow_training_seeds=True)
    assert len(done["rows"]["planner (oracle)"]["results"]) == 1
    policy = str(__import__("pathlib").Path(__file__).resolve().parents[1] / "experiments" / "policies" /
                 "ppo_rovergrid.npz")
    cli = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "evaluate-policy", policy, "--seeds", "train",
                          "--episodes", "1"], capture_output=True, text=True, timeout=300)
    assert cli.returncode == 2 and "--allow-training-seeds" in cli.stderr


def test_the_cli_table_names_the_terrains_it_was_measured_on():
    import subprocess
    import sys

    policy = str(__import__("pathlib").Path(__file__).resolve().parents[1] / "experiments" / "policies" /
                 "ppo_rovergrid.npz")
    cli = subprocess.run([sys.executable, "-m", "terrain_rl.cli", "evaluate-policy", policy, "--seeds", "validation",
                          "--episodes", "1", "--no-progress"], capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0, cli.stderr
    assert "| agent (1 validation episodes) |" in cli.stdout and "held-out" not in cli.stdout
