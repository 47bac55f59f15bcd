"""The observation functions against ASE's own formulation: heading quaternions and joint angles.

:mod:`unimax.envs.observations` writes the heading-frame rotation out with the heading's
cosine and sine and reads joint rotations off the world body rotations; ASE composes
quaternions and reads the joints from the angles. Both must give the same numbers.
"""

from __future__ import annotations

import torch

from unimax.character.kinematics import forward_kinematics, joint_rotations_from_body_rotations, local_rotations_from_dofs
from unimax.envs.observations import discriminator_observation, policy_observation
from unimax import rotations as rot


def _random_pose(character, n: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    root_pos = torch.randn(n, 3, generator=g, dtype=torch.float64)
    root_rot = rot.quat_normalize(torch.randn(n, 4, generator=g, dtype=torch.float64))
    dof_pos = torch.rand(n, character.num_dofs, generator=g, dtype=torch.float64) * 2.0 - 1.0
    body_pos, body_rot = forward_kinematics(character, root_pos, root_rot, dof_pos)
    return g, dof_pos, body_pos, body_rot


def _ase_policy_observation(body_pos, body_rot, body_vel, body_ang_vel):
    n, b = body_pos.shape[:2]
    h = rot.heading_quat_inverse(body_rot[:, 0]).unsqueeze(1).expand(n, b, 4)
    ex = torch.zeros(n, b, 3, dtype=body_pos.dtype)
    ex[..., 0] = 1.0
    ez = torch.zeros_like(ex)
    ez[..., 2] = 1.0
    local_q = rot.quat_mul(h, body_rot)
    parts = [
        body_pos[:, 0, 2:3],
        rot.quat_rotate(h, body_pos - body_pos[:, :1])[:, 1:],
        torch.cat([rot.quat_rotate(local_q, ex), rot.quat_rotate(local_q, ez)], dim=-1),
        rot.quat_rotate(h, body_vel),
        rot.quat_rotate(h, body_ang_vel),
    ]
    return torch.cat([p.reshape(n, -1) for p in parts], dim=-1)


def test_policy_observation_matches_heading_quaternions(warrior):
    g, _, body_pos, body_rot = _random_pose(warrior, 64, 0)
    body_vel = torch.randn(body_pos.shape, generator=g, dtype=torch.float64)
    body_ang_vel = torch.randn(body_pos.shape, generator=g, dtype=torch.float64)
    got = policy_observation(body_pos, body_rot, body_vel, body_ang_vel)
    assert got.shape == (64, 253)
    assert torch.allclose(got, _ase_policy_observation(body_pos, body_rot, body_vel, body_ang_vel), atol=1e-12)


def test_joint_rotations_from_bodies_equal_those_from_the_angles(warrior, humanoid):
    for character in (warrior, humanoid):
        _, dof_pos, _, body_rot = _random_pose(character, 50, 1)
        joint_bodies = [j.body_index for j in character.joints]
        expected = local_rotations_from_dofs(character, dof_pos)[:, joint_bodies]
        got = joint_rotations_from_body_rotations(character, body_rot)
        assert torch.allclose(rot.quat_angle_between(got, expected), torch.zeros(expected.shape[:-1], dtype=torch.float64), atol=1e-6)


def test_discriminator_observation_matches_joint_angle_formulation(warrior):
    g, dof_pos, body_pos, body_rot = _random_pose(warrior, 64, 2)
    root_vel, root_ang_vel = torch.randn(64, 3, generator=g, dtype=torch.float64), torch.randn(64, 3, generator=g, dtype=torch.float64)
    dof_vel = torch.randn(64, warrior.num_dofs, generator=g, dtype=torch.float64)
    keys = torch.as_tensor(warrior.key_body_indices)
    root_pos, root_rot = body_pos[:, 0], body_rot[:, 0]
    got = discriminator_observation(warrior, root_pos, root_rot, root_vel, root_ang_vel, body_rot, dof_vel, body_pos[:, keys])
    assert got.shape == (64, 140)

    h = rot.heading_quat_inverse(root_rot)
    joint_rot = local_rotations_from_dofs(warrior, dof_pos)[:, [j.body_index for j in warrior.joints]]
    k = keys.numel()
    expected = torch.cat(
        [
            root_pos[:, 2:3],
            rot.quat_to_tan_norm(rot.quat_mul(h, root_rot)),
            rot.quat_rotate(h, root_vel),
            rot.quat_rotate(h, root_ang_vel),
            rot.quat_to_tan_norm(joint_rot).reshape(64, -1),
            dof_vel,
            rot.quat_rotate(h.unsqueeze(1).expand(64, k, 4), body_pos[:, keys] - root_pos.unsqueeze(1)).reshape(64, -1),
        ],
        dim=-1,
    )
    assert (got - expected).abs().max() < 1e-10
