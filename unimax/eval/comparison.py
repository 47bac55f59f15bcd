"""The rows of ``unimax compare``: one per evaluated policy, with its training budget, plus the paper's.

Methods are compared at equal budget on CPU (DESIGN.md), so every row carries the samples
and wall-clock seconds its policy was trained for. Evaluations are read from the
``metrics.json`` that ``unimax eval --out DIR`` writes (its ``subjects`` each hold one
protocol result per key); a run folder with no evaluation gives a row of its budget alone.
A measure a file does not hold stays ``None`` (printed "—"), never an error.
"""

from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from unimax.eval import paper
from unimax.learning.checkpoint import trainer_checkpoint_file
from unimax.torch_files import safe_torch_load

METRICS_FILE = "metrics.json"
SCALARS_FILE = "scalars.csv"

#: (key, title, unit) of the measured columns; "fraction" prints as a percentage, "m" in metres
COLUMNS: list[tuple[str, str, str]] = [
    ("coverage_sphere", "coverage, sphere z", "fraction"),
    ("coverage_encoded", "coverage, encoded z", "fraction"),
    ("completeness_strict", "completeness (min score 0.5)", "fraction"),
    ("completeness_literal", "completeness (literal)", "fraction"),
    ("controllability", "controllability (mean per-clip)", "fraction"),
    ("spread_center", "diversity spread, z = u (m)", "m"),
    ("spread_vmf", "diversity spread, sampled z (m)", "m"),  # UniMax z ~ vMF(u, κ); CALM z ~ E(m); C·ASE label + z on its sphere
]

#: where each column lives in one subject's metrics (paths of keys)
_PATHS: dict[str, tuple[str, ...]] = {
    "coverage_sphere": ("coverage", "sources", "sphere", "coverage"),
    "coverage_encoded": ("coverage", "sources", "clip_features", "coverage"),
    "completeness_strict": ("completeness", "completeness"),
    "completeness_literal": ("completeness", "completeness_literal"),
    "controllability": ("controllability", "balanced_accuracy"),
}

#: the paper's numbers by method, in our columns (paper.py holds them by the paper's own labels).
#: Its completeness is put beside our strict rule, as ``unimax eval``'s report does; C·ASE's
#: coverage (one clip per skill label) beside our encoded-clip embeddings.
_PAPER_COLUMNS: dict[str, dict[str, str]] = {
    "UniMax": {"coverage_sphere": "UniMax (sphere)"},
    "CALM": {"coverage_sphere": "CALM (sphere)", "coverage_encoded": "CALM (encoded)"},
    "C·ASE": {"coverage_sphere": "C·ASE"},  # random labels with random latents: what unimax.eval.case_skills calls sphere
    "UniMax w/o uniform centers": {"coverage_sphere": "UniMax w/o uniform centers"},
    "UniMax w/o Embedding Expansion": {"coverage_sphere": "UniMax w/o Embedding Expansion"},
}

_CHECKPOINT_IN_DESCRIPTION = re.compile(r"checkpoint (\S+) \(")


@dataclass
class Entry:
    """One row: a policy's measures, its budget and where they were read from."""

    name: str
    source: str  # the metrics.json (or run folder) the row was read from; "paper" for the paper's
    values: dict[str, float | None] = field(default_factory=dict)
    samples: int | None = None
    wall_s: float | None = None
    notes: list[str] = field(default_factory=list)  # settings that qualify a value (controllability start, ...)

    @property
    def is_paper(self) -> bool:
        return self.source == "paper"


def _get(node: Any, path: tuple[str, ...]) -> Any:
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


def _number(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


VARIETY_CONDITIONS = ("vmf", "encoded", "sampled")  # UniMax, CALM, C·ASE: z drawn rather than the clip's center


def mean_spread(subject: dict[str, Any], condition: str) -> float | None:
    """Final root spread (m) under ``condition`` (center or vmf), averaged over the diversity clips."""
    clips = _get(subject, ("diversity", "clips")) or {}
    values = [_number(_get(c, ("conditions", condition, "final_spread_m"))) for c in clips.values()]
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def run_folder_of(checkpoint: str | Path) -> Path:
    """The run folder of a checkpoint spec: the folder itself, a ``checkpoint.pt``'s parent, a snapshot's run."""
    path = Path(checkpoint)
    if path.is_dir():
        return path
    return path.parent.parent if path.parent.name == "snapshots" else path.parent


def budget_from_scalars(run: Path, samples: int | None) -> tuple[int | None, float | None]:
    """(samples, wall seconds) from a run's ``scalars.csv``: the row at ``samples`` (the last one before it
    when logging skipped it), or the last row when ``samples`` is None; (samples, None) without the file."""
    path = run / SCALARS_FILE
    if not path.is_file():
        return samples, None
    best: tuple[int, float] | None = None
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                s, w = int(float(row["samples"])), float(row["wall_s"])
            except (KeyError, TypeError, ValueError):
                continue
            if samples is None or s <= samples:
                best = (s, w)
    if best is None:
        return samples, None
    return (best[0] if samples is None else samples), best[1]


def checkpoint_of(subject: dict[str, Any]) -> str | None:
    """The checkpoint a subject's metrics were measured on (``checkpoint``, else named in its description)."""
    if isinstance(subject.get("checkpoint"), str):
        return subject["checkpoint"]
    found = _CHECKPOINT_IN_DESCRIPTION.search(str(subject.get("description", "")))
    return found.group(1) if found else None


def subject_entry(name: str, subject: dict[str, Any], source: Path, base: Path) -> Entry:
    """One subject of a metrics.json; checkpoint paths are tried as written, then relative to ``base``."""
    values = {key: _number(_get(subject, path)) for key, path in _PATHS.items()}
    values["spread_center"] = mean_spread(subject, "center")
    # each method's own variety condition (unimax.eval.calm_skills / case_skills name theirs)
    values["spread_vmf"] = next((v for v in (mean_spread(subject, c) for c in VARIETY_CONDITIONS) if v is not None), None)
    entry = Entry(name, str(source), values, samples=subject.get("trained_samples"))
    ctrl = subject.get("controllability")
    if isinstance(ctrl, dict) and "start" in ctrl:
        entry.notes.append(f"controllability from {ctrl['start']}" + (", sampled actions" if ctrl.get("sampled_actions") else ""))
    ckpt = checkpoint_of(subject)
    if ckpt is not None:
        run = next((c for c in (Path(ckpt), base / ckpt) if c.exists()), None)
        if run is not None:
            entry.samples, entry.wall_s = budget_from_scalars(run_folder_of(run), entry.samples)
            if entry.wall_s is None:  # a packed model folder keeps no logs, its checkpoint does
                entry.samples, entry.wall_s = budget_from_checkpoint(run, entry.samples)
    return entry


def budget_from_checkpoint(spec: Path, samples: int | None) -> tuple[int | None, float | None]:
    """(samples, wall seconds) a trainer checkpoint or snapshot stores; (samples, None) when it has no
    ``wall_s``, is not a torch file, or stores another sample count than the evaluation says."""
    path = trainer_checkpoint_file(spec)
    try:
        state = safe_torch_load(path, "checkpoint")
    except (OSError, ValueError):
        return samples, None
    if not isinstance(state, dict) or _number(state.get("wall_s")) is None:
        return samples, None
    stored = int(state.get("samples", -1))
    if samples is not None and stored != samples:
        return samples, None
    return stored, float(state["wall_s"])


def read_metrics(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None
    if not isinstance(data, dict) or not isinstance(data.get("subjects"), dict):
        raise ValueError(f"{path}: no 'subjects' mapping (is it a metrics.json written by unimax eval?)")
    return data


def _metrics_files(path: Path) -> list[Path]:
    """An evaluation folder's metrics.json, else those of its sub-folders (one per protocol run)."""
    if path.is_file():
        return [path]
    if (path / METRICS_FILE).is_file():
        return [path / METRICS_FILE]
    return sorted(path.glob(f"*/{METRICS_FILE}"))


def load_entries(paths: list[str | Path], base: Path | None = None) -> tuple[list[Entry], list[str]]:
    """Rows of every evaluation (or run folder) given, and the paper's dataset labels they were on."""
    base = base or Path.cwd()
    entries: list[Entry] = []
    datasets: list[str] = []
    for given in map(Path, paths):
        if not given.exists():
            raise FileNotFoundError(f"{given}: no such evaluation or run folder")
        files = _metrics_files(given)
        if not files:
            if not (given / SCALARS_FILE).is_file():
                raise ValueError(f"{given}: neither a {METRICS_FILE} (unimax eval --out) nor a run folder's {SCALARS_FILE}")
            samples, wall = budget_from_scalars(given, None)
            entries.append(Entry(given.name, str(given), {k: None for k, _, _ in COLUMNS}, samples, wall, ["not evaluated"]))
            continue
        for f in files:
            data = read_metrics(f)
            datasets.append(str(_get(data, ("dataset", "label")) or ""))
            label = f.parent.name if len(files) > 1 or given.is_file() else given.name
            for name, subject in data["subjects"].items():
                entries.append(subject_entry(f"{label}: {name}", subject, f, base))
    return entries, datasets


def paper_dataset(labels: list[str]) -> str | None:
    """The paper dataset the evaluations were on ("Sword&Shield", "MSA"), when they agree on one."""
    bases = {lab.split(" ")[0].replace("-like", "") for lab in labels if lab}
    bases &= set(paper.COVERAGE)
    return bases.pop() if len(bases) == 1 else None


def paper_entries(dataset: str | None) -> list[Entry]:
    """The paper's numbers for ``dataset`` as rows (completeness exists for Sword&Shield only)."""
    if dataset not in paper.COVERAGE:
        return []
    coverage = paper.COVERAGE[dataset]
    rows = []
    for method, columns in _PAPER_COLUMNS.items():
        values: dict[str, float | None] = {k: None for k, _, _ in COLUMNS}
        values.update({col: coverage.get(label) for col, label in columns.items()})
        if dataset == "Sword&Shield" and method in paper.COMPLETENESS:
            values["completeness_strict"] = paper.COMPLETENESS[method]
        rows.append(Entry(f"paper: {method}", "paper", values, notes=[f"paper, {dataset}"]))
    return rows
