"""ASE's location task: walk to a target on the ground (``humanoid_location.py``).

Targets are uniform in a square of ±``target_range`` around the character. The reward
r^G = 0.5 · exp(-0.5 d²) + 0.4 · exp(-4 max(v* - v_toward, 0)²) + 0.1 · max(facing · to_target, 0),
with the velocity term 0 while moving away (v_toward <= 0) and both velocity and facing 1 within
``near_distance_sq`` of the target; the velocity is the root's displacement over the control step.
Observation: the target relative to the root in the heading frame (2). Success: within
``success_radius`` of the target.
"""

from __future__ import annotations

from typing import Any

import torch

from unimax.sim.markers import Marker
from unimax.tasks.config import TaskConfig
from unimax.tasks.geometry import facing_xy, to_heading_frame
from unimax.tasks.rewards import velocity_toward_term
from unimax.tasks.task import Task, TaskStep

Tensor = torch.Tensor


def location_terms(root_pos: Tensor, prev_root_pos: Tensor, root_rot: Tensor, target: Tensor, dt: float, cfg) -> dict[str, Tensor]:
    """The three unweighted terms of ASE's ``compute_location_reward`` ((N,) each)."""
    to_target = target - root_pos[:, :2]
    dist_sq = to_target.square().sum(-1)
    position = torch.exp(-cfg.position_scale * dist_sq)
    velocity = velocity_toward_term(root_pos, prev_root_pos, target, dt, cfg.target_speed, cfg.velocity_scale)
    facing = (torch.nn.functional.normalize(to_target, dim=-1) * facing_xy(root_rot)).sum(-1).clamp_min(0.0)
    near = dist_sq < cfg.near_distance_sq
    one = torch.ones_like(position)
    return {"position": position, "velocity": torch.where(near, one, velocity), "facing": torch.where(near, one, facing)}


class LocationTask(Task):
    name = "location"
    obs_size = 2
    goal_in_obs = True
    goal_fields = ("target",)

    def __init__(self, cfg: TaskConfig, num_envs: int, dt: float, seed: int = 0, device: torch.device | str = "cpu") -> None:
        super().__init__(cfg, num_envs, dt, seed, device)
        self.target = torch.zeros(num_envs, 2, device=self.device)  # world xy

    @property
    def reward_weights(self) -> dict[str, float]:
        c = self.cfg.location
        return {"position": c.position_weight, "velocity": c.velocity_weight, "facing": c.facing_weight}

    def _draw_goals(self, ids: Tensor, root_pos: Tensor, root_rot: Tensor) -> None:
        r = self.cfg.location.target_range
        offset = self.uniform(2 * ids.numel(), -r, r).reshape(-1, 2)
        self.target[ids] = root_pos[:, :2].to(self.target) + offset

    def observe(self, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        return to_heading_frame(root_rot, self.target - root_pos[:, :2])

    def distance(self, root_pos: Tensor) -> Tensor:
        """(N,) horizontal distance of each root to its target."""
        return (self.target - root_pos[:, :2]).norm(dim=-1)

    def markers(self, frame: Any, count: int | None = None) -> list[list[Marker]]:
        """The target as a flat disc of the success radius on the floor."""
        r = float(self.cfg.location.success_radius)
        return [[Marker("cylinder", (float(x), float(y), 0.01), (r, r, 0.01))] for x, y in self.target[:count].tolist()]

    def step(self, frame: Any, prev_root_pos: Tensor) -> TaskStep:
        terms = location_terms(frame.root_pos, prev_root_pos, frame.root_rot, self.target, self.dt, self.cfg.location)
        return TaskStep(terms, self.distance(frame.root_pos) < self.cfg.location.success_radius)
