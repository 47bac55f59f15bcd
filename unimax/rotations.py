"""Quaternion and rotation helpers on torch tensors.

Convention (the one of ASE/CALM poselib files): quaternions are stored **xyzw**
(scalar last), act on column vectors, and compose as ``q_parent * q_local``.
MuJoCo stores quaternions wxyz; convert at the boundary with :func:`xyzw_to_wxyz`
and :func:`wxyz_to_xyzw`, never inside the math.

Every function broadcasts over leading dimensions.
"""

from __future__ import annotations

import math

import torch

Tensor = torch.Tensor


def xyzw_to_wxyz(q: Tensor) -> Tensor:
    return torch.cat([q[..., 3:4], q[..., :3]], dim=-1)


def wxyz_to_xyzw(q: Tensor) -> Tensor:
    return torch.cat([q[..., 1:4], q[..., 0:1]], dim=-1)


def quat_normalize(q: Tensor) -> Tensor:
    return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def quat_conjugate(q: Tensor) -> Tensor:
    return torch.cat([-q[..., :3], q[..., 3:4]], dim=-1)


def quat_mul(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product a*b (apply b first, then a)."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        dim=-1,
    )


def quat_rotate(q: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors v by unit quaternions q."""
    xyz, w = q[..., :3], q[..., 3:4]
    t = 2.0 * torch.linalg.cross(xyz, v)  # broadcasts q's and v's batch dimensions
    return v + w * t + torch.linalg.cross(xyz, t)


def quat_rotate_inverse(q: Tensor, v: Tensor) -> Tensor:
    return quat_rotate(quat_conjugate(q), v)


def quat_from_axis_angle(axis: Tensor, angle: Tensor) -> Tensor:
    """Unit quaternion for a rotation of ``angle`` (radians) about unit ``axis``."""
    half = 0.5 * angle.unsqueeze(-1)
    return torch.cat([axis * torch.sin(half), torch.cos(half)], dim=-1)


def quat_to_axis_angle(q: Tensor) -> tuple[Tensor, Tensor]:
    """Axis and angle in [0, pi]; the quaternion is first put on the w >= 0 hemisphere."""
    q = quat_normalize(q)
    q = torch.where(q[..., 3:4] < 0, -q, q)
    s = q[..., :3].norm(dim=-1)
    angle = 2.0 * torch.atan2(s, q[..., 3])
    axis = q[..., :3] / s.clamp_min(1e-12).unsqueeze(-1)
    default = torch.zeros_like(axis)
    default[..., 0] = 1.0
    axis = torch.where((s > 1e-9).unsqueeze(-1), axis, default)
    return axis, angle


def quat_to_exp_map(q: Tensor) -> Tensor:
    axis, angle = quat_to_axis_angle(q)
    return axis * angle.unsqueeze(-1)


def quat_from_exp_map(e: Tensor) -> Tensor:
    angle = e.norm(dim=-1)
    axis = e / angle.clamp_min(1e-12).unsqueeze(-1)
    default = torch.zeros_like(axis)
    default[..., 0] = 1.0
    axis = torch.where((angle > 1e-9).unsqueeze(-1), axis, default)
    return quat_from_axis_angle(axis, angle)


def quat_to_matrix(q: Tensor) -> Tensor:
    x, y, z, w = quat_normalize(q).unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))


def quat_slerp(q0: Tensor, q1: Tensor, t: Tensor) -> Tensor:
    """Spherical interpolation along the shorter arc; ``t`` broadcasts as q[..., :1]."""
    if t.dim() < q0.dim():
        t = t.unsqueeze(-1)
    cos = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(cos < 0, -q1, q1)
    cos = cos.abs().clamp(max=1.0)
    theta = torch.acos(cos)
    sin = torch.sin(theta)
    small = sin < 1e-6
    w0 = torch.where(small, 1.0 - t, torch.sin((1.0 - t) * theta) / sin.clamp_min(1e-12))
    w1 = torch.where(small, t, torch.sin(t * theta) / sin.clamp_min(1e-12))
    return quat_normalize(w0 * q0 + w1 * q1)


def heading_angle(q: Tensor) -> Tensor:
    """Yaw of the rotated x axis projected on the ground plane (z up)."""
    fwd = torch.zeros(q.shape[:-1] + (3,), dtype=q.dtype, device=q.device)
    fwd[..., 0] = 1.0
    fwd = quat_rotate(q, fwd)
    return torch.atan2(fwd[..., 1], fwd[..., 0])


def heading_cos_sin(q: Tensor) -> tuple[Tensor, Tensor]:
    """Cosine and sine of :func:`heading_angle`, from the rotated x axis without atan2.

    A rotated x axis pointing straight up or down has no heading: (1, 0), as atan2(0, 0) = 0.
    """
    x, y, z, w = q.unbind(-1)
    fx = 1 - 2 * (y * y + z * z)
    fy = 2 * (x * y + z * w)
    r = torch.sqrt(fx * fx + fy * fy)
    flat = r > 1e-12
    r = torch.where(flat, r, torch.ones_like(r))
    return torch.where(flat, fx / r, torch.ones_like(r)), torch.where(flat, fy / r, torch.zeros_like(r))


def rotate_about_z(v: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Rotate vectors v (..., 3) about the z axis by the angle with ``cos``, ``sin`` (shaped as v[..., 0]).

    With the heading's cosine and minus its sine this maps world vectors into the
    heading frame: what :func:`heading_quat_inverse` does, in four multiplications.
    """
    vx, vy, vz = v.unbind(-1)
    return torch.stack([cos * vx - sin * vy, sin * vx + cos * vy, vz], dim=-1)


def heading_quat(q: Tensor) -> Tensor:
    """Rotation about z by the heading of q."""
    axis = torch.zeros(q.shape[:-1] + (3,), dtype=q.dtype, device=q.device)
    axis[..., 2] = 1.0
    return quat_from_axis_angle(axis, heading_angle(q))


def heading_quat_inverse(q: Tensor) -> Tensor:
    """Rotation that removes the heading of q (maps world into the heading frame)."""
    axis = torch.zeros(q.shape[:-1] + (3,), dtype=q.dtype, device=q.device)
    axis[..., 2] = 1.0
    return quat_from_axis_angle(axis, -heading_angle(q))


def quat_to_tan_norm(q: Tensor) -> Tensor:
    """6-D rotation feature: the rotated x (tangent) and z (normal) axes, as in ASE.

    They are the first and third columns of the rotation matrix of the unit quaternion,
    written out: no trigonometry and a few ops, which the observations run on every body.
    """
    x, y, z, w = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
            2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    )


def quat_angle_between(a: Tensor, b: Tensor) -> Tensor:
    """Geodesic angle (radians) between two rotations."""
    d = (a * b).sum(-1).abs().clamp(max=1.0)
    return 2.0 * torch.acos(d)


def euler_xyz_from_quat(q: Tensor) -> tuple[Tensor, Tensor]:
    """Both intrinsic x-y-z Euler solutions (q = Rx(a) Ry(b) Rz(c)), each shape (..., 3).

    A 3-DoF MJCF joint made of hinges x, y, z in that order composes exactly as
    Rx(a) Ry(b) Rz(c). The second solution is (a + pi, pi - b, c + pi), wrapped to (-pi, pi].
    """
    m = quat_to_matrix(q)
    # R = Rx(a) Ry(b) Rz(c): R[0,2] = sin b, R[1,2] = -sin a cos b, R[2,2] = cos a cos b,
    # R[0,1] = -cos b sin c, R[0,0] = cos b cos c.
    sb = m[..., 0, 2].clamp(-1.0, 1.0)
    b = torch.asin(sb)
    a = torch.atan2(-m[..., 1, 2], m[..., 2, 2])
    c = torch.atan2(-m[..., 0, 1], m[..., 0, 0])
    first = torch.stack([a, b, c], dim=-1)
    second = torch.stack([a + math.pi, math.pi - b, c + math.pi], dim=-1)
    second = torch.remainder(second + math.pi, 2 * math.pi) - math.pi
    return first, second


def quat_from_euler_xyz(e: Tensor) -> Tensor:
    """Intrinsic x-y-z composition Rx(e0) Ry(e1) Rz(e2)."""
    one = torch.ones_like(e[..., 0])
    zero = torch.zeros_like(one)
    qx = quat_from_axis_angle(torch.stack([one, zero, zero], -1), e[..., 0])
    qy = quat_from_axis_angle(torch.stack([zero, one, zero], -1), e[..., 1])
    qz = quat_from_axis_angle(torch.stack([zero, zero, one], -1), e[..., 2])
    return quat_mul(quat_mul(qx, qy), qz)


def quat_log_velocity(q0: Tensor, q1: Tensor, dt: float) -> Tensor:
    """Angular velocity (world frame) that takes q0 to q1 in dt seconds."""
    dq = quat_mul(q1, quat_conjugate(q0))
    return quat_to_exp_map(dq) / dt
