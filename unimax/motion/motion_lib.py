"""MotionLib: a dataset of clips on a character, as tensors ready for batched sampling.

Every clip is converted once to the character's joint coordinates (MuJoCo ``qpos``
layout: root position, root rotation, hinge angles) and to world body states by the
character's own forward kinematics, so what the simulator is given and what the
discriminator is shown come from one source. Frames of all clips are stored end to
end; ``clip_start[i]`` is the first frame of clip ``i``.

Velocities use one estimator for everything (the one poselib used to make the ASE
files): central differences of positions, forward differences of rotations, both
smoothed with a Gaussian of sigma = 2 frames. On the Sword&Shield files this
reproduces the stored ``global_velocity`` to ~1e-6 m/s.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from unimax.character.character import Character
from unimax.character.kinematics import dof_trajectory_from_local_rotations, forward_kinematics
from unimax import rotations as rot
from unimax.motion.clip import MotionClip, MotionFormatError
from unimax.motion.manifest import load_dataset

Tensor = torch.Tensor

VELOCITY_SMOOTHING_SIGMA = 2.0  # frames; poselib's value


class DroppedBodiesWarning(UserWarning):
    """Clips of a dataset carry bodies the character lacks; they are ignored (e.g. Sword&Shield on the humanoid)."""


@dataclass
class MotionState:
    """Character state at a batch of times. Rotations xyzw; velocities in the world frame."""

    root_pos: Tensor  # (N, 3)
    root_rot: Tensor  # (N, 4)
    root_vel: Tensor  # (N, 3)
    root_ang_vel: Tensor  # (N, 3)
    dof_pos: Tensor  # (N, D)
    dof_vel: Tensor  # (N, D)
    body_pos: Tensor  # (N, B, 3)
    body_rot: Tensor  # (N, B, 4)
    body_vel: Tensor  # (N, B, 3)
    body_ang_vel: Tensor  # (N, B, 3)

    def index(self, idx: Tensor | slice) -> "MotionState":
        return MotionState(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})


def gaussian_smooth(x: np.ndarray, sigma: float = VELOCITY_SMOOTHING_SIGMA) -> np.ndarray:
    """1-D Gaussian filter along axis 0 with edge padding (scipy's ``mode='nearest'``, truncate 4)."""
    radius = int(4.0 * sigma + 0.5)
    k = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (k / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.concatenate([np.repeat(x[:1], radius, 0), x, np.repeat(x[-1:], radius, 0)], axis=0)
    out = np.zeros_like(x, dtype=np.float64)
    for i, w in enumerate(kernel):
        out += w * padded[i : i + x.shape[0]]
    return out


def linear_velocity(pos: np.ndarray, fps: float) -> np.ndarray:
    return gaussian_smooth(np.gradient(pos, axis=0) * fps)


def angular_velocity(quat_xyzw: np.ndarray, fps: float) -> np.ndarray:
    q = torch.as_tensor(quat_xyzw, dtype=torch.float64)
    w = np.zeros(quat_xyzw.shape[:-1] + (3,))
    w[:-1] = rot.quat_log_velocity(q[:-1], q[1:], 1.0 / fps).numpy()
    return gaussian_smooth(w)


def continuous_quats(q: np.ndarray) -> np.ndarray:
    """Flip signs along time (axis 0) so consecutive quaternions lie on the same hemisphere."""
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    signs = np.concatenate([np.ones_like(dots[:1]), np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)])
    return q * signs[..., None]


@dataclass
class _ClipFrames:
    """One clip converted to the character (float64 numpy)."""

    root_pos: np.ndarray
    root_rot: np.ndarray
    dof_pos: np.ndarray
    body_pos: np.ndarray
    body_rot: np.ndarray


def dropped_bodies(clip: MotionClip, character: Character) -> list[str]:
    """Bodies of the clip's skeleton that the character lacks: :func:`convert_clip` ignores them."""
    kept = set(character.body_names)
    return [n for n in clip.node_names if n not in kept]


def warn_dropped_bodies(clips: list[MotionClip], character: Character) -> None:
    """One warning per dataset naming the ignored bodies (Sword&Shield on the humanoid loses sword and shield)."""
    dropping = [(c, dropped_bodies(c, character)) for c in clips]
    dropping = [(c, d) for c, d in dropping if d]
    if not dropping:
        return
    names = list(dict.fromkeys(n for _, d in dropping for n in d))
    first = dropping[0][0]
    warnings.warn(
        f"{len(dropping)} clip(s) (e.g. {first.source or first.name}) have bodies {names} that character "
        f"'{character.name}' lacks: their motion is ignored; use a character that has them to keep it",
        DroppedBodiesWarning,
        stacklevel=3,
    )


def convert_clip(clip: MotionClip, character: Character) -> _ClipFrames:
    """Map a clip's skeleton onto the character by body name and compute joint angles and FK."""
    index = {n: i for i, n in enumerate(clip.node_names)}
    missing = [b for b in character.body_names if b not in index]
    if missing:
        raise MotionFormatError(f"{clip.source or clip.name}: skeleton lacks bodies {missing} of character '{character.name}'")
    order = [index[b] for b in character.body_names]
    local = torch.as_tensor(clip.local_rotation[:, order], dtype=torch.float64)
    root_pos = torch.as_tensor(clip.root_translation, dtype=torch.float64)
    root_rot = rot.quat_normalize(local[:, 0])
    dof_t = dof_trajectory_from_local_rotations(character, local)  # continuous in time: sound to interpolate
    dof = dof_t.numpy()
    body_pos, body_rot = forward_kinematics(character, root_pos, root_rot, dof_t)
    return _ClipFrames(root_pos.numpy(), continuous_quats(root_rot.numpy()), dof, body_pos.numpy(), continuous_quats(body_rot.numpy()))


class MotionLib:
    """Clips of one character as flat frame tensors with per-clip offsets."""

    def __init__(
        self,
        clips: list[MotionClip],
        character: Character,
        weights: list[float] | None = None,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        if not clips:
            raise ValueError("MotionLib needs at least one clip")
        self.character = character
        self.clips = clips
        self.device = torch.device(device)
        self.dtype = dtype
        self.clip_names = [c.name for c in clips]
        w = np.ones(len(clips)) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != (len(clips),) or (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"weights must be {len(clips)} non-negative numbers with a positive sum")
        self.clip_weights = torch.as_tensor(w / w.sum(), dtype=torch.float64, device=self.device)

        warn_dropped_bodies(clips, character)
        per_clip = {name: [] for name in ("root_pos", "root_rot", "root_vel", "root_ang_vel", "dof_pos", "dof_vel", "body_pos", "body_rot", "body_vel", "body_ang_vel")}
        for clip in clips:
            fr = convert_clip(clip, character)
            body_vel = linear_velocity(fr.body_pos, clip.fps)
            body_ang_vel = angular_velocity(fr.body_rot, clip.fps)
            per_clip["root_pos"].append(fr.root_pos)
            per_clip["root_rot"].append(fr.root_rot)
            per_clip["root_vel"].append(body_vel[:, 0])
            per_clip["root_ang_vel"].append(body_ang_vel[:, 0])
            per_clip["dof_pos"].append(fr.dof_pos)
            per_clip["dof_vel"].append(gaussian_smooth(np.gradient(fr.dof_pos, axis=0) * clip.fps))
            per_clip["body_pos"].append(fr.body_pos)
            per_clip["body_rot"].append(fr.body_rot)
            per_clip["body_vel"].append(body_vel)
            per_clip["body_ang_vel"].append(body_ang_vel)
        self.frames = MotionState(**{k: torch.as_tensor(np.concatenate(v), dtype=dtype, device=self.device) for k, v in per_clip.items()})

        self.num_frames = torch.tensor([c.num_frames for c in clips], dtype=torch.long, device=self.device)
        self.clip_start = torch.cumsum(self.num_frames, 0) - self.num_frames
        self.fps = torch.tensor([c.fps for c in clips], dtype=torch.float64, device=self.device)
        self.durations = (self.num_frames - 1).to(torch.float64) / self.fps

    # ----------------------------------------------------------------- loading
    @classmethod
    def from_path(cls, path: str | Path, character: Character, **kwargs) -> "MotionLib":
        """Load a manifest, a folder of ``.npy``/``.npz`` clips, or a single file."""
        clips, weights = load_dataset(path)
        return cls(clips, character, weights=weights, **kwargs)

    @property
    def num_clips(self) -> int:
        return len(self.clips)

    def clip_index(self, name: str) -> int:
        """Index of a clip by exact name, or by a unique substring (e.g. 'RunForward')."""
        if name in self.clip_names:
            return self.clip_names.index(name)
        hits = [i for i, n in enumerate(self.clip_names) if name in n]
        if len(hits) != 1:
            raise KeyError(f"clip '{name}' matches {len(hits)} clips; known: {self.clip_names}")
        return hits[0]

    def dataset_hash(self) -> str:
        """Identity of the dataset: clip names and their raw frames (so a changed clip changes it)."""
        h = hashlib.sha256()
        for clip in self.clips:
            h.update(clip.name.encode())
            h.update(np.ascontiguousarray(clip.root_translation, dtype=np.float64).tobytes())
            h.update(np.ascontiguousarray(clip.local_rotation, dtype=np.float64).tobytes())
        return h.hexdigest()

    # ---------------------------------------------------------------- sampling
    def sample_clips(self, n: int, generator: torch.Generator | None = None) -> Tensor:
        return torch.multinomial(self.clip_weights, n, replacement=True, generator=generator)

    def sample_times(self, clip_ids: Tensor, generator: torch.Generator | None = None, truncate: float = 0.0) -> Tensor:
        """Uniform times in [0, duration - truncate] of each clip (float64 seconds)."""
        u = torch.rand(clip_ids.shape, dtype=torch.float64, device=self.device, generator=generator)
        return u * (self.durations[clip_ids] - truncate).clamp_min(0.0)

    def frame_blend(self, clip_ids: Tensor, times: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Global frame indices (f0, f1) around each time and the blend weight in [0, 1]."""
        times = times.to(torch.float64)
        n = self.num_frames[clip_ids]
        phase = (times / self.durations[clip_ids]).clamp(0.0, 1.0)
        pos = phase * (n - 1).to(torch.float64)
        f0 = pos.floor().long().clamp(max=n - 1)
        f1 = torch.minimum(f0 + 1, n - 1)
        blend = (pos - f0.to(torch.float64)).clamp(0.0, 1.0)
        start = self.clip_start[clip_ids]
        return start + f0, start + f1, blend

    def state(self, clip_ids: Tensor, times: Tensor) -> MotionState:
        """Interpolated state: root and joint angles and all velocities linearly, root rotation by
        slerp; body positions and rotations by forward kinematics of the interpolated pose, so a
        state between frames is one the character can actually take."""
        f0, f1, blend = self.frame_blend(clip_ids, times)
        b = blend.to(self.dtype)
        out = {}
        for f in fields(MotionState):
            if f.name in ("body_pos", "body_rot"):
                continue
            a0 = getattr(self.frames, f.name)[f0]
            a1 = getattr(self.frames, f.name)[f1]
            w = b.view(b.shape + (1,) * (a0.dim() - b.dim()))
            if f.name.endswith("_rot"):
                out[f.name] = rot.quat_slerp(a0, a1, w.expand(a0.shape[:-1] + (1,)))
            else:
                out[f.name] = a0 + w * (a1 - a0)
        out["body_pos"], out["body_rot"] = forward_kinematics(self.character, out["root_pos"], out["root_rot"], out["dof_pos"])
        return MotionState(**out)

    # ----------------------------------------------------------------- windows
    def window_times(self, clip_id: int, window_frames: int = 60, fps: float = 30.0, stride_frames: int = 1) -> Tensor:
        """Start-aligned sample times (W, window_frames) of every overlapping 2-s sub-motion.

        The clip is resampled at ``fps``. A clip shorter than the window is loop-padded:
        times wrap around its duration, and there is one window per starting frame.
        """
        duration = float(self.durations[clip_id])
        span = (window_frames - 1) / fps
        offsets = torch.arange(window_frames, dtype=torch.float64, device=self.device) / fps
        if duration + 1e-9 >= span:
            num = int(math.floor((duration - span) * fps + 1e-6)) // stride_frames + 1
            starts = torch.arange(num, dtype=torch.float64, device=self.device) * stride_frames / fps
            return starts[:, None] + offsets[None, :]
        num = max(1, int(math.floor(duration * fps + 1e-6)) // stride_frames)
        starts = torch.arange(num, dtype=torch.float64, device=self.device) * stride_frames / fps
        # loop over the period [0, duration): the frame at `duration` is followed by frame 0
        period = duration + 1.0 / fps
        times = torch.remainder(starts[:, None] + offsets[None, :], period)
        return times.clamp(max=duration)

    def windows_per_clip(self, window_frames: int = 60, fps: float = 30.0, stride_frames: int = 1) -> list[int]:
        return [int(self.window_times(i, window_frames, fps, stride_frames).shape[0]) for i in range(self.num_clips)]
