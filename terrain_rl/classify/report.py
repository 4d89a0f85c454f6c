"""The classifier's evaluation as Markdown tables, a JSON of all numbers, and confusion-matrix figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._atomic import save_figure


def plot_confusion(metrics: dict, names, title: str, path) -> None:
    """Row-normalised confusion matrix (truth rows, prediction columns) as a figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matrix = np.asarray(metrics["confusion"], dtype=float)
    labels = list(names) + ["unknown"] if len(metrics["labels"]) == len(names) + 1 else list(names)
    matrix = matrix[: len(labels), : len(labels)]
    keep = matrix.sum(axis=1) > 0
    keep_cols = keep | (matrix.sum(axis=0) > 0)
    with np.errstate(invalid="ignore"):
        share = matrix / matrix.sum(axis=1, keepdims=True)
    share = share[keep][:, keep_cols]
    rows = [n for n, k in zip(labels, keep, strict=True) if k]
    cols = [n for n, k in zip(labels, keep_cols, strict=True) if k]
    fig, ax = plt.subplots(figsize=(1.1 * len(cols) + 2.2, 0.9 * len(rows) + 1.8))
    image = ax.imshow(share, vmin=0, vmax=1, cmap="Blues")
    for i in range(share.shape[0]):
        for j in range(share.shape[1]):
            if share[i, j] >= 0.005:
                ax.text(j, i, f"{share[i, j]:.2f}", ha="center", va="center", fontsize=8,
                        color="white" if share[i, j] > 0.6 else "black")
    ax.set_xticks(range(len(cols)), cols, rotation=40, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=10)
    fig.colorbar(image, ax=ax, fraction=0.046, pad=0.04, label="share of true class")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def _fmt(value) -> str:
    return f"{value:.3f}" if isinstance(value, float) else str(value)


def _learner(result: dict) -> str:
    """The learner of a LAS row (rows written before the benchmark named one are the saliency GMM's)."""
    return result.get("learner", "SaliencyGMMClassifier")


def markdown_report(synthetic: dict | None, las: list[dict], speed: dict | None = None) -> str:
    """The evaluation as Markdown tables."""
    lines = []
    if synthetic is not None:
        gmm = synthetic["methods"]["SaliencyGMMClassifier"]
        base = synthetic["methods"]["ThresholdBaseline"]
        lines += [
            "### Synthetic benchmark (held-out seeds)",
            "",
            f"Presets {', '.join(synthetic['presets'])}; training seeds {synthetic['train_seeds'][0]}–"
            f"{synthetic['train_seeds'][-1]} ({synthetic['train_cells']} cells), held-out seeds "
            f"{synthetic['test_seeds'][0]}–{synthetic['test_seeds'][-1]} ({synthetic['test_cells']} cells of "
            f"{synthetic['cell_resolution']:g} m); simulated LMS200, two interlaced 180-line images at 0.5°. "
            "Both methods decide on the same cells.",
            "",
            "| class | support | GMM precision | GMM recall | GMM F1 | threshold F1 | GMM hazard recall "
            "| threshold hazard recall |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for i, name in enumerate(synthetic["class_names"]):
            lines.append(
                f"| {name} | {gmm['classes']['support'][i]} | {_fmt(gmm['classes']['precision'][i])} | "
                f"{_fmt(gmm['classes']['recall'][i])} | **{_fmt(gmm['classes']['f1'][i])}** | "
                f"{_fmt(base['classes']['f1'][i])} | {_fmt(gmm['hazard_recall_by_class'][name])} | "
                f"{_fmt(base['hazard_recall_by_class'][name])} |")
        lines += [
            "",
            "| method | macro-F1 (terrain types) | hazard precision | hazard recall | hazard F1 | cells/s |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        learned = [(name, m) for name, m in synthetic["methods"].items() if name != "ThresholdBaseline"]
        for name, m in learned + [("ThresholdBaseline (paper)", base)]:
            lines.append(f"| {name} | {_fmt(m['macro_f1'])} | {_fmt(m['hazard']['precision'])} | "
                         f"{_fmt(m['hazard']['recall'])} | {_fmt(m['hazard']['f1'])} | "
                         f"{m['cells_per_second']:,.0f} |")
        pre = gmm["hazard_before_fuse"]
        lines += ["", f"Hazard truth is the simulator's lethal mask for the K10 rover. Both methods keep every step "
                  f"over 10 cm lethal: the paper's continuity rule marks both cells of each step, the classifier's "
                  f"fuse the upper one (the rock's top, the ditch's brink). The classifier's own call before that "
                  f"fuse: precision {pre['precision']:.3f}, recall {pre['recall']:.3f}, F1 {pre['f1']:.3f}"
                  + "".join(f"; {name}'s: F1 {m['hazard_before_fuse']['f1']:.3f}" for name, m in learned[1:]) + ".",
                  "", f"GMM fit: {gmm['fit_seconds']:.2f} s; components per class {gmm['n_components']}.", ""]
    if las:
        lines += [
            "### Real labelled LAS (per point, train on one file, test on another)",
            "",
            "| train → test | learner (features) | test points | overall accuracy | "
            + " | ".join(f"{n} P / R / F1" for n in las[0]["class_names"]) + " | features (points/s) |",
            "|---|---|---:|---:|" + "---:|" * len(las[0]["class_names"]) + "---:|",
        ]
        for r in las:
            cells = []
            for i, _ in enumerate(r["class_names"]):
                c = r["classes"]
                cells.append(f"{c['precision'][i]:.2f} / {c['recall'][i]:.2f} / {c['f1'][i]:.2f}"
                             if c["support"][i] else "— (absent)")
            learner = f"{_learner(r)} ({r.get('features', 'las')})"
            lines.append(f"| {r['train']} → {r['test']} | {learner} | {r['test_points']} | **{r['accuracy']:.3f}** | "
                         + " | ".join(cells) + f" | {r['test_points_per_second_features']:,} |")
        lines.append("")
    if speed:
        lines += ["### Speed", "", "| measurement | value |", "|---|---:|"]
        lines += [f"| {k} | {v} |" for k, v in speed.items()]
        lines.append("")
    return "\n".join(lines)


def write_report(synthetic: dict | None, las: list[dict], out_md, figure_dir, speed: dict | None = None) -> list:
    """Write the Markdown table, a JSON of all numbers beside it, and the confusion figures; returns paths."""
    out_md = Path(out_md)
    figure_dir = Path(figure_dir)
    out_md.parent.mkdir(parents=True, exist_ok=True)
    figure_dir.mkdir(parents=True, exist_ok=True)
    written = []
    if synthetic is not None:
        for name, tag in (("SaliencyGMMClassifier", "gmm"), ("ThresholdBaseline", "threshold")):
            path = figure_dir / f"confusion_synthetic_{tag}.png"
            plot_confusion(synthetic["methods"][name]["classes"], synthetic["class_names"],
                           f"{name}, synthetic held-out seeds", path)
            written.append(path)
    for r in las:
        # the GMM's figures keep their names; another learner's carry its tag
        tag = "" if _learner(r) == "SaliencyGMMClassifier" else "_boosted"
        path = figure_dir / f"confusion_las_{Path(r['train']).stem}_to_{Path(r['test']).stem}{tag}.png"
        plot_confusion(r["classes"], r["class_names"], f"{r['train']} → {r['test']} ({_learner(r)})", path)
        written.append(path)
    out_md.write_text(markdown_report(synthetic, las, speed))
    written.append(out_md)
    numbers = out_md.with_suffix(".json")
    numbers.write_text(json.dumps({"synthetic": synthetic, "las": las, "speed": speed}, indent=1))
    written.append(numbers)
    return written
