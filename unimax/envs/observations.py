"""ASE/CALM-compatible observations, as pure functions of body states.

One function computes each observation from tensors, so the simulator's state and a
MotionLib reference state go through the very same code: that is what makes
demonstration and policy samples comparable for the discriminator and the encoder.

- :func:`policy_observation` — ASE's "humanoid obs": root height; every body's
  position relative to the root (root itself omitted), tan-norm rotation, linear and
  angular velocity, all in the root's heading frame (warrior: 253-D).
- :func:`discriminator_observation` — ASE's AMP observation of one frame: root height,
  heading-free root rotation (tan-norm), root linear/angular velocity in the heading
  frame, every joint's local rotation (tan-norm), joint velocities, key-body positions
  relative to the root in the heading frame (warrior: 140-D).

Joint rotations are the exact local rotations of the joints' bodies (from the world body
rotations), where ASE reads a 3-DoF joint's angles as an exponential map (an
approximation). Rotations into the heading frame are rotations about z by minus the
heading, written out with its cosine and sine: the same numbers as ASE's heading
quaternions in a fraction of the operations, which matters as these run every step.
"""

from __future__ import annotations

import torch

from unimax.character.character import Character
from unimax.character.kinematics import joint_rotations_from_body_rotations
from unimax import rotations as rot

Tensor = torch.Tensor


def policy_observation_size(character: Character) -> int:
    b = len(character.body_names)
    return 1 + 3 * (b - 1) + 6 * b + 3 * b + 3 * b


def discriminator_observation_size(character: Character) -> int:
    return 1 + 6 + 3 + 3 + 6 * len(character.joints) + character.num_dofs + 3 * len(character.key_body_names)


def _minus_heading(root_rot: Tensor) -> tuple[Tensor, Tensor]:
    """Cosine and sine of minus the heading: with :func:`rot.rotate_about_z`, world → heading frame."""
    cos, sin = rot.heading_cos_sin(root_rot)
    return cos, -sin


def _tan_norm_in_heading_frame(q: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Tan-norm of ``heading_inv * q``: q's rotated x and z axes, each turned into the heading frame."""
    axes = rot.quat_to_tan_norm(q).unflatten(-1, (2, 3))
    return rot.rotate_about_z(axes, cos.unsqueeze(-1), sin.unsqueeze(-1)).flatten(-2)


def policy_observation(body_pos: Tensor, body_rot: Tensor, body_vel: Tensor, body_ang_vel: Tensor) -> Tensor:
    """(N, B, ·) world body states → (N, 1 + 3(B-1) + 12B) observation."""
    n = body_pos.shape[0]
    root_pos = body_pos[:, 0]
    cos, sin = _minus_heading(body_rot[:, 0])
    cos, sin = cos.unsqueeze(1), sin.unsqueeze(1)  # the same rotation for every body
    local_pos = rot.rotate_about_z(body_pos[:, 1:] - root_pos.unsqueeze(1), cos, sin)
    local_rot = _tan_norm_in_heading_frame(body_rot, cos, sin)
    local_vel = rot.rotate_about_z(body_vel, cos, sin)
    local_ang_vel = rot.rotate_about_z(body_ang_vel, cos, sin)
    return torch.cat(
        [root_pos[:, 2:3], local_pos.reshape(n, -1), local_rot.reshape(n, -1), local_vel.reshape(n, -1), local_ang_vel.reshape(n, -1)],
        dim=-1,
    )


def discriminator_observation(
    character: Character,
    root_pos: Tensor,
    root_rot: Tensor,
    root_vel: Tensor,
    root_ang_vel: Tensor,
    body_rot: Tensor,
    dof_vel: Tensor,
    key_body_pos: Tensor,
) -> Tensor:
    """One frame of the AMP observation; all velocities given in the world frame.

    The joint rotations come from the world body rotations ``body_rot`` (N, B, 4), which
    the simulator and MotionLib both provide, rather than from the joint angles.
    """
    n = root_pos.shape[0]
    cos, sin = _minus_heading(root_rot)
    root_rot_obs = _tan_norm_in_heading_frame(root_rot, cos, sin)
    local_vel = rot.rotate_about_z(root_vel, cos, sin)
    local_ang_vel = rot.rotate_about_z(root_ang_vel, cos, sin)
    joint_obs = rot.quat_to_tan_norm(joint_rotations_from_body_rotations(character, body_rot)).reshape(n, -1)
    key_local = rot.rotate_about_z(key_body_pos - root_pos.unsqueeze(1), cos.unsqueeze(1), sin.unsqueeze(1))
    return torch.cat([root_pos[:, 2:3], root_rot_obs, local_vel, local_ang_vel, joint_obs, dof_vel, key_local.reshape(n, -1)], dim=-1)


def discriminator_frame_layout(character: Character) -> dict[str, slice]:
    """Where each part of a discriminator frame lies (the order :func:`discriminator_observation` writes)."""
    sizes = [("height", 1), ("root_rot", 6), ("root_vel", 3), ("root_ang_vel", 3), ("joints", 6 * len(character.joints)),
             ("dof_vel", character.num_dofs), ("key", 3 * len(character.key_body_names))]
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    return out


def discriminator_observation_from_state(character: Character, state) -> Tensor:
    """AMP observation of a :class:`~unimax.motion.motion_lib.MotionState`-like object."""
    keys = torch.tensor(character.key_body_indices, dtype=torch.long, device=state.body_pos.device)
    return discriminator_observation(
        character, state.root_pos, state.root_rot, state.root_vel, state.root_ang_vel, state.body_rot, state.dof_vel, state.body_pos[:, keys]
    )
