"""The envs' sensed world map, the on-demand stops, the planner that never enters undecided ground, and the
perception metric."""

import math

import numpy as np
import pytest

from terrain_rl.envs import RoverGridEnv, RoverGridVectorEnv
from terrain_rl.envs.baselines import PlannerAgent
from terrain_rl.envs.perception import PerceptionTracker, truth_lethal_on_map_grid
from terrain_rl.envs.sensing import ENV_SCAN_PLAN, NEAR_SCAN_PLAN, SensedMap
from terrain_rl.envs.world import POLICY_HELDOUT_SEEDS, build_world
from terrain_rl.errors import InputError
from terrain_rl.mapping import TerrainMap
from terrain_rl.sim.lidar import SimulatedLidar


def corridor_undecided(passable, grid, x, y, yaw, start, end, half_width):
    """Undecided cells whose centres lie in the rectangle [start, end] ahead × ±half_width (test's own geometry)."""
    xs, ys = grid.cell_centers()
    cx, cy = np.meshgrid(xs, ys)
    along = (cx - x) * math.cos(yaw) + (cy - y) * math.sin(yaw)
    across = (cy - y) * math.cos(yaw) - (cx - x) * math.sin(yaw)
    inside = (along >= start) & (along <= end) & (np.abs(across) <= half_width)
    return int(np.count_nonzero(inside & ~np.isfinite(passable)))


def test_the_sensed_map_fuses_every_scan_instead_of_letting_the_newest_win():
    world = build_world(4, size_m=10.0)
    x, y = world.fine.cell_to_world(*world.free_cells[len(world.free_cells) // 2])
    poses = [(float(x), float(y), 0.0), (float(x) + 0.6, float(y), 0.2)]
    sensed = SensedMap(world, rng=np.random.default_rng(7))
    for pose in poses:
        sensed.scan(*pose)
    rng = np.random.default_rng(7)  # the same scans, fused by hand into a TerrainMap
    images = [SimulatedLidar(world.terrain, pose=pose, seed=rng).scan(ENV_SCAN_PLAN) for pose in poses]
    fused = TerrainMap(world.map_grid, world.profile)
    singles = []
    for image in images:
        fused.integrate_image(image)
        alone = TerrainMap(world.map_grid, world.profile)
        alone.integrate_image(image)
        singles.append(alone.count)
    np.testing.assert_array_equal(sensed.terrain_map.count, fused.count)
    np.testing.assert_array_equal(sensed.terrain_map.count, singles[0] + singles[1])
    assert np.any((singles[0] > 0) & (singles[1] > 0))  # cells both saw hold both scans' points
    np.testing.assert_array_equal(np.nan_to_num(sensed.passable, nan=-1),
                                  np.nan_to_num(fused.cost_map(sensed.method).passable, nan=-1))
    assert sensed.scans == 2


def test_the_undecided_ground_ahead_is_counted_as_the_corridors_geometry_says_at_any_pose_and_edge():
    world = build_world(4, size_m=10.0)
    sensed = SensedMap(world, rng=np.random.default_rng(0))
    rng = np.random.default_rng(11)
    sensed.passable[:] = np.where(rng.random(sensed.passable.shape) < 0.4, np.nan, 1.0)
    sensed.passable[rng.random(sensed.passable.shape) < 0.1] = np.inf  # not finite: undecided too
    g = sensed.grid
    counts = []
    for _ in range(300):
        # poses inside the map and up to 2 m past its edges, so the corridor is clipped on every side
        x = g.origin[0] + rng.uniform(-2.0, g.cols * g.resolution + 2.0)
        y = g.origin[1] + rng.uniform(-2.0, g.rows * g.resolution + 2.0)
        yaw, start = rng.uniform(-4.0, 4.0), rng.uniform(0.0, 0.8)
        end, half = start + rng.uniform(0.1, 2.5), rng.uniform(0.05, 0.8)
        expected = corridor_undecided(sensed.passable, g, x, y, yaw, start, end, half)
        assert sensed.unknown_ahead(x, y, yaw, start, end, half) == expected
        counts.append(expected)
    assert min(counts) == 0 and max(counts) > 20  # empty corridors and full ones were both met


@pytest.mark.parametrize("batched", [False, True], ids=["single", "vector"])
def test_on_demand_stops_when_the_ground_ahead_is_undecided_and_only_then(batched):
    kwargs = dict(terrain_seeds=[0, 1, 2], scan_policy="on_demand", max_steps=60)
    env = RoverGridVectorEnv(num_envs=1, **kwargs) if batched else RoverGridEnv(**kwargs)
    env.reset(seed=3)
    rng = np.random.default_rng(4)
    p = env.cfg.profile if not batched else env.cfg.profile
    last_stop = None
    scans_before = 1
    stood = turned = rescans = 0
    for step in range(150):
        if step % 10 < 3:
            action = np.array([-1.0, 0.0], np.float32)  # stand still
        else:
            action = np.array([rng.uniform(0.0, 1.0), rng.uniform(-1.0, 1.0)], np.float32)
        _, _, terminated, truncated, info = env.step(action[None] if batched else action)
        done = bool(np.ravel(terminated)[0] or np.ravel(truncated)[0])
        if done:
            env.reset(seed=step)
            scans_before, last_stop = 1, None
            continue
        scans = int(np.ravel(info["scans"])[0])
        if batched:
            x, y, yaw, sensed = float(env.x[0]), float(env.y[0]), float(env.yaw[0]), env.sensed[0]
        else:
            x, y, yaw, sensed = env.x, env.y, env.yaw, env.sensed
        last_stop = last_stop or (x, y, yaw)
        moved = math.hypot(x - last_stop[0], y - last_stop[1]) >= 0.05 or \
            abs(math.remainder(yaw - last_stop[2], 2 * math.pi)) >= 0.15
        if scans > scans_before:
            rescans += 1
            assert moved, f"step {step}: a stop without moving or turning since the last"
            last_stop = (x, y, yaw)
        else:
            undecided = corridor_undecided(sensed.passable, sensed.grid, x, y, yaw, p.length / 2,
                                           p.length / 2 + env.cfg.lookahead, p.width / 2)
            assert not (moved and undecided), f"step {step}: {undecided} undecided cells ahead and no stop"
            stood += not moved
            turned += moved
        scans_before = scans
    assert rescans >= 5 and stood >= 5 and turned >= 5  # every branch was exercised


def test_the_sensed_planner_never_drives_into_undecided_ground():
    # one stop only (at the start): past the ground that stop decided, the planner must hold, not drive on
    seeds = list(POLICY_HELDOUT_SEEDS)
    env = RoverGridEnv(terrain_seeds=seeds, scan_every=1000, scan_distance=1000.0, max_steps=40,
                       scan_plan=NEAR_SCAN_PLAN)
    agent = PlannerAgent(env, "sensed", guard=True)
    p = env.cfg.profile
    moved, held = [], []
    for episode in range(4):
        env.reset(seed=episode, options={"terrain_seed": seeds[episode]})
        # facing the goal, so that the one stop sees the way it may set off on
        start, goal = (env.x, env.y), env.goal
        heading = math.atan2(goal[1] - start[1], goal[0] - start[0])
        obs, _ = env.reset(seed=episode, options={"terrain_seed": seeds[episode], "start": (*start, heading),
                                                  "goal": goal})
        agent.reset()
        xs, ys = env.sensed.grid.cell_centers()
        cx, cy = np.meshgrid(xs, ys)
        moved.append(0.0)
        while True:
            before = env.sensed.passable.copy()
            x0, y0, yaw0 = env.x, env.y, env.yaw
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            moved[-1] += math.hypot(env.x - x0, env.y - y0)
            along = (cx - x0) * math.cos(yaw0) + (cy - y0) * math.sin(yaw0)
            # cells ahead of the bumper that came within the crash radius of the centre (2 cm inside both lines)
            entered = (np.hypot(cx - env.x, cy - env.y) <= p.inscribed_radius - 0.02) & \
                (along >= p.length / 2 + 0.02)
            assert not np.any(entered & np.isnan(before)), f"episode {episode}, step {info['steps']}: drove " \
                "into undecided cells"
            if terminated or truncated:
                break
        assert info["scans"] == 1
        held.append(agent.held)
    # it drove over the ground it had seen (a guard that always holds would not), and held where it had not
    assert sum(moved) > 1.0 and min(held) > 0, (moved, held)


def test_hazard_recall_counts_a_hazard_only_if_it_was_marked_before_the_rover_came_close():
    world = build_world(5, size_m=10.0)
    sensed = SensedMap(world, rng=np.random.default_rng(0))
    truth = truth_lethal_on_map_grid(world)
    rows, cols = np.nonzero(truth)
    target = (rows[0], cols[0])
    hx, hy = (float(v) for v in world.map_grid.cell_to_world(*target))
    radius = world.profile.inscribed_radius
    tracker = PerceptionTracker(world, sensed)
    # far (3 m) and unmarked; then marked at 1.2 m from the footprint: in time
    tracker.update(hx + 3.0 + radius, hy)
    sensed.passable[target] = 0.0
    tracker.update(hx + 1.2 + radius, hy)
    tracker.update(hx + 0.2 + radius, hy)
    late = PerceptionTracker(world, SensedMap(world, rng=np.random.default_rng(0)))
    late.update(hx + 3.0 + radius, hy)
    late.update(hx + 0.8 + radius, hy)  # already within 1 m when first marked: too late
    late.sensed.passable[target] = 0.0
    late.update(hx + 0.5 + radius, hy)
    late.update(hx + 1.3 + radius, hy)  # backing off afterwards does not make it in time
    on_time, too_late = tracker.counts(), late.counts()
    assert on_time.hazards_met >= 1 and too_late.hazards_met >= 1
    index = list(zip(rows.tolist(), cols.tolist(), strict=True)).index(target)
    assert tracker.marked[index] and tracker.met[index]
    assert late.met[index] and not late.marked[index]
    assert on_time.hazards_marked_in_time == 1 and too_late.hazards_marked_in_time == 0
    # false-lethal: seen cells free in the truth that the map marks lethal
    free = np.argwhere(~truth)[:4]
    sensed.passable[free[:, 0], free[:, 1]] = [0.0, 0.0, 1.0, 1.0]
    sensed.visibility[free[:, 0], free[:, 1]] = 2
    counts = tracker.counts()
    assert (counts.seen_free, counts.seen_free_marked_lethal) == (4, 2) and counts.false_lethal_rate == 0.5
    sensed.visibility[free[0, 0], free[0, 1]] = 1  # a lethal guess about a swept cell is not a misreading
    counts = tracker.counts()
    assert (counts.seen_free, counts.seen_free_marked_lethal) == (3, 1)


def test_a_hazard_the_episode_starts_beside_is_counted_apart_not_as_met():
    world = build_world(5, size_m=10.0)
    truth = truth_lethal_on_map_grid(world)
    rows, cols = np.nonzero(truth)
    target = (rows[0], cols[0])
    hx, hy = (float(v) for v in world.map_grid.cell_to_world(*target))
    radius = world.profile.inscribed_radius
    index = list(zip(rows.tolist(), cols.tolist(), strict=True)).index(target)
    for start in (0.5, 1.4):  # inside decide, and between decide and near
        tracker = PerceptionTracker(world, SensedMap(world, rng=np.random.default_rng(0)))
        tracker.update(hx + start + radius, hy)
        tracker.update(hx + 0.2 + radius, hy)  # and the rover drives right up to it
        counts = tracker.counts()
        assert tracker.at_start[index] and not tracker.met[index], start
        assert counts.hazards_at_start >= 1 and counts.hazards_at_start == int(tracker.at_start.sum())
    # 1.6 m away at the start is beyond near: driving up to it unmarked is a miss
    tracker = PerceptionTracker(world, SensedMap(world, rng=np.random.default_rng(0)))
    tracker.update(hx + 1.6 + radius, hy)
    tracker.update(hx + 0.2 + radius, hy)
    assert tracker.met[index] and not tracker.at_start[index] and not tracker.marked[index]


def test_a_bad_scan_policy_is_refused_with_the_choices():
    with pytest.raises(InputError, match="scan_policy must be one of"):
        RoverGridEnv(scan_policy="always")


def test_a_false_lethal_cell_beside_the_start_does_not_send_the_planner_through_lethal_ground():
    seeds = list(POLICY_HELDOUT_SEEDS)
    env = RoverGridEnv(terrain_seeds=seeds, scan_policy="on_demand")
    obs, _ = env.reset(seed=3, options={"terrain_seed": seeds[3]})
    agent = PlannerAgent(env, "sensed")
    grid = env.sensed.grid
    x, y, yaw = env.x, env.y, env.yaw
    cos, sin = math.cos(yaw), math.sin(yaw)
    xs, ys = grid.cell_centers()
    cx, cy = np.meshgrid(xs, ys)
    along, across = (cx - x) * cos + (cy - y) * sin, (cy - y) * cos - (cx - x) * sin
    # a wall 1.5 m ahead with a 2.4 m gap to the left, and a lethal cell 0.5 m beside the rover: inside the
    # inflated radius, so no inflated plan leaves the start
    wall = (np.abs(along - 1.5) < 0.13) & (np.abs(across) < 4.0) & ~((across > 0.3) & (across < 2.7))
    beside = (np.abs(along) < 0.13) & (np.abs(across + 0.5) < 0.13)
    env.sensed.passable[wall | beside] = 0.0
    env.sensed.cost[wall | beside] = 1.0
    env.sensed.passable[np.isnan(env.sensed.passable)] = 1.0  # the rest decided free, so only these cells matter
    env.sensed.cost[np.isnan(env.sensed.cost)] = 0.0
    env.goal = (x + 3.0 * cos, y + 3.0 * sin)
    agent.reset()
    agent.act(obs)
    path = np.asarray(agent.path)
    assert len(path) > 2
    # the path passes the wall through its gap with the inflated clearance (the no-inflation fallback grazes it)
    clearance = np.hypot(path[:, None, 0] - cx[wall][None], path[:, None, 1] - cy[wall][None]).min()
    assert clearance >= env.cfg.profile.inscribed_radius + agent.margin - grid.resolution / 2


def _facing_the_centre(seed=3):
    """An on-demand env reset on a held-out terrain, and the frame of a heading from the rover toward the map's
    centre (so that a goal ahead lies on the map): (env, obs, x, y, cos, sin, cell x, cell y, along, across)."""
    seeds = list(POLICY_HELDOUT_SEEDS)
    env = RoverGridEnv(terrain_seeds=seeds, scan_policy="on_demand")
    obs, _ = env.reset(seed=seed, options={"terrain_seed": seeds[seed]})
    x, y = env.x, env.y
    heading = math.atan2(-y, -x)
    cos, sin = math.cos(heading), math.sin(heading)
    cx, cy = np.meshgrid(*env.sensed.grid.cell_centers())
    along, across = (cx - x) * cos + (cy - y) * sin, (cy - y) * cos - (cx - x) * sin
    return env, obs, x, y, cos, sin, cx, cy, along, across


def test_a_faster_inflation_decay_lets_the_planner_pass_an_obstacle_closer_and_never_inside_its_crash_radius():
    clearances = {}
    for factor in (5.0, 20.0):
        env, obs, x, y, cos, sin, cx, cy, along, across = _facing_the_centre()
        agent = PlannerAgent(env, "sensed", cost_scaling_factor=factor)
        grid = env.sensed.grid
        # a block 2 m ahead, its edge 0.4 m left of the straight line to the goal 4 m ahead: the path must bend
        # right around it, and how wide it swings is the inflation's decay
        block = (np.abs(along - 2.0) < 0.4) & (across > -0.4) & (across < 1.5)
        env.sensed.passable[:] = 1.0
        env.sensed.cost[:] = 0.0
        env.sensed.passable[block] = 0.0
        env.sensed.cost[block] = 1.0
        env.goal = (x + 4.0 * cos, y + 4.0 * sin)
        agent.reset()
        agent.act(obs)
        path = np.asarray(agent.path)
        clearances[factor] = np.hypot(path[:, None, 0] - cx[block][None], path[:, None, 1] - cy[block][None]).min()
        assert clearances[factor] >= env.cfg.profile.inscribed_radius + agent.margin - grid.resolution / 2
    assert clearances[20.0] < clearances[5.0], clearances


def test_the_planner_takes_a_gap_a_little_wider_than_the_rover_rather_than_walk_around_the_wall():
    env, obs, x, y, cos, sin, cx, cy, along, across = _facing_the_centre()
    grid = env.sensed.grid
    radius = env.cfg.profile.inscribed_radius

    def plan(gap, wall_half_length, **kwargs):
        # a wall 1.5 m ahead across the way to a goal 3 m ahead, with a gap of `gap` m around the straight line
        wall = (np.abs(along - 1.5) < 0.13) & (np.abs(across) < wall_half_length) & (np.abs(across) > gap / 2)
        env.sensed.passable[:] = 1.0
        env.sensed.cost[:] = 0.0
        env.sensed.passable[wall] = 0.0
        env.sensed.cost[wall] = 1.0
        env.goal = (x + 3.0 * cos, y + 3.0 * sin)
        agent = PlannerAgent(env, "sensed", **kwargs)
        agent.act(obs)
        path = np.asarray(agent.path)
        clearance = np.hypot(path[:, None, 0] - cx[wall][None], path[:, None, 1] - cy[wall][None]).min()
        length = np.hypot(*np.diff(np.vstack([[x, y], path]), axis=0).T).sum()
        return agent, clearance, length

    # a 1.1 m gap: too narrow for the margin's 0.6 m radius, wide enough for the narrow margin's 0.5 m
    agent, clearance, length = plan(1.1, 3.5)
    assert length < 3.6, length  # through the gap, not around a wall 7 m long
    assert clearance >= radius + agent.narrow_margin - grid.resolution / 2
    _, _, around = plan(1.1, 3.5, detour_ratio=math.inf)  # never narrower: the walk around the wall
    assert around > 1.3 * length, (around, length)
    # a gap as wide as the margin wants is taken with the margin's clearance
    agent, clearance, length = plan(1.6, 3.5)
    assert clearance >= radius + agent.margin - grid.resolution / 2 and length < 3.6


def test_a_weak_lethal_call_far_off_is_planned_through_until_the_rover_comes_within_reach():
    env, obs, x, y, cos, sin, cx, cy, along, across = _facing_the_centre()
    count = env.sensed.terrain_map.count.reshape(cx.shape)
    # a wall 3 m ahead across the way to a goal 5 m ahead, 7 m long: around it is a long walk
    wall = (np.abs(along - 3.0) < 0.13) & (np.abs(across) < 3.5)
    env.sensed.passable[:] = 1.0
    env.sensed.cost[:] = 0.0
    env.sensed.passable[wall] = 0.0
    env.sensed.cost[wall] = 1.0
    env.goal = (x + 5.0 * cos, y + 5.0 * sin)

    def crossings(path):
        a = (np.asarray(path)[:, 0] - x) * cos + (np.asarray(path)[:, 1] - y) * sin
        b = (np.asarray(path)[:, 1] - y) * cos - (np.asarray(path)[:, 0] - x) * sin
        return bool(np.any((np.abs(a - 3.0) < 0.3) & (np.abs(b) < 3.0)))

    def plan(points, **kwargs):
        count[:] = 20
        count[wall] = points
        agent = PlannerAgent(env, "sensed", **kwargs)
        agent.act(obs)
        return agent

    weak = plan(3)
    assert crossings(weak.path) and len(weak._tentative) == int(wall.sum())  # through the weak call, 3 m off
    assert not crossings(plan(12).path)  # a call on enough points for a plane is a wall
    assert not crossings(plan(3, tentative_points=0).path)  # turned off
    assert not crossings(plan(3, tentative_reach=5.0).path)  # all of the wall lies within this reach
    # driving up to it: once within the reach the agent plans again, and the weak calls within it are a wall
    env.x, env.y = x + 1.9 * cos, y + 1.9 * sin
    weak.act(obs)
    near = wall & (np.hypot(cx - env.x, cy - env.y) <= weak.tentative_reach)
    assert near.sum() >= 5 and len(weak._tentative) == int((wall & ~near).sum())
    path = np.asarray(weak.path)
    gap = np.hypot(path[:, None, 0] - cx[near][None], path[:, None, 1] - cy[near][None]).min()
    assert gap >= env.cfg.profile.inscribed_radius
    with pytest.raises(InputError, match="tentative_points"):
        PlannerAgent(env, "sensed", tentative_points=-1)
    with pytest.raises(InputError, match="tentative_reach"):
        PlannerAgent(env, "sensed", tentative_reach=float("nan"))


def test_the_physics_rover_never_takes_a_narrow_plan_and_the_grid_rover_does():
    import gymnasium as gym

    from terrain_rl.envs.baselines import DETOUR_RATIO

    physics = gym.make("TerrainRL/RoverMujoco-v0").unwrapped
    grid = RoverGridEnv(terrain_seeds=[3])
    assert not physics.kinematic and grid.kinematic
    assert PlannerAgent(physics, "oracle").detour_ratio == math.inf
    assert PlannerAgent(grid, "sensed").detour_ratio == DETOUR_RATIO
    assert PlannerAgent(physics, "oracle", detour_ratio=2.0).detour_ratio == 2.0  # a caller may still ask for it


def test_a_goal_beside_a_rock_is_planned_to_from_its_free_side_with_the_rovers_clearance():
    env, obs, x, y, cos, sin, cx, cy, along, across = _facing_the_centre()
    radius = env.cfg.profile.inscribed_radius
    goal = (x + 3.0 * cos, y + 3.0 * sin)
    # a rock whose nearest cell centre lies 0.37 m beyond the goal: within the rover's radius of the goal
    rock = (along > 3.2) & (along < 3.9) & (np.abs(across) < 0.5)
    env.sensed.passable[:] = 1.0
    env.sensed.cost[:] = 0.0
    env.sensed.passable[rock] = 0.0
    env.sensed.cost[rock] = 1.0
    env.goal = goal
    agent = PlannerAgent(env, "sensed")
    agent.act(obs)
    path = np.asarray(agent.path)
    assert len(path) > 2
    clearance = np.hypot(path[:, None, 0] - cx[rock][None], path[:, None, 1] - cy[rock][None]).min()
    assert clearance >= radius  # the plans to the goal itself (no margin, or a point robot) come within 0.36 m
    assert math.hypot(path[-1][0] - goal[0], path[-1][1] - goal[1]) <= env.cfg.goal_radius


def test_with_no_plan_the_rover_fits_the_turning_fallback_turns_on_the_spot_and_the_point_one_drives():
    actions = {}
    for fallback in ("point", "turn"):
        env, obs, x, y, cos, sin, cx, cy, along, across = _facing_the_centre()
        env.cfg.action_type = "arcs"
        # the rover walled in by lethal ground 1 m around it, a gap 0.4 m wide straight ahead
        ring = (np.abs(np.hypot(cx - x, cy - y) - 1.0) < 0.15) & ~((along > 0) & (np.abs(across) < 0.2))
        env.sensed.passable[:] = 1.0
        env.sensed.cost[:] = 0.0
        env.sensed.passable[ring] = 0.0
        env.sensed.cost[ring] = 1.0
        env.goal = (x + 3.0 * cos, y + 3.0 * sin)
        env.yaw = math.atan2(sin, cos)
        agent = PlannerAgent(env, "sensed", fallback=fallback, guard=False)
        actions[fallback] = int(agent.act(obs))
        turns = {len(env.arcs) - 1, len(env.arcs) - 2}
        assert (actions[fallback] in turns) == (fallback == "turn"), actions
    with pytest.raises(InputError, match="fallback"):
        PlannerAgent(env, "sensed", fallback="reverse")


def test_the_physics_rover_stops_on_demand_from_its_chassis_true_pose_and_on_the_schedule_never():
    import gymnasium as gym

    from terrain_rl.rangeimage import Pose

    for policy in ("on_demand", "schedule"):
        env = gym.make("TerrainRL/RoverMujoco-v0", terrain_seeds=[3], scan_policy=policy).unwrapped
        env.reset(seed=5)
        stops = []
        scan = env.sensed.scan

        def spy(x, y, yaw, *, pose=None, scan=scan, stops=stops):
            stops.append(pose)
            return scan(x, y, yaw, pose=pose)

        env.sensed.scan = spy
        for _ in range(100):  # one tick a step: a stop's pose is the chassis' at the end of the step
            before = len(stops)
            _, _, terminated, truncated, _ = env.step(np.array([0.6, 0.3], np.float32))
            if len(stops) > before:
                d = env.scene.data
                body = env.scene.ids["body"]
                chassis = Pose.from_matrix(d.xmat[body], d.xpos[body])
                fields = ("x", "y", "z", "roll", "pitch", "yaw")
                assert stops[-1] is not None
                np.testing.assert_allclose([getattr(stops[-1], f) for f in fields],
                                           [getattr(chassis, f) for f in fields], rtol=0, atol=1e-12)
                assert abs(stops[-1].roll) + abs(stops[-1].pitch) > 0  # not a level frame
            if terminated or truncated:
                break
        if policy == "schedule":
            assert stops == []  # the nodding lines are its only scans after the first
        else:
            assert len(stops) >= 3, "no stop while the rover drove into ground the first scan had not decided"


def test_the_physics_planner_with_stops_on_demand_is_not_guarded_and_reaches_its_goal():
    """The physics rover's scanner rides at the chassis' front face: a stop sees nothing just ahead of the bumper,
    so a guard waiting for a stop to decide that ground turns back and forth until the time runs out (validation
    episode 3 of the MuJoCo env at 0.5 s, as measured); unguarded, the stops on demand take it to the goal."""
    import gymnasium as gym

    env = gym.make("TerrainRL/RoverMujoco-v0", terrain_seeds="validation", scan_policy="on_demand", dt=0.5).unwrapped
    grid = RoverGridEnv(terrain_seeds=[3], scan_policy="on_demand")
    assert PlannerAgent(grid, "sensed")._guarded() and not PlannerAgent(env, "sensed")._guarded()
    outcomes = {}
    for guard in (None, True):
        env.reset(seed=3)
        agent = PlannerAgent(env, "sensed", guard=guard)
        while True:
            _, _, terminated, truncated, _ = env.step(agent.act())
            if terminated or truncated:
                break
        outcomes[guard] = env.status
    assert outcomes == {None: "goal", True: "timeout"}, outcomes
