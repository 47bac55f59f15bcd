"""The frozen low-level controller π(a | s, z) of a UniMax checkpoint, driven by unit latents.

The network is rebuilt exactly as the evaluator rebuilds it
(:class:`~unimax.eval.loading.CheckpointPolicy`: its own network configuration, observation
normalizer, deterministic action mean) and frozen: no parameter requires a gradient and every
call runs under ``no_grad``, so the high-level PPO update can never reach it. The high-level
action is not a cluster center, so no motion-progress encoding is added (``use_progress``
is false everywhere), and z̄ is mapped onto the sphere here, before the network sees it.
"""

from __future__ import annotations

from typing import Any

import torch

from unimax.eval.loading import CheckpointPolicy
from unimax.eval.rollout import SkillClock
from unimax.learning.checkpoint import TRAINER_IDENTITY_KEYS, read_trainer_checkpoint
from unimax.tasks.rewards import normalize_latent

Tensor = torch.Tensor


def controller_state(spec: str) -> dict[str, Any]:
    """The policy-only part of a UniMax checkpoint (run, file or model folder): identity + actor-critic
    weights, small enough to travel inside every high-level checkpoint."""
    state = read_trainer_checkpoint(spec)
    policy = state.get("ppo", {}).get("policy")
    if policy is None:
        raise ValueError(f"{spec}: the checkpoint holds no policy weights (ppo.policy)")
    return {**{k: state[k] for k in TRAINER_IDENTITY_KEYS if k in state}, "ppo": {"policy": policy}}


class FrozenController:
    """``(obs (N, O), z̄ (N, d)) -> actions (N, A)`` of a trained controller that never trains."""

    def __init__(self, state: dict[str, Any], character) -> None:
        if state.get("character") != character.name:
            raise ValueError(f"the controller was trained on character {state.get('character')!r}, the task simulates {character.name!r}")
        self.state = state
        self.policy = CheckpointPolicy(state, character, deterministic=True)
        self.net = self.policy.net
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.latent_dim = self.policy.latent_dim
        self.centers: Tensor = state["centers"].to(torch.float32)
        self.clip_names: list[str] = list(state.get("clip_names", []))

    def __call__(self, obs: Tensor, z_bar: Tensor) -> Tensor:
        if z_bar.shape != (obs.shape[0], self.latent_dim):
            raise ValueError(f"latents must have shape ({obs.shape[0]}, {self.latent_dim}), got {tuple(z_bar.shape)}")
        n = obs.shape[0]
        no_progress = SkillClock(torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.bool))
        with torch.no_grad():
            return self.policy(obs, normalize_latent(z_bar.detach()), no_progress)

    def clip_id(self, name: str) -> int:
        """The controller's clip called ``name``, or the one clip whose name contains it (``RunForward``)."""
        if name in self.clip_names:
            return self.clip_names.index(name)
        hits = [i for i, c in enumerate(self.clip_names) if name.lower() in c.lower()]
        if len(hits) != 1:
            what = "no clip" if not hits else f"{len(hits)} clips ({', '.join(self.clip_names[i] for i in hits)})"
            raise ValueError(f"style clip {name!r} matches {what} of the controller; its clips: {', '.join(self.clip_names)}")
        return hits[0]

    def center(self, name: str) -> Tensor:
        """u = C(m): the cluster center of the style clip ``name`` (d,)."""
        return self.centers[self.clip_id(name)]
