"""The batched LIDAR: many rovers' scans in one pass are the images SimulatedLidar takes one after another, to the
bit, whatever the threads, plans and terrains; bad input is refused before anything is cast."""

import numpy as np
import pytest

from terrain_rl.envs import RoverGridVectorEnv
from terrain_rl.errors import InputError
from terrain_rl.rangeimage import Pose, ScanPlan
from terrain_rl.sim.lidar import LidarErrorModel, SimulatedLidar
from terrain_rl.sim.presets import generate_terrain
from terrain_rl.sim.scan_batch import ScanBatch

ENV_PLAN = ScanPlan(lines=30, tilt_start_deg=-40.0, tilt_end_deg=-5.0, fov_deg=100.0, resolution_deg=1.0)


@pytest.fixture(scope="module")
def terrains():
    # every primitive shape (field: spheres, capsules, cylinders; office: boxes too) and a bare heightfield
    return [generate_terrain(2, size_m=12.0, resolution=0.1, preset=preset) for preset in ("lunar", "field", "office")]


POSES = [(0.3, -0.2, 0.4), (1.0, 2.0, -2.0), Pose(0.1, 0.2, 0.5, roll=0.05, pitch=-0.1, yaw=1.0),
         (-1.5, 0.5, 0.2, 3.0)]


def _one_by_one(terrains, poses, plan, seed, errors=None):
    rng = np.random.default_rng(seed)
    return [SimulatedLidar(t, pose=p, errors=errors, seed=rng).scan(plan) for t, p in zip(terrains, poses, strict=True)]


def _assert_same(batch, reference, exact=True):
    """Equal images; ``exact=False`` for unquantised ranges, whose world rays may differ in the last bit."""
    assert len(batch) == len(reference)
    for k, (got, want) in enumerate(zip(batch, reference, strict=True)):
        if exact:
            np.testing.assert_array_equal(got.ranges, want.ranges, err_msg=f"rover {k}")
        else:
            np.testing.assert_allclose(got.ranges, want.ranges, rtol=0, atol=1e-12, err_msg=f"rover {k}")
        np.testing.assert_array_equal(got.reasons, want.reasons, err_msg=f"rover {k}")
        np.testing.assert_array_equal(got.labels, want.labels, err_msg=f"rover {k}")
        np.testing.assert_array_equal(got.tilt_angles, want.tilt_angles)
        np.testing.assert_array_equal(got.timestamps, want.timestamps)
        assert got.pose == want.pose and got.mount == want.mount and got.meta == want.meta


@pytest.mark.parametrize("plan", [ENV_PLAN, ScanPlan(lines=20, interlaced=True)], ids=["env plan", "interlaced"])
def test_a_batch_of_rovers_is_simulated_lidar_scan_by_scan_to_the_bit(terrains, plan):
    rovers = [terrains[k % 3] for k in range(len(POSES))]
    batch = ScanBatch(plan).scan(rovers, POSES, np.random.default_rng(11))
    _assert_same(batch, _one_by_one(rovers, POSES, plan, 11))
    # the scans saw things: ground, primitives, dropouts and open sky all occur
    reasons = np.concatenate([image.reasons.ravel() for image in batch])
    assert {0, 1} <= set(np.unique(reasons).tolist())
    assert (np.concatenate([image.labels.ravel() for image in batch]) > 1).any()


def test_the_error_model_options_are_those_of_simulated_lidar(terrains):
    for errors in (LidarErrorModel.exact(), LidarErrorModel(threshold_jitter=0.0), LidarErrorModel(max_range=4.0),
                   LidarErrorModel(noise_sigma=0.02, dropouts=False)):
        plan = ScanPlan(lines=12, tilt_start_deg=-40, tilt_end_deg=-5, units="cm")
        batch = ScanBatch(plan, errors=errors).scan(terrains, POSES[:3], np.random.default_rng(5))
        _assert_same(batch, _one_by_one(terrains, POSES[:3], plan, 5, errors), exact=errors.quantize)


def test_threads_and_per_rover_generators_change_nothing(terrains):
    rovers = [terrains[k % 3] for k in range(7)]
    poses = [(0.4 * k - 1.0, 0.3 - 0.2 * k, 0.9 * k) for k in range(7)]
    one = ScanBatch(ENV_PLAN, threads=1).scan(rovers, poses, [np.random.default_rng(k) for k in range(7)])
    three = ScanBatch(ENV_PLAN, threads=3).scan(rovers, poses, [np.random.default_rng(k) for k in range(7)])
    _assert_same(three, one)
    # a rover's own generator gives its own scan wherever it stands in the batch
    alone = ScanBatch(ENV_PLAN).scan([rovers[4]], [poses[4]], [np.random.default_rng(4)])
    _assert_same(alone, one[4:5])


def test_the_vector_env_casts_a_steps_stops_together_as_it_would_one_by_one():
    kwargs = dict(terrain_seeds=[0, 1, 2], max_steps=50)
    batched, single = RoverGridVectorEnv(5, **kwargs), RoverGridVectorEnv(5, **kwargs)
    batched.reset(seed=3)
    single.reset(seed=3)
    rovers = [0, 2, 3, 4]
    batched._scan_many(rovers)
    for i in rovers:
        single._scan_many([i])
    np.testing.assert_array_equal(batched.packed, single.packed)
    np.testing.assert_array_equal(batched.scans, single.scans)
    assert (batched.scans[rovers] == 2).all() and batched.scans[1] == 1


def test_bad_batches_are_refused_before_anything_is_cast(terrains):
    batch = ScanBatch(ENV_PLAN)
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match="one pose per terrain"):
        batch.scan(terrains, POSES[:2], rng)
    with pytest.raises(InputError, match="rover 1: ScanBatch scans a Terrain"):
        batch.scan([terrains[0], "lunar"], POSES[:2], rng)
    with pytest.raises(InputError, match="outside the terrain"):
        batch.scan(terrains[:2], [(0.0, 0.0, 0.0), (40.0, 0.0, 0.0)], rng)
    with pytest.raises(InputError, match="one per rover"):
        batch.scan(terrains[:2], POSES[:2], [rng])
    with pytest.raises(InputError, match="threads"):
        ScanBatch(ENV_PLAN, threads=0)
    with pytest.raises(InputError, match="ScanPlan"):
        ScanBatch("env plan")
    assert batch.scan([], [], rng) == []


def _scan_in_child(batch, terrains, queue):
    images = batch.scan(terrains * 2, POSES[:3] * 2, np.random.default_rng(1))
    queue.put([image.ranges for image in images])


def test_a_forked_child_scans_on_threads_of_its_own(terrains):
    import multiprocessing

    batch = ScanBatch(ENV_PLAN, threads=2)
    # six scans: enough lines for both threads, so the parent's pool now holds two
    here = batch.scan(terrains * 2, POSES[:3] * 2, np.random.default_rng(1))
    assert batch._pool is not None
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_scan_in_child, args=(batch, terrains, queue), daemon=True)
    child.start()
    try:
        ranges = queue.get(timeout=120)  # read before join: a child exits only once its queue is drained
    except Exception:  # noqa: BLE001  (queue.Empty: no answer within the time)
        ranges = None
    child.join(timeout=30)
    if child.is_alive():
        child.kill()
    assert ranges is not None, "the forked child's scan never finished: it waited on the parent's threads"
    assert child.exitcode == 0
    for got, want in zip(ranges, here, strict=True):
        np.testing.assert_array_equal(got, want.ranges)
