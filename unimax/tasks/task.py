"""What every high-level task is: goals per environment, their schedule, and what is computed from them.

A task holds one goal per environment (a target, a command). Goals are drawn when an
episode starts and again every ``change_steps_min..max`` control steps within it (ASE's
``_update_task``), each time relative to where the character then is. Once per control
step, on the state that step reached (before the environment resets finished episodes),
:meth:`Task.step` returns the named reward terms, which environments have succeeded, and
which must end for the task's own reasons; :meth:`Task.observe` gives the goal in the
character's heading frame, the policy's task observation.

A task with a body in the physics (strike's pillar) says so with :meth:`Task.pillar`, so that
its environment builds the simulator with one, and is handed that simulator by
:meth:`Task.attach` before its first episode: drawing a goal then means placing the body.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from unimax.sim.markers import Marker
from unimax.sim.pillar import Pillar
from unimax.tasks.config import TaskConfig

Tensor = torch.Tensor


@dataclass
class TaskStep:
    """A task's view of one control step (all (N,))."""

    terms: dict[str, Tensor]  # unweighted reward terms, composed with Task.reward_weights into r^G
    success: Tensor  # bool: the goal is reached (location) or the command is met (steering) now
    terminated: Tensor | None = None  # bool: the episode must end for the task's own reasons (None: never)


class Task:
    """Base class: the goal schedule, episode starts and state; subclasses define the goals."""

    name: str = ""
    obs_size: int = 0
    goal_in_obs: bool = False  # the task observation starts with the goal's heading-frame x, y (its distance is scored)
    #: names of the per-environment goal tensors (saved in checkpoints, reset by :meth:`start_episodes`)
    goal_fields: tuple[str, ...] = ()

    def __init__(self, cfg: TaskConfig, num_envs: int, dt: float, seed: int = 0, device: torch.device | str = "cpu") -> None:
        self.cfg = cfg
        self.num_envs = num_envs
        self.dt = float(dt)
        self.device = torch.device(device)
        self.generator = torch.Generator(device="cpu").manual_seed(int(seed))
        self.change_at = torch.zeros(num_envs, dtype=torch.long, device=self.device)  # episode step of the next goal change
        self.goal_index = torch.zeros(num_envs, dtype=torch.long, device=self.device)  # goals set so far (evaluation segments)

    # ------------------------------------------------------------------ to define
    @classmethod
    def pillar(cls, cfg: TaskConfig) -> Pillar | None:
        """The pillar this task needs in every simulation (None: the character alone)."""
        return None

    def attach(self, sim: Any) -> None:
        """The simulator of the task's environments (a task with a pillar places it through this)."""

    @property
    def reward_weights(self) -> dict[str, float]:
        """Weights of :attr:`TaskStep.terms` in r^G."""
        raise NotImplementedError

    def _draw_goals(self, ids: Tensor, root_pos: Tensor, root_rot: Tensor) -> None:
        """Set new goals for ``ids`` from their current root states (rows of ``ids``)."""
        raise NotImplementedError

    def observe(self, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        """(N, obs_size) task observation of all environments, in the heading frame of ``root_rot``."""
        raise NotImplementedError

    def step(self, frame: Any, prev_root_pos: Tensor) -> TaskStep:
        """Reward terms, success and terminations of the state ``frame`` reached from root position ``prev_root_pos``."""
        raise NotImplementedError

    def _clear(self, ids: Tensor) -> None:
        """Forget per-episode memory of ``ids`` (e.g. a smoothed velocity) when their episodes start."""

    def markers(self, frame: Any, count: int | None = None) -> list[list[Marker]]:
        """For the first ``count`` environments (all: None), the goal as shapes to draw into a video of the state ``frame`` (none by default)."""
        return [[] for _ in range(self.num_envs)][:count]

    # ------------------------------------------------------------------ schedule
    def start_episodes(self, ids: Tensor, progress: Tensor, root_pos: Tensor, root_rot: Tensor) -> None:
        """New episodes in ``ids`` (root states are rows of ``ids``): fresh goals and schedule."""
        if ids.numel() == 0:
            return
        self._clear(ids)
        self._set_goals(ids, progress, root_pos, root_rot)

    def update(self, progress: Tensor, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        """Change the goals whose time has come (``progress``: (N,) steps into each episode); return their ids."""
        if self.cfg.change_steps_max <= 0:
            return torch.zeros(0, dtype=torch.long, device=self.device)
        ids = (progress >= self.change_at).nonzero().squeeze(1)
        if ids.numel():
            self._set_goals(ids, progress[ids], root_pos[ids], root_rot[ids])
        return ids

    def _set_goals(self, ids: Tensor, progress: Tensor, root_pos: Tensor, root_rot: Tensor) -> None:
        self._draw_goals(ids, root_pos, root_rot)
        self.goal_index[ids] += 1
        if self.cfg.change_steps_max > 0:
            wait = torch.randint(self.cfg.change_steps_min, self.cfg.change_steps_max + 1, (ids.numel(),), generator=self.generator)
            self.change_at[ids] = progress + wait.to(self.device)

    def uniform(self, n: int, low: float, high: float) -> Tensor:
        """(n,) uniform draws from the task's generator (so resumed runs draw the same goals)."""
        return (low + (high - low) * torch.rand(n, generator=self.generator, dtype=torch.float32)).to(self.device)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        fields = ("change_at", "goal_index", *self.goal_fields)
        return {"goals": {f: getattr(self, f).to("cpu", copy=True) for f in fields}, "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for f, value in state["goals"].items():
            mine = getattr(self, f, None)
            if mine is None or tuple(mine.shape) != tuple(value.shape):
                raise ValueError(f"task state field '{f}' does not fit this {self.name} task of {self.num_envs} environments")
            mine.copy_(value)
        self.generator.set_state(state["generator"])
