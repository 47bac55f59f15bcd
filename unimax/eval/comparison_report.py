"""``unimax compare``'s outputs: a markdown table and a bar figure of the rows of :mod:`unimax.eval.comparison`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from unimax.atomic import atomic_write_text
from unimax.eval.comparison import COLUMNS, Entry
from unimax.eval.figures import COLORS, _save, plt

MISSING = "—"


def format_value(value: float | None, unit: str) -> str:
    if value is None:
        return MISSING
    return f"{100 * value:.1f}%" if unit == "fraction" else f"{value:.2f}"


def format_samples(samples: int | None) -> str:
    return MISSING if samples is None else f"{samples / 1e6:.1f}M"


def format_wall(wall_s: float | None) -> str:
    return MISSING if wall_s is None else f"{wall_s / 60:.0f} min"


def markdown(entries: list[Entry]) -> str:
    """One row per entry: every measure, then the budget (samples, wall time) and its notes."""
    header = ["policy", *[title for _, title, _ in COLUMNS], "samples", "wall time", "notes"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for e in entries:
        cells = [e.name, *[format_value(e.values.get(k), unit) for k, _, unit in COLUMNS], format_samples(e.samples), format_wall(e.wall_s), "; ".join(e.notes)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(entries: list[Entry], path: Path) -> Path:
    """Grouped bars: fractions (left) and diversity spreads in metres (right), one colour per entry;
    a missing measure draws no bar. Paper rows are hatched."""
    groups = [[c for c in COLUMNS if c[2] == "fraction"], [c for c in COLUMNS if c[2] == "m"]]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [len(groups[0]), max(1, len(groups[1]))]})
    width = 0.8 / max(1, len(entries))
    for ax, cols, ylabel in zip(axes, groups, ("fraction", "final root spread (m)")):
        x = np.arange(len(cols))
        for k, e in enumerate(entries):
            vals = [e.values.get(key) for key, _, _ in cols]
            have = [i for i, v in enumerate(vals) if v is not None]
            budget = f" ({format_samples(e.samples)}, {format_wall(e.wall_s)})" if not e.is_paper else ""
            ax.bar(x[have] - 0.4 + width * (k + 0.5), [vals[i] for i in have], width=width, color=COLORS[k % len(COLORS)],
                   hatch="//" if e.is_paper else None, edgecolor="black" if e.is_paper else None, label=e.name + budget)
        if not any(e.values.get(key) is not None for e in entries for key, _, _ in cols):
            ax.text(0.5, 0.5, "not measured", transform=ax.transAxes, ha="center", color="gray")
        ax.set_xticks(x, [title for _, title, _ in cols], rotation=20, ha="right", fontsize=8)
        ax.set_ylabel(ylabel)
    axes[0].set_ylim(0, 1)
    axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(0, -0.35), ncol=2)
    return _save(fig, path)


def write_comparison(entries: list[Entry], out: Path) -> tuple[Path, Path]:
    """``comparison.md`` (the table, naming where each row was read) and ``comparison.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    sources = "\n".join(f"- {e.name}: `{e.source}`" for e in entries if not e.is_paper)
    text = f"# unimax compare\n\n{markdown(entries)}\n\n![comparison](comparison.png)\n\nRead from:\n\n{sources}\n"
    md = out / "comparison.md"
    atomic_write_text(md, text)
    return md, plot(entries, out / "comparison.png")
