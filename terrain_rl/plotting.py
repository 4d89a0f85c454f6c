"""Figures: the paper's four cost-map panels (its Figs 14–17) and map overlays.

matplotlib runs with the non-interactive Agg backend, so figures render on machines with no display.
"""

from __future__ import annotations

import math

import matplotlib

from ._atomic import save_figure

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .costmap import CostMap  # noqa: E402

#: Beyond this distance from 0 (m) a grid is in projected coordinates (UTM, state plane): figures then plot
#: relative to the grid's origin, whose world coordinates the title states, so tick labels stay readable.
PROJECTED_BEYOND_M = 10_000.0
UNKNOWN_GREY = "#bbbbbb"


class Frame:
    """How a grid's world coordinates appear on a figure: as they are (a rover's frame), or relative to the
    grid's origin (projected coordinates, where "484650 484700 …" would run together)."""

    def __init__(self, grid):
        x0, x1, y0, y1 = grid.extent
        far = max(abs(x0), abs(x1), abs(y0), abs(y1))
        self.relative = far >= PROJECTED_BEYOND_M
        self.dx, self.dy = (math.floor(grid.origin[0]), math.floor(grid.origin[1])) if self.relative else (0, 0)
        self.extent = (x0 - self.dx, x1 - self.dx, y0 - self.dy, y1 - self.dy)

    def labels(self, ax, rover_frame: bool = True) -> None:
        if self.relative:
            ax.set_xlabel(f"x − {self.dx:,} (m)")
            ax.set_ylabel(f"y − {self.dy:,} (m)")
        else:
            ax.set_xlabel("x (m, forward)" if rover_frame else "x (m)")
            ax.set_ylabel("y (m, left)" if rover_frame else "y (m)")
        ax.ticklabel_format(useOffset=False, style="plain")

    def title(self, text: str | None) -> str | None:
        if not self.relative:
            return text
        origin = f"axes from the grid origin x = {self.dx:,} m, y = {self.dy:,} m"
        return f"{text}\n{origin}" if text else origin


def _colorbar(ax, image, label: str):
    """A colour bar as tall as its panel, whatever the grid's aspect (fraction= sizes it by the figure)."""
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    cax = make_axes_locatable(ax).append_axes("right", size="4%", pad=0.06)
    ax.figure.colorbar(image, cax=cax).set_label(label)


def _imshow(ax, cost_map: CostMap, values, title: str, cmap: str, label: str, frame: Frame | None = None,
            **kwargs):
    frame = frame or Frame(cost_map.grid)
    masked = np.ma.masked_invalid(values)
    image = ax.imshow(masked, origin="lower", extent=frame.extent, cmap=cmap, interpolation="nearest", **kwargs)
    ax.set_title(title, fontsize=10)
    frame.labels(ax)
    ax.set_facecolor(UNKNOWN_GREY)  # unknown cells
    _colorbar(ax, image, label)
    return image


def _categories(ax, cost_map: CostMap, values, title: str, categories, frame: Frame | None = None):
    """A layer of a few values (hazard or not, unseen / swept / seen) with a legend rather than a colour bar.
    ``categories``: [(value, name, colour)]; NaN shows as unknown (grey)."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    frame = frame or Frame(cost_map.grid)
    levels = [value for value, _, _ in categories]
    colours = ListedColormap([colour for _, _, colour in categories])
    bounds = [levels[0] - 0.5] + [value + 0.5 for value in levels]
    ax.imshow(np.ma.masked_invalid(values), origin="lower", extent=frame.extent, cmap=colours,
              norm=BoundaryNorm(bounds, colours.N), interpolation="nearest")
    ax.set_title(title, fontsize=10)
    frame.labels(ax)
    ax.set_facecolor(UNKNOWN_GREY)
    handles = [Patch(color=colour, label=name) for _, name, colour in categories]
    if not np.isfinite(values).all():
        handles.append(Patch(color=UNKNOWN_GREY, label="unknown"))
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.85)


def paper_panels(cost_map: CostMap, path=None, title: str | None = None, *, visibility: bool = False):
    """The paper's four panels: discretised terrain, gradient magnitude, continuity hazards, roughness cost.

    Grey is unknown. Needs the feature layers ``elevation``, ``gradient`` and ``continuity`` (a map of
    :func:`~terrain_rl.decision.build_costmap` has them). With ``visibility`` (a world map's, which has the
    layer) two more: what the rays saw (unseen, swept, seen) and the decision (passable, lethal, unknown).
    On projected coordinates the axes run from the grid's origin, which the title states. Returns the
    matplotlib Figure; writes it to ``path`` when given.
    """
    cost_map.require("elevation", "gradient", "continuity", purpose="the paper's panels")
    if visibility:
        cost_map.require("visibility", purpose="the visibility panel")
    frame = Frame(cost_map.grid)
    cols = 3 if visibility else 2
    fig = plt.figure(figsize=(6 * cols, 10))
    ax3d = fig.add_subplot(2, cols, 1, projection="3d")
    x, y = cost_map.grid.cell_centers()
    xx, yy = np.meshgrid(x - frame.dx, y - frame.dy)
    z = cost_map["elevation"].astype(float)
    ax3d.plot_surface(xx, yy, np.ma.masked_invalid(z), cmap="terrain", linewidth=0, antialiased=False,
                      rcount=min(100, z.shape[0]), ccount=min(100, z.shape[1]))
    ax3d.set_title("Discretised terrain (Fig 14)", fontsize=10)
    frame.labels(ax3d, rover_frame=False)
    ax3d.set_zlabel("z (m)")
    gradient = cost_map["gradient"]
    top = max(float(np.nanpercentile(gradient, 99)), 1e-6) if np.isfinite(gradient).any() else 1.0
    _imshow(fig.add_subplot(2, cols, 2), cost_map, gradient, "Gradient magnitude (Fig 15)", "gray", "|∇h| (m/m)",
            frame, vmin=0, vmax=top)
    threshold = cost_map.metadata.get("method", {}).get("continuity_threshold", 0.10)
    hazard = np.where(np.isfinite(cost_map["continuity"]), cost_map["continuity"] > threshold, np.nan)
    _categories(fig.add_subplot(2, cols, cols + 1), cost_map, hazard,
                f"Continuity hazards > {threshold * 100:g} cm (Fig 16)",
                [(0, "no hazard", "#fdf0e6"), (1, "continuity hazard", "#b2182b")], frame)
    _imshow(fig.add_subplot(2, cols, cols + 2), cost_map, cost_map["cost"], "Roughness cost (Fig 17)", "viridis",
            "cost (0 free … 1 lethal)", frame, vmin=0, vmax=1)
    if visibility:
        _categories(fig.add_subplot(2, cols, 3), cost_map, cost_map["visibility"], "Visibility",
                    [(0, "unseen", "#2b2b2b"), (1, "swept (passed over)", "#8fa8c8"), (2, "seen", "#f2e394")],
                    frame)
        _categories(fig.add_subplot(2, cols, 6), cost_map, cost_map.passable, "Decision",
                    [(0, "lethal", "#c0392b"), (1, "passable", "#4caf50")], frame)
    fig.suptitle(frame.title(title) or "", fontsize=11)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path, dpi=110)
        plt.close(fig)
    return fig


def path_figure(cost_map: CostMap, result, path, *, start=None, goal=None, title: str | None = None):
    """A planned path over the cost map: cost colours, lethal in red, unknown grey. ``result`` is a
    :class:`~terrain_rl.planning.planner.PlanResult`."""
    frame = Frame(cost_map.grid)
    shift = np.array([frame.dx, frame.dy], dtype=float)
    cost = np.where(cost_map.lethal, np.nan, cost_map.cost)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.set_facecolor("0.6")
    shown = ax.imshow(cost, origin="lower", extent=frame.extent, cmap="viridis", vmin=0, vmax=1,
                      interpolation="nearest")
    lethal = np.where(cost_map.lethal, 1.0, np.nan)
    ax.imshow(lethal, origin="lower", extent=frame.extent, cmap="Reds", vmin=0, vmax=1.2, interpolation="nearest")
    if result.success:
        ax.plot(result.path[:, 0] - shift[0], result.path[:, 1] - shift[1], color="white", lw=2,
                label=f"path {result.length:.2f} m")
        start = result.path[0] if start is None else start
        goal = result.path[-1] if goal is None else goal
    if start is not None:
        ax.plot(*(np.asarray(start, dtype=float) - shift), "o", color="cyan", label="start")
    if goal is not None:
        ax.plot(*(np.asarray(goal, dtype=float) - shift), "*", color="magenta", ms=12, label="goal")
    frame.labels(ax, rover_frame=False)
    status = "plan" if result.success else f"no plan: {result.status.value}"
    ax.set_title(frame.title(f"{title + ': ' if title else ''}{status} (red lethal, grey unknown)"), fontsize=10)
    _colorbar(ax, shown, "cost")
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
    frame = Frame(cost_map.grid)
    classes = cost_map["class"].astype(float)
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.set_facecolor(UNKNOWN_GREY)
    ax.imshow(np.ma.masked_invalid(classes), origin="lower", extent=frame.extent,
              cmap=ListedColormap(colours), vmin=-0.5, vmax=len(colours) - 0.5, interpolation="nearest")
    present = sorted({int(v) for v in np.unique(classes[np.isfinite(classes)])})
    ax.legend(handles=[Patch(color=colours[i], label=CLASS_NAMES[i]) for i in present], loc="upper left",
              fontsize=8, framealpha=0.8)
    frame.labels(ax)
    ax.set_title(frame.title(title or "terrain classes"), fontsize=10)
    save_figure(fig, path, dpi=120, bbox_inches="tight")
    plt.close(fig)
