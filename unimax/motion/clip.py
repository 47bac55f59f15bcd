"""One motion clip of a skeleton, as plain numpy arrays.

This is the common currency between file readers (poselib ``.npy``, our ``.npz``)
and :class:`~unimax.motion.motion_lib.MotionLib`. Rotations are quaternions in
**xyzw** order; ``local_rotation[:, 0]`` is the root's world rotation and every
other joint's rotation is relative to its parent (poselib's convention).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from unimax import rotations as rot


# Plausible frame rates of a motion file. Below 1 frame per second a "clip" is a slide show
# that no capture or animation tool writes, and its duration in seconds becomes huge (fps=1e-6
# made ``encoder train`` allocate 30 GB of windows); above 1000 lies beyond the fastest
# optical motion capture (a few hundred Hz), so such a value is a mistake of units, not data.
MIN_FPS = 1.0
MAX_FPS = 1000.0


class MotionFormatError(ValueError):
    """A motion file that cannot be read; the message names the file and the field."""


@dataclass
class MotionClip:
    name: str
    fps: float
    node_names: list[str]
    parent_indices: np.ndarray  # (J,) int, -1 for the root
    local_translation: np.ndarray  # (J, 3) offset of each joint in its parent's frame
    root_translation: np.ndarray  # (T, 3) world position of the root
    local_rotation: np.ndarray  # (T, J, 4) xyzw
    global_velocity: np.ndarray | None = None  # (T, J, 3) world linear velocity per joint
    global_angular_velocity: np.ndarray | None = None  # (T, J, 3) world angular velocity
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    @property
    def num_frames(self) -> int:
        return int(self.root_translation.shape[0])

    @property
    def num_joints(self) -> int:
        return len(self.node_names)

    @property
    def duration(self) -> float:
        """Time between the first and last frame, in seconds."""
        return (self.num_frames - 1) / self.fps

    def validate(self) -> None:
        where = self.source or self.name
        j = len(self.node_names)

        def need(cond: bool, what: str) -> None:
            if not cond:
                raise MotionFormatError(f"{where}: {what}")

        need(
            bool(MIN_FPS <= self.fps <= MAX_FPS),
            f"field 'fps' is {self.fps}, outside the plausible {MIN_FPS:g}-{MAX_FPS:g} frames per second",
        )
        need(self.parent_indices.shape == (j,), f"field 'parent_indices' has shape {self.parent_indices.shape}, expected ({j},)")
        need(self.local_translation.shape == (j, 3), f"field 'local_translation' has shape {self.local_translation.shape}, expected ({j}, 3)")
        need(self.root_translation.ndim == 2 and self.root_translation.shape[1] == 3, f"field 'root_translation' has shape {self.root_translation.shape}, expected (T, 3)")
        t = self.root_translation.shape[0]
        need(t >= 2, f"needs at least 2 frames, has {t}")
        need(self.local_rotation.shape == (t, j, 4), f"field 'rotation' has shape {self.local_rotation.shape}, expected ({t}, {j}, 4)")
        for name, arr in (("global_velocity", self.global_velocity), ("global_angular_velocity", self.global_angular_velocity)):
            if arr is not None:
                need(arr.shape == (t, j, 3), f"field '{name}' has shape {arr.shape}, expected ({t}, {j}, 3)")
        need(self.parent_indices[0] == -1, "the first node must be the root (parent -1)")
        need(all(0 <= p < i for i, p in enumerate(self.parent_indices[1:], start=1)), "parents must precede their children")
        for name, arr in self.float_fields().items():
            need(bool(np.isfinite(arr).all()), f"field '{name}' contains {_non_finite_kind(arr)} values")
        norms = np.linalg.norm(self.local_rotation, axis=-1)
        need(bool(np.all(np.abs(norms - 1.0) < 1e-3)), "field 'rotation' holds quaternions that are not unit length")

    def float_fields(self) -> dict[str, np.ndarray]:
        """The real-valued arrays of the clip by file field name (velocities when stored)."""
        fields = {
            "local_translation": self.local_translation,
            "root_translation": self.root_translation,
            "rotation": self.local_rotation,
            "global_velocity": self.global_velocity,
            "global_angular_velocity": self.global_angular_velocity,
        }
        return {name: arr for name, arr in fields.items() if arr is not None}

    def global_transforms(self, dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
        """World (positions (T,J,3), rotations (T,J,4)) of every joint by skeleton forward kinematics."""
        local_rot = torch.as_tensor(self.local_rotation, dtype=dtype)
        offsets = torch.as_tensor(self.local_translation, dtype=dtype)
        root = torch.as_tensor(self.root_translation, dtype=dtype)
        pos: list[torch.Tensor] = []
        quat: list[torch.Tensor] = []
        for i, p in enumerate(self.parent_indices.tolist()):
            if p < 0:
                pos.append(root)
                quat.append(rot.quat_normalize(local_rot[:, i]))
            else:
                pos.append(pos[p] + rot.quat_rotate(quat[p], offsets[i].expand(root.shape[0], 3)))
                quat.append(rot.quat_normalize(rot.quat_mul(quat[p], local_rot[:, i])))
        return torch.stack(pos, dim=1), torch.stack(quat, dim=1)


def _non_finite_kind(arr: np.ndarray) -> str:
    """'NaN', 'infinite' or both: which one tells the user what went wrong upstream."""
    kinds = [k for k, bad in (("NaN", np.isnan(arr).any()), ("infinite", np.isinf(arr).any())) if bad]
    return " and ".join(kinds)
