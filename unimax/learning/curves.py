"""Training curves as one PNG, from a run's ``scalars.csv``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from unimax.atomic import atomic_path  # noqa: E402
from unimax.learning.run_log import read_scalars  # noqa: E402

PANELS: list[tuple[str, list[str]]] = [
    ("mean episode length (control steps)", ["episode_length"]),
    ("style reward per step", ["style_reward"]),
    ("discriminator accuracy", ["disc/acc_positive", "disc/acc_mismatch", "disc/acc_policy"]),
    ("samples / s", ["samples_per_s"]),
]


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or y.size < window:
        return y
    valid = np.isfinite(y)
    filled = np.where(valid, y, 0.0)
    kernel = np.ones(window)
    num = np.convolve(filled, kernel, mode="same")
    den = np.convolve(valid.astype(float), kernel, mode="same")
    return np.where(den > 0, num / np.maximum(den, 1), np.nan)


def plot_training_curves(run_dir: str | Path, out: str | Path | None = None, smooth: int = 5) -> Path:
    run_dir = Path(run_dir)
    data = read_scalars(run_dir / "scalars.csv")
    if not data:
        raise ValueError(f"{run_dir / 'scalars.csv'} has no rows yet")
    x = np.asarray(data["samples"]) / 1e6
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.4))
    for ax, (title, keys) in zip(axes, PANELS):
        for key in keys:
            if key in data:
                y = np.asarray(data[key], dtype=float)
                ax.plot(x, y, alpha=0.25, lw=0.8)
                ax.plot(x, _smooth(y, smooth), lw=1.6, label=key.split("/")[-1])
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("samples (millions)")
        ax.grid(alpha=0.3)
        if len(keys) > 1:
            ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out) if out is not None else run_dir / "training_curves.png"
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return out
