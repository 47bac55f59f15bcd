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
# dtype kinds (numpy ``dtype.kind``) each field may have, and how the error describes them
_NUMBER, _INTEGER, _TEXT = ("fiu", "a real number array"), ("iu", "an integer array"), ("U", "text")
_KINDS = {
    "format": _TEXT,
    "name": _TEXT,
    "node_names": _TEXT,
    "fps": _NUMBER,
    "parent_indices": _INTEGER,
    "local_translation": _NUMBER,
    "root_translation": _NUMBER,
    "rotation": _NUMBER,
    "global_velocity": _NUMBER,
    "global_angular_velocity": _NUMBER,
}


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
    """Read a clip written by :func:`save_npz_motion`; any field of the wrong kind is refused by name."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"motion file not found: {path}")
    try:
        data = np.load(path, allow_pickle=False)  # object arrays would be pickles: never unpickled
    except Exception as err:
        raise MotionFormatError(f"{path}: not a readable .npz file ({err})") from None
    with data:
        missing = [k for k in _REQUIRED if k not in data.files]
        if missing:
            raise MotionFormatError(f"{path}: missing field(s) {missing}")
        fields = {k: _read_field(data, k, path) for k in _KINDS if k in data.files}
    fmt = str(fields["format"])
    if fmt != FORMAT:
        raise MotionFormatError(f"{path}: field 'format' is '{fmt}', this version reads '{FORMAT}'")
    if fields["fps"].size != 1:
        raise MotionFormatError(f"{path}: field 'fps' must be one number, has shape {fields['fps'].shape}")
    optional = {k: fields[k].astype(np.float64) if k in fields else None for k in _OPTIONAL}
    return MotionClip(
        name=str(fields["name"]) if "name" in fields else path.stem,
        fps=float(fields["fps"].reshape(())),
        node_names=[str(n) for n in np.atleast_1d(fields["node_names"])],
        parent_indices=fields["parent_indices"].astype(np.int64),
        local_translation=fields["local_translation"].astype(np.float64),
        root_translation=fields["root_translation"].astype(np.float64),
        local_rotation=fields["rotation"].astype(np.float64),
        global_velocity=optional["global_velocity"],
        global_angular_velocity=optional["global_angular_velocity"],
        source=str(path),
    )


def _read_field(data: np.lib.npyio.NpzFile, key: str, path: Path) -> np.ndarray:
    """One array of the file, refused unless its dtype is of the field's kind.

    Every other reader here converts with ``astype``, which would read the text "0.5" as
    a number or fail with numpy's message that names neither the file nor the field.
    """
    kinds, what = _KINDS[key]
    try:
        arr = data[key]
    except ValueError:  # numpy refuses object arrays under allow_pickle=False
        raise MotionFormatError(f"{path}: field '{key}' holds Python objects (dtype object), which are never unpickled; expected {what}") from None
    except Exception as err:  # a damaged member of the zip archive
        raise MotionFormatError(f"{path}: field '{key}' is unreadable ({type(err).__name__}: {err})") from None
    if arr.dtype.kind not in kinds:
        raise MotionFormatError(f"{path}: field '{key}' has dtype {arr.dtype}, expected {what}")
    return arr
