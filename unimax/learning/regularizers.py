"""Bounded per-step costs on how the character moves, beside the style reward (not the paper's).

Each cost is ``weight · (exp(−scale · x) − 1)`` ∈ [−weight, 0]: zero when ``x`` is zero, saturating
instead of growing without bound, so it can shape a policy without swamping the discriminator's
reward. ``x`` is one of:

- foot slip: the environment's ``info["foot_slip"]``, ground contact · squared horizontal foot speed
  (:func:`unimax.envs.character_env.foot_slip`);
- action rate (:func:`action_rate`): how far the PD targets jump from one control step to the next.
  The ``cpu-ss12`` controllers chatter: their deterministic actions change 15–23× more per step than
  the actions that hold the clips' poses, most of it above 5 Hz (docs/EXPERIMENTS.md, "The controller chatters").
"""

from __future__ import annotations

import torch
from torch import Tensor


def saturating_cost(x: Tensor, weight: float, scale: float) -> Tensor:
    """``weight · (exp(−scale · x) − 1)``, in [−weight, 0] for x ≥ 0 (zeros when ``weight`` is 0)."""
    if weight == 0.0:
        return torch.zeros_like(x)
    return weight * torch.expm1(-scale * x)


def action_rate(actions: Tensor, dones: Tensor) -> Tensor:
    """(T, N) mean over the action dimensions of the squared change of the clamped action since the step before.

    ``actions`` (T, N, A) as sampled (the environment clamps them to [−1, 1] before mapping them to PD
    targets, so the clamped values are what moved the joints); ``dones`` (T, N) 1 where the episode
    ended at that step. Zero where there is no step before in the same episode: at an episode's first
    step and at the rollout's first step (the step before belongs to the last rollout; leaving it out
    keeps the cost a function of the rollout alone, so a resumed run pays what an uninterrupted one does).
    """
    a = actions.clamp(-1.0, 1.0)
    rate = torch.zeros(actions.shape[:2], dtype=actions.dtype, device=actions.device)
    rate[1:] = (a[1:] - a[:-1]).square().mean(dim=-1) * (1.0 - dones[:-1])
    return rate
