"""Independent references the tests compare the library against.

Each is written the slow, obvious way, from the definition and not from the library's code: a boolean mask per
cell, ``numpy.cov`` and ``numpy.linalg.eigh`` per cell, and a loop over the eight neighbours. This is how the
paper's Matlab computed the map; ``benchmarks/costmap.py`` times the library against the same functions.
"""

from __future__ import annotations

import numpy as np

#: Vandapel et al. (2004)'s saliencies from the descending eigenvalues λ0 ≥ λ1 ≥ λ2 of a covariance.
SALIENCY_DEFINITIONS = {
    "scatter": lambda lam: lam[2],
    "linear": lambda lam: lam[0] - lam[1],
    "surface": lambda lam: lam[1] - lam[2],
}


def cell_of(points, grid):
    """(row, col) of every point by floor division, the definition of a cell's half-open extent."""
    col = np.floor((points[:, 0] - grid.origin[0]) / grid.resolution)
    row = np.floor((points[:, 1] - grid.origin[1]) / grid.resolution)
    return row, col


def reference_eigen(member: np.ndarray) -> dict[str, float]:
    """Eigen features of one cell's points: eigenvalues, the saliencies, the up-pointing normal and the slope."""
    covariance = np.cov(member.T, bias=True)
    values, vectors = np.linalg.eigh(covariance)  # ascending
    lam = np.maximum(values[::-1], 0.0)
    normal = vectors[:, 0] * (1.0 if vectors[2, 0] >= 0 else -1.0)
    out = {"lambda0": lam[0], "lambda1": lam[1], "lambda2": lam[2],
           "normal_x": normal[0], "normal_y": normal[1], "normal_z": normal[2],
           "slope": float(np.arccos(min(1.0, abs(normal[2]))))}
    out.update({name: float(rule(lam)) for name, rule in SALIENCY_DEFINITIONS.items()})
    return out


def reference_steps(height: np.ndarray) -> dict[str, np.ndarray]:
    """Largest rise, largest fall and largest absolute step to the known 8-neighbours (NaN where none)."""
    rows, cols = height.shape
    out = {name: np.full(height.shape, np.nan) for name in ("continuity", "step_up", "drop")}
    for r in range(rows):
        for c in range(cols):
            if np.isnan(height[r, c]):
                continue
            differences = []
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if (dr or dc) and 0 <= rr < rows and 0 <= cc < cols and not np.isnan(height[rr, cc]):
                        differences.append(height[rr, cc] - height[r, c])
            if differences:
                out["continuity"][r, c] = max(abs(d) for d in differences)
                out["step_up"][r, c] = max(max(differences), 0.0)
                out["drop"][r, c] = max(max(-d for d in differences), 0.0)
    return out


def paper_reference(points: np.ndarray, grid, min_points: int = 5) -> dict[str, np.ndarray]:
    """The paper's three layers as its Matlab computed them: a mask per cell, ``numpy.cov``,
    ``numpy.linalg.eigvalsh`` for the smallest eigenvalue, and the neighbour loop for continuity. This is also the
    reference ``benchmarks/costmap.py`` times the library against, so it does no more work than those layers need.
    """
    rows, cols = grid.shape
    row, col = cell_of(points, grid)
    height = np.full(grid.shape, np.nan)
    roughness = np.full(grid.shape, np.nan)
    for r in range(rows):
        for c in range(cols):
            member = points[(row == r) & (col == c)]
            if len(member) == 0:
                continue
            height[r, c] = member[:, 2].mean()
            if len(member) >= min_points:
                roughness[r, c] = max(np.linalg.eigvalsh(np.cov(member.T, bias=True))[0], 0.0)
    return {"roughness": roughness, "continuity": reference_steps(height)["continuity"],
            "measured_elevation": height}


def reference_features(points: np.ndarray, grid, min_points: int = 5,
                       eigen: bool = True) -> dict[str, np.ndarray]:
    """The per-cell loop: count, mean height, z range, eigen features (≥ ``min_points``), continuity and steps."""
    rows, cols = grid.shape
    row, col = cell_of(points, grid)
    names = ["certainty", "measured_elevation", "z_min", "z_max"]
    if eigen:
        names += ["lambda0", "lambda1", "lambda2", "normal_x", "normal_y", "normal_z", "slope",
                  *SALIENCY_DEFINITIONS]
    out = {name: np.full(grid.shape, np.nan) for name in names}
    out["certainty"][:] = 0.0
    for r in range(rows):
        for c in range(cols):
            member = points[(row == r) & (col == c)]
            if len(member) == 0:
                continue
            out["certainty"][r, c] = len(member)
            out["measured_elevation"][r, c] = member[:, 2].mean()
            out["z_min"][r, c] = member[:, 2].min()
            out["z_max"][r, c] = member[:, 2].max()
            if eigen and len(member) >= min_points:
                for name, value in reference_eigen(member).items():
                    out[name][r, c] = value
    if eigen:
        out["roughness"] = out["lambda2"]
    out.update(reference_steps(out["measured_elevation"]))
    return out
