"""Figures of Stage 1 (PNG, matplotlib Agg): PCA of window features (paper Fig. 2b),
training curves (Fig. 9a), the uniformity curve (Fig. 9b) and per-center counts (Fig. 8)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

from unimax.motion.manifest import short_clip_name  # noqa: E402

Tensor = torch.Tensor


def _colors(n: int):
    cmap = plt.get_cmap("gist_ncar")
    return [cmap(0.05 + 0.9 * i / max(n - 1, 1)) for i in range(n)]


def pca_2d(x: Tensor) -> tuple[Tensor, Tensor]:
    """Projection matrix (E, 2) of the top-2 principal axes, and the mean."""
    mean = x.mean(0)
    _, _, v = torch.linalg.svd((x - mean).to(torch.float64), full_matrices=False)
    return v[:2].T.to(x.dtype), mean


def plot_pca(
    features: Tensor, labels: Tensor, centers: Tensor, names: list[str], durations: list[float], path: Path, title: str, fit_rows: list[int] | None = None
) -> Path:
    """Window features and centers in the top-2 PCA plane *of the centers*, labelled 'name (length s)'.

    The axes come from the centers (each clip once), not from the windows: window PCA is
    dominated by the long clips (Standoff_Circle has 281 windows, Dodge_Left 40), which is
    the length bias the paper's Fig. 2 is about. ``fit_rows`` (the distinct clips) keeps
    coincident centers of identical clips from counting twice.
    """
    proj, mean = pca_2d(centers if fit_rows is None else centers[fit_rows])
    p = ((features - mean) @ proj).numpy()
    c = ((centers - mean) @ proj).numpy()
    colors = _colors(len(names))
    fig, ax = plt.subplots(figsize=(16, 13))
    for i in range(len(names)):
        sel = (labels == i).numpy()
        ax.scatter(p[sel, 0], p[sel, 1], s=3, color=colors[i], alpha=0.5, linewidths=0)
    ax.scatter(c[:, 0], c[:, 1], s=25, c=colors, edgecolors="black", linewidths=0.5, zorder=3)
    for i, name in enumerate(names):
        ax.annotate(f"{short_clip_name(name)} ({durations[i]:.1f}s)", c[i], fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.set_title(title)
    ax.set_xlabel("PC 1 of the centers")
    ax.set_ylabel("PC 2 of the centers")
    ax.set_aspect("equal", adjustable="datalim")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_curves(history: list[dict], path: Path, title: str) -> Path:
    """Loss, window accuracy and NC1 against epoch."""
    epochs = [h["epoch"] for h in history]
    panels = [("loss", "loss", False), ("accuracy", "window accuracy", False), ("nc1", "NC1  tr(Σ_W Σ_B⁺)/n", True)]
    panels = [p for p in panels if all(p[0] in h for h in history)]
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4))
    axes = [axes] if len(panels) == 1 else list(axes)
    for ax, (key, label, log) in zip(axes, panels):
        ax.plot(epochs, [h[key] for h in history])
        ax.set_xlabel("epoch")
        ax.set_ylabel(label)
        if log:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_uniformity_curve(history: list[dict], floor_std: float, path: Path, title: str) -> Path:
    """Std of nearest-center counts (distinct clips) against epoch, with the multinomial floor."""
    epochs = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(epochs, [h["uniformity_std"] for h in history], label="count std (distinct clips)")
    ax.axhline(floor_std, color="gray", linestyle="--", label=f"noise floor {floor_std:.1f}")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("std of points per center")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_counts(counts: list[int], names: list[str], samples_per_center: int, floor_std: float, path: Path, title: str) -> Path:
    """Sphere points per center (one draw), with the fair share and its ±2σ noise band."""
    fig, ax = plt.subplots(figsize=(max(8, 0.16 * len(names)), 4.5))
    ax.bar(range(len(counts)), counts, color="tab:blue")
    ax.axhline(samples_per_center, color="black", linewidth=0.8)
    ax.axhspan(samples_per_center - 2 * floor_std, samples_per_center + 2 * floor_std, color="gray", alpha=0.3, label="fair share ±2σ noise")
    ax.set_xlim(-0.6, len(counts) - 0.4)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels([short_clip_name(n) for n in names], rotation=90, fontsize=5)
    ax.set_ylabel("points nearest to center")
    ax.set_title(title)
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
