"""What a motion source names: the one rule behind every ``motions`` setting.

The trainer's ``motions``, the evaluator's ``motions`` (``--motions``), the environment's
``env.motion_file``, ``unimax encoder train --motions`` and ``unimax data subset`` all pass
their text through :func:`resolve_motion_source`, so one spelling means one dataset
everywhere:

======================================  ==============================================================
spec                                    dataset
======================================  ==============================================================
``""`` or ``builtin``                   the built-in clips (``unimax/motion/builtin/manifest.yaml``),
                                        which ship with unimax and so are always there
an existing file or folder              itself (a manifest, a folder of clips, one clip); a path wins
                                        over a dataset name spelled the same
a dataset name (``ase-sword-shield``,   its folder under the data root (:func:`default_data_dir`),
its folder name ``ase_sword_shield``)   checked complete against the shipped SHA-256 list; the error
                                        says ``unimax data fetch NAME`` when it is not
anything else                           refused, naming the spec and the names it could have been
======================================  ==============================================================

Where a command's default differs, it is a default *value*, not another meaning of ``""``:
``unimax eval`` defaults to ``ase-sword-shield`` (the paper's dataset); an environment
started in the default pose only (``init_mode: default``) loads no motions when given none.
"""

from __future__ import annotations

from pathlib import Path

from unimax.data.fetch import DATASETS, ensure_dataset, get_dataset
from unimax.motion.builtin_clips import builtin_manifest

BUILTIN = "builtin"


def resolve_motion_source(spec: str) -> Path:
    """The manifest, folder or file a motion source ``spec`` names (the module's table)."""
    if spec in ("", BUILTIN):
        return builtin_manifest()  # before the path test: Path("") is the working directory
    path = Path(spec).expanduser()
    if path.exists():
        return path
    try:
        dataset = get_dataset(spec)
    except ValueError:
        raise FileNotFoundError(
            f"motions {spec!r} is neither an existing path nor a known dataset name ({', '.join(DATASETS)}) or '{BUILTIN}' (the built-in clips)"
        ) from None
    folder = ensure_dataset(dataset.key, download=False)
    if not dataset.clips_manifest:
        return folder  # the dataset's own manifest is in it
    manifest = folder / dataset.clips_manifest
    if not manifest.is_file():
        raise FileNotFoundError(f"{manifest} is missing (written by unimax data fetch): write it with `unimax data manifest {dataset.key} --out {manifest}`")
    return manifest
