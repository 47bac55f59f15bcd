"""Gaussian actor-critic whose inputs are an observation and, optionally, a latent z.

Skill-conditioned controllers (CALM, UniMax) feed the policy and the value function the
character state concatenated with a skill embedding z. The embedding is already a unit
vector, so only the observation goes through the running normalizer; z is appended after it,
times ``latent_scale``. A unit vector in d dimensions has components of variance 1/d, so next
to ~250 normalized (unit-variance) observations the raw z carries well under 1% of the first
layer's input variance and the network starts nearly blind to the skill it is asked for;
``latent_scale_for("sqrt_dim", d)`` = √d gives z's components unit variance like the rest
(docs/EXPERIMENTS.md, "z input scale").

Observations are normalized once, by :meth:`ActorCritic.preprocess`, when they are
collected; the rollout buffer stores the normalized tensor, so the update step evaluates
the policy on exactly the inputs that produced the actions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence

import torch
from torch import nn

from unimax.learning.normalizer import RunningMeanStd
from unimax.learning.precision import MatmulPrecision, check_precision, run_mlp

Activation = Literal["relu", "tanh", "elu", "silu"]
LatentScale = Literal["sqrt_dim", "unit"]


def latent_scale_for(rule: LatentScale, latent_dim: int) -> float:
    """The factor z is multiplied by at a network's input: √d (``sqrt_dim``) or 1 (``unit``, the raw unit vector)."""
    if rule == "sqrt_dim":
        return math.sqrt(latent_dim) if latent_dim > 0 else 1.0
    if rule == "unit":
        return 1.0
    raise ValueError(f"unknown latent scale {rule!r}; choose 'sqrt_dim' or 'unit'")
ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "silu": nn.SiLU}


def build_mlp(
    in_dim: int,
    hidden: Sequence[int],
    out_dim: int,
    activation: Activation = "relu",
    out_gain: float = 1.0,
) -> nn.Sequential:
    """An MLP with orthogonal weights (gain √2 hidden, ``out_gain`` output) and zero biases.

    Orthogonal initialization with a small output gain is one of the PPO details that
    matter (Andrychowicz et al. 2021); it starts the policy near a zero-mean action.
    """
    if activation not in ACTIVATIONS:
        raise ValueError(f"unknown activation {activation!r}; choose one of {sorted(ACTIVATIONS)}")
    layers: list[nn.Module] = []
    sizes = [in_dim, *hidden]
    for a, b in zip(sizes[:-1], sizes[1:]):
        linear = nn.Linear(a, b)
        nn.init.orthogonal_(linear.weight, math.sqrt(2.0))
        nn.init.zeros_(linear.bias)
        layers += [linear, ACTIVATIONS[activation]()]
    head = nn.Linear(sizes[-1], out_dim)
    nn.init.orthogonal_(head.weight, out_gain)
    nn.init.zeros_(head.bias)
    layers.append(head)
    return nn.Sequential(*layers)


@dataclass
class ActionSample:
    """What the rollout needs to store for one step of acting."""

    actions: torch.Tensor  # (N, A), unclipped samples
    log_probs: torch.Tensor  # (N,)
    values: torch.Tensor  # (N,), in return units (denormalized)
    means: torch.Tensor  # (N, A)


@dataclass
class PolicyEvaluation:
    """The policy re-evaluated on stored inputs, for the losses."""

    log_probs: torch.Tensor  # (N,)
    entropy: torch.Tensor  # (N,)
    values: torch.Tensor  # (N,), raw head output (normalized units when value normalization is on)
    means: torch.Tensor  # (N, A)


class ActorCritic(nn.Module):
    """Separate policy and value MLPs on ``[normalize(obs), z]`` with a diagonal Gaussian policy.

    ``log_std`` is state-independent: fixed (CALM: -2.9, not trained) or a learned
    parameter (CleanRL: initialized at 0). With ``normalize_values`` the value head
    predicts returns in the units of a running return normalizer (rl_games'
    ``normalize_value``, used by ASE/CALM); :meth:`value` always answers in return units.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        latent_dim: int = 0,
        actor_hidden: Sequence[int] = (1024, 1024, 512),
        critic_hidden: Sequence[int] = (1024, 1024, 512),
        activation: Activation = "relu",
        log_std_init: float = -2.9,
        learn_log_std: bool = False,
        normalize_obs: bool = True,
        obs_clip: float | None = 5.0,
        normalize_values: bool = False,
        actor_out_gain: float = 0.01,
        latent_scale: float = 1.0,
        matmul_precision: MatmulPrecision = "float32",
    ) -> None:
        super().__init__()
        if obs_dim <= 0 or action_dim <= 0 or latent_dim < 0:
            raise ValueError(f"bad sizes: obs_dim={obs_dim}, action_dim={action_dim}, latent_dim={latent_dim}")
        self.obs_dim, self.action_dim, self.latent_dim = obs_dim, action_dim, latent_dim
        self.latent_scale = float(latent_scale)
        self.matmul_precision = check_precision(matmul_precision)  # unimax/learning/precision.py
        in_dim = obs_dim + latent_dim
        self.actor = build_mlp(in_dim, actor_hidden, action_dim, activation, out_gain=actor_out_gain)
        self.critic = build_mlp(in_dim, critic_hidden, 1, activation, out_gain=1.0)
        log_std = torch.full((action_dim,), float(log_std_init))
        if learn_log_std:
            self.log_std = nn.Parameter(log_std)
        else:
            self.register_buffer("log_std", log_std)
        self.obs_normalizer = RunningMeanStd(obs_dim, clip=obs_clip) if normalize_obs else None
        self.value_normalizer = RunningMeanStd(()) if normalize_values else None

    # -- inputs -----------------------------------------------------------------------
    def preprocess(self, obs: torch.Tensor, update: bool = False) -> torch.Tensor:
        """Normalize raw observations (N, obs_dim); with ``update`` first fold them into the statistics."""
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"ActorCritic expects obs of size {self.obs_dim}, got {tuple(obs.shape)}")
        if self.obs_normalizer is None:
            return obs
        if update:
            self.obs_normalizer.update(obs)
        return self.obs_normalizer.normalize(obs)

    def _inputs(self, obs: torch.Tensor, z: torch.Tensor | None) -> torch.Tensor:
        if self.latent_dim == 0:
            if z is not None and z.shape[-1] != 0:
                raise ValueError("this ActorCritic has latent_dim=0 but a latent z was given")
            return obs
        if z is None or z.shape[-1] != self.latent_dim or z.shape[:-1] != obs.shape[:-1]:
            got = None if z is None else tuple(z.shape)
            raise ValueError(f"expected z of shape {(*obs.shape[:-1], self.latent_dim)}, got {got}")
        return torch.cat([obs, z.to(obs.dtype) * self.latent_scale], dim=-1)

    # -- heads ------------------------------------------------------------------------
    def action_mean(self, obs: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        return run_mlp(self.actor, self._inputs(obs, z), self.matmul_precision)

    def distribution(self, obs: torch.Tensor, z: torch.Tensor | None = None) -> torch.distributions.Normal:
        mean = self.action_mean(obs, z)
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))

    def raw_value(self, obs: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        """The value head's output (N,), in normalized units when value normalization is on."""
        return run_mlp(self.critic, self._inputs(obs, z), self.matmul_precision).squeeze(-1)

    def value(self, obs: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        """V(obs, z) in return units (N,)."""
        v = self.raw_value(obs, z)
        return v if self.value_normalizer is None else self.value_normalizer.denormalize(v)

    @torch.no_grad()
    def act(
        self,
        obs: torch.Tensor,
        z: torch.Tensor | None = None,
        deterministic: bool = False,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> ActionSample:
        """Sample (or take the mean of) the policy on preprocessed ``obs``; also returns V.

        ``noise``: the unit-normal draw to act with (e.g. :class:`~unimax.learning.exploration.CorrelatedNoise`);
        default, a fresh one from ``generator``."""
        mean = self.action_mean(obs, z)
        std = self.log_std.exp().expand_as(mean)
        if deterministic:
            actions = mean
        else:
            if noise is None:  # drawn where the generator lives (a GPU run keeps its one generator on the CPU)
                draw_on = generator.device if generator is not None else mean.device
                noise = torch.randn(mean.shape, generator=generator, device=draw_on, dtype=mean.dtype)
            actions = mean + std * noise.to(device=mean.device, dtype=mean.dtype)
        log_probs = torch.distributions.Normal(mean, std).log_prob(actions).sum(-1)
        return ActionSample(actions=actions, log_probs=log_probs, values=self.value(obs, z), means=mean)

    def evaluate(self, obs: torch.Tensor, actions: torch.Tensor, z: torch.Tensor | None = None) -> PolicyEvaluation:
        """Log-probabilities, entropy, raw values and means for stored (obs, z, actions), with grads."""
        dist = self.distribution(obs, z)
        return PolicyEvaluation(
            log_probs=dist.log_prob(actions).sum(-1),
            entropy=dist.entropy().sum(-1),
            values=self.raw_value(obs, z),
            means=dist.loc,
        )
