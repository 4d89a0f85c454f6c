"""The paper's Figure 7: the smallest PCA eigenvalue (latent value) of a patch against its known surface variance.

10,000 simulated terrain patches, each a 0.2 m × 0.2 m bin (the 100 × 100 grid over 20 m) of 20 points (the
paper's "about 20 points per bin") whose heights have a known variance σ² drawn uniformly from 1e-6 to
1e-4 m² (1 mm to 1 cm roughness).
The paper could only test level patches; a second set is tilted by up to 30° to show what it argued: the z
variance stops measuring roughness on a slope, λmin does not.

Run: ``python experiments/fig7_latent_vs_variance.py [--out docs/figures]``. Prints Pearson r and the fitted
slope, writes the figure, and replaces the generated block ``fig7`` of docs/results/fig7.md (the table and the
command line as it was run; text outside the markers is kept).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from terrain_rl.features import eigvalsh3  # noqa: E402
from terrain_rl.results import require_markers, write_generated  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "fig7.md"
PATCHES = 10_000
POINTS_PER_PATCH = 20
PATCH_SIZE = 0.2


def simulate(seed: int, tilted: bool):
    """Covariances of PATCHES patches and their true surface variances."""
    rng = np.random.default_rng(seed)
    variance = rng.uniform(1e-6, 1e-4, PATCHES)
    xy = rng.uniform(0, PATCH_SIZE, (PATCHES, POINTS_PER_PATCH, 2))
    z = rng.standard_normal((PATCHES, POINTS_PER_PATCH)) * np.sqrt(variance)[:, None]
    local = np.concatenate([xy, z[..., None]], axis=-1)
    if tilted:
        # Roughness is measured along the surface normal; tilt the patch about a random horizontal axis.
        angle = np.radians(rng.uniform(0, 30, PATCHES))
        heading = rng.uniform(0, 2 * np.pi, PATCHES)
        axis = np.stack([np.cos(heading), np.sin(heading), np.zeros(PATCHES)], axis=-1)
        k = np.zeros((PATCHES, 3, 3))
        k[:, 0, 2], k[:, 1, 2] = axis[:, 1], -axis[:, 0]
        k[:, 2, 0], k[:, 2, 1] = -axis[:, 1], axis[:, 0]
        eye = np.eye(3)[None]
        rot = eye + np.sin(angle)[:, None, None] * k + (1 - np.cos(angle))[:, None, None] * (k @ k)
        local = local @ rot.transpose(0, 2, 1)
    centred = local - local.mean(axis=1, keepdims=True)
    cov = centred.transpose(0, 2, 1) @ centred / POINTS_PER_PATCH
    return cov, variance


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs/figures", help="figure folder, relative to the repository root")
    parser.add_argument("--seed", type=int, default=7)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    require_markers(RESULTS, "fig7")

    rows = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, tilted in zip(axes, (False, True), strict=True):
        cov, variance = simulate(args.seed + tilted, tilted)
        latent = eigvalsh3(cov)[:, 2]
        z_variance = cov[:, 2, 2]
        r, _ = stats.pearsonr(variance, latent)
        fit = stats.linregress(variance, latent)
        r_z, _ = stats.pearsonr(variance, z_variance)
        label = "tilted 0–30°" if tilted else "level (the paper's test)"
        rows.append((label, r, fit.slope, fit.intercept, r_z))
        ax.scatter(variance * 1e4, latent * 1e4, s=2, alpha=0.35, label="λmin (roughness metric)")
        if tilted:
            ax.scatter(variance * 1e4, z_variance * 1e4, s=2, alpha=0.25, color="tab:red", label="variance of z")
        grid = np.linspace(0, variance.max(), 50)
        ax.plot(grid * 1e4, (fit.intercept + fit.slope * grid) * 1e4, "k-", lw=1,
                label=f"fit: slope {fit.slope:.3f}, r = {r:.4f}")
        ax.set_xlabel("known surface variance σ² (cm²)")
        ax.set_ylabel("latent value (cm²)")
        ax.set_title(f"{PATCHES:,} patches of {POINTS_PER_PATCH} points, {label}", fontsize=10)
        ax.legend(markerscale=4, fontsize=8)
        if tilted:
            ax.set_ylim(0, 2.5)
    fig.suptitle("Fig 7: correlation of latent values with surface variance")
    fig.tight_layout()
    out = ROOT / args.out
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "fig7_latent_vs_variance.png", dpi=110)

    table = ["| patches | Pearson r (λmin vs σ²) | fitted slope | intercept (m²) | Pearson r (z variance vs σ²) |",
             "|---|---|---|---|---|"]
    table += [f"| {label} | {r:.4f} | {slope:.4f} | {icpt:.2e} | {r_z:.4f} |" for label, r, slope, icpt, r_z in rows]
    text = "\n".join(table)
    print(text)
    command = shlex.join(["python", "experiments/fig7_latent_vs_variance.py", *argv])
    write_generated(RESULTS, "fig7", f"`{command}`\n\n{text}")
    print(f"wrote {out / 'fig7_latent_vs_variance.png'} and {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
