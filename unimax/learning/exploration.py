"""Exploration noise correlated in time: an AR(1) process per environment and action.

The policy's i.i.d. Gaussian noise, redrawn every 33-ms control step and mapped through ASE's
action scale (~2 rad per unit), makes the joints move ~10x as fast as the clips' and lets the
discriminator reject every policy transition on joint speeds alone; cutting its size from the
start stops the character learning to stand (docs/EXPERIMENTS.md, "What tells the policy from
the data"). Correlated noise keeps the size of each step's perturbation and lowers its rate:

    eps_t = beta * eps_{t-1} + sqrt(1 - beta^2) * xi_t,    xi_t ~ N(0, I),

so every eps_t is N(0, I) (the first of an episode is a fresh draw) and an action
mean + sigma * eps_t has the policy's own Gaussian as its marginal: PPO's log-probabilities and
ratios stay those of N(mean, sigma^2). beta = 0 is the usual i.i.d. noise; the correlation time
is -1 / ln(beta) control steps (beta = 0.9: ~9.5 steps, 0.32 s at 30 Hz).

Hollenstein, Martius and Piater ("Colored Noise in PPO", arXiv 2312.11091) found temporally
correlated noise better than white noise for PPO, more so with many parallel environments; they
draw 1/f^b colored noise over a whole episode, where AR(1) needs only the last step's state.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


class CorrelatedNoise:
    """Unit-variance AR(1) noise of shape (num_envs, action_dim), restarted per environment."""

    def __init__(self, num_envs: int, action_dim: int, correlation: float) -> None:
        if not 0.0 <= correlation < 1.0:
            raise ValueError(f"noise correlation must be in [0, 1), got {correlation}")
        self.correlation = float(correlation)
        self.innovation_scale = math.sqrt(1.0 - self.correlation**2)
        self.eps = torch.zeros(num_envs, action_dim)
        self.restarting = torch.ones(num_envs, dtype=torch.bool)  # whose next noise is a fresh draw

    def next(self, generator: torch.Generator | None = None) -> Tensor:
        """This step's noise (num_envs, action_dim), each entry N(0, 1): one AR step, or for the
        environments restarted since the last call, the step's innovation alone."""
        xi = torch.randn(self.eps.shape, generator=generator)
        stepped = self.correlation * self.eps + self.innovation_scale * xi
        self.eps = torch.where(self.restarting.unsqueeze(1), xi, stepped)
        self.restarting = torch.zeros_like(self.restarting)
        return self.eps

    def restart(self, ids: Tensor) -> None:
        """Environments ``ids`` begin new episodes: their next noise is independent of the episode before."""
        self.restarting[ids.to(self.restarting.device)] = True  # next() replaces the mask, so nothing else holds this one

    def state_dict(self) -> dict[str, Tensor]:
        return {"eps": self.eps.clone(), "restarting": self.restarting.clone()}

    def load_state_dict(self, state: dict[str, Tensor], source: str = "checkpoint") -> None:
        if tuple(state["eps"].shape) != tuple(self.eps.shape):
            raise ValueError(f"{source}: exploration noise of shape {tuple(state['eps'].shape)}, this run's is {tuple(self.eps.shape)}")
        self.eps, self.restarting = state["eps"].clone(), state["restarting"].clone()
