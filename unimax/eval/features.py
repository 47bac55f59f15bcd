"""What the reconstruction score compares: each frame's pose and root velocity in its own heading frame.

A frame is described by

- ``pose`` — every body's origin (the joint positions) relative to the point on the
  ground under the root, rotated into the root's heading frame. The root's height is
  kept (it is the z of the root's own entry), so a character lying on the floor does not
  match a standing frame with the same limb layout; the world x-y position and the
  heading are removed, so the score is the same wherever the character stands and
  whichever way it faces.
- ``root_vel`` — the root's linear velocity in the same heading frame.

Reference frames (a :class:`~unimax.motion.motion_lib.MotionLib`) and generated
frames (simulated states) go through the same function, so they are comparable by
construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from unimax import rotations as rot

Tensor = torch.Tensor


@dataclass
class FrameFeatures:
    """A flat batch of frames: ``pose`` (N, 3B) and ``root_vel`` (N, 3), float32."""

    pose: Tensor
    root_vel: Tensor

    def __post_init__(self) -> None:
        if self.pose.dim() != 2 or self.root_vel.dim() != 2 or self.pose.shape[0] != self.root_vel.shape[0]:
            raise ValueError(f"FrameFeatures needs pose (N, 3B) and root_vel (N, 3), got {tuple(self.pose.shape)} and {tuple(self.root_vel.shape)}")
        if self.pose.shape[1] % 3 or self.root_vel.shape[1] != 3:
            raise ValueError(f"pose must have 3 numbers per body and root_vel 3, got {self.pose.shape[1]} and {self.root_vel.shape[1]}")

    def __len__(self) -> int:
        return int(self.pose.shape[0])

    @property
    def num_bodies(self) -> int:
        return int(self.pose.shape[1] // 3)

    def index(self, idx: Tensor | slice) -> "FrameFeatures":
        return FrameFeatures(self.pose[idx], self.root_vel[idx])

    @staticmethod
    def cat(parts: list["FrameFeatures"]) -> "FrameFeatures":
        return FrameFeatures(torch.cat([p.pose for p in parts]), torch.cat([p.root_vel for p in parts]))


def frame_features(body_pos: Tensor, root_rot: Tensor, root_vel: Tensor) -> FrameFeatures:
    """Features of frames with any leading shape: ``body_pos`` (..., B, 3) world, ``root_rot`` (..., 4) xyzw, ``root_vel`` (..., 3) world.

    Body 0 must be the root. Computed in float64, returned as float32 (flattened to (N, ·)).
    """
    if body_pos.shape[-1] != 3 or body_pos.dim() < 2:
        raise ValueError(f"body_pos must be (..., B, 3), got {tuple(body_pos.shape)}")
    lead = body_pos.shape[:-2]
    if root_rot.shape != lead + (4,) or root_vel.shape != lead + (3,):
        raise ValueError(f"root_rot must be {tuple(lead) + (4,)} and root_vel {tuple(lead) + (3,)}, got {tuple(root_rot.shape)} and {tuple(root_vel.shape)}")
    b = body_pos.shape[-2]
    pos = body_pos.reshape(-1, b, 3).to(torch.float64)
    q = root_rot.reshape(-1, 4).to(torch.float64)
    vel = root_vel.reshape(-1, 3).to(torch.float64)
    origin = pos[:, 0].clone()
    origin[:, 2] = 0.0  # keep heights: the origin is the ground point under the root
    heading_inv = rot.heading_quat_inverse(q)
    local = rot.quat_rotate(heading_inv.unsqueeze(1).expand(-1, b, 4), pos - origin.unsqueeze(1))
    local_vel = rot.quat_rotate(heading_inv, vel)
    return FrameFeatures(local.reshape(-1, 3 * b).to(torch.float32), local_vel.to(torch.float32))


def state_features(state) -> FrameFeatures:
    """Features of a MotionState / SimFrame-like object (``body_pos``, ``root_rot``, ``root_vel``)."""
    return frame_features(state.body_pos, state.root_rot, state.root_vel)


def reference_features(lib) -> FrameFeatures:
    """Features of every frame of a :class:`~unimax.motion.motion_lib.MotionLib`, clips end to end."""
    return state_features(lib.frames)


def frame_clip_ids(lib) -> Tensor:
    """Clip id of every frame of a MotionLib, in ``lib.frames`` order."""
    return torch.repeat_interleave(torch.arange(lib.num_clips, device=lib.num_frames.device), lib.num_frames)
