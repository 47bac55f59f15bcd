"""Reference "models" that check the evaluator itself.

- :class:`KinematicOracle` replays the dataset (no physics): the clip each character is
  asked for, from its start time, looping with the root carried on (each repetition
  starts where and facing how the last one ended, as a character repeating the skill
  would). Every frame it produces *is* a reference frame, so it must score ≈ 100% on
  coverage and completeness; anything less is a bug in the evaluator.
- :class:`ZeroPolicy` (PD targets at the action offset: the character collapses) and
  :class:`RandomPolicy` (uniform actions in [-1, 1] every step) must score low.
- :func:`still_trajectory` holds the default standing pose without moving (kinematic):
  not a model, but the answer to "how much does merely standing score?" — the dataset
  has idle frames, and a frame whose root velocity is matched needs little pose
  similarity to pass s > 0.5.
"""

from __future__ import annotations

import torch

from unimax.eval.rollout import ALL_FIELDS, StartSpec, Trajectory
from unimax import rotations as rot

Tensor = torch.Tensor


class ZeroPolicy:
    """Action 0 everywhere: every PD target at its offset (3-DoF joints at zero, hinges mid-range)."""

    def __init__(self, num_actions: int) -> None:
        self.num_actions = int(num_actions)

    def __call__(self, obs: Tensor, z: Tensor, clock) -> Tensor:
        return torch.zeros(obs.shape[0], self.num_actions, dtype=torch.float32)


class RandomPolicy:
    """Independent uniform actions in [-1, 1] each control step, from its own seeded generator."""

    def __init__(self, num_actions: int, seed: int = 0) -> None:
        self.num_actions = int(num_actions)
        self.generator = torch.Generator().manual_seed(int(seed))

    def __call__(self, obs: Tensor, z: Tensor, clock) -> Tensor:
        return torch.rand(obs.shape[0], self.num_actions, generator=self.generator) * 2.0 - 1.0


def _yaw_quat(theta: Tensor) -> Tensor:
    """xyzw rotations about z by ``theta``."""
    half = 0.5 * theta
    z = torch.zeros_like(half)
    return torch.stack([z, z, torch.sin(half), torch.cos(half)], dim=-1)


def _rotate2(theta: Tensor, v: Tensor) -> Tensor:
    """Rotate 2-D vectors ``v`` (K, 2) by ``theta`` (K,)."""
    c, s = torch.cos(theta), torch.sin(theta)
    return torch.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], -1)


def _rotate_xy(theta: Tensor, v: Tensor) -> Tensor:
    """Rotate the x-y part of vectors ``v`` (..., 3) about z by ``theta`` (broadcast over trailing bodies)."""
    while theta.dim() < v.dim() - 1:
        theta = theta.unsqueeze(-1)
    c, s = torch.cos(theta), torch.sin(theta)
    x, y = v[..., 0], v[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y, v[..., 2]], dim=-1)


class KinematicOracle:
    """Replays clips of a MotionLib at the control rate; frames are exact (interpolated) reference states."""

    def __init__(self, motion_lib, dt: float = 1.0 / 30.0) -> None:
        self.lib = motion_lib
        self.dt = float(dt)
        lib = motion_lib
        first = lib.clip_start
        last = lib.clip_start + lib.num_frames - 1
        q0, q1 = lib.frames.root_rot[first].double(), lib.frames.root_rot[last].double()
        self._h0 = rot.heading_angle(q0)  # (C,) start heading
        self._p0 = lib.frames.root_pos[first].double()[:, :2]  # (C, 2) start ground point
        h1 = rot.heading_angle(q1)
        p1 = lib.frames.root_pos[last].double()[:, :2]
        self._delta = h1 - self._h0  # yaw change over one repetition
        d = p1 - self._p0
        self._step = _rotate2(-self._h0, d)  # one repetition's displacement, in the start frame

    def _cycle_transforms(self, clips: Tensor, cycles: Tensor) -> tuple[Tensor, Tensor]:
        """World-frame planar transform (yaw, xy shift) taking repetition 0 of each entry's clip to repetition ``cycles``.

        One repetition is Δ = T0⁻¹ T1 (start to end root, on the ground); repetition m
        is T0 Δ^m T0⁻¹, whose yaw is m·δ and whose shift is p0 + R(h0) S_m - R(m·δ) p0
        with S_m = Σ_{i<m} R(i·δ) d.
        """
        delta, step = self._delta[clips], self._step[clips]  # (K,), (K, 2)
        yaw = torch.zeros_like(delta)
        shift = torch.zeros_like(step)
        out_yaw = torch.zeros_like(delta)
        out_shift = torch.zeros_like(step)
        for m in range(int(cycles.max()) + 1 if cycles.numel() else 0):
            hit = cycles == m
            out_yaw[hit] = yaw[hit]
            out_shift[hit] = shift[hit]
            shift = shift + _rotate2(yaw, step)
            yaw = yaw + delta
        h0, p0 = self._h0[clips], self._p0[clips]
        return out_yaw, p0 + _rotate2(h0, out_shift) - _rotate2(out_yaw, p0)

    def generate(self, clip_ids: Tensor, start_times: Tensor, steps: int, record: tuple[str, ...] = ALL_FIELDS) -> Trajectory:
        """Frames at ``start + k·dt`` for k = 1..steps of each clip, looping with the root carried on."""
        lib = self.lib
        n = clip_ids.shape[0]
        clips = clip_ids.long().to(lib.device)
        k = torch.arange(1, steps + 1, dtype=torch.float64)
        t = start_times.to(torch.float64).reshape(n, 1) + k * self.dt  # (N, T)
        dur = lib.durations[clips].reshape(n, 1)
        cycles = torch.floor(t / dur + 1e-9).long()
        tau = (t - cycles * dur).clamp(min=0.0)
        cc = clips.reshape(n, 1).expand(n, steps)
        state = lib.state(cc.reshape(-1), tau.reshape(-1))
        yaw, shift = self._cycle_transforms(cc.reshape(-1), cycles.reshape(-1))
        yaw32, shift32 = yaw.to(torch.float32), shift.to(torch.float32)
        qy = _yaw_quat(yaw32)
        out: dict[str, Tensor] = {}
        for name in record:
            v = getattr(state, name)
            if name.endswith("_pos") and name != "dof_pos":
                v = _rotate_xy(yaw32, v)
                s = shift32 if v.dim() == 2 else shift32.unsqueeze(1)
                v = v.clone()
                v[..., :2] += s
            elif name in ("root_vel", "root_ang_vel", "body_vel", "body_ang_vel"):
                v = _rotate_xy(yaw32, v)
            elif name in ("root_rot", "body_rot"):
                q = qy if v.dim() == 2 else qy.unsqueeze(1).expand(v.shape)
                v = rot.quat_mul(q, v)
            out[name] = v.reshape((n, steps) + tuple(v.shape[1:])).to(torch.float32)
        return Trajectory(out, clip_ids.long().clone(), self.dt)


def still_trajectory(character, num: int, steps: int, dt: float = 1.0 / 30.0, record: tuple[str, ...] = ALL_FIELDS) -> Trajectory:
    """``num`` characters standing in ``character.standing_qpos()`` for ``steps`` frames, at rest."""
    from unimax.character.kinematics import forward_kinematics

    q = torch.as_tensor(character.standing_qpos(), dtype=torch.float64)
    root_pos, root_rot, dof = q[:3], rot.wxyz_to_xyzw(q[3:7]), q[7:]
    body_pos, body_rot = forward_kinematics(character, root_pos[None], root_rot[None], dof[None])
    b, d = body_pos.shape[1], dof.shape[0]
    one = {
        "root_pos": root_pos, "root_rot": root_rot, "root_vel": torch.zeros(3), "root_ang_vel": torch.zeros(3),
        "dof_pos": dof, "dof_vel": torch.zeros(d), "body_pos": body_pos[0], "body_rot": body_rot[0],
        "body_vel": torch.zeros(b, 3), "body_ang_vel": torch.zeros(b, 3),
    }
    fields = {k: one[k].to(torch.float32).expand((num, steps) + tuple(one[k].shape)).clone() for k in record}
    return Trajectory(fields, torch.full((num,), -1, dtype=torch.long), dt)


def round_robin_clips(clip_ids: Tensor, num_clips: int) -> Tensor:
    """Unassigned characters (-1) play clip ``row mod num_clips``: every clip gets its share."""
    ids = clip_ids.clone().long()
    free = ids < 0
    ids[free] = torch.arange(ids.shape[0])[free] % num_clips
    return ids


def oracle_trajectory(oracle: KinematicOracle, start: StartSpec, steps: int, record: tuple[str, ...] = ALL_FIELDS) -> Trajectory:
    """The oracle's answer to a rollout request: the asked-for clips (round-robin where none) from their start times."""
    clips = round_robin_clips(start.clip_ids, oracle.lib.num_clips)
    times = start.times if not start.default_pose else torch.zeros(len(start), dtype=torch.float64)
    return oracle.generate(clips, times, steps, record)
