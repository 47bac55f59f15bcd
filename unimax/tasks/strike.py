"""ASE's strike task: walk to a pillar and knock it over (``humanoid_strike.py``).

Each episode places one free pillar (:mod:`unimax.sim.pillar`) upright at a distance uniform in
[0.5, 10] m (with probability 0.5 in [0.5, 1.5] m) in a uniform direction from the character,
turned about z uniformly; it stays for the episode (ASE places it once: the goal schedule of
:class:`~unimax.tasks.task.Task` does not apply). With u = up · the pillar's z axis,
r^G = 0.6 · max(1 - u, 0) + 0.4 · exp(-4 max(1 - v_toward, 0)²) (velocity term 0 while moving
away, as location's), and every term is 1 once u < 0.2: knocked over, the success.
Observation (15): the pillar's position (ground offset from the root, height absolute), rotation
(tan-norm), linear and angular velocity, all in the root's heading frame.

Early termination (ASE's ``compute_humanoid_reset``): the pillar is touched and a body other
than the feet and the strike bodies (sword, right hand, right lower arm) touches the ground or
the pillar, from the second step of an episode on (as ASE; a fresh placement may overlap the
character): knocking it over with the shoulder or falling onto it fails. ASE's "touched" is a
horizontal contact force on the pillar above 1 N from anything; here it is any character body in
contact with it (the contact list), so the pillar falling on the floor alone does not count.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from unimax import rotations as rot
from unimax.sim.markers import Marker
from unimax.sim.pillar import PILLAR_RGBA, Pillar
from unimax.tasks.config import StrikeConfig, TaskConfig
from unimax.tasks.geometry import unit_xy
from unimax.tasks.rewards import velocity_toward_term
from unimax.tasks.task import Task, TaskStep

Tensor = torch.Tensor


def pillar_up(pillar_rot: Tensor) -> Tensor:
    """(N,) up · the pillar's z axis for rotations (N, 4 xyzw): 1 upright, 0 lying."""
    x, y = pillar_rot[:, 0], pillar_rot[:, 1]
    return 1.0 - 2.0 * (x.square() + y.square())  # the z row of the rotation matrix, times (0, 0, 1)


def knocked_over(pillar_rot: Tensor, cfg: StrikeConfig) -> Tensor:
    """(N,) bool: the pillar's axis leans far enough from vertical (ASE: up · z < 0.2)."""
    return pillar_up(pillar_rot) < cfg.knocked_up_dot


def strike_terms(root_pos: Tensor, prev_root_pos: Tensor, pillar_pos: Tensor, pillar_rot: Tensor, dt: float, cfg: StrikeConfig) -> dict[str, Tensor]:
    """The two unweighted terms of ASE's ``compute_strike_reward``, both 1 once the pillar is knocked over."""
    tilt = (1.0 - pillar_up(pillar_rot)).clamp_min(0.0)
    velocity = velocity_toward_term(root_pos, prev_root_pos, pillar_pos[:, :2], dt, cfg.target_speed, cfg.velocity_scale)
    done = knocked_over(pillar_rot, cfg)
    one = torch.ones_like(tilt)
    return {"tilt": torch.where(done, one, tilt), "velocity": torch.where(done, one, velocity)}


def strike_observation(root_pos: Tensor, root_rot: Tensor, pillar_pos: Tensor, pillar_rot: Tensor, pillar_vel: Tensor, pillar_ang_vel: Tensor) -> Tensor:
    """(N, 15) ASE's ``compute_strike_observations``: the pillar in the heading frame of ``root_rot``."""
    heading_inv = rot.heading_quat_inverse(root_rot)
    offset = torch.cat([pillar_pos[:, :2] - root_pos[:, :2], pillar_pos[:, 2:3]], dim=-1)  # height stays absolute
    return torch.cat(
        [
            rot.quat_rotate(heading_inv, offset),
            rot.quat_to_tan_norm(rot.quat_mul(heading_inv, pillar_rot)),
            rot.quat_rotate(heading_inv, pillar_vel),
            rot.quat_rotate(heading_inv, pillar_ang_vel),
        ],
        dim=-1,
    )


def strike_failed(pillar_contact: Tensor, ground_contact: Tensor, other_bodies: Tensor) -> Tensor:
    """(N,) bool: the pillar is touched (pillar_contact (N, B)) while a body of ``other_bodies`` (B,) bool
    touches the ground or the pillar."""
    touched = pillar_contact.any(dim=1)
    other = ((pillar_contact | ground_contact) & other_bodies).any(dim=1)
    return touched & other


def other_body_mask(character: Any, strike_bodies: list[str]) -> Tensor:
    """(B,) bool: the bodies whose contacts end a struck episode (not the feet, not the strike bodies)."""
    mask = torch.ones(character.num_bodies, dtype=torch.bool)
    mask[[int(i) for i in character.contact_body_indices]] = False  # the feet
    strike = [character.body_names.index(b) for b in strike_bodies if b in character.body_names]
    if not strike:
        raise ValueError(f"task.strike.strike_bodies {strike_bodies} names no body of character {character.name!r} (bodies: {character.body_names})")
    mask[strike] = False
    return mask


class StrikeTask(Task):
    name = "strike"
    obs_size = 15
    goal_in_obs = True
    # the pillar's pose is physics state (the simulator's qpos/qvel), checkpointed with it; the task keeps the episode's steps
    goal_fields = ("episode_steps",)

    def __init__(self, cfg: TaskConfig, num_envs: int, dt: float, seed: int = 0, device: torch.device | str = "cpu") -> None:
        super().__init__(cfg, num_envs, dt, seed, device)
        self.sim: Any = None
        self.other_bodies: Tensor | None = None
        self.episode_steps = torch.zeros(num_envs, dtype=torch.long, device=self.device)  # control steps seen this episode

    @classmethod
    def pillar(cls, cfg: TaskConfig) -> Pillar:
        c = cfg.strike
        return Pillar(size=tuple(float(s) for s in c.pillar_size), density=float(c.pillar_density))

    def attach(self, sim: Any) -> None:
        if getattr(sim.state(), "target_pos", None) is None:
            raise ValueError("the strike task needs a simulator with a pillar (make_sim(..., pillar=StrikeTask.pillar(cfg)))")
        self.sim = sim
        self.other_bodies = other_body_mask(sim.character, self.cfg.strike.strike_bodies).to(self.device)

    @property
    def reward_weights(self) -> dict[str, float]:
        c = self.cfg.strike
        return {"tilt": c.tilt_weight, "velocity": c.velocity_weight}

    def _draw_goals(self, ids: Tensor, root_pos: Tensor, root_rot: Tensor) -> None:
        """Place the pillars of ``ids`` upright around their characters (ASE's ``_reset_target``)."""
        if self.sim is None:
            raise RuntimeError("StrikeTask.attach(sim) must come before its first episode: the pillar lives in the simulator")
        c, n = self.cfg.strike, ids.numel()
        near = self.uniform(n, 0.0, 1.0) < c.near_prob
        reach = torch.where(near, c.near_distance, c.distance_max)
        distance = c.distance_min + (reach - c.distance_min) * self.uniform(n, 0.0, 1.0)
        angle = self.uniform(n, -math.pi, math.pi)
        yaw = self.uniform(n, -math.pi, math.pi)
        ground = root_pos[:, :2].to(distance) + distance.unsqueeze(-1) * unit_xy(angle)
        pos = torch.cat([ground, torch.full_like(distance, self.pillar(self.cfg).half_height).unsqueeze(-1)], dim=-1)
        zeros = torch.zeros_like(yaw)
        turn = torch.stack([zeros, zeros, torch.sin(0.5 * yaw), torch.cos(0.5 * yaw)], dim=-1)
        self.sim.set_target(ids, pos, turn)

    def _clear(self, ids: Tensor) -> None:
        self.episode_steps[ids] = 0

    def update(self, progress: Tensor, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        """No goal changes within an episode: the pillar is placed once (ASE)."""
        return torch.zeros(0, dtype=torch.long, device=self.device)

    def observe(self, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        f = self.sim.state()  # the state the environment observes now (before or after its resets)
        return strike_observation(root_pos, root_rot, f.target_pos, f.target_rot, f.target_vel, f.target_ang_vel).to(self.device)

    def markers(self, frame: Any, count: int | None = None) -> list[list[Marker]]:
        """The pillar where the simulator has it (the render model holds the character alone)."""
        half = tuple(0.5 * float(s) for s in self.cfg.strike.pillar_size)
        return [[Marker("box", tuple(p), half, PILLAR_RGBA, quat_xyzw=tuple(q))] for p, q in zip(frame.target_pos[:count].tolist(), frame.target_rot[:count].tolist())]

    def step(self, frame: Any, prev_root_pos: Tensor) -> TaskStep:
        c = self.cfg.strike
        self.episode_steps += 1
        terms = strike_terms(frame.root_pos, prev_root_pos, frame.target_pos, frame.target_rot, self.dt, c)
        failed = strike_failed(frame.target_contact, frame.contact, self.other_bodies) & (self.episode_steps > 1)
        return TaskStep(terms, knocked_over(frame.target_rot, c) & ~failed, terminated=failed)  # toppled by a forbidden body: a failure
