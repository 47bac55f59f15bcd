"""The controller's policy observation from MuJoCo state, in numpy only (no torch).

An engine that runs the exported controller must compute the very observation the
policy was trained on; this is that computation without torch, the reference for ports
to other languages. It mirrors :func:`unimax.envs.observations.policy_observation` and
the way unimax's simulator reads bodies (``unimax.sim.mujoco_backend``): float32 body
states taken from MuJoCo's float64 fields — positions ``xpos``, rotations ``xquat``
(turned xyzw), angular velocities from ``cvel``, and linear velocities of the body
*origins*, ``v + ω × (xpos − subtree_com[root])`` — and the same operations in the same
order, so the two agree to float32 rounding (tests/test_export_onnx.py checks ~1e-5).

Observation (ASE's "humanoid obs", warrior 253-D), everything in the root's heading
frame (the root's rotated x axis projected on the ground): root height; positions of
bodies 1…B-1 relative to the root; every body's rotation as tan-norm (rotated x and z
axes); every body's linear, then angular velocity.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def policy_observation_layout(body_names: list[str]) -> list[dict[str, Any]]:
    """The observation's segments in order: name, first index, size, bodies and per-body width."""
    segments = [
        ("root_height", ["root"], 1, "height of the root body's origin above the ground plane (m)"),
        ("body_pos", body_names[1:], 3, "body origin minus root origin, heading frame (m)"),
        ("body_rot", body_names, 6, "tan-norm of the heading-free body rotation: rotated x axis, rotated z axis"),
        ("body_vel", body_names, 3, "linear velocity of the body origin, heading frame (m/s)"),
        ("body_ang_vel", body_names, 3, "angular velocity, heading frame (rad/s)"),
    ]
    layout, start = [], 0
    for name, bodies, width, meaning in segments:
        size = width if name == "root_height" else width * len(bodies)
        layout.append({"name": name, "start": start, "size": size, "per_body": width, "bodies": bodies, "meaning": meaning})
        start += size
    return layout


def mujoco_body_states(model, data, body_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(B, ·) float32 positions, xyzw rotations, origin linear and angular velocities of ``body_ids`` (contiguous, one tree).

    ``data`` must have its position and velocity stages computed for its current state
    (``mj_fwdPosition`` + ``mj_fwdVelocity`` after ``mj_step``, which leaves them one substep old).
    """
    ids = np.asarray(body_ids)
    root = int(model.body_rootid[ids[0]])
    pos = data.xpos[ids].astype(np.float32)
    xquat = data.xquat[ids].astype(np.float32)
    rot = np.concatenate([xquat[:, 1:4], xquat[:, 0:1]], axis=1)
    ang_vel = data.cvel[ids, 0:3].astype(np.float32)
    vel = data.cvel[ids, 3:6].astype(np.float32)
    com = data.subtree_com[root].astype(np.float32)
    vel = vel + np.cross(ang_vel, pos - com[None]).astype(np.float32)
    return pos, rot, vel, ang_vel


def _heading_cos_sin(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cosine and sine of the heading of xyzw ``q`` (..., 4); (1, 0) where the rotated x axis is vertical."""
    x, y, z, w = (q[..., i] for i in range(4))
    fx = 1 - 2 * (y * y + z * z)
    fy = 2 * (x * y + z * w)
    r = np.sqrt(fx * fx + fy * fy)
    flat = r > 1e-12
    r = np.where(flat, r, np.ones_like(r))
    return np.where(flat, fx / r, np.ones_like(r)), np.where(flat, fy / r, np.zeros_like(r))


def _rotate_about_z(v: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([cos * vx - sin * vy, sin * vx + cos * vy, vz], axis=-1)


def _tan_norm(q: np.ndarray) -> np.ndarray:
    """Rotated x and z axes of xyzw ``q`` (..., 4) → (..., 2, 3)."""
    x, y, z, w = (q[..., i] for i in range(4))
    tangent = [1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)]
    normal = [2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)]
    return np.stack([np.stack(tangent, axis=-1), np.stack(normal, axis=-1)], axis=-2)


def policy_observation(body_pos: np.ndarray, body_rot: np.ndarray, body_vel: np.ndarray, body_ang_vel: np.ndarray) -> np.ndarray:
    """(N, B, ·) world body states (xyzw rotations) → (N, 1 + 3(B-1) + 12B) observation, in their dtype."""
    n = body_pos.shape[0]
    cos, sin = _heading_cos_sin(body_rot[:, 0])
    cos, sin = cos[:, None], -sin[:, None]  # minus the heading, the same for every body
    local_pos = _rotate_about_z(body_pos[:, 1:] - body_pos[:, :1], cos, sin)
    local_rot = _rotate_about_z(_tan_norm(body_rot), cos[..., None], sin[..., None])
    local_vel = _rotate_about_z(body_vel, cos, sin)
    local_ang_vel = _rotate_about_z(body_ang_vel, cos, sin)
    parts = [body_pos[:, 0, 2:3], local_pos, local_rot, local_vel, local_ang_vel]
    return np.concatenate([p.reshape(n, -1) for p in parts], axis=-1)
