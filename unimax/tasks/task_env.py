"""A character environment with a task: goals reset with episodes, task rewards, task observations.

:class:`TaskEnv` wraps a :class:`~unimax.envs.character_env.CharacterEnv` rather than
re-implementing it. The one thing a wrapper cannot see from outside is the state a step
reached *before* finished episodes were reset (the task reward and the final task
observation of an ended episode are computed from it), so the environment it builds is a
minimal subclass that hands that state to the task through ``CharacterEnv.compute_reward``,
the hook the environment provides for task rewards. Everything else (new goals when
episodes start, goal changes on schedule, task terminations) happens in :meth:`TaskEnv.step`.

A task with a pillar (strike) gets a simulator built with one, and places it when it draws
goals. Task terminations, like falls, end episodes only with ``early_termination`` (evaluation
turns it off: one episode per rollout).
"""

from __future__ import annotations

from typing import Any, Callable

import torch

from unimax.character.character import Character
from unimax.envs.character_env import CharacterEnv, make_env_sim
from unimax.envs.config import CharacterEnvConfig
from unimax.tasks.config import TaskConfig
from unimax.tasks.registry import make_task, task_class
from unimax.tasks.rewards import compose_rewards
from unimax.tasks.task import TaskStep

Tensor = torch.Tensor

TASK_SEED_OFFSET = 7919  # the task's goal generator is seeded apart from the start sampler's


class _StepHookedEnv(CharacterEnv):
    """A CharacterEnv whose reward is whatever ``step_hook(frame)`` makes of the pre-reset state."""

    step_hook: Callable[[Any], Tensor] | None = None

    def compute_reward(self, frame, actions: Tensor) -> Tensor:
        if self.step_hook is None:
            return super().compute_reward(frame, actions)
        return self.step_hook(frame)


class TaskEnv:
    """N character environments, each with a goal of ``task_cfg.name``.

    :meth:`step` returns ``(obs, task_reward, terminated, truncated, info)`` like
    ``CharacterEnv.step`` (``obs`` the low-level policy observation, the reward r^G), and
    ``info`` adds ``task_terms`` (unweighted r^G terms), ``success``, ``final_task_obs``
    (the task observation of the state reached, before resets) and ``goal_index`` (which
    goal of its environment the step was rewarded for), all (N, ...).
    """

    def __init__(self, env_cfg: CharacterEnvConfig, task_cfg: TaskConfig, character: Character, motion_lib=None) -> None:
        sim = make_env_sim(env_cfg, character, pillar=task_class(task_cfg.name).pillar(task_cfg))
        self.env = _StepHookedEnv(env_cfg, motion_lib=motion_lib, character=character, sim=sim)
        self.env.step_hook = self._on_step
        self.num_envs, self.dt = self.env.num_envs, self.env.dt
        self.task = make_task(task_cfg, self.num_envs, self.dt, seed=env_cfg.seed + TASK_SEED_OFFSET, device=self.env.device)
        self.task.attach(self.env.sim)
        self.obs_size = self.env.obs_size + self.task.obs_size
        self._prev_root_pos = torch.zeros(self.num_envs, 3, device=self.env.device)
        self._last: TaskStep | None = None
        self._terminal_task_obs: Tensor | None = None
        self._goal_index: Tensor | None = None
        self.reset()

    # ------------------------------------------------------------------ API
    def reset(self) -> Tensor:
        """New episodes and goals everywhere; the full observation (N, obs_size)."""
        self.env.reset()
        frame = self.env.sim.state()
        self.task.start_episodes(torch.arange(self.num_envs, device=self.env.device), self.env.progress, frame.root_pos, frame.root_rot)
        return self.observation()

    def task_observation(self) -> Tensor:
        frame = self.env.sim.state()
        return self.task.observe(frame.root_pos, frame.root_rot)

    def observation(self) -> Tensor:
        """(N, obs_size): the low-level policy observation, then the task observation."""
        return torch.cat([self.env.obs, self.task_observation()], dim=-1)

    def step(self, actions: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Any]]:
        self._prev_root_pos = self.env.sim.state().root_pos.clone()
        obs, reward, terminated, truncated, info = self.env.step(actions)
        result, final_task_obs = self._last, self._terminal_task_obs
        if result.terminated is not None and self.env.cfg.early_termination:
            task_end = result.terminated & ~(terminated | truncated)
            if bool(task_end.any()):  # the environment did not end these episodes: end them here
                ids = task_end.nonzero().squeeze(1)
                info["final_obs"] = info["final_obs"].clone()  # it may alias env.obs, which the reset rewrites
                self.env.reset_envs(ids)
                obs = self.env.obs
                terminated = terminated | task_end
        frame = self.env.sim.state()
        done = (terminated | truncated).nonzero().squeeze(1)
        if done.numel():
            self.task.start_episodes(done, self.env.progress[done], frame.root_pos[done], frame.root_rot[done])
        self.task.update(self.env.progress, frame.root_pos, frame.root_rot)
        failed = result.terminated if result.terminated is not None else torch.zeros_like(result.success)
        info.update(task_terms=result.terms, success=result.success, task_failed=failed, final_task_obs=final_task_obs, goal_index=self._goal_index)
        return obs, reward, terminated, truncated, info

    def state_dict(self) -> dict[str, Any]:
        return {"env": self.env.state_dict(), "task": self.task.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.env.load_state_dict(state["env"])
        self.task.load_state_dict(state["task"])

    def close(self) -> None:
        self.env.close()

    # ------------------------------------------------------------------ internals
    def _on_step(self, frame) -> Tensor:
        """The pre-reset state of a step: the task's terms, success and terminal observation; returns r^G."""
        self._last = self.task.step(frame, self._prev_root_pos)
        self._terminal_task_obs = self.task.observe(frame.root_pos, frame.root_rot)
        self._goal_index = self.task.goal_index.clone()  # the goal this step was rewarded for (it may change after it)
        return compose_rewards(self._last.terms, self.task.reward_weights)
