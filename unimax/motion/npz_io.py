"""Our own compact motion format: a ``.npz`` of plain arrays, read without pickle.

Same fields as :class:`~unimax.motion.clip.MotionClip`; ``format`` names the version
so that a file from a future release fails with a clear message instead of a guess.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from unimax.atomic import atomic_path
from unimax.motion.clip import MotionClip, MotionFormatError

FORMAT = "unimax-motion-1"
_REQUIRED = ("format", "fps", "node_names", "parent_indices", "local_translation", "root_translation", "rotation")
_OPTIONAL = ("global_velocity", "global_angular_velocity")


def save_npz_motion(clip: MotionClip, path: str | Path) -> Path:
    """Write ``clip`` atomically (temp file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT),
        "name": np.array(clip.name),
        "fps": np.array(clip.fps, dtype=np.float64),
        "node_names": np.array(clip.node_names, dtype=np.str_),
        "parent_indices": clip.parent_indices.astype(np.int64),
        "local_translation": clip.local_translation.astype(np.float64),
        "root_translation": clip.root_translation.astype(np.float64),
        "rotation": clip.local_rotation.astype(np.float64),
    }
    for key, value in (("global_velocity", clip.global_velocity), ("global_angular_velocity", clip.global_angular_velocity)):
        if value is not None:
            arrays[key] = value.astype(np.float64)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
    return path


def load_npz_motion(path: str | Path) -> MotionClip:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"motion file not found: {path}")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as err:
        raise MotionFormatError(f"{path}: not a readable .npz file ({err})") from None
    with data:
        missing = [k for k in _REQUIRED if k not in data.files]
        if missing:
            raise MotionFormatError(f"{path}: missing field(s) {missing}")
        fmt = str(data["format"])
        if fmt != FORMAT:
            raise MotionFormatError(f"{path}: field 'format' is '{fmt}', this version reads '{FORMAT}'")
        name = str(data["name"]) if "name" in data.files else path.stem
        return MotionClip(
            name=name,
            fps=float(data["fps"]),
            node_names=[str(n) for n in data["node_names"]],
            parent_indices=data["parent_indices"].astype(np.int64),
            local_translation=data["local_translation"].astype(np.float64),
            root_translation=data["root_translation"].astype(np.float64),
            local_rotation=data["rotation"].astype(np.float64),
            global_velocity=data["global_velocity"].astype(np.float64) if "global_velocity" in data.files else None,
            global_angular_velocity=data["global_angular_velocity"].astype(np.float64) if "global_angular_velocity" in data.files else None,
            source=str(path),
        )
