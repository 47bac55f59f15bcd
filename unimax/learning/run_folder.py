"""A training run's folder: started once, continued exactly, never mixed with another run.

``unimax train`` writes a checkpoint, logs (``scalars.csv``, ``per_clip.csv``, ``train.log``,
TensorBoard events), policy snapshots and figures into one folder. Three ways to open it:

* ``new`` — the folder must not hold a run yet: starting over silently would replace the
  checkpoint and append the new run's rows to the old logs, so this is refused.
* ``resume`` — continue from ``checkpoint.pt``. What was logged after that checkpoint (rows,
  snapshots) belongs to iterations that will be run again, so it is cut away first: the
  logs then hold each iteration once, whether the process was killed or a save failed.
* ``overwrite`` — delete this run's files (only those; nothing else in the folder) and start clean.

Temporaries a killed writer left behind (:mod:`unimax.atomic`) are removed in every mode.
"""

from __future__ import annotations

import csv
import io
import shutil
from pathlib import Path
from typing import Literal

from unimax.atomic import atomic_write_text, remove_stale_temporaries

OpenMode = Literal["new", "resume", "overwrite"]

CHECKPOINT_FILE = "checkpoint.pt"
LOG_TABLES = ("scalars.csv", "per_clip.csv")  # CSVs whose first column is the sample count
RUN_FILES = (CHECKPOINT_FILE, *LOG_TABLES, "train.log", "config.yaml", "training_curves.png")
RUN_DIRS = ("snapshots", "tb")


class RunFolderError(ValueError):
    """A run folder that cannot be opened the way it was asked for; the message says what to do."""


def run_artifacts(out: Path) -> list[Path]:
    """The files and folders of a training run present in ``out`` (rank files of data-parallel runs included)."""
    if not out.is_dir():
        return []
    found = [out / name for name in (*RUN_FILES, *RUN_DIRS) if (out / name).exists()]
    found += sorted(out.glob("checkpoint.rank*.pt")) + sorted(p for p in out.glob("rank*") if p.is_dir())
    return found


def open_run_folder(out: str | Path, mode: OpenMode) -> Path:
    """Prepare ``out`` for a run started in ``mode``; raises :class:`RunFolderError` naming the folder."""
    out = Path(out)
    if mode not in ("new", "resume", "overwrite"):
        raise ValueError(f"unknown run-folder mode {mode!r}; choose new, resume or overwrite")
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"out={out} is a file, not a folder")
    existing = run_artifacts(out)
    if mode == "new" and existing:
        names = ", ".join(p.name for p in existing)
        raise RunFolderError(
            f"{out} already holds a training run ({names}). Continue it with --resume, start it again "
            f"with --overwrite (deletes that run), or choose another out=FOLDER."
        )
    if mode == "resume" and not (out / CHECKPOINT_FILE).is_file():
        raise RunFolderError(f"--resume: {out} has no {CHECKPOINT_FILE} to continue from; start a new run without --resume")
    if mode == "overwrite":
        for p in existing:
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    try:  # before anything is computed: an unwritable out fails now, not after the first checkpoint
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".unimax_write_probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise RunFolderError(f"out={out} cannot be written ({type(err).__name__}: {err.strerror or err}); choose another out=FOLDER") from None
    for folder in (out, out / "snapshots"):
        remove_stale_temporaries(folder)
    return out


def cut_logs_to(out: str | Path, samples: int, iteration: int) -> dict[str, int]:
    """Drop what a run logged after its checkpoint (at ``samples``, ``iteration``): CSV rows with a
    larger sample count and later snapshots. Each CSV is rewritten atomically. Returns the number
    of rows or files removed per name."""
    out = Path(out)
    removed: dict[str, int] = {}
    for name in LOG_TABLES:
        path = out / name
        if not path.is_file():
            continue
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        if not rows:
            continue
        header, body = rows[0], rows[1:]
        keep = [r for r in body if r and float(r[0]) <= samples]
        if len(keep) != len(body):
            buf = io.StringIO()
            csv.writer(buf).writerows([header, *keep])  # the dialect the logs are appended in (\r\n rows)
            atomic_write_text(path, buf.getvalue())
            removed[name] = len(body) - len(keep)
    later = [p for p in (out / "snapshots").glob("iter_*.pt") if _snapshot_iteration(p) > iteration]
    for p in later:
        p.unlink()
    if later:
        removed["snapshots"] = len(later)
    return removed


def _snapshot_iteration(path: Path) -> int:
    try:
        return int(path.stem.split("_", 1)[1])
    except (IndexError, ValueError):
        return -1
