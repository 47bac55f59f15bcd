"""The report's PNG figures; several subjects share a figure so they can be compared at a glance."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from unimax.motion.manifest import short_clip_name as short_name  # noqa: E402  (ASE file names without prefix/suffix)

Tensor = torch.Tensor
COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray"]


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_score_histograms(histograms: dict[str, dict], threshold: float, path: Path, title: str) -> Path:
    """Paper Fig. 4: reference frames per reconstruction-score bin, one bar group per subject."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    names = list(histograms)
    width = 1.0 / (len(names) + 1)
    for k, name in enumerate(names):
        h = histograms[name]
        edges = np.asarray(h["edges"])
        counts = np.asarray(h["counts"])
        step = edges[1] - edges[0]
        ax.bar(edges[:-1] + step * width * (k + 0.5), counts, width=step * width, color=COLORS[k % len(COLORS)], label=name, align="edge")
    ax.axvline(threshold, color="black", linestyle="--", linewidth=0.8, label=f"threshold {threshold}")
    ax.set_xlabel("reconstruction score")
    ax.set_ylabel("reference frames")
    ax.set_title(title)
    ax.legend()
    return _save(fig, path)


def plot_per_clip(values: dict[str, list[float]], clip_names: list[str], ylabel: str, path: Path, title: str) -> Path:
    """One bar per clip and subject (per-clip coverage, or Fig. 6's completeness per combo)."""
    n = len(clip_names)
    fig, ax = plt.subplots(figsize=(max(8, 0.18 * n * max(1, len(values))), 4.5))
    names = list(values)
    width = 0.8 / max(1, len(names))
    x = np.arange(n)
    for k, name in enumerate(names):
        ax.bar(x + k * width, values[name], width=width, color=COLORS[k % len(COLORS)], label=name)
    ax.set_xticks(x + 0.4 - width / 2)
    ax.set_xticklabels([short_name(c) for c in clip_names], rotation=90, fontsize=6 if n > 30 else 8)
    ax.set_ylim(0, 1.2)  # room for the legend above bars that reach 1
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="upper center", ncol=max(1, len(names)), fontsize=8)
    return _save(fig, path)


def plot_sensitivity(rows: dict[str, list[dict]], path: Path, title: str) -> Path:
    """Coverage against the factor applied to k_pose or k_vel (log scale), per subject."""
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for k, (name, table) in enumerate(rows.items()):
        for which, style in (("k_pose", "-"), ("k_vel", "--")):
            pts = sorted((r["factor"], r["coverage"]) for r in table if r["varied"] == which)
            if pts:
                f, c = zip(*pts)
                ax.plot(f, [100 * v for v in c], style, marker="o", color=COLORS[k % len(COLORS)], label=f"{name}: {which} × factor")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("factor on the constant (1 = default)")
    ax.set_ylabel("coverage (% frames with s > threshold)")
    ax.set_ylim(-2, 102)
    ax.set_title(title)
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_trajectories(paths: dict[str, dict[str, Tensor]], clip_name: str, path: Path) -> Path:
    """Paper Fig. 5: top view of the characters' root paths; rows = subjects, columns = conditions, reference dashed."""
    subjects = list(paths)
    titles = {
        "center": "conditioned on u", "vmf": "conditioned on z ~ vMF(u, κ)", "encoded": "conditioned on z ~ E(m) (CALM)",
        "sampled": "the clip's label, z on its sphere (C·ASE)",
    }
    # every method's conditions (unimax.eval.calm_skills / case_skills name theirs), the known ones in this order
    present = {c for s in subjects for c in paths[s] if c != "reference"}
    conds = [c for c in titles if c in present] + sorted(present - set(titles))
    if not conds:
        raise ValueError(f"no rollout paths to draw for {clip_name}: {subjects} hold only {sorted({c for s in subjects for c in paths[s]})}")
    fig, axes = plt.subplots(len(subjects), len(conds), figsize=(4.2 * len(conds), 4.0 * len(subjects)), squeeze=False)
    for r, s in enumerate(subjects):
        for c, cond in enumerate(conds):
            ax = axes[r][c]
            xy = paths[s].get(cond)
            if xy is not None:
                arr = xy.numpy()
                for i in range(arr.shape[0]):
                    ax.plot(arr[i, :, 0], arr[i, :, 1], linewidth=0.5, alpha=0.35, color=COLORS[r % len(COLORS)])
                ax.plot(arr[:, -1, 0], arr[:, -1, 1], ".", markersize=2, color="black")  # NaN (not drawn) after a blow-up
            ref = paths[s].get("reference")
            if ref is not None:
                ax.plot(ref[:, 0].numpy(), ref[:, 1].numpy(), "k--", linewidth=1.0, label="reference clip")
                ax.plot([float(ref[0, 0])], [float(ref[0, 1])], "k*", markersize=8)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{s}: {titles.get(cond, cond)}", fontsize=9)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            if r == 0 and c == 0:
                ax.legend(fontsize=7)
    fig.suptitle(f"root trajectories, {short_name(clip_name)}")
    return _save(fig, path)


def plot_confusion(confusion: Tensor, clip_names: list[str], path: Path, title: str) -> Path:
    """Row-normalized confusion matrix (row = conditioned clip, column = encoder's prediction)."""
    c = confusion.double()
    norm = (c / c.sum(1, keepdim=True).clamp_min(1)).numpy()
    n = len(clip_names)
    size = max(6, 0.11 * n)
    fig, ax = plt.subplots(figsize=(size + 1.5, size))
    im = ax.imshow(norm, vmin=0, vmax=1, cmap="viridis")
    labels = [short_name(x) for x in clip_names]
    fs = 4 if n > 40 else 7
    ax.set_xticks(range(n))
    ax.set_yticks(range(n))
    ax.set_xticklabels(labels, rotation=90, fontsize=fs)
    ax.set_yticklabels(labels, fontsize=fs)
    ax.set_xlabel("predicted clip")
    ax.set_ylabel("conditioned on u of clip")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, fraction=0.046)
    return _save(fig, path)


def plot_over_training(points: list[tuple[int, float]], references: dict[str, float], chance: float, path: Path, ylabel: str) -> Path:
    """A metric of a run's snapshots against trained samples, with reference subjects and chance as lines."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    x = [p[0] / 1e6 for p in points]
    ax.plot(x, [100 * p[1] for p in points], "o-", label="checkpoints")
    ax.axhline(100 * chance, color="gray", ls=":", label=f"chance ({100 * chance:.0f}%)")
    ax.axhline(200 * chance, color="gray", ls="--", label="2x chance")
    for i, (name, value) in enumerate(references.items()):
        ax.axhline(100 * value, color=f"C{i + 1}", lw=1, label=name)
    ax.set_xlabel("trained samples (millions)")
    ax.set_ylabel(ylabel + " (%)")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return _save(fig, path)
