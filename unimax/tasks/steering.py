"""ASE's heading task as the direction controller of interactive play: move along a commanded
direction at a commanded speed, facing a commanded direction (``humanoid_heading.py``).

Commands (direction uniform on the circle, speed uniform in [speed_min, speed_max], facing =
the direction unless ``random_facing``) change every ``change_steps_min..max`` control steps.
r^G = 0.7 · exp(-0.25 (Δv² + 0.1 v_side²)) + 0.3 · max(facing · commanded facing, 0), the first
term 0 while moving backwards. ASE takes the *sum* of the two sideways velocity components as
v_side; we take its length, which does not depend on how the command is oriented.
Observation (5): commanded direction in the heading frame (2), speed (1), facing direction (2).
Success: the velocity, smoothed over ``smoothing_s``, within the angle and speed tolerances.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from unimax.sim.markers import Marker
from unimax.tasks.config import TaskConfig
from unimax.tasks.geometry import facing_xy, to_heading_frame, unit_xy
from unimax.tasks.task import Task, TaskStep

Tensor = torch.Tensor


def steering_terms(velocity_xy: Tensor, root_rot: Tensor, direction: Tensor, speed: Tensor, facing: Tensor, cfg) -> dict[str, Tensor]:
    """The two unweighted terms of ASE's ``compute_heading_reward`` ((N,) each)."""
    along = (direction * velocity_xy).sum(-1)
    sideways = velocity_xy - along.unsqueeze(-1) * direction
    err = (speed - along).square() + cfg.tangent_weight * sideways.square().sum(-1)
    move = torch.where(along > 0, torch.exp(-cfg.velocity_scale * err), torch.zeros_like(along))
    face = (facing * facing_xy(root_rot)).sum(-1).clamp_min(0.0)
    return {"direction": move, "facing": face}


def command_met(velocity_xy: Tensor, direction: Tensor, speed: Tensor, cfg) -> Tensor:
    """(N,) bool: ``velocity_xy`` points within the angle tolerance of ``direction`` at ``speed`` ± tolerance."""
    v = velocity_xy.norm(dim=-1)
    cos = (velocity_xy * direction).sum(-1) / v.clamp_min(1e-6)
    return (cos >= math.cos(math.radians(cfg.angle_tolerance_deg))) & ((v - speed).abs() <= cfg.speed_tolerance)


class SteeringTask(Task):
    name = "steering"
    obs_size = 5
    goal_fields = ("direction", "speed", "facing", "smoothed_velocity")

    def __init__(self, cfg: TaskConfig, num_envs: int, dt: float, seed: int = 0, device: torch.device | str = "cpu") -> None:
        super().__init__(cfg, num_envs, dt, seed, device)
        self.direction = torch.zeros(num_envs, 2, device=self.device)
        self.direction[:, 0] = 1.0
        self.speed = torch.zeros(num_envs, device=self.device)
        self.facing = self.direction.clone()
        self.smoothed_velocity = torch.zeros(num_envs, 2, device=self.device)  # exponential average of the root's ground velocity

    @property
    def reward_weights(self) -> dict[str, float]:
        c = self.cfg.steering
        return {"direction": c.direction_weight, "facing": c.facing_weight}

    def _draw_goals(self, ids: Tensor, root_pos: Tensor, root_rot: Tensor) -> None:
        c, n = self.cfg.steering, ids.numel()
        self.direction[ids] = unit_xy(self.uniform(n, -math.pi, math.pi))
        self.speed[ids] = self.uniform(n, c.speed_min, c.speed_max)
        self.facing[ids] = unit_xy(self.uniform(n, -math.pi, math.pi)) if c.random_facing else self.direction[ids]

    def _clear(self, ids: Tensor) -> None:
        self.smoothed_velocity[ids] = 0.0

    def observe(self, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        return torch.cat([to_heading_frame(root_rot, self.direction), self.speed.unsqueeze(-1), to_heading_frame(root_rot, self.facing)], dim=-1)

    def markers(self, frame: Any, count: int | None = None) -> list[list[Marker]]:
        """The commanded velocity as an arrow on the floor from the root: 1 m per m/s."""
        out = []
        for (x, y, _), (dx, dy), v in zip(frame.root_pos[:count].tolist(), self.direction[:count].tolist(), self.speed[:count].tolist()):
            length = max(0.2, v)
            out.append([Marker("arrow", (x, y, 0.05), (0.04, 0.04, 0.0), end=(x + length * dx, y + length * dy, 0.05))])
        return out

    def step(self, frame: Any, prev_root_pos: Tensor) -> TaskStep:
        c = self.cfg.steering
        velocity = (frame.root_pos[:, :2] - prev_root_pos[:, :2]) / self.dt
        alpha = min(1.0, self.dt / c.smoothing_s) if c.smoothing_s > 0 else 1.0
        self.smoothed_velocity.lerp_(velocity, alpha)
        terms = steering_terms(velocity, frame.root_rot, self.direction, self.speed, self.facing, c)
        return TaskStep(terms, command_met(self.smoothed_velocity, self.direction, self.speed, c))
