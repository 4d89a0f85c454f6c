"""Figures stay readable: on projected coordinates the axes run from the grid origin (stated in the title)
with no offset text; two- and three-valued layers get a legend, not a colour bar; colour bars are as tall as
their panel on a non-square grid; the trajectory figure has axes and a 1 m scale bar."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_rl.decision import build_costmap
from terrain_rl.plotting import paper_panels


def _map(x0, y0, width=30.0, height=10.0):
    rng = np.random.default_rng(0)
    n = 6000
    points = np.column_stack([x0 + rng.uniform(0, width, n), y0 + rng.uniform(0, height, n),
                              rng.normal(0, 0.01, n)])
    points[:300, 2] += 0.5  # a step somewhere, so both hazard values occur
    return build_costmap(points, resolution=0.5)


def _panels(fig):
    """The 2-D panels (not the 3-D one, not the colour-bar axes), by title."""
    return {ax.get_title(): ax for ax in fig.axes if ax.get_title() and ax.name != "3d"}


def test_projected_coordinates_plot_from_the_origin_named_in_the_title():
    fig = paper_panels(_map(484650.3, 6632000.7))
    fig.canvas.draw()
    assert "x = 484,650 m, y = 6,632,000 m" in fig._suptitle.get_text()
    for ax in _panels(fig).values():
        ticks = [float(t.get_text().replace("−", "-")) for t in ax.get_xticklabels() if t.get_text()]
        assert ticks and max(abs(v) for v in ticks) <= 40  # metres from the origin, not 484650 …
        assert ax.xaxis.get_offset_text().get_text() == "" and ax.yaxis.get_offset_text().get_text() == ""
        assert ax.get_xlabel() == "x − 484,650 (m)"


def test_a_rover_frame_map_keeps_its_own_coordinates():
    fig = paper_panels(_map(-2.0, -3.0, 6.0, 6.0))
    assert "origin" not in (fig._suptitle.get_text() if fig._suptitle else "")
    assert _panels(fig)["Gradient magnitude (Fig 15)"].get_xlabel() == "x (m, forward)"


def test_binary_layers_have_a_legend_and_colour_bars_fit_their_panel():
    cost_map = _map(0.0, 0.0, 30.0, 10.0)  # 3 : 1
    fig = paper_panels(cost_map)
    fig.canvas.draw()
    panels = _panels(fig)
    hazard = panels["Continuity hazards > 10 cm (Fig 16)"]
    legend = [t.get_text() for t in hazard.get_legend().get_texts()]
    assert legend[:2] == ["no hazard", "continuity hazard"]
    bars = [ax for ax in fig.axes if ax not in panels.values() and ax.name != "3d"]
    assert len(bars) == 2  # gradient and cost only
    for bar in bars:
        owner = min(panels.values(), key=lambda ax: abs(ax.get_position().x1 - bar.get_position().x0))
        assert bar.get_position().height == pytest.approx(owner.get_position().height, rel=0.02)


def test_a_world_maps_visibility_and_decision_have_legends():
    cost_map = _map(0.0, 0.0, 8.0, 8.0)
    cost_map.layers["visibility"] = np.where(np.isfinite(cost_map.passable), 2, 0).astype(np.uint8)
    panels = _panels(paper_panels(cost_map, visibility=True))
    assert [t.get_text() for t in panels["Visibility"].get_legend().get_texts()] == [
        "unseen", "swept (passed over)", "seen"]
    assert "lethal" in [t.get_text() for t in panels["Decision"].get_legend().get_texts()]
