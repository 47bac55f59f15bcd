"""Read ASE/CALM poselib ``SkeletonMotion`` ``.npy`` files without executing their code.

These files are ``.npy`` arrays of dtype object: a pickled ``OrderedDict`` of
``{"arr": ndarray, "context": {...}}`` entries. ``numpy.load(allow_pickle=True)``
would run whatever callable the pickle names, so we parse the ``.npy`` header with
numpy's safe header reader and unpickle the payload with an unpickler that admits
only the handful of globals these files contain (numpy array reconstruction,
dtypes, scalars, ``OrderedDict``). Anything else is refused with an error naming
the file and the global it asked for.
"""

from __future__ import annotations

import collections
import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import numpy.lib.format as npy_format

from unimax.motion.clip import MotionClip, MotionFormatError

# numpy 2 renamed numpy.core to numpy._core; old files name the former.
_ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {}
for _module in ("numpy.core.multiarray", "numpy._core.multiarray"):
    _ALLOWED_GLOBALS[(_module, "_reconstruct")] = np._core.multiarray._reconstruct
    _ALLOWED_GLOBALS[(_module, "scalar")] = np._core.multiarray.scalar
_ALLOWED_GLOBALS[("numpy", "ndarray")] = np.ndarray
_ALLOWED_GLOBALS[("numpy", "dtype")] = np.dtype
_ALLOWED_GLOBALS[("collections", "OrderedDict")] = collections.OrderedDict


class UnsafePickleError(MotionFormatError):
    """The file's pickle asked for something other than plain data."""


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, stream: io.BytesIO, source: str) -> None:
        super().__init__(stream)
        self._source = source

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _ALLOWED_GLOBALS[(module, name)]
        except KeyError:
            raise UnsafePickleError(
                f"{self._source}: refusing to load: the file asks for '{module}.{name}', "
                "which is not plain array data (only numpy arrays, dtypes, scalars and dicts are allowed)"
            ) from None

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError(f"{self._source}: refusing to load: persistent ids are not allowed")


def _read_object_npy(path: Path) -> Any:
    with open(path, "rb") as f:
        try:
            version = npy_format.read_magic(f)
            read_header = npy_format.read_array_header_1_0 if version == (1, 0) else npy_format.read_array_header_2_0
            shape, _, dtype = read_header(f)  # numpy parses the header as a literal, not code
        except ValueError as err:
            raise MotionFormatError(f"{path}: not a .npy file ({err})") from None
        payload = f.read()
    if dtype != np.dtype(object):
        raise MotionFormatError(f"{path}: expected a pickled SkeletonMotion (dtype object), found dtype {dtype}")
    try:
        obj = _RestrictedUnpickler(io.BytesIO(payload), str(path)).load()
    except UnsafePickleError:
        raise
    except Exception as err:  # truncated or malformed pickle
        raise MotionFormatError(f"{path}: malformed pickle payload ({type(err).__name__}: {err})") from None
    if isinstance(obj, np.ndarray) and obj.dtype == object and obj.shape == ():
        obj = obj.item()
    if shape != () and not isinstance(obj, dict):
        raise MotionFormatError(f"{path}: expected a single pickled dict, got array of shape {shape}")
    return obj


def _array(d: Any, key: str, path: Path, dtype: type = np.float64) -> np.ndarray:
    if not isinstance(d, dict) or key not in d:
        raise MotionFormatError(f"{path}: missing field '{key}'")
    value = d[key]
    if isinstance(value, dict):
        if "arr" not in value:
            raise MotionFormatError(f"{path}: field '{key}' has no 'arr' entry")
        value = value["arr"]
    if not isinstance(value, np.ndarray) or value.dtype == object:
        raise MotionFormatError(f"{path}: field '{key}' is not a numeric array")
    return np.asarray(value, dtype=dtype)


def load_poselib_motion(path: str | Path) -> MotionClip:
    """Load a poselib ``SkeletonMotion`` file into a :class:`MotionClip`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"motion file not found: {path}")
    data = _read_object_npy(path)
    if not isinstance(data, dict):
        raise MotionFormatError(f"{path}: expected a dict of motion fields, got {type(data).__name__}")
    kind = data.get("__name__", "SkeletonMotion")
    if kind != "SkeletonMotion":
        raise MotionFormatError(f"{path}: expected a SkeletonMotion, found '{kind}'")
    if data.get("is_local", True) is not True:
        raise MotionFormatError(f"{path}: only local-rotation motions are supported (field 'is_local' is False)")
    tree = data.get("skeleton_tree")
    if not isinstance(tree, dict):
        raise MotionFormatError(f"{path}: missing field 'skeleton_tree'")
    names = tree.get("node_names")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise MotionFormatError(f"{path}: field 'skeleton_tree.node_names' must be a list of strings")
    fps = data.get("fps")
    if isinstance(fps, (bool, np.bool_)) or not isinstance(fps, (int, float, np.integer, np.floating)):
        raise MotionFormatError(f"{path}: field 'fps' must be a number, got {fps!r}")  # float("30") would pass text
    clip = MotionClip(
        name=path.stem,
        fps=float(fps),
        node_names=list(names),
        parent_indices=_array(tree, "parent_indices", path, np.int64),
        local_translation=_array(tree, "local_translation", path),
        root_translation=_array(data, "root_translation", path),
        local_rotation=_array(data, "rotation", path),
        global_velocity=_array(data, "global_velocity", path) if "global_velocity" in data else None,
        global_angular_velocity=_array(data, "global_angular_velocity", path) if "global_angular_velocity" in data else None,
        source=str(path),
    )
    return clip
