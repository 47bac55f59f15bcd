"""Planar goal geometry in the character's heading frame.

Task observations give goals relative to where the character stands and faces (ASE's
``calc_heading_quat_inv``), so a policy learned facing +x works facing anywhere. The heading
is read off the root rotation without trigonometry (:func:`unimax.rotations.heading_cos_sin`).
"""

from __future__ import annotations

import torch

from unimax import rotations as rot

Tensor = torch.Tensor


def facing_xy(root_rot: Tensor) -> Tensor:
    """(N, 2) unit vector the character faces in the ground plane (its root's x axis, heading only)."""
    cos, sin = rot.heading_cos_sin(root_rot)
    return torch.stack([cos, sin], dim=-1)


def to_heading_frame(root_rot: Tensor, vec_xy: Tensor) -> Tensor:
    """World ground-plane vectors (N, 2) in the heading frame of ``root_rot`` (N, 4 xyzw): x = ahead, y = left."""
    cos, sin = rot.heading_cos_sin(root_rot)
    x, y = vec_xy.unbind(-1)
    return torch.stack([cos * x + sin * y, -sin * x + cos * y], dim=-1)


def from_heading_frame(root_rot: Tensor, vec_xy: Tensor) -> Tensor:
    """The inverse of :func:`to_heading_frame`: heading-frame ground vectors back in the world frame."""
    cos, sin = rot.heading_cos_sin(root_rot)
    x, y = vec_xy.unbind(-1)
    return torch.stack([cos * x - sin * y, sin * x + cos * y], dim=-1)


def unit_xy(angle: Tensor) -> Tensor:
    """(N, 2) unit vectors at ``angle`` radians from +x."""
    return torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)
