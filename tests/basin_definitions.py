"""The basin's definitions in plain Python, the references of the basin kernel's and the map's tests."""

import math

import numpy as np


def spill_levels_by_definition(surface):
    """The least, over 8-connected paths of known cells to an outlet (a known cell on the edge or beside a NaN),
    of the highest surface on the path: relaxed until nothing changes, in plain Python."""
    rows, cols = surface.shape
    known = np.isfinite(surface)
    level = np.full(surface.shape, math.inf)
    for r in range(rows):
        for c in range(cols):
            if not known[r, c]:
                continue
            beside = [(r + a, c + b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
            if r in (0, rows - 1) or c in (0, cols - 1) or any(not known[x, y] for x, y in beside):
                level[r, c] = surface[r, c]
    changed = True
    while changed:
        changed = False
        for r in range(rows):
            for c in range(cols):
                if not known[r, c]:
                    continue
                for a in (-1, 0, 1):
                    for b in (-1, 0, 1):
                        x, y = r + a, c + b
                        if 0 <= x < rows and 0 <= y < cols and known[x, y]:
                            through = max(surface[r, c], level[x, y])
                            if through < level[r, c]:
                                level[r, c] = through
                                changed = True
    level[~known] = np.nan
    return level


def depth_with_obstacles(surface, seen, obstacle, inside_unknown=False):
    """The basin by its definition with obstacles: each stands at the lowest known non-obstacle height beside it,
    one with none at the lowest of the obstacles beside it that stand somewhere, ring by ring inward (or, with
    ``inside_unknown``, is unknown), one that never stands anywhere is unknown; an obstacle has no depth."""
    rows, cols = surface.shape
    lowered = np.where(obstacle, np.nan, surface)
    placed = ~obstacle
    while True:
        ring = {}
        for r, c in zip(*np.nonzero(~placed), strict=True):
            beside = [lowered[rr, cc] for rr in range(max(r - 1, 0), min(r + 2, rows))
                      for cc in range(max(c - 1, 0), min(c + 2, cols))
                      if placed[rr, cc] and np.isfinite(lowered[rr, cc])]
            if beside:
                ring[r, c] = min(beside)
        if not ring:
            break
        for (r, c), h in ring.items():
            lowered[r, c], placed[r, c] = h, True
        if inside_unknown:
            break
    level = spill_levels_by_definition(lowered)
    return np.where(seen & ~obstacle, level - lowered, np.where(seen, 0.0, np.nan))
