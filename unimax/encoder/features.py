"""Windows of per-frame motion features: the encoder's samples, one class per clip.

Every overlapping 2-s sub-motion of a clip (``MotionLib.window_times``, loop-padded for
short clips) is one sample of that clip's class. Windows share almost all their frames,
so features are computed once per *distinct* sample time and a window is a row of
indices into that table: 6819 windows of Sword&Shield need a ~12k-row table instead of
409k frames.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from unimax.character.character import Character
from unimax.encoder.config import FrameFeature
from unimax.envs.observations import discriminator_observation_from_state, policy_observation
from unimax.motion.motion_lib import MotionLib, MotionState

Tensor = torch.Tensor
FrameFeatureFn = Callable[[Character, MotionState], Tensor]


def _amp_features(character: Character, state: MotionState) -> Tensor:
    return discriminator_observation_from_state(character, state)


def _policy_features(character: Character, state: MotionState) -> Tensor:
    return policy_observation(state.body_pos, state.body_rot, state.body_vel, state.body_ang_vel)


# name -> per-frame feature of a MotionState-like object; "amp" is what the discriminator sees
FRAME_FEATURES: dict[FrameFeature, FrameFeatureFn] = {"amp": _amp_features, "policy": _policy_features}


def frame_features(name: str, character: Character, state: MotionState) -> Tensor:
    """Per-frame features ``(N, F)`` of a batch of states, by registered name."""
    if name not in FRAME_FEATURES:
        raise ValueError(f"unknown frame feature '{name}'; known: {sorted(FRAME_FEATURES)}")
    return FRAME_FEATURES[name](character, state)


def sliding_windows(frames: Tensor, window_frames: int = 60, stride_frames: int = 1) -> Tensor:
    """Every ``window_frames``-long window of a ``(..., T, F)`` frame sequence: ``(..., W, window_frames, F)``.

    For rollouts recorded at the encoder's fps (30 Hz control = 30 fps windows); a view, no copy.
    """
    if frames.shape[-2] < window_frames:
        raise ValueError(f"need at least {window_frames} frames for one window, got {frames.shape[-2]}")
    return frames.unfold(-2, window_frames, stride_frames).transpose(-1, -2)


@dataclass
class WindowDataset:
    """All windows of a MotionLib: ``table[index[w]]`` is window ``w`` (window_frames, F)."""

    table: Tensor  # (T, F) float32 features of distinct sample times
    index: Tensor  # (W, window_frames) long rows of `table`
    labels: Tensor  # (W,) long clip id
    clip_names: list[str]
    durations: list[float]  # seconds, of each clip
    dataset_hash: str
    duplicate_groups: list[list[int]]  # clips with byte-identical frames (indistinguishable classes)
    feature_name: str
    window_frames: int
    fps: float
    stride_frames: int
    character_name: str

    @property
    def num_windows(self) -> int:
        return int(self.index.shape[0])

    @property
    def num_classes(self) -> int:
        return len(self.clip_names)

    @property
    def feature_dim(self) -> int:
        return int(self.table.shape[1])

    def windows_per_class(self) -> Tensor:
        return torch.bincount(self.labels, minlength=self.num_classes)

    def windows(self, ids: Tensor | None = None) -> Tensor:
        """Materialized raw windows ``(len(ids), window_frames, F)`` (all when ``ids`` is None)."""
        idx = self.index if ids is None else self.index[ids]
        return self.table[idx]


def duplicate_groups(lib: MotionLib) -> list[list[int]]:
    """Groups (size ≥ 2) of clips whose raw frames are byte-identical, whatever their names."""
    by_hash: dict[str, list[int]] = {}
    for i, clip in enumerate(lib.clips):
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(clip.root_translation, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(clip.local_rotation, dtype=np.float64).tobytes())
        h.update(np.float64(clip.fps).tobytes())
        by_hash.setdefault(h.hexdigest(), []).append(i)
    return [g for g in by_hash.values() if len(g) > 1]


def build_window_dataset(
    lib: MotionLib,
    feature_name: str = "amp",
    window_frames: int = 60,
    fps: float = 30.0,
    stride_frames: int = 1,
) -> WindowDataset:
    """Compute every window of every clip once (float32 features, float64 times)."""
    tables, indices, labels = [], [], []
    offset = 0
    for clip_id in range(lib.num_clips):
        times = lib.window_times(clip_id, window_frames, fps, stride_frames)  # (W, window_frames)
        # k/fps + j/fps and (k+j)/fps differ in the last bit; key on nanoseconds so they coincide
        keys = torch.round(times * 1e9).long()
        uniq, inverse = torch.unique(keys.reshape(-1), return_inverse=True)
        first = torch.full((uniq.numel(),), -1, dtype=torch.long)
        first.scatter_reduce_(0, inverse, torch.arange(inverse.numel()), reduce="amin", include_self=False)
        clip_times = times.reshape(-1)[first]
        state = lib.state(torch.full((clip_times.numel(),), clip_id, dtype=torch.long, device=lib.device), clip_times)
        tables.append(frame_features(feature_name, lib.character, state).to(torch.float32).cpu())
        indices.append(inverse.reshape(times.shape).cpu() + offset)
        labels.append(torch.full((times.shape[0],), clip_id, dtype=torch.long))
        offset += uniq.numel()
    return WindowDataset(
        table=torch.cat(tables),
        index=torch.cat(indices),
        labels=torch.cat(labels),
        clip_names=list(lib.clip_names),
        durations=[float(d) for d in lib.durations],
        dataset_hash=lib.dataset_hash(),
        duplicate_groups=duplicate_groups(lib),
        feature_name=feature_name,
        window_frames=window_frames,
        fps=fps,
        stride_frames=stride_frames,
        character_name=lib.character.name,
    )


def window_statistics(data: WindowDataset, std_floor: float) -> tuple[Tensor, Tensor]:
    """Per-dimension mean/std of frames *as windows see them* (a frame counts once per window)."""
    counts = torch.bincount(data.index.reshape(-1), minlength=data.table.shape[0]).to(torch.float64)
    x = data.table.to(torch.float64)
    total = counts.sum()
    mean = (counts[:, None] * x).sum(0) / total
    var = (counts[:, None] * (x - mean) ** 2).sum(0) / total
    return mean.to(torch.float32), var.sqrt().clamp_min(std_floor).to(torch.float32)
