"""The YAML manifest of a dataset's clips, for datasets whose upstream ships none (DeepMimic).

``unimax data fetch`` writes it beside the data with relative paths, so the folder reads as a
dataset (``--motions ~/.cache/unimax/data/deepmimic_humanoid``); ``unimax data manifest`` writes
one with absolute paths for a copy that was not fetched by unimax (e.g. a read-only share).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from unimax.motion.manifest import write_manifest

if TYPE_CHECKING:
    from unimax.data.fetch import DatasetSpec


def write_clips_manifest(spec: "DatasetSpec", folder: Path, files: Iterable[str], out: str | Path | None = None) -> tuple[Path, int]:
    """Manifest of every file under ``spec.clips_under``; beside the data (relative) unless ``out`` is given."""
    if not spec.clips_manifest:
        raise ValueError(f"dataset {spec.key} ships its own manifest; nothing to write")
    clips = [Path(folder) / name for name in sorted(files) if name.startswith(spec.clips_under)]
    target = Path(folder) / spec.clips_manifest if out is None else Path(out)
    comment = f"{len(clips)} clips of {spec.key} in {Path(folder).resolve()} (unimax data)"
    return write_manifest(clips, target, comment, relative=out is None), len(clips)
