"""Read DeepMimic motion files (Peng et al. 2018) as clips of unimax's ``humanoid``.

A DeepMimic motion is JSON: ``{"Loop": "wrap"|"none", "Frames": [[duration, root position (3),
root rotation (4, wxyz), then per joint of the character file, in its order, a quaternion (4,
wxyz) for a spherical joint or an angle (1) for a revolute one], ...]}``. The character file
(``characters/humanoid3d.txt``) gives that joint order, the joint types and the offsets. Its
world is y-up with x forward and z to the character's right; ours is z-up with y to the left,
so every position and rotation is turned by +90 degrees about x. Revolute joints turn about
their own z axis, which becomes our -y: the knee's negative DeepMimic angles become our
positive ones. The result is an ordinary :class:`~unimax.motion.clip.MotionClip` whose nodes
carry our body names, so it goes through the same ``MotionLib`` path as the poselib files,
and ``unimax motion check`` compares the file's own skeleton with MuJoCo's kinematics.

The files are untrusted input: JSON cannot run code, but sizes, NaN/Infinity tokens, deep
nesting, wrong types and wrong lengths are refused with the file and the field named.
Quaternions are normalized, as DeepMimic does on load (some files carry norms of 0.6-1.4).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from unimax import rotations as rot
from unimax.motion.clip import MotionClip, MotionFormatError

MAX_FILE_BYTES = 32 * 2**20  # the largest upstream file is 0.2 MB
SKELETON_FILE = Path("characters") / "humanoid3d.txt"
LOOP_MODES = ("wrap", "none")
UNIFORM_TIME_TOLERANCE = 1e-3  # relative spread of frame durations still read as one frame rate
MIN_QUAT_NORM = 0.1  # below this a "quaternion" names no rotation worth normalizing

# DeepMimic humanoid3d joint -> the unimax humanoid body that joint turns.
DEEPMIMIC_TO_HUMANOID: dict[str, str] = {
    "root": "pelvis",
    "chest": "torso",
    "neck": "head",
    "right_hip": "right_thigh",
    "right_knee": "right_shin",
    "right_ankle": "right_foot",
    "right_shoulder": "right_upper_arm",
    "right_elbow": "right_lower_arm",
    "right_wrist": "right_hand",
    "left_hip": "left_thigh",
    "left_knee": "left_shin",
    "left_ankle": "left_foot",
    "left_shoulder": "left_upper_arm",
    "left_elbow": "left_lower_arm",
    "left_wrist": "left_hand",
}
# values each joint type takes in a frame (the root: position 3 + quaternion 4)
PARAM_SIZES: dict[str, int] = {"none": 7, "spherical": 4, "revolute": 1, "fixed": 0}
REVOLUTE_AXIS = (0.0, 0.0, 1.0)
# +90 degrees about x, xyzw: DeepMimic's up (y) -> our up (z), its right (+z) -> our right (-y)
Y_UP_TO_Z_UP = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))


def read_json_file(path: Path, what: str) -> Any:
    """Parse a bounded, UTF-8, strictly finite JSON file; any failure names the file."""
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise MotionFormatError(f"{path}: {size:,} bytes is more than a {what} may have ({MAX_FILE_BYTES:,})")

    def no_constants(token: str) -> Any:
        raise ValueError(f"non-finite number {token}")

    try:
        return json.loads(path.read_bytes().decode("utf-8"), parse_constant=no_constants)
    except UnicodeDecodeError as err:
        raise MotionFormatError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    except json.JSONDecodeError as err:
        raise MotionFormatError(f"{path}: not a JSON {what} ({err.msg} at line {err.lineno} column {err.colno})") from None
    except (ValueError, RecursionError) as err:
        raise MotionFormatError(f"{path}: not a JSON {what} ({type(err).__name__}: {err})") from None


def _is_finite_number(value: Any) -> bool:
    return type(value) in (int, float) and math.isfinite(value)  # a bool is no number here


def _finite_number(value: Any, where: str) -> float:
    if not _is_finite_number(value):
        raise MotionFormatError(f"{where} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class DeepMimicSkeleton:
    """The joints of a DeepMimic character file, in its (frame) order, y-up."""

    source: str
    names: tuple[str, ...]
    types: tuple[str, ...]
    parents: np.ndarray  # (J,) int, -1 for the root
    offsets: np.ndarray  # (J, 3) joint origin in its parent's frame, DeepMimic axes

    @property
    def frame_width(self) -> int:
        """Values in one frame: the duration and every joint's parameters."""
        return 1 + sum(PARAM_SIZES[t] for t in self.types)


def load_deepmimic_skeleton(path: str | Path) -> DeepMimicSkeleton:
    """Read ``Skeleton.Joints`` of a DeepMimic character file (bodies and shapes are not needed)."""
    path = Path(path)
    data = read_json_file(path, "DeepMimic character file")
    skeleton = data.get("Skeleton") if isinstance(data, dict) else None
    joints = skeleton.get("Joints") if isinstance(skeleton, dict) else None
    if not isinstance(joints, list) or not joints:
        raise MotionFormatError(f"{path}: field 'Skeleton.Joints' must be a non-empty list")
    names, types, parents, offsets = [], [], [], []
    for i, joint in enumerate(joints):
        where = f"{path}: field 'Skeleton.Joints[{i}]"
        if not isinstance(joint, dict):
            raise MotionFormatError(f"{where}' must be an object")
        name, kind, parent = joint.get("Name"), joint.get("Type"), joint.get("Parent")
        if name not in DEEPMIMIC_TO_HUMANOID:
            raise MotionFormatError(f"{where}.Name' is {name!r}, not a joint of DeepMimic's humanoid3d (known: {', '.join(DEEPMIMIC_TO_HUMANOID)})")
        if name in names:
            raise MotionFormatError(f"{where}.Name' repeats joint {name!r}")
        if kind not in PARAM_SIZES:
            raise MotionFormatError(f"{where}.Type' is {kind!r}; this reader knows {', '.join(PARAM_SIZES)}")
        if type(parent) is not int or not (parent == -1 if i == 0 else 0 <= parent < i):
            raise MotionFormatError(f"{where}.Parent' is {parent!r}: the first joint is the root (-1), every other names an earlier joint")
        if (i == 0) != (kind == "none"):
            raise MotionFormatError(f"{where}.Type' is {kind!r}: exactly the root (joint 0) has type 'none'")
        for axis in "XYZ":
            if _finite_number(joint.get(f"AttachTheta{axis}", 0.0), f"{where}.AttachTheta{axis}'") != 0.0:
                raise MotionFormatError(f"{where}.AttachTheta{axis}' is not 0: rotated joint frames are not supported")
        names.append(name)
        types.append(kind)
        parents.append(parent)
        offsets.append([_finite_number(joint.get(f"Attach{axis}"), f"{where}.Attach{axis}'") for axis in "XYZ"])
    return DeepMimicSkeleton(str(path), tuple(names), tuple(types), np.array(parents, dtype=np.int64), np.array(offsets, dtype=np.float64))


def find_skeleton_file(motion_path: Path, levels: int = 3) -> Path:
    """``characters/humanoid3d.txt`` in the nearest folder above the motion (DeepMimic's ``data/`` layout)."""
    tried = []
    for folder in list(motion_path.resolve().parents)[:levels]:
        candidate = folder / SKELETON_FILE
        if candidate.is_file():
            return candidate
        tried.append(str(candidate))
    raise FileNotFoundError(f"{motion_path}: no DeepMimic character file beside it; looked for {', '.join(tried)}")


def _read_frames(path: Path, data: Any, width: int) -> np.ndarray:
    if not isinstance(data, dict):
        raise MotionFormatError(f"{path}: expected a JSON object with 'Loop' and 'Frames', got {type(data).__name__}")
    frames = data.get("Frames")
    if not isinstance(frames, list):
        raise MotionFormatError(f"{path}: field 'Frames' must be a list of frames, got {type(frames).__name__}")
    if len(frames) < 2:
        raise MotionFormatError(f"{path}: field 'Frames' needs at least 2 frames, has {len(frames)}")
    for t, frame in enumerate(frames):
        if not isinstance(frame, list) or len(frame) != width:
            got = f"{len(frame)} values" if isinstance(frame, list) else type(frame).__name__
            raise MotionFormatError(f"{path}: field 'Frames[{t}]' must hold {width} numbers for this skeleton, got {got}")
        for k, value in enumerate(frame):
            if not _is_finite_number(value):
                _finite_number(value, f"{path}: field 'Frames[{t}][{k}]'")
    return np.asarray(frames, dtype=np.float64)


def _frame_times(path: Path, durations: np.ndarray) -> np.ndarray:
    """Frame start times from the per-frame durations (the last frame's duration is unused)."""
    steps = durations[:-1]
    bad = np.flatnonzero(~(steps > 0))
    if bad.size:
        raise MotionFormatError(f"{path}: field 'Frames[{bad[0]}][0]' (duration) must be positive, got {steps[bad[0]]!r}")
    if durations[-1] < 0:
        raise MotionFormatError(f"{path}: field 'Frames[{len(durations) - 1}][0]' (duration) must not be negative")
    return np.concatenate([[0.0], np.cumsum(steps)])


def _unit_quaternions(path: Path, wxyz: np.ndarray, first_column: int) -> tuple[np.ndarray, float]:
    """xyzw unit quaternions from (T, 4) wxyz values, and the largest norm deviation seen."""
    norm = np.linalg.norm(wxyz, axis=-1)
    bad = np.flatnonzero(norm < MIN_QUAT_NORM)
    if bad.size:
        raise MotionFormatError(f"{path}: field 'Frames[{bad[0]}][{first_column}:{first_column + 4}]' is no rotation (quaternion norm {norm[bad[0]]:.3g})")
    q = wxyz / norm[:, None]
    return q[:, [1, 2, 3, 0]], float(np.abs(norm - 1.0).max())


def _resample(times: np.ndarray, root_pos: np.ndarray, local_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Put irregularly timed frames on a uniform grid at the median step (linear positions, slerped rotations)."""
    total = float(times[-1])
    n = int(round(total / float(np.median(np.diff(times))))) + 1
    grid = np.linspace(0.0, total, n)
    hi = np.clip(np.searchsorted(times, grid, side="right"), 1, len(times) - 1)
    lo = hi - 1
    w = (grid - times[lo]) / (times[hi] - times[lo])
    pos = root_pos[lo] + w[:, None] * (root_pos[hi] - root_pos[lo])
    q0, q1 = torch.as_tensor(local_rot[lo]), torch.as_tensor(local_rot[hi])
    weight = torch.as_tensor(w)[:, None, None].expand(q0.shape[:-1] + (1,))
    return pos, rot.quat_slerp(q0, q1, weight).numpy(), (n - 1) / total


def _to_z_up(q_xyzw: np.ndarray) -> np.ndarray:
    """A rotation expressed in DeepMimic's frame, expressed in ours: R q R^-1."""
    r = torch.tensor(Y_UP_TO_Z_UP, dtype=torch.float64).expand(q_xyzw.shape)
    return rot.quat_mul(rot.quat_mul(r, torch.as_tensor(q_xyzw)), rot.quat_conjugate(r)).numpy()


def _vectors_to_z_up(v: np.ndarray) -> np.ndarray:
    r = torch.tensor(Y_UP_TO_Z_UP, dtype=torch.float64).expand(v.shape[:-1] + (4,))
    return rot.quat_rotate(r, torch.as_tensor(v, dtype=torch.float64)).numpy()


def load_deepmimic_motion(path: str | Path, skeleton: str | Path | DeepMimicSkeleton | None = None) -> MotionClip:
    """Read a DeepMimic motion into a :class:`MotionClip` of the humanoid's bodies, z-up.

    ``skeleton`` is the character file (or one already read); by default the nearest
    ``characters/humanoid3d.txt`` above the motion. ``meta`` records ``loop`` (True for
    ``"Loop": "wrap"``), whether the frames were resampled to a uniform rate, and the largest
    quaternion-norm deviation that was normalized away.
    """
    path = Path(path)
    if not isinstance(skeleton, DeepMimicSkeleton):
        skeleton = load_deepmimic_skeleton(skeleton if skeleton is not None else find_skeleton_file(path))
    data = read_json_file(path, "DeepMimic motion")
    frames = _read_frames(path, data, skeleton.frame_width)
    loop = data.get("Loop", "none")
    if loop not in LOOP_MODES:
        raise MotionFormatError(f"{path}: field 'Loop' is {loop!r}; expected one of {LOOP_MODES}")

    t_len, j_len = frames.shape[0], len(skeleton.names)
    local = np.zeros((t_len, j_len, 4))
    local[..., 3] = 1.0
    root_pos = frames[:, 1:4]
    norm_deviation = 0.0
    column = 4  # after the duration and the root position: the root's quaternion comes first
    for j, kind in enumerate(skeleton.types):
        if kind in ("none", "spherical"):
            local[:, j], dev = _unit_quaternions(path, frames[:, column : column + 4], column)
            norm_deviation = max(norm_deviation, dev)
            column += 4
        elif kind == "revolute":
            axis = torch.tensor(REVOLUTE_AXIS, dtype=torch.float64).expand(t_len, 3)
            local[:, j] = rot.quat_from_axis_angle(axis, torch.as_tensor(frames[:, column])).numpy()
            column += 1

    times = _frame_times(path, frames[:, 0])
    steps = np.diff(times)
    resampled = bool(np.ptp(steps) > UNIFORM_TIME_TOLERANCE * np.median(steps))
    if resampled:
        root_pos, local, fps = _resample(times, root_pos, local)
    else:
        fps = (t_len - 1) / float(times[-1])

    offsets = _vectors_to_z_up(skeleton.offsets)
    offsets[0] = 0.0  # the root's place is the frame's root position
    return MotionClip(
        name=path.stem,
        fps=fps,
        node_names=[DEEPMIMIC_TO_HUMANOID[n] for n in skeleton.names],
        parent_indices=skeleton.parents.copy(),
        local_translation=offsets,
        root_translation=_vectors_to_z_up(root_pos),
        local_rotation=_to_z_up(local),
        source=str(path),
        meta={"loop": loop == "wrap", "resampled": resampled, "quat_norm_deviation": norm_deviation, "skeleton": skeleton.source},
    )


def looks_like_deepmimic_motion(path: Path) -> bool:
    """Cheap test for folder scans: a ``.txt`` holding a JSON object (a README or licence note is not)."""
    try:
        with open(path, "rb") as f:
            head = f.read(64).lstrip()
    except OSError:
        return False
    return head.startswith(b"{")
