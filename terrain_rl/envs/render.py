"""``render_mode="rgb_array"``: the ground truth and the sensed map side by side, with rover, path and goal.

Pure numpy rasterisation (no figure toolkit per frame): north up, 2 px per ground-truth cell.
"""

from __future__ import annotations

import math

import numpy as np

PX = 2  # pixels per fine cell


def _truth_image(world) -> np.ndarray:
    grey = (235 - 150 * world.cost).astype(np.uint8)
    img = np.stack([grey, grey, grey], axis=-1)
    img[world.blocked] = (200, 150, 150)
    lethal = world.truth_map.passable == 0
    img[lethal] = (150, 30, 30)
    return img


def _sensed_image(env) -> np.ndarray:
    world = env.world
    interior = env._sampler.interior(env._padded)
    cost, lethal, unknown = interior[0], interior[1] > 0, interior[2] > 0
    grey = (235 - 150 * (cost / 255.0)).astype(np.uint8)
    img = np.stack([grey, grey, grey], axis=-1)
    img[unknown] = (60, 70, 110)
    img[lethal] = (150, 30, 30)
    k = int(round(world.map_grid.resolution / world.fine.resolution))
    img = np.repeat(np.repeat(img, k, axis=0), k, axis=1)
    out = np.zeros(world.fine.shape + (3,), dtype=np.uint8)
    out[:img.shape[0], :img.shape[1]] = img[:out.shape[0], :out.shape[1]]
    return out


def _to_px(world, x, y, height):
    res = world.fine.resolution
    col = (np.asarray(x) - world.fine.origin[0]) / res * PX
    row = height - 1 - (np.asarray(y) - world.fine.origin[1]) / res * PX
    return row, col


def _disc(img, row, col, radius, color):
    h, w = img.shape[:2]
    r0, r1 = max(int(row - radius), 0), min(int(row + radius) + 1, h)
    c0, c1 = max(int(col - radius), 0), min(int(col + radius) + 1, w)
    if r0 >= r1 or c0 >= c1:
        return
    rr, cc = np.mgrid[r0:r1, c0:c1]
    mask = (rr - row) ** 2 + (cc - col) ** 2 <= radius**2
    img[rr[mask], cc[mask]] = color


def _polyline(img, rows, cols, color):
    h, w = img.shape[:2]
    for (ra, ca), (rb, cb) in zip(zip(rows[:-1], cols[:-1], strict=True), zip(rows[1:], cols[1:], strict=True),
                                  strict=True):
        n = int(max(abs(rb - ra), abs(cb - ca))) + 1
        t = np.linspace(0.0, 1.0, n + 1)
        rr = np.clip(np.rint(ra + t * (rb - ra)).astype(int), 0, h - 1)
        cc = np.clip(np.rint(ca + t * (cb - ca)).astype(int), 0, w - 1)
        img[rr, cc] = color


def draw_panel(world, base: np.ndarray, path, pose, goal) -> np.ndarray:
    img = np.repeat(np.repeat(base[::-1], PX, axis=0), PX, axis=1).copy()
    height = img.shape[0]
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) > 1:
        rows, cols = _to_px(world, path[:, 0], path[:, 1], height)
        _polyline(img, rows, cols, (30, 90, 230))
    gr, gc = _to_px(world, goal[0], goal[1], height)
    _disc(img, gr, gc, 0.5 / world.fine.resolution * PX, (40, 170, 60))
    x, y, yaw = pose
    rr, rc = _to_px(world, x, y, height)
    radius = world.profile.inscribed_radius / world.fine.resolution * PX
    _disc(img, rr, rc, radius, (250, 200, 40))
    hr, hc = _to_px(world, x + 0.6 * math.cos(yaw), y + 0.6 * math.sin(yaw), height)
    _polyline(img, np.array([rr, hr]), np.array([rc, hc]), (0, 0, 0))
    return img


def draw_episode(env) -> np.ndarray:
    """The frame of an env: ground truth (left) and what the rover sensed (right)."""
    world = env.world
    pose = (env.x, env.y, env.yaw)
    left = draw_panel(world, _truth_image(world), env.path, pose, env.goal)
    right = draw_panel(world, _sensed_image(env), env.path, pose, env.goal)
    gap = np.full((left.shape[0], 4, 3), 255, dtype=np.uint8)
    return np.concatenate([left, gap, right], axis=1)
