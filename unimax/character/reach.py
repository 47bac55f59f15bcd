"""How far a pose lies outside what a character's joint ranges let it reach, as a rotation.

A clip's Euler angles can overshoot a 3-DoF joint's hinge ranges by far more than the pose is
out of reach: near the x-y-z decomposition's singularity a large ``a`` and ``c`` nearly cancel,
and an in-range triple gives almost the same rotation (Sword&Shield's kick overshoots the right
hip's x range by 68° while the nearest reachable hip rotation is 26° away). What the simulated
character can or cannot imitate is the rotation, so this measures the geodesic angle between
each local joint rotation and the nearest one its hinges allow inside their ranges.
"""

from __future__ import annotations

import torch

from unimax import rotations as rot
from unimax.character.character import Character
from unimax.character.kinematics import dofs_from_local_rotations, local_rotations_from_dofs

Tensor = torch.Tensor


def _in_box(e: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    return ((e >= lower) & (e <= upper)).all(-1)


def _best_grid_point(target: Tensor, lo: Tensor, hi: Tensor, per_axis: int) -> Tensor:
    """The in-range Euler triple (N, 3) of a ``per_axis``³ grid over each row's box closest to ``target``."""
    u = torch.linspace(0.0, 1.0, per_axis, dtype=target.dtype)
    unit = torch.cartesian_prod(u, u, u)  # (G, 3)
    grid = lo[:, None, :] + unit[None] * (hi - lo)[:, None, :]  # (N, G, 3)
    dots = (rot.quat_from_euler_xyz(grid) * target[:, None, :]).sum(-1).abs()  # (N, G)
    return grid[torch.arange(len(target)), dots.argmax(dim=1)]


def nearest_euler_in_range(q: Tensor, lower: Tensor, upper: Tensor, steps: int = 200, lr: float = 0.03, grid_per_axis: int = 8) -> Tensor:
    """Geodesic angle (N,) from rotations ``q`` (N, 4, xyzw) to the nearest ``Rx(a) Ry(b) Rz(c)`` in the box.

    ``lower``/``upper`` are (3,) or per row (N, 3). Exact (0) when either Euler solution is
    inside the ranges. Otherwise the problem is not convex (clamping either Euler solution can
    start in the wrong basin by tens of degrees), so projected Adam on the box runs from three
    starts at once: both clamped solutions and the best point of a coarse grid; the best wins.
    The test checks it against a fine grid search.
    """
    lower, upper = lower.expand(q.shape[0], 3), upper.expand(q.shape[0], 3)
    first, second = rot.euler_xyz_from_quat(q)
    out = torch.zeros(q.shape[0], dtype=q.dtype)
    todo = ~(_in_box(first, lower, upper) | _in_box(second, lower, upper))
    n = int(todo.sum())
    if n == 0:
        return out
    lo, hi, target = lower[todo], upper[todo], q[todo]
    starts = torch.cat([first[todo], second[todo], _best_grid_point(target, lo, hi, grid_per_axis)])
    lo, hi, target = lo.repeat(3, 1), hi.repeat(3, 1), target.repeat(3, 1)
    e = torch.clamp(starts, lo, hi).clone().requires_grad_(True)
    opt = torch.optim.Adam([e], lr=lr)
    for _ in range(steps):
        opt.zero_grad()
        # 1 - <q1, q2>^2 grows with the angle and, unlike acos, has a gradient at the optimum
        loss = (1.0 - (rot.quat_from_euler_xyz(e) * target).sum(-1).pow(2)).sum()
        loss.backward()
        opt.step()
        with torch.no_grad():
            e.copy_(torch.clamp(e, lo, hi))
    with torch.no_grad():
        angle = rot.quat_angle_between(rot.quat_from_euler_xyz(e), target).reshape(3, n)
    out[todo] = angle.min(dim=0).values
    return out


def unreachable_angles(character: Character, local_rot: Tensor) -> Tensor:
    """Per frame and joint (T, J), the angle (radians) from the local rotation (T, B, 4) to the nearest reachable one.

    1-DoF joints: the nearest hinge rotation is the twist angle clamped to the range (the
    angle to it also counts any swing the hinge cannot make). The 3-DoF joints are solved
    in one batch.
    """
    local_rot = local_rot.to(torch.float64)
    lower_all = torch.tensor(character.dof_lower, dtype=torch.float64)
    upper_all = torch.tensor(character.dof_upper, dtype=torch.float64)
    frames = local_rot.shape[0]
    out = torch.zeros(frames, len(character.joints), dtype=torch.float64)
    hinge = [j for j, joint in enumerate(character.joints) if joint.dof_count == 1]
    ball = [j for j, joint in enumerate(character.joints) if joint.dof_count == 3]
    if hinge:
        # the hinges' twist angles (their 3-DoF entries are unused here), clamped, turned back into rotations
        clamped = torch.clamp(dofs_from_local_rotations(character, local_rot), lower_all, upper_all)
        bodies = [character.joints[j].body_index for j in hinge]
        out[:, hinge] = rot.quat_angle_between(local_rotations_from_dofs(character, clamped)[:, bodies], local_rot[:, bodies])
    if ball:
        joints = [character.joints[j] for j in ball]
        q = local_rot[:, [joint.body_index for joint in joints]].reshape(-1, 4)  # (T * J3, 4), joint fastest
        lower = torch.stack([lower_all[joint.dof_slice] for joint in joints]).repeat(frames, 1)
        upper = torch.stack([upper_all[joint.dof_slice] for joint in joints]).repeat(frames, 1)
        out[:, ball] = nearest_euler_in_range(q, lower, upper).reshape(frames, len(ball))
    return out
