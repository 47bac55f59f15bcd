"""Batched forward kinematics of a character and conversion between joint rotations and DoFs.

A 3-DoF joint is three hinges x, y, z at one point, so its local rotation is
``Rx(a) Ry(b) Rz(c)``; a 1-DoF joint rotates about its axis. These functions are the
one place where a rotation becomes MuJoCo ``qpos`` and back, and the tests check them
against MuJoCo's own ``mj_kinematics``.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
import torch

from unimax.character.character import Character
from unimax import rotations as rot

Tensor = torch.Tensor


def _axes(character: Character, dtype: torch.dtype, device: torch.device | str) -> list[Tensor]:
    return [torch.tensor(np.asarray(j.axes), dtype=dtype, device=device) for j in character.joints]


@dataclass(frozen=True)
class _Plan:
    """A character's kinematic tree laid out for batched tensor ops (built once per character).

    Per-body Python loops cost one small tensor op per body and hinge; grouping the
    hinges by slot and the bodies by depth makes the cost a few ops per tree level.
    """

    hinge_axes: np.ndarray  # (D, 3) every hinge's axis, in DoF order
    hinge_slots: Tensor  # (K, B) long: DoF of body b's k-th hinge, or D (the identity) where it has fewer
    levels: tuple[tuple[Tensor, Tensor], ...]  # (bodies, their parents) as long tensors, per depth 1, 2, ...
    offsets: np.ndarray  # (B, 3) body origins in their parents' frames
    joint_bodies: Tensor  # (J,) long: the body of every joint, in character.joints order
    joint_parents: Tensor  # (J,) long: their parent bodies


_PLANS: "weakref.WeakKeyDictionary[Character, _Plan]" = weakref.WeakKeyDictionary()


def _plan(character: Character) -> _Plan:
    plan = _PLANS.get(character)
    if plan is None:
        d, b = character.num_dofs, len(character.body_names)
        axes = np.zeros((d, 3))
        slots = np.full((max([j.dof_count for j in character.joints], default=1), b), d, dtype=np.int64)
        for joint in character.joints:
            axes[joint.dof_start : joint.dof_start + joint.dof_count] = np.asarray(joint.axes)
            slots[: joint.dof_count, joint.body_index] = np.arange(joint.dof_start, joint.dof_start + joint.dof_count)
        parents = np.asarray(character.parent_indices)
        if parents[0] != -1 or np.any(parents[1:] < 0) or np.any(parents[1:] >= np.arange(1, b)):
            raise ValueError(f"{character.name}: bodies must be in tree order with the root first, got parents {parents.tolist()}")
        depth = np.zeros(b, dtype=np.int64)
        for i in range(1, b):
            depth[i] = depth[parents[i]] + 1
        levels = tuple(
            (torch.as_tensor(np.flatnonzero(depth == k)), torch.as_tensor(parents[depth == k])) for k in range(1, int(depth.max(initial=0)) + 1)
        )
        joint_bodies = np.array([j.body_index for j in character.joints], dtype=np.int64)
        plan = _PLANS[character] = _Plan(
            axes, torch.as_tensor(slots), levels, np.array(character.local_offsets, dtype=np.float64),
            torch.as_tensor(joint_bodies), torch.as_tensor(parents[joint_bodies]),
        )
    return plan


def local_rotations_from_dofs(character: Character, dof_pos: Tensor) -> Tensor:
    """Local rotation (xyzw) of every body for joint angles ``dof_pos`` (..., D) → (..., B, 4).

    The root's entry is the identity; bodies without a joint (e.g. the sword) too. All
    hinges are turned into quaternions at once, then each body composes its hinges in
    order (``Rx Ry Rz``), padded with identities: the products are exactly those of a
    loop over the joints.
    """
    plan = _plan(character)
    axes = torch.as_tensor(plan.hinge_axes, dtype=dof_pos.dtype, device=dof_pos.device)
    hinges = rot.quat_from_axis_angle(axes.expand(dof_pos.shape + (3,)), dof_pos)  # (..., D, 4)
    identity = torch.zeros(dof_pos.shape[:-1] + (1, 4), dtype=dof_pos.dtype, device=dof_pos.device)
    identity[..., 3] = 1.0
    hinges = torch.cat([hinges, identity], dim=-2)
    slots = plan.hinge_slots.to(dof_pos.device)
    q = hinges.index_select(-2, slots[0])  # index_select: several times faster than x[..., idx, :] on the CPU
    for k in range(1, slots.shape[0]):
        q = rot.quat_mul(q, hinges.index_select(-2, slots[k]))
    return q


def joint_rotations_from_body_rotations(character: Character, body_rot: Tensor) -> Tensor:
    """Local rotation (xyzw) of every joint's body, in ``character.joints`` order: (..., B, 4) → (..., J, 4).

    A body's rotation is its parent's times its local rotation (the character's bodies have
    no fixed frame offsets: :func:`forward_kinematics`), so the local one is the parent's
    conjugate times the body's. From world rotations this costs one product per joint,
    against sines, cosines and hinge products from the joint angles
    (:func:`local_rotations_from_dofs`, which gives the same rotations).
    """
    plan = _plan(character)
    bodies, parents = plan.joint_bodies.to(body_rot.device), plan.joint_parents.to(body_rot.device)
    return rot.quat_mul(rot.quat_conjugate(body_rot.index_select(-2, parents)), body_rot.index_select(-2, bodies))


def forward_kinematics(character: Character, root_pos: Tensor, root_rot: Tensor, dof_pos: Tensor) -> tuple[Tensor, Tensor]:
    """World body positions (..., B, 3) and rotations (..., B, 4) from the root pose and joint angles.

    One level of the tree at a time: every body of a level is placed from its parent in one op.
    """
    plan = _plan(character)
    local = local_rotations_from_dofs(character, dof_pos)
    offsets = torch.as_tensor(plan.offsets, dtype=dof_pos.dtype, device=dof_pos.device)
    batch, b = root_pos.shape[:-1], local.shape[-2]
    pos = torch.empty(batch + (b, 3), dtype=root_pos.dtype, device=root_pos.device)
    quat = torch.empty(batch + (b, 4), dtype=root_rot.dtype, device=root_rot.device)
    pos[..., 0, :] = root_pos
    quat[..., 0, :] = rot.quat_normalize(root_rot)
    for bodies, parents in plan.levels:
        bodies, parents = bodies.to(root_pos.device), parents.to(root_pos.device)
        parent_rot = quat.index_select(-2, parents)
        pos.index_copy_(-2, bodies, pos.index_select(-2, parents) + rot.quat_rotate(parent_rot, offsets[bodies].expand(batch + (bodies.numel(), 3))))
        quat.index_copy_(-2, bodies, rot.quat_mul(parent_rot, local.index_select(-2, bodies)))
    return pos, quat


def _range_violation(angles: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    return (torch.clamp(lower - angles, min=0.0) + torch.clamp(angles - upper, min=0.0)).sum(-1)


def dofs_from_local_rotations(character: Character, local_rot: Tensor) -> Tensor:
    """Joint angles (..., D) whose hinges reproduce the local body rotations (..., B, 4).

    3-DoF joints: of the two x-y-z Euler solutions, the one that violates the joint
    ranges less (ties: the first, |b| <= pi/2). 1-DoF joints: the twist angle about
    the hinge axis; any swing component is dropped (a hinge cannot express it).
    """
    batch = local_rot.shape[:-2]
    dofs = torch.zeros(batch + (character.num_dofs,), dtype=local_rot.dtype, device=local_rot.device)
    lower_all = torch.tensor(character.dof_lower, dtype=local_rot.dtype, device=local_rot.device)
    upper_all = torch.tensor(character.dof_upper, dtype=local_rot.dtype, device=local_rot.device)
    for joint, axes in zip(character.joints, _axes(character, local_rot.dtype, local_rot.device)):
        q = local_rot[..., joint.body_index, :]
        sl = slice(joint.dof_start, joint.dof_start + joint.dof_count)
        if joint.dof_count == 3:
            if not torch.allclose(axes, torch.eye(3, dtype=axes.dtype, device=axes.device)):
                raise ValueError(f"{character.name}: joint '{joint.name}' has hinge axes {axes.tolist()}, expected x, y, z")
            first, second = rot.euler_xyz_from_quat(q)
            lo, hi = lower_all[sl], upper_all[sl]
            use_second = _range_violation(second, lo, hi) < _range_violation(first, lo, hi) - 1e-9
            dofs[..., sl] = torch.where(use_second.unsqueeze(-1), second, first)
        elif joint.dof_count == 1:
            axis = axes[0]
            # twist about the axis: q = (sin(a/2) axis, cos(a/2)) for a pure hinge rotation
            s = (q[..., :3] * axis).sum(-1)
            angle = 2.0 * torch.atan2(s, q[..., 3])
            dofs[..., joint.dof_start] = torch.remainder(angle + math.pi, 2 * math.pi) - math.pi
        else:
            raise ValueError(f"{character.name}: joint '{joint.name}' has {joint.dof_count} DoFs; only 1 or 3 are supported")
    return dofs


def dof_trajectory_from_local_rotations(character: Character, local_rot: Tensor, violation_weight: float = 4.0) -> Tensor:
    """Joint angles (T, D) for a motion (T, B, 4), continuous in time.

    Per frame the two Euler solutions of a 3-DoF joint are equally exact, so choosing
    each frame on its own (as :func:`dofs_from_local_rotations` does) can flip between
    them and make the hinges spin half a turn from one frame to the next. Here the
    choice is a shortest path over time (Viterbi, all joints at once): each frame pays
    ``violation_weight`` per radian of joint-range violation, each step pays the angle
    it moves. The tracks are then unwrapped, and every DoF's track is shifted by whole
    turns to sit best inside its range.
    """
    dofs = dofs_from_local_rotations(character, local_rot).numpy().copy()
    lower, upper = np.asarray(character.dof_lower), np.asarray(character.dof_upper)
    joints = [j for j in character.joints if j.dof_count == 3]
    if joints:
        cols = np.array([list(range(j.dof_start, j.dof_start + 3)) for j in joints])  # (J, 3)
        q = local_rot[:, [j.body_index for j in joints], :]
        cands = torch.stack(rot.euler_xyz_from_quat(q), dim=2).numpy()  # (T, J, 2, 3)
        lo, hi = lower[cols][None, :, None, :], upper[cols][None, :, None, :]
        unary = violation_weight * (np.maximum(lo - cands, 0) + np.maximum(cands - hi, 0)).sum(-1)  # (T, J, 2)
        t_len, n_j = cands.shape[:2]
        cost = unary[0].copy()
        back = np.zeros((t_len, n_j, 2), dtype=np.int64)
        for t in range(1, t_len):
            diff = cands[t][:, None, :, :] - cands[t - 1][:, :, None, :]  # (J, prev, next, 3)
            step = np.linalg.norm(np.remainder(diff + np.pi, 2 * np.pi) - np.pi, axis=-1)
            total = cost[:, :, None] + step
            back[t] = total.argmin(1)
            cost = total.min(1) + unary[t]
        choice = np.zeros((t_len, n_j), dtype=np.int64)
        choice[-1] = cost.argmin(1)
        rows = np.arange(n_j)
        for t in range(t_len - 1, 0, -1):
            choice[t - 1] = back[t, rows, choice[t]]
        chosen = np.take_along_axis(cands, choice[:, :, None, None].repeat(3, axis=3), axis=2)[:, :, 0]  # (T, J, 3)
        dofs[:, cols.reshape(-1)] = chosen.reshape(t_len, -1)
    track = np.unwrap(dofs, axis=0)
    shifts = np.arange(-2, 3) * 2 * np.pi
    shifted = track[None] + shifts[:, None, None]  # (5, T, D)
    viol = (np.maximum(lower - shifted, 0) + np.maximum(shifted - upper, 0)).sum(1)  # (5, D)
    best = viol.argmin(0)
    return torch.as_tensor(track + shifts[best], dtype=local_rot.dtype)
