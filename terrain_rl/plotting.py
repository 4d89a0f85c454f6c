"""Figures: the paper's four cost-map panels (its Figs 14–17) and map overlays.

matplotlib runs with the non-interactive Agg backend, so figures render on machines with no display.
"""

from __future__ import annotations

import matplotlib

from ._atomic import save_figure

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .costmap import CostMap  # noqa: E402


def _imshow(ax, cost_map: CostMap, values, title: str, cmap: str, label: str, **kwargs):
    masked = np.ma.masked_invalid(values)
    image = ax.imshow(masked, origin="lower", extent=cost_map.grid.extent, cmap=cmap, interpolation="nearest",
                      **kwargs)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")
    ax.set_facecolor("#bbbbbb")  # unknown cells
    cbar = plt.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
    cbar.set_label(label)
    return image


def paper_panels(cost_map: CostMap, path=None, title: str | None = None, *, visibility: bool = False):
    """The paper's four panels: discretised terrain, gradient magnitude, continuity hazards, roughness cost.

    Grey is unknown. Needs the feature layers ``elevation``, ``gradient`` and ``continuity`` (a map of
    :func:`~terrain_rl.decision.build_costmap` has them). With ``visibility`` (a world map's, which has the
    layer) two more: what the rays saw (unseen, swept, seen) and the decision (passable, lethal, unknown).
    Returns the matplotlib Figure; writes it to ``path`` when given.
    """
    cost_map.require("elevation", "gradient", "continuity", purpose="the paper's panels")
    if visibility:
        cost_map.require("visibility", purpose="the visibility panel")
    cols = 3 if visibility else 2
    fig = plt.figure(figsize=(6 * cols, 10))
    ax3d = fig.add_subplot(2, cols, 1, projection="3d")
    x, y = cost_map.grid.cell_centers()
    xx, yy = np.meshgrid(x, y)
    z = cost_map["elevation"].astype(float)
    ax3d.plot_surface(xx, yy, np.ma.masked_invalid(z), cmap="terrain", linewidth=0, antialiased=False,
                      rcount=min(100, z.shape[0]), ccount=min(100, z.shape[1]))
    ax3d.set_title("Discretised terrain (Fig 14)", fontsize=10)
    ax3d.set_xlabel("x (m)")
    ax3d.set_ylabel("y (m)")
    ax3d.set_zlabel("z (m)")
    _imshow(fig.add_subplot(2, cols, 2), cost_map, cost_map["gradient"], "Gradient magnitude (Fig 15)", "gray",
            "|∇h| (m/m)", vmin=0, vmax=max(float(np.nanpercentile(cost_map["gradient"], 99)), 1e-6)
            if np.isfinite(cost_map["gradient"]).any() else 1.0)
    threshold = cost_map.metadata.get("method", {}).get("continuity_threshold", 0.10)
    hazard = np.where(np.isfinite(cost_map["continuity"]), cost_map["continuity"] > threshold, np.nan)
    _imshow(fig.add_subplot(2, cols, cols + 1), cost_map, hazard,
            f"Continuity hazards > {threshold * 100:g} cm (Fig 16)", "Reds", "impassable", vmin=0, vmax=1)
    _imshow(fig.add_subplot(2, cols, cols + 2), cost_map, cost_map["cost"], "Roughness cost (Fig 17)", "viridis",
            "cost (0 free … 1 lethal)", vmin=0, vmax=1)
    if visibility:
        _imshow(fig.add_subplot(2, cols, 3), cost_map, cost_map["visibility"],
                "Visibility: 0 unseen, 1 swept, 2 seen", "cividis", "visibility", vmin=0, vmax=2)
        _imshow(fig.add_subplot(2, cols, 6), cost_map, cost_map.passable, "Passable (1) or lethal (0)", "RdYlGn",
                "passable", vmin=0, vmax=1)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path, dpi=110)
        plt.close(fig)
    return fig


def path_figure(cost_map: CostMap, result, path, *, start=None, goal=None, title: str | None = None):
    """A planned path over the cost map: cost colours, lethal in red, unknown grey. ``result`` is a
    :class:`~terrain_rl.planning.planner.PlanResult`."""
    cost = np.where(cost_map.lethal, np.nan, cost_map.cost)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.set_facecolor("0.6")
    shown = ax.imshow(cost, origin="lower", extent=cost_map.grid.extent, cmap="viridis", vmin=0, vmax=1,
                      interpolation="nearest")
    lethal = np.where(cost_map.lethal, 1.0, np.nan)
    ax.imshow(lethal, origin="lower", extent=cost_map.grid.extent, cmap="Reds", vmin=0, vmax=1.2,
              interpolation="nearest")
    if result.success:
        ax.plot(result.path[:, 0], result.path[:, 1], color="white", lw=2, label=f"path {result.length:.2f} m")
        start = result.path[0] if start is None else start
        goal = result.path[-1] if goal is None else goal
    if start is not None:
        ax.plot(*start, "o", color="cyan", label="start")
    if goal is not None:
        ax.plot(*goal, "*", color="magenta", ms=12, label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    status = "plan" if result.success else f"no plan: {result.status.value}"
    ax.set_title(f"{title + ': ' if title else ''}{status} (red lethal, grey unknown)", fontsize=10)
    fig.colorbar(shown, ax=ax, label="cost", shrink=0.8)
    ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def class_map_figure(cost_map: CostMap, path, title: str | None = None):
    """The per-cell terrain class (the ``class`` layer of a classifier's cost map) with a legend."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from .classes import CLASS_NAMES

    cost_map.require("class", purpose="a class map")
    colours = ["#c8e6a0", "#e0c068", "#8b5a2b", "#3050c0", "#d07030", "#2e8b57", "#c02090", "#bbbbbb"]
    classes = cost_map["class"].astype(float)
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.set_facecolor("#bbbbbb")
    ax.imshow(np.ma.masked_invalid(classes), origin="lower", extent=cost_map.grid.extent,
              cmap=ListedColormap(colours), vmin=-0.5, vmax=len(colours) - 0.5, interpolation="nearest")
    present = sorted({int(v) for v in np.unique(classes[np.isfinite(classes)])})
    ax.legend(handles=[Patch(color=colours[i], label=CLASS_NAMES[i]) for i in present], loc="upper left",
              fontsize=8, framealpha=0.8)
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")
    ax.set_title(title or "terrain classes", fontsize=10)
    save_figure(fig, path, dpi=120, bbox_inches="tight")
    plt.close(fig)
