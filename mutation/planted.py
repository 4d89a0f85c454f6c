"""The planted bugs of issues 10, 12, 13, 14, 15 and 16: each is planted in a copy of the tree; the tests must fail.

These are the hand-made bugs that once survived the suite (five of thirteen did), kept as a standing check
beside the mutation run: a bug a reviewer would plausibly write, in the code that decides what is lethal.
Each names the text it replaces, so a refactor that moves the code makes this script fail loudly until the plant
follows it.

Run: ``python mutation/planted.py`` (part of ``make mutation``). Exits 1 if any plant survives or cannot be placed.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import WORK, copy_tree, environment  # noqa: E402


@dataclass(frozen=True)
class Plant:
    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


FEATURES = ("tests/test_features_reference.py", "tests/test_features_layers.py", "tests/test_features_eigen.py",
            "tests/test_decision.py", "tests/test_costmap.py")
ENVS = ("tests/test_envs_dynamics.py", "tests/test_envs_rover.py")
BINNING = "terrain_rl/features/_binning.py"
EIGEN = "terrain_rl/features/_eigen_kernel.py"
LAYERS = "terrain_rl/features/_layer_kernels.py"
MAPPING = ("tests/test_mapping.py",)
MAP_KERNELS = "terrain_rl/mapping/_kernels.py"
BASIN = ("tests/test_mapping_basin_kernel.py", "tests/test_mapping_basin.py")
#: The basin kernel's surface and its rings' start, from the obstacles' heights to their ring marks.
BASIN_SURFACE = """(np.nan if obstacle[k] else mean[k, 2] if count[k] > 0
                                        else upper[k] if math.isfinite(upper[k]) else np.nan)
    # ring 0: the ground (known or not); ring 1: obstacles beside known ground; ring k: beside ring k - 1. Each
    # ring's cells are listed, so the rings cost O(cells) however thick an obstacle is.
    ring = np.where(obstacle, -1, 0)"""
TILES = ("tests/test_scale_tiles.py",)
GEOTIFF = ("tests/test_export_geotiff.py",)
RECORD = ("tests/test_drivers_record.py",)
SERVICE = ("tests/test_planning_service_hardening.py",)
SCAN_BATCH = "terrain_rl/sim/scan_batch.py"
SCANS = ("tests/test_sim_scan_batch.py",)
CONTEXTUAL = "terrain_rl/classify/contextual.py"
CONTEXT_TESTS = ("tests/test_classify_contextual.py",)
ROUTE = "terrain_rl/envs/route.py"
ROUTE_TESTS = ("tests/test_envs_route.py", "tests/test_envs_v1.py")
SHIELD = "terrain_rl/envs/shield.py"
SHIELD_TESTS = ("tests/test_envs_shield.py",)
RECOVERY = "terrain_rl/envs/recovery.py"
RECOVERY_TESTS = ("tests/test_envs_recovery.py",)

PLANTS = [
    Plant("continuity = rise + drop", LAYERS,
          "continuity[r, c] = max(up, down)", "continuity[r, c] = up + down", FEATURES),
    Plant("continuity skips the diagonals", LAYERS,
          "if (dr == 0 and dc == 0) or cc < 0", "if dr * dc != 0 or (dr == 0 and dc == 0) or cc < 0", FEATURES),
    Plant("linear saliency λ0 − λ2", EIGEN, "out[8, k] = l0 - l1", "out[8, k] = l0 - l2", FEATURES),
    Plant("surface saliency λ0 − λ2", EIGEN, "out[9, k] = l1 - l2", "out[9, k] = l0 - l2", FEATURES),
    Plant("the textbook eigen formula", EIGEN,
          "    return (l0 + q) * scale, (l1 + q) * scale, (l2 + q) * scale, nx, ny, nz",
          "    b0 = 2.0 * math.cos(phi)\n    b2 = 2.0 * math.cos(phi + 2.0 * math.pi / 3.0)\n"
          "    b1 = -b0 - b2\n"
          "    return (q + p * b0) * scale, (q + p * b1) * scale, (q + p * b2) * scale, nx, ny, nz",
          FEATURES),
    Plant("binning rounds instead of flooring", BINNING,
          "        c = int(fc)\n        r = int(fr)\n        k = r * cols + c",
          "        c = min(int(fc + 0.5), cols - 1)\n"
          "        r = min(int(fr + 0.5), rows - 1)\n        k = r * cols + c",
          FEATURES),
    Plant("continuity threshold ≥ instead of >", "terrain_rl/decision.py",
          "steep = continuity > self.continuity_threshold", "steep = continuity >= self.continuity_threshold",
          FEATURES),
    Plant("predict ignores the class priors", "terrain_rl/classify/_gmm_kernels.py",
          "value = loglik[r, c] + log_prior[c]", "value = loglik[r, c]",
          ("tests/test_classify_predict.py", "tests/test_classify_gmm.py")),
    Plant("crash test without the footprint", "terrain_rl/envs/world.py",
          "blocked = distance <= profile.inscribed_radius", "blocked = distance <= 0.0", ENVS),
    Plant("crash check deleted (the dynamics both envs share)", "terrain_rl/envs/dynamics.py",
          "            if blocked[i, cell]:\n                crashed = True",
          "            if False:\n                crashed = True", ENVS),
    Plant("single env's path cost without the cost weight", "terrain_rl/envs/rover_grid.py",
          "self.path_cost += ds * (1.0 + PATH_COST_WEIGHT * mean_cost)", "self.path_cost += ds * (1.0 + mean_cost)",
          ENVS),
    Plant("vector env scans by step count only", "terrain_rl/envs/vector.py",
          "due = ~terminated & ((self.since_steps >= cfg.scan_every) | (self.since_m >= cfg.scan_distance))",
          "due = ~terminated & (self.since_steps >= cfg.scan_every)", ENVS),
    Plant("Nav2 image without the row flip", "terrain_rl/planning/export.py",
          "occ = np.asarray(occupancy, dtype=np.int16)[::-1]", "occ = np.asarray(occupancy, dtype=np.int16)",
          ("tests/test_planning_export.py",)),
    Plant("CRC polynomial slip (0x8005 → 0x8850)", "terrain_rl/drivers/lms2xx_protocol.py",
          "reg ^= 0x8005", "reg ^= 0x8850", ("tests/test_drivers_lms2xx.py",)),
    Plant("the ray walk sweeps the cell it ended in", MAP_KERNELS,
          "skip_last = 1 if hits[i] and t1 >= 1.0 else 0", "skip_last = 0", MAPPING),
    Plant("overhangs fused into the surface", MAP_KERNELS,
          "if rise > max_obstacle_height:", "if rise > max_obstacle_height + 100.0:", MAPPING),
    Plant("the plane step without the plane", LAYERS,
          "residual = min(drop + gcx * dx + gcy * dy, drop + gnx * dx + gny * dy)",
          "residual = drop", MAPPING),
    Plant("merge without the means' cross term", MAP_KERNELS,
          "                    weight = fa * fb / n\n", "                    weight = 0.0\n", MAPPING),
    Plant("the sensed planner drives into undecided ground", "terrain_rl/envs/baselines.py",
          "if self.map == \"sensed\" and self._guarded() and env.sensed is not None and self._enters_unseen(bearing):",
          "if False:", ("tests/test_envs_scan_policy.py",)),
    Plant("the physics rover's wheels are not steered (skid steering)", "terrain_rl/envs/rover_mujoco.py",
          "        d.ctrl[STEER_CTRL:STEER_CTRL + 4] = headings\n", "        d.ctrl[STEER_CTRL:STEER_CTRL + 4] = 0.0\n",
          ("tests/test_envs_rover.py",)),
    Plant("the tyres collide with the chassis they run beside", "terrain_rl/sim/scene.py",
          "        spec.add_exclude(bodyname1=\"rover\", bodyname2=name)", "        pass",
          ("tests/test_envs_rover.py",)),
    Plant("--init-weights trains from a fresh network", "terrain_rl/rl/train.py",
          "        model.policy.load_state_dict(source.state_dict())\n", "        source.state_dict()\n",
          ("tests/test_train_ppo.py",)),
    Plant("a MuJoCo config on the grid's batched env", "terrain_rl/rl/config.py",
          "    if env_id == MUJOCO_ENV_ID and own[\"vec_env\"] != \"subproc\":", "    if False:",
          ("tests/test_train_ppo.py",)),
    Plant("a MuJoCo step holds its command for one control tick", "terrain_rl/envs/rover_mujoco.py",
          "        for _ in range(self.cfg.ticks):\n", "        for _ in range(1):\n", ("tests/test_envs_rover.py",)),
    Plant("a MuJoCo step drives on past the episode's end", "terrain_rl/envs/rover_mujoco.py",
          "            if failed or reached:\n                break\n",
          "            if False:\n                break\n", ("tests/test_envs_rover.py",)),
    Plant("a tyre touching an obstacle is not a collision", "terrain_rl/envs/rover_mujoco.py",
          "rover[a] & ~rover[b] & (~tyre[a] | obstacle[b])", "rover[a] & ~rover[b] & ~tyre[a]",
          ("tests/test_envs_rover.py",)),
    Plant("a policy moved to another env acts at that env's rate", "terrain_rl/rl/config.py",
          "            kwargs.setdefault(\"dt\", self.decision_period())", "            pass",
          ("tests/test_train_ppo.py",)),
    Plant("the planner agent plans to the goal's cell only", "terrain_rl/envs/baselines.py",
          "        tolerance = max(env.cfg.goal_radius - cost_map.grid.resolution / 2.0, 0.0)\n",
          "        tolerance = 0.0\n", ("tests/test_envs_scan_policy.py",)),
    Plant("CRC over the frame without STX", "terrain_rl/drivers/lms2xx_protocol.py",
          "return head + struct.pack(\"<H\", crc16(head))", "return head + struct.pack(\"<H\", crc16(head[1:]))",
          ("tests/test_drivers_lms2xx.py",)),
    # issue 14's defects, planted back
    Plant("a resume appends after the torn bytes", "terrain_rl/drivers/acquisition.py",
          "            handle.truncate(contents.intact_bytes)\n", "            pass\n", RECORD),
    Plant("a new scan overwrites an existing record", "terrain_rl/drivers/acquisition.py",
          "if resume or overwrite or not path.exists():", "if True:", RECORD),
    Plant("saves write the file in place", "terrain_rl/_atomic.py",
          "    with atomic_file(path, \"wb\") as handle:\n        save(handle, **arrays)",
          "    save(str(path), **arrays)", ("tests/test_atomic_writes.py",)),
    Plant("an SB3 .zip is unpickled without --trust-pickle", "terrain_rl/rl/policy.py",
          "    if not trust_pickle:\n        raise InputError(", "    if False:\n        raise InputError(",
          ("tests/test_train_ppo.py",)),
    Plant("a restarted service numbers its maps from 1 again", "terrain_rl/planning/service.py",
          "        self._restore()\n", "", SERVICE),
    Plant("serve starts a thread for every connection", "terrain_rl/planning/http.py",
          "if not self._slots.acquire(blocking=False):", "if not self._slots.acquire(blocking=True):", SERVICE),
    Plant("LAS feet read as metres", "terrain_rl/io.py",
          "return PointCloud(points * scale if not units.is_metres else points, fields, units)",
          "return PointCloud(points, fields, units)", ("tests/test_io_units.py",)),
    # issue 15's survey tiles, GeoTIFF and ROS exports
    Plant("a tile map's neighbour is dropped in the merge", "terrain_rl/mapping/terrain_map.py",
          "    out._fold_cells(b, dr - r0, dc - c0)\n", "", TILES),
    Plant("a tile map that crossed Dask keeps the socket's read-only buffers", "terrain_rl/scale/_dask_wire.py",
          "buffer = bytearray(view) if view.readonly else view", "buffer = view", TILES),
    Plant("a run on Dask leaves its workers pickling tile maps whole", "terrain_rl/scale/tiles.py",
          "    client.register_plugin(TileFramesPlugin())", "    TileFramesPlugin()", TILES),
    Plant("survey points judged by the rover's overhang rule", "terrain_rl/mapping/terrain_map.py",
          "clearance=math.inf, height=math.inf,\n"
          "                                                    max_obstacle_height=math.inf,",
          "clearance=self.rover.clearance, height=self.rover.height,\n"
          "                                                    max_obstacle_height=self.max_obstacle_height,",
          TILES),
    Plant("an unreadable tile is left out silently", "terrain_rl/scale/tiles.py",
          "        if failed and not allow_missing:", "        if False:", TILES),
    Plant("a GeoTIFF laid in metres under a feet CRS", "terrain_rl/planning/export.py",
          '        unit_m = float(crs_meta.get("horizontal_m") or 1.0)', "        unit_m = 1.0", GEOTIFF),
    Plant("a GeoTIFF south up", "terrain_rl/planning/export.py",
          "np.asarray(cost_map[n], dtype=np.float32)[::-1] for n in names",
          "np.asarray(cost_map[n], dtype=np.float32) for n in names", GEOTIFF),
    Plant("a GridMap layer flipped on one axis only", "terrain_rl/planning/ros_export.py",
          "np.asarray(values, dtype=np.float32)[::-1, ::-1]", "np.asarray(values, dtype=np.float32)[::-1]",
          ("tests/test_export_ros.py",)),
    Plant("a servo's tilt offset ignored", "terrain_rl/ros/bags.py",
          "angle = math.radians(float(message.data) * scale + offset_deg)",
          "angle = math.radians(float(message.data) * scale)", ("tests/test_ros_bags.py",)),
    Plant("scans stamped by receive time, not their header", "terrain_rl/ros/bags.py",
          "            stamps.append(_stamp_ns(message, received))", "            stamps.append(int(received))",
          ("tests/test_ros_bags.py",)),
    Plant("a sweep trial trains on the base config", "terrain_rl/scale/sweep.py",
          "    for dotted, value in params.items():\n        _set(keys, dotted, value)\n",
          "    for dotted, value in params.items():\n        pass\n", ("tests/test_scale_sweep.py",)),
    Plant("evaluate --workers keeps one block's perception counts", "terrain_rl/rl/evaluate.py",
          '"perception": [sum(v) for v in zip(*perception, strict=True)] if perception else None}',
          '"perception": perception[0] if perception else None}', ("tests/test_evaluate_workers.py",)),
    Plant("a transform walked backwards is not inverted", "terrain_rl/ros/bags.py",
          "            if backwards:\n                r, t = r.T, -r.T @ t\n", "", ("tests/test_ros_bags.py",)),
    Plant("the ONNX policy's outputs swapped", "terrain_rl/rl/onnx_policy.py",
          "        actions, scores = self.session.run(None, feeds)",
          "        scores, actions = self.session.run(None, feeds)", ("tests/test_rl_onnx.py",)),
    Plant("the MuJoCo scanner cast from a level frame", "terrain_rl/envs/rover_mujoco.py",
          "        pose = Pose.from_matrix(d.xmat[body], d.xpos[body])",
          "        pose = Pose(float(d.xpos[body][0]), float(d.xpos[body][1]), float(d.xpos[body][2]),\n"
          "                    yaw=math.atan2(d.xmat[body][3], d.xmat[body][0]))", ("tests/test_envs_rover.py",)),
    Plant("the physics rover's collisions counted in no column", "terrain_rl/rl/evaluate.py",
          'crash = [r for r in res if r["status"] not in ("goal", "timeout")]',
          'crash = [r for r in res if r["status"] in ("crash", "off_map")]', ("tests/test_evaluate_workers.py",)),
    # issue 13: the exact k-nearest search, the two GMM scoring passes and the lockstep tree walk
    Plant("kNN search skips the last cell of its chord", "terrain_rl/features/_knn.py",
          "_index((qu + reach - lo_u) * inv, nu) + 1):", "_index((qu + reach - lo_u) * inv, nu)):",
          ("tests/test_features_knn.py",)),
    Plant("GMM quadratic forms count each cross term once", "terrain_rl/classify/_gmm_kernels.py",
          "np.where(rows == cols, 1.0, 2.0)", "np.where(rows == cols, 1.0, 1.0)", ("tests/test_classify_predict.py",)),
    Plant("GMM class log-likelihood drops its last component", "terrain_rl/classify/_gmm_kernels.py",
          "        for k in range(class_start[c], class_start[c + 1]):\n"
          "            row = exp_scores[k]",
          "        for k in range(class_start[c], class_start[c + 1] - 1):\n"
          "            row = exp_scores[k]",
          ("tests/test_classify_predict.py",)),
    Plant("boosted lockstep gives the fourth row the third's leaf", "terrain_rl/classify/boosted.py",
          "out[i + 3, c] += leaf_value[n3]", "out[i + 3, c] += leaf_value[n2]", ("tests/test_classify_boosted.py",)),
    Plant("boosted lockstep walks the eighth row from the seventh's offset", "terrain_rl/classify/boosted.py",
          "            o7 = o6 + stride\n", "            o7 = o6\n", ("tests/test_classify_boosted.py",)),
    Plant("a command's output may be its input (the data it is made from overwritten)",
          "terrain_rl/commands/_common.py", "        if same_file(path, source):", "        if False:",
          ("tests/test_cli_bad_files.py",)),
    Plant("scan writes --map over its own range image", "terrain_rl/commands/scan.py",
          "        if same_file(args.map, output):", "        if False:", ("tests/test_cli_bad_files.py",)),
    Plant("export -o site.yaml makes a folder called site.yaml", "terrain_rl/commands/export.py",
          "    return str(output.parent), output.stem\n", "    return args.output, args.name\n",
          ("tests/test_planning_cli.py",)),
    Plant("the physics rover ignores scan_policy='on_demand' (no stop comes)", "terrain_rl/envs/rover_mujoco.py",
          "            self._measure_line()\n            self._sense()\n", "            self._measure_line()\n",
          ("tests/test_envs_scan_policy.py",)),
    Plant("the physics rover's stop scans from a level frame, not the chassis' true pose",
          "terrain_rl/envs/rover_mujoco.py", "return pose is not None and self._stop(pose)",
          "return pose is not None and self._stop()", ("tests/test_envs_scan_policy.py",)),
    Plant("the planner agent guards the physics rover too, waiting for stops that cannot see under its bumper",
          "terrain_rl/envs/baselines.py",
          'return self.env.cfg.scan_policy in ("on_demand", "learned") and self.env.kinematic',
          'return self.env.cfg.scan_policy in ("on_demand", "learned")', ("tests/test_envs_scan_policy.py",)),
    Plant("boosted prediction calls no row empty, so a row without features gets the trees' prior",
          "terrain_rl/classify/boosted.py", "no_value[start + i] = empty", "no_value[start + i] = False",
          ("tests/test_classify_boosted.py",)),
    Plant("a classifier with a geometry drops its slope limit", "terrain_rl/classify/costs.py",
          "lethal = step | np.asarray(tilted).ravel()", "lethal = step", ("tests/test_classify_costs.py",)),
    Plant("the env's named classifier decides without the world map's step and slope limits",
          "terrain_rl/envs/sensing.py", "return default_model(rover, geometry=map_cost_method(rover))",
          "return default_model(rover)", ("tests/test_envs_cost_method.py",)),
    Plant("packing lets a node be reached twice", "terrain_rl/classify/boosted.py",
          " or reached[a] or reached[b] or a == b:", ":", ("tests/test_classify_boosted.py",)),
    Plant("a classifier's decision reads no context around a cell", "terrain_rl/features/cells.py",
          "for sizes in CONTEXT_WINDOWS.values()) // 2", "for sizes in CONTEXT_WINDOWS.values()) // 100",
          ("tests/test_mapping_window.py",)),
    Plant("boosted trees send a value on a split whose missing values go right to the right (x < t, not x ≤ t)",
          "terrain_rl/classify/boosted.py", "flipped = -np.nextafter(threshold, np.inf)", "flipped = -threshold",
          ("tests/test_classify_boosted.py",)),
    Plant("the contextual model's second stage learns from stage 1's in-sample answers, not out of fold",
          CONTEXTUAL, "                    oof[here] = model.predict_proba(FeatureTable(f.values[here], names))",
          "                    oof[here] = self.first_.predict_proba(FeatureTable(f.values[here], names))",
          CONTEXT_TESTS),
    Plant("the context's neighbour means run over the classes, not the neighbours", CONTEXTUAL,
          "out[lo:hi, base:base + c] = around.mean(axis=1)",
          "out[lo:hi, base:base + c] = around.mean(axis=2, keepdims=True)", CONTEXT_TESTS),
    Plant("the context reads each point's own answer k times (no neighbours)", CONTEXTUAL,
          "around = proba[neighbours[lo:hi, :k]]", "around = proba[neighbours[lo:hi, :1]]", CONTEXT_TESTS),
    Plant("a balanced subsample draws the rare class instead of keeping it whole", CONTEXTUAL,
          "quota[k] = min(int(counts[k]), share)", "quota[k] = min(int(counts[k]) // 2, share)", CONTEXT_TESTS),
    Plant("slabs band a cloud along its shorter axis", CONTEXTUAL,
          "axis = int(np.argmax(np.ptp(p[:, :2], axis=0)))", "axis = int(np.argmin(np.ptp(p[:, :2], axis=0)))",
          CONTEXT_TESTS),
    Plant("a contextual model file is loaded without checking its stages fit together", CONTEXTUAL,
          "        if (model.first_.feature_set_ != model.feature_set_ or model.second_.feature_set_ != expected",
          "        if (False and model.second_.feature_set_ != expected", CONTEXT_TESTS),
    # issue 16: the scanner's echo pass, the decision around a scan, the sharded env, terrains on disk, seeds
    Plant("echo pass looks a hit's cell up by (col, row)", "terrain_rl/sim/_echo_kernel.py",
          "return int(row), int(col)", "return int(col), int(row)", ("tests/test_sim_echo.py",)),
    Plant("the decision's reach one cell short of its lethal rules' (the pockets' share dropped)",
          "terrain_rl/mapping/terrain_map.py",
          "return lethal + pocket_cells(self.rover, self.grid.resolution)", "return lethal - 1",
          ("tests/test_mapping_window.py",)),
    Plant("the second stage's reach one cell short (its longest chain: depression, hidden side, pocket)",
          "terrain_rl/mapping/terrain_map.py", "        return HIDDEN_BACK_CELLS + max(self._shadow_radius(),",
          "        return HIDDEN_BACK_CELLS - 1 + max(self._shadow_radius(),", ("tests/test_mapping_window.py",)),
    Plant("pockets that touch the map's edge are filled", MAP_KERNELS,
          "inland = r0 > 0 and c0 > 0 and r1 < rows - 1 and c1 < cols - 1", "inland = r0 >= 0",
          ("tests/test_mapping_pockets.py",)),
    Plant("pockets join across corners (8-connected)", MAP_KERNELS,
          "for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):  # 4-connected",
          "for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):  # 4-connected",
          ("tests/test_mapping_pockets.py",)),
    Plant("a pocket level with its ring is filled", MAP_KERNELS,
          "abs(a - b) <= rise)", "abs(a - b) < 0.0)", ("tests/test_mapping_pockets.py",)),
    Plant("a basin drains only over the map's edge, not into unseen ground", MAP_KERNELS,
          "if not outlet and not math.isfinite(surface[r + dr, c + dc]):", "if False:", BASIN),
    Plant("a basin's flood is 4-connected", MAP_KERNELS,
          "if done[k] or not math.isfinite(h):", "if done[k] or not math.isfinite(h) or (rr != r and cc != c):",
          BASIN),
    Plant("a basin's swept cells are outlets, not walls at the rays' height", MAP_KERNELS,
          "else upper[k] if math.isfinite(upper[k]) else np.nan)", "else np.nan)", BASIN),
    Plant("a basin's obstacles hold water at their own height (a closed room's floor a pit)", MAP_KERNELS,
          BASIN_SURFACE, BASIN_SURFACE.replace("np.nan if obstacle[k] else ", "").replace(
              "np.where(obstacle, -1, 0)", "np.where(obstacle & False, -1, 0)"), BASIN),
    Plant("a basin's obstacles are outlets, as if unknown", MAP_KERNELS,
          "if ring[rr, cc] == current - 1 and h < lowest:", "if ring[rr, cc] == current - 1 and h < -lowest:",
          BASIN),
    Plant("the flood's heap loses its last entry but one", MAP_KERNELS,
          "    if size > 0:\n        levels[k] = last_level", "    if size > 1:\n        levels[k] = last_level",
          BASIN),
    Plant("the flood's heap skips the last right child", MAP_KERNELS,
          "if child + 1 < size and levels[child + 1] < levels[child]:",
          "if child + 2 < size and levels[child + 1] < levels[child]:", BASIN),
    Plant("the inside of a boulder is unknown, a basin's way out", MAP_KERNELS,
          "    while n_candidates:\n", "    while n_candidates and current < 1:\n", BASIN),
    Plant("a basin lethal at a step's depth below its rim", "terrain_rl/mapping/terrain_map.py",
          "(basin > BASIN_DEPTH_FACTOR * self.rover.max_step))", "(basin > self.rover.max_step))", BASIN),
    Plant("a crater closed far from a scan is not decided again", "terrain_rl/mapping/terrain_map.py",
          "        if rows.size:  # a crater", "        if False:  # a crater", BASIN),
    Plant("the statistics put a cell's y mean on its column's corner", MAP_KERNELS,
          "mean_out[k, 1] = (y0 + (k // cols) * resolution) + mean[k, 1]",
          "mean_out[k, 1] = (y0 + (k % cols) * resolution) + mean[k, 1]", MAPPING),
    Plant("a pocket's height is its mean, not its median", MAP_KERNELS,
          "return (part[(n - 1) // 2] + part[n // 2]) / 2.0", "return part.mean()",
          ("tests/test_mapping_pockets.py",)),
    Plant("a plane-less cell's borrowed step ignores its raw drop", "terrain_rl/features/_layer_kernels.py",
          "residual = min(drop + gnx * dx + gny * dy, drop)", "residual = drop + gnx * dx + gny * dy",
          ("tests/test_mapping.py",)),
    Plant("hazards the episode starts beside count as met", "terrain_rl/envs/perception.py",
          "self.met |= (distance <= self.near) & ~self.at_start", "self.met |= distance <= self.near",
          ("tests/test_envs_scan_policy.py",)),
    Plant("the batched env decides with the thresholds whatever cost method it is given", "terrain_rl/envs/vector.py",
          "self.cost_method = resolve_cost_method(self.cfg.cost_method, self.cfg.profile)",
          "self.cost_method = resolve_cost_method(None, self.cfg.profile)", ("tests/test_envs_cost_method.py",)),
    Plant("a config's cost method name goes unchecked", "terrain_rl/envs/base.py",
          "        check_cost_method(self.cost_method)\n", "", ("tests/test_envs_cost_method.py",)),
    Plant("the planner agent never takes the narrow plan", "terrain_rl/envs/baselines.py",
          "if narrow.success and result.length > self.detour_ratio * narrow.length:", "if False:",
          ("tests/test_envs_scan_policy.py",)),
    Plant("the physics rover takes narrow plans", "terrain_rl/envs/baselines.py",
          "DETOUR_RATIO if getattr(env, \"kinematic\", True) else math.inf", "DETOUR_RATIO",
          ("tests/test_envs_scan_policy.py",)),
    Plant("the planner agent ignores its inflation decay", "terrain_rl/envs/baselines.py",
          "                         cost_scaling_factor=self.cost_scaling_factor)", "                         )",
          ("tests/test_envs_scan_policy.py",)),
    Plant("a scan's changed box leaves out its rays", "terrain_rl/mapping/_kernels.py",
          "math.isfinite(far[i, 2])):\n            continue\n        _grow(box, x, y)",
          "math.isfinite(far[i, 2])):\n            continue", ("tests/test_mapping_window.py",)),
    Plant("sharded env returns the new episodes' observations as the final ones", "terrain_rl/envs/shards.py",
          'merged["final_obs"] = _concat([i.get("final_obs", o) for i, o in zip(infos, observations, strict=True)])',
          'merged["final_obs"] = _concat(observations)', ("tests/test_envs_shards.py",)),
    Plant("terrains on disk lose their primitives' rotations", "terrain_rl/sim/terrain_store.py",
          "mat=tuple(mat.tolist())", "mat=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)",
          ("tests/test_sim_terrain_store.py",)),
    Plant("the seeds' bootstrap resamples the pooled episodes", "terrain_rl/rl/seeds.py",
          "draws[r] = stats.trim_mean(np.concatenate([g[rng.integers(0, g.size, g.size)] for g in groups]), 0.25)",
          "pool = np.concatenate(groups)\n        draws[r] = stats.trim_mean(pool[rng.integers(0, pool.size, "
          "pool.size)], 0.25)", ("tests/test_rl_seeds.py",)),
    Plant("radii and nearest-neighbour columns named in the wrong order", "terrain_rl/features/points.py",
          "labels = radius_labels + k_labels", "labels = k_labels + radius_labels",
          ("tests/test_classify_points.py",)),
    Plant("multiscale density read from the nearest-neighbour counts", "terrain_rl/classify/datasets.py",
          "counts = table.neighbors[:, :len(radii)]", "counts = table.neighbors[:, -len(radii):]",
          ("tests/test_classify_context.py",)),
    Plant("a point model's features rebuilt without their nearest-neighbour scales",
          "terrain_rl/classify/labelling.py", "        return make, scales, k\n", "        return make, scales, ()\n",
          ("tests/test_classify_context.py",)),
    Plant("classify keeps nearest-neighbour scales for a feature set without them",
          "terrain_rl/classify/labelling.py",
          "    if k:\n        raise InputError(f\"this model's",
          "    if False:\n        raise InputError(f\"this model's",
          ("tests/test_classify_context.py",)),
    Plant("a smoothed leg may cross cells beside the inflated zone", "terrain_rl/planning/planner.py",
          "self._clear = ndimage.minimum_filter(np.isfinite(self.costs), size=3, mode=\"nearest\")",
          "self._clear = np.isfinite(self.costs)",
          ("tests/test_planning_shortcut.py",)),
    Plant("a smoothed leg is taken whatever it costs", "terrain_rl/planning/_shortcut.py",
          "            if cost <= own * (1.0 + 1e-12):", "            if cost < math.inf:",
          ("tests/test_planning_shortcut.py",)),
    Plant("the boosted trees fit a feature with no training value as it is", "terrain_rl/classify/boosted.py",
          "        if empty.any():\n            fit_X[:, empty] = 0.0",
          "        if False:\n            fit_X[:, empty] = 0.0",
          ("tests/test_classify_boosted.py",)),
    Plant("a rising ray's lowest height over a block read at the block's far side", MAP_KERNELS,
          "if oz + (t if rising else min(t_bx, t_by)) * dz < block_max[br * block_cols + bc]:",
          "if oz + min(t_bx, t_by) * dz < block_max[br * block_cols + bc]:", MAPPING),
    Plant("the walk's block bounds kept after the map's bounds were replaced", "terrain_rl/mapping/terrain_map.py",
          "        if self._blocks_of is not self.upper:", "        if self._blocks is None:", MAPPING),
    Plant("a block's bound recomputed as its lowest cell", MAP_KERNELS,
          "                if v > high:\n                    high = v\n        block_max[b] = high",
          "                if v < -high:\n                    high = -v\n        block_max[b] = -high", MAPPING),
    Plant("the batch turns each ray by the transposed rotation", SCAN_BATCH,
          "dx = rot[0, 0] * ux + rot[0, 1] * uy + rot[0, 2] * uz",
          "dx = rot[0, 0] * ux + rot[1, 0] * uy + rot[2, 0] * uz", SCANS),
    Plant("an interlaced pass draws its jitter for the hits of both passes", SCAN_BATCH,
          "np.count_nonzero(np.isfinite(dist[k, chunk]))", "np.count_nonzero(np.isfinite(dist[k]))", SCANS),
    Plant("a thread starts one item late", SCAN_BATCH,
          "work[k].append((lo - start, hi - start,", "work[k].append((lo - start + 1, hi - start,", SCANS),
    Plant("the dropout threshold's jitter stays on the first hit", "terrain_rl/sim/_error_kernel.py",
          "                k += 1\n", "", ("tests/test_sim_lidar.py",)),
    Plant("the vector env scans every rover on the first one's terrain", "terrain_rl/envs/vector.py",
          "scan([self.worlds[i].terrain for i in sensing]", "scan([self.worlds[sensing[0]].terrain for i in sensing]",
          SCANS),
    Plant("the channels floor the cost level", "terrain_rl/envs/channels.py",
          "out[0, r, c] = np.uint8(np.rint(level * np.float32(FULL)))",
          "out[0, r, c] = np.uint8(math.floor(level * np.float32(FULL)))", ("tests/test_envs_channels.py",)),
    Plant("a lethal cell keeps its method's cost in the sensed map", "terrain_rl/envs/channels.py",
          "            elif p == 0:\n                stored = np.float32(1.0)\n", "", ("tests/test_envs_channels.py",)),
    Plant("a forked child keeps its parent's pool, whose threads it has not", SCAN_BATCH,
          "if self._pool is None or self._pool_pid != os.getpid():", "if self._pool is None:", SCANS),
    Plant("the route's carrot measured from the route's start, not from its point nearest the rover", ROUTE,
          "s = self.along[nearest] + self.lookahead", "s = self.lookahead", ROUTE_TESTS),
    Plant("the carrot's bearing taken with the heading added", ROUTE,
          "bearing = math.atan2(cy - y, cx - x) - yaw", "bearing = math.atan2(cy - y, cx - x) + yaw", ROUTE_TESTS),
    Plant("the route planned for a point, never with the rover's footprint", ROUTE,
          "for inflation in (*self.inflations, None):", "for inflation in (None,):", ROUTE_TESTS),
    Plant("no bare-footprint plan between the margin's and a point's", ROUTE,
          "for margin in (ROUTE_MARGIN, 0.0)]", "for margin in (ROUTE_MARGIN,)]", ROUTE_TESTS),
    Plant("the single env's route not planned again after a stop", "terrain_rl/envs/base.py",
          "        self._scan_requested = False\n        self._replan()\n", "        self._scan_requested = False\n",
          ROUTE_TESTS),
    Plant("the batched env's route not planned again after a stop", "terrain_rl/envs/vector.py",
          "            if self.routes is not None:\n                self.routes[i].plan(",
          "            if False:\n                self.routes[i].plan(", ROUTE_TESTS),
    Plant("the shield sweeps every arc as a straight line", SHIELD,
          "turning = np.abs(w) > STRAIGHT_TURN_RATE", "turning = np.abs(w) < 0", SHIELD_TESTS),
    Plant("the shield checks an arc's end pose only", SHIELD,
          "p = self.all_poses(x, y, yaw).reshape(-1, 1, 2)",
          "p = self.all_poses(x, y, yaw)[:, -1:].repeat(SUBSTEPS, axis=1).reshape(-1, 1, 2)", SHIELD_TESTS),
    Plant("the shield lets no rover inside the margin move, even away", SHIELD,
          "return (nearest >= self.clearance) | (nearest >= now)", "return nearest >= self.clearance", SHIELD_TESTS),
    Plant("the shield prefers a turn on the spot nearer in turn rate to an arc that moves", SHIELD,
          "key=lambda a: (self.arcs[a, 0] == 0.0, abs(self.arcs[a, 1] - w), a))",
          "key=lambda a: (abs(self.arcs[a, 1] - w), a))", SHIELD_TESTS),
    Plant("evaluate's shielded policy drives its arcs unshielded", "terrain_rl/rl/evaluate.py",
          "                    if shield is not None:\n", "                    if False:\n", SHIELD_TESTS),
    Plant("evaluate drives the planners through the shield of an env made with it", "terrain_rl/rl/evaluate.py",
          "    env = policy_env if learned else planner_env\n", "    env = policy_env\n", SHIELD_TESTS),
    Plant("the progress check never fails", RECOVERY,
          "if math.hypot(env.x - x0, env.y - y0) < self.radius:", "if math.hypot(env.x - x0, env.y - y0) < 0.0:",
          RECOVERY_TESTS),
    Plant("the progress check measures from the pose one step back", RECOVERY,
          "x0, y0 = self._poses[0]", "x0, y0 = self._poses[-2]", RECOVERY_TESTS),
    Plant("after a recovery the check goes on with the poses from before it", RECOVERY,
          "            self._poses.clear()  # the policy gets", "            pass  # the policy gets", RECOVERY_TESTS),
    Plant("the recovery's planner takes over with the plan of its last stop", RECOVERY,
          "self.planner.path = None  # planned afresh", "pass  # planned afresh", RECOVERY_TESTS),
    Plant("a reset leaves a recovery running", RECOVERY,
          "        self._left = 0\n        self.driven = 0", "        self.driven = 0", RECOVERY_TESTS),
    Plant("evaluate shields the recovering policy with the shield's own margin", "terrain_rl/rl/evaluate.py",
          "ArcShield.for_env(env, RECOVERY_SHIELD_MARGIN) if agent", "ArcShield.for_env(env) if agent",
          RECOVERY_TESTS),
    Plant("evaluate's recovering policy is never recovered", "terrain_rl/rl/evaluate.py",
          "action = recovery.act(action)", "action = action", RECOVERY_TESTS),
    Plant("evaluate shields the recovering policy before the recovery, the planner's arcs unshielded",
          "terrain_rl/rl/evaluate.py",
          "                    if recovery is not None:\n                        action = recovery.act(action)\n"
          "                    if shield is not None:\n"
          "                        action = shield.filter_env(env, action)\n",
          "                    if shield is not None:\n"
          "                        action = shield.filter_env(env, action)\n"
          "                    if recovery is not None:\n                        action = recovery.act(action)\n",
          RECOVERY_TESTS),
    Plant("the deployed seeds' table shows each mean for its spread", "experiments/deployed_seeds.py",
          "{over[agent][k][1]:.1%}", "{over[agent][k][0]:.1%}", ("tests/test_experiments_deployed_seeds.py",)),
    Plant("the sharded env's workers are made without the shield", "terrain_rl/envs/shards.py",
          "env = make_vector_env(env_id, num_envs, **kwargs)",
          "env = make_vector_env(env_id, num_envs, **{k: v for k, v in kwargs.items() if k != 'shield'})",
          SHIELD_TESTS),
    Plant("the shield accepts an env with no sensed map", SHIELD,
          '    if sensing != "lidar":\n', "    if False:\n", SHIELD_TESTS),
    Plant("an env made with the shield drives its arcs unshielded", "terrain_rl/envs/base.py",
          "            if self.shield is not None:\n                safe = self.shield.filter_env(self, a)",
          "            if False:\n                safe = self.shield.filter_env(self, a)", SHIELD_TESTS),
    Plant("a shielded env's count of shielded steps runs on over its episodes", "terrain_rl/envs/base.py",
          "        self.shielded_steps = 0\n        self._scan_requested = False\n",
          "        self._scan_requested = False\n",
          SHIELD_TESTS),
    Plant("the shielded vector env shields every rover on rover 0's map", "terrain_rl/envs/vector.py",
          "self.shield.filter(arc, m.passable, m.grid, x, y, yaw)",
          "self.shield.filter(arc, self.sensed[0].passable, m.grid, x, y, yaw)", SHIELD_TESTS),
    Plant("the shielded vector env's count of shielded steps runs on over its episodes", "terrain_rl/envs/vector.py",
          "self.steps[i] = self.shielded[i] = 0", "self.steps[i] = 0", SHIELD_TESTS),
    Plant("the on-demand corridor's across-track distance with the sign of the sine flipped",
          "terrain_rl/envs/sensing.py", "abs(-dx * sin + dy * cos)", "abs(dx * sin + dy * cos)",
          ("tests/test_envs_scan_policy.py",)),
    Plant("the on-demand corridor loses the window's last column", "terrain_rl/envs/sensing.py",
          "for c in range(c0, c1):", "for c in range(c0, c1 - 1):", ("tests/test_envs_scan_policy.py",)),
    Plant("the inflation's bounded distance misses the cells exactly at its reach",
          "terrain_rl/planning/inflation.py", "    limit = reach * reach\n", "    limit = reach * reach - 1\n",
          ("tests/test_planning_inflation_float.py",)),
    Plant("the inflation's bounded distance stamps one row short", "terrain_rl/planning/inflation.py",
          "for rr in range(max(r - reach, 0), min(r + reach + 1, rows)):",
          "for rr in range(max(r - reach, 0), min(r + reach, rows)):", ("tests/test_planning_inflation_float.py",)),
    Plant("the sensed map's first stage decided again without its features' margin",
          "terrain_rl/mapping/terrain_map.py",
          "        first = _grow(changed, decided, g.shape)",
          "        first = _grow(changed, decided - FEATURE_REACH_CELLS, g.shape)", ("tests/test_mapping_window.py",)),
    Plant("the hidden rest of an obstacle one row short of its reach", MAP_KERNELS,
          "            for rr in range(max(r - cells, 0), min(r + cells + 1, rows)):",
          "            for rr in range(max(r - cells, 0), min(r + cells, rows)):", MAPPING),
    Plant("the hidden rest grown from unseen lethal cells too", MAP_KERNELS,
          "            if not (seen[r, c] and lethal[r, c]):", "            if not lethal[r, c]:", MAPPING),
    Plant("the planner agent does not plan again when it comes within reach of a tentative lethal call",
          "terrain_rl/envs/baselines.py", "                or near_tentative:", "                or False:",
          ("tests/test_envs_scan_policy.py",)),
    Plant("every weak lethal call is tentative, however near", "terrain_rl/envs/baselines.py",
          "far = np.hypot(xs[cols] - env.x, ys[rows] - env.y) > self.tentative_reach",
          "far = np.hypot(xs[cols] - env.x, ys[rows] - env.y) >= 0", ("tests/test_envs_scan_policy.py",)),
    Plant("tentative lethal calls kept lethal", "terrain_rl/envs/baselines.py",
          "        self._tentative = np.column_stack([xs[cols], ys[rows]])\n"
          "        passable, cost = cost_map.passable.copy(), cost_map.cost.copy()\n"
          "        passable[rows, cols], cost[rows, cols] = 1.0, 1.0\n",
          "        self._tentative = np.column_stack([xs[cols], ys[rows]])\n"
          "        passable, cost = cost_map.passable.copy(), cost_map.cost.copy()\n"
          "        cost[rows, cols] = 1.0\n", ("tests/test_envs_scan_policy.py",)),
    Plant("the exported actor leaves the route out of its observation", "terrain_rl/rl/policy.py",
          "        if route is not None:  # the envs' route hint", "        if False:  # the envs' route hint",
          ("tests/test_rl_onnx.py",)),
    # the sixteenth session: the second-stage rules' kernels against their definitions, and new-user probes
    Plant("the first group found never collects its ring's heights (always a pocket)", MAP_KERNELS,
          "ring_mark = np.full(n, -1, np.int64)", "ring_mark = np.full(n, 0, np.int64)",
          ("tests/test_mapping_pockets.py",)),
    Plant("a depression's diagonals reach as far as its axes", MAP_KERNELS,
          "steps = radius if dr == 0 or dc == 0 else max(1, int(radius / math.sqrt(2.0) + 0.5))",
          "steps = radius", ("tests/test_mapping_rule_kernels.py",)),
    Plant("a shadow's ground is not lowered by the slope the rover climbs", MAP_KERNELS,
          "fall[dr + radius, dc + radius] = math.hypot(dr, dc) * resolution * tan_slope",
          "fall[dr + radius, dc + radius] = 0.0", ("tests/test_mapping_rule_kernels.py",)),
    Plant("a map merged with itself counts its points twice", "terrain_rl/mapping/terrain_map.py",
          "        if other is self:\n", "        if False:\n", MAPPING),
    Plant("terrain-rl map fuses a file given twice", "terrain_rl/commands/map.py",
          "    check_distinct_inputs(args.inputs)\n", "", ("tests/test_mapping_stream_cli.py",)),
    Plant("a misspelt reset option is ignored", "terrain_rl/envs/base.py",
          "    if unknown:\n        raise InputError(f\"unknown reset option",
          "    if False:\n        raise InputError(f\"unknown reset option",
          ("tests/test_envs_rover.py",)),
    Plant("a text cloud's first row with numbers in it is dropped as a header", "terrain_rl/io.py",
          "    if not any(_is_number(v) for v in first):", "    if not all(_is_number(v) for v in first):",
          ("tests/test_io.py",)),
    Plant("train's rate divides the steps asked for", "terrain_rl/rl/train.py",
          "\"steps_per_second\": _finite(trained / seconds", "\"steps_per_second\": _finite(timesteps / seconds",
          ("tests/test_train_ppo.py",)),
]


def check(plant: Plant, copy: Path) -> tuple[str, float]:
    """'caught', 'SURVIVED' or 'NOT PLACED', and the seconds the tests took."""
    target = copy / plant.path
    original = target.read_text()
    if original.count(plant.old) != 1:
        return "NOT PLACED", 0.0
    target.write_text(original.replace(plant.old, plant.new))
    start = time.perf_counter()
    try:
        result = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                                 *plant.tests], cwd=copy, env=environment(copy), capture_output=True, text=True,
                                timeout=900)
    finally:
        target.write_text(original)
    return ("caught" if result.returncode == 1 else
            "SURVIVED" if result.returncode == 0 else f"error {result.returncode}"), time.perf_counter() - start


def main() -> int:
    copy = WORK / "planted"
    copy_tree(copy)
    failures = 0
    print("| planted bug | file | tests | outcome |\n|---|---|---|---|")
    for plant in PLANTS:
        outcome, seconds = check(plant, copy)
        failures += outcome != "caught"
        tests = ", ".join(os.path.basename(t) for t in plant.tests)
        print(f"| {plant.name} | `{plant.path}` | {tests} | {outcome} ({seconds:.0f} s) |", flush=True)
    print(f"\n{len(PLANTS) - failures} of {len(PLANTS)} planted bugs caught")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
