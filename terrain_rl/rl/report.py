"""The evaluation as a Markdown table, and the figures: trajectories on the ground truth, the learning curve."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._atomic import save_figure
from ..errors import InputError
from .config import ENV_ID


def markdown_table(table: dict, episodes: int, seed_set: str = "held-out") -> str:
    """The rows of :func:`terrain_rl.rl.evaluate.summarise` as a Markdown table; ``seed_set`` names the episodes'
    terrains in its header ("held-out", "validation", …)."""
    lines = [f"| agent ({episodes} {seed_set} episodes) | success | crash | timeout | mean path length (m) | "
             "mean path cost | cost / oracle | mean time (s) | decision (ms/step) | scans / m | "
             "hazard recall at decision time | false-lethal |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def rate(value, digits="0%"):
        return "–" if value is None or math.isnan(value) else f"{value:.{digits}}"

    for agent, e in table.items():
        lines.append(f"| {agent} | {e['success_rate']:.0%} | {e['crash_rate']:.0%} | {e['timeout_rate']:.0%} | "
                     f"{e['mean_length']:.2f} | {e['mean_cost']:.2f} | {e.get('cost_vs_oracle', math.nan):.2f} | "
                     f"{e['mean_time_s']:.1f} | {e['decide_ms_per_step']:.2f} | {rate(e.get('scans_per_m'), '2f')} | "
                     f"{rate(e.get('hazard_recall'), '1%')} | {rate(e.get('false_lethal_rate'), '1%')} |")
    return "\n".join(lines) + "\n"


def trajectory_figure(evaluation: dict, path, env_kwargs: dict | None = None) -> None:
    """Ground-truth maps of the recorded episodes with each agent's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    from ..envs import config_class
    from ..envs.world import get_world

    env_id = evaluation.get("env_id", ENV_ID)
    cfg = config_class(env_id).from_kwargs(env_id, {**(env_kwargs or evaluation.get("env_kwargs") or {})})
    episodes = sorted({t["episode"] for t in evaluation["trajectories"]})
    cols = min(3, len(episodes))
    rows = int(math.ceil(len(episodes) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    colors = {"policy": "tab:blue", "policy (stochastic)": "tab:purple", "policy (shielded)": "tab:red",
              "policy (shield + recovery)": "tab:brown",
              "planner (sensed)": "tab:orange",
              "planner (oracle)": "tab:green"}
    for ax, ep in zip(axes.ravel(), episodes, strict=False):
        tr = [t for t in evaluation["trajectories"] if t["episode"] == ep]
        world = get_world(tr[0]["terrain_seed"], **cfg.world_kwargs())
        shade = np.where(world.blocked, 0.55, 1.0 - 0.5 * world.cost)
        shade[world.truth_map.passable == 0] = 0.15
        ax.imshow(shade, origin="lower", extent=world.fine.extent, cmap="gray", vmin=0, vmax=1)
        for t in tr:
            p = np.asarray(t["path"])
            ax.plot(p[:, 0], p[:, 1], color=colors.get(t["agent"], "k"), lw=1.6,
                    label=f"{t['agent']}: {t['status']}")
        ax.plot(*p[0], "o", color="gold", ms=7)
        ax.plot(*tr[0]["goal"], "*", color="tab:red", ms=12)
        ax.set_title(f"terrain {tr[0]['terrain_seed']}, episode {ep}", fontsize=9)
        ax.legend(fontsize=6, loc="lower left")
        ax.set_xlabel("x (m)", fontsize=7)
        ax.set_ylabel("y (m)", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.add_artist(AnchoredSizeBar(ax.transData, 1.0, "1 m", "lower right", pad=0.3, color="black",
                                      frameon=True, size_vertical=0.08, fontproperties={"size": 6}))
    for ax in axes.ravel()[len(episodes):]:
        ax.axis("off")
    fig.suptitle("held-out terrains: hazards black, crash zone grey; start ● goal ★", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def learning_curve_figure(run_dir, path) -> None:
    """Validation success rate and mean reward against timesteps from ``run_dir/evaluations.npz``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    file = Path(run_dir) / "evaluations.npz"
    if not file.is_file():
        raise InputError(f"{file}: no evaluations (the EvalCallback writes it during training)")
    from .._npz import load_npz

    with load_npz(file) as data:
        steps = data["timesteps"]
        reward = data["results"].mean(axis=1)
        success = data["successes"].mean(axis=1) if "successes" in data.files and data["successes"].size else None
    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.plot(steps, reward, color="tab:blue", label="mean return")
    ax.set_xlabel("timesteps")
    ax.set_ylabel("mean return (validation)")
    if success is not None:
        ax2 = ax.twinx()
        ax2.plot(steps, success, color="tab:green", label="success rate")
        ax2.set_ylabel("success rate (validation)")
        ax2.set_ylim(-0.04, 1.04)  # a rate of 0 or 1 stays visible, not under the frame
    ax.set_title("PPO on TerrainRL/RoverGrid-v0 (validation terrains)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
