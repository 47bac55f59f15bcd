"""Proximal Policy Optimization for batched torch environments.

Three separate pieces, so each can be checked by hand and reused by the UniMax trainer:

* pure functions — :func:`bootstrap_next_values`, :func:`compute_gae`, :func:`policy_loss`,
  :func:`value_loss`, :func:`bound_loss`, :func:`learning_rate_at`;
* :class:`RolloutBuffer` — (T, N) storage of one rollout and its mini-batches;
* :class:`PPO` — one update (mini-epochs over shuffled mini-batches) of an
  :class:`~unimax.learning.networks.ActorCritic`.

Terminations and truncations differ: a terminated episode has no future (its next value
is 0), while an episode cut by a time limit continues in principle, so its last step
bootstraps from V of the final observation, the one seen *before* the environment reset.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Collection, Iterator, Literal, Protocol

import torch
from torch import nn

from unimax.learning import distributed as dist_utils
from unimax.learning.networks import ActionSample, ActorCritic, PolicyEvaluation

# --------------------------------------------------------------------------------------
# pure functions
# --------------------------------------------------------------------------------------


def bootstrap_next_values(
    values: torch.Tensor,
    last_values: torch.Tensor,
    dones: torch.Tensor,
    boundary_values: torch.Tensor,
) -> torch.Tensor:
    """V(s_{t+1}) for every stored step (T, N).

    Inside an episode the successor's value is the next stored value (``last_values`` after
    the final step). Where the episode ended at step t (``dones``), the next stored value
    belongs to a new episode, so ``boundary_values`` is used instead: V(final obs) after a
    truncation, 0 after a termination.
    """
    next_values = torch.cat([values[1:], last_values.unsqueeze(0)], dim=0)
    return torch.where(dones.bool(), boundary_values, next_values)


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalized advantage estimation (Schulman et al. 2016) over a (T, N) rollout.

    δ_t = r_t + γ V(s_{t+1}) − V(s_t);  A_t = δ_t + γλ (1 − done_t) A_{t+1}.
    Returns (advantages, returns = advantages + values).
    """
    not_done = 1.0 - dones.to(rewards.dtype)
    deltas = rewards + gamma * next_values - values
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = deltas[t] + gamma * lam * not_done[t] * running
        advantages[t] = running
    return advantages, advantages + values


@dataclass
class PolicyLossTerms:
    loss: torch.Tensor
    clip_fraction: torch.Tensor
    approx_kl: torch.Tensor  # k3 estimator: E[(r − 1) − log r]


def policy_loss(
    log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor, clip: float
) -> PolicyLossTerms:
    """PPO's clipped surrogate, as a loss: mean(max(−A·r, −A·clip(r, 1−ε, 1+ε)))."""
    log_ratio = log_probs - old_log_probs
    ratio = log_ratio.exp()
    unclipped = -advantages * ratio
    clipped = -advantages * ratio.clamp(1.0 - clip, 1.0 + clip)
    with torch.no_grad():
        clip_fraction = ((ratio - 1.0).abs() > clip).float().mean()
        approx_kl = ((ratio - 1.0) - log_ratio).mean()
    return PolicyLossTerms(torch.max(unclipped, clipped).mean(), clip_fraction, approx_kl)


def value_loss(
    values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor, clip: float | None = None
) -> torch.Tensor:
    """Mean squared error to the returns (no ½); with ``clip``, the pessimistic PPO2 variant
    max((v − R)², (v_old + clip(v − v_old, ±clip) − R)²)."""
    err = (values - returns).square()
    if clip is None:
        return err.mean()
    clipped = old_values + (values - old_values).clamp(-clip, clip)
    return torch.max(err, (clipped - returns).square()).mean()


def bound_loss(means: torch.Tensor, bound: float = 1.0) -> torch.Tensor:
    """Quadratic penalty on action means outside [−bound, bound], summed over action
    dimensions and averaged over the batch (ASE/CALM's ``bound_loss``)."""
    high = (means - bound).clamp(min=0.0).square()
    low = (means + bound).clamp(max=0.0).square()
    return (high + low).sum(-1).mean()


def explained_variance(predictions: torch.Tensor, targets: torch.Tensor) -> float:
    """1 − Var[target − prediction] / Var[target]; NaN when the targets are constant."""
    var = targets.var(unbiased=False)
    if var == 0:
        return float("nan")
    return float(1.0 - (targets - predictions).var(unbiased=False) / var)


LRSchedule = Literal["constant", "linear"]


def learning_rate_at(schedule: LRSchedule, base_lr: float, progress: float) -> float:
    """Learning rate at ``progress`` ∈ [0, 1] of training; ``linear`` anneals to 0 at 1."""
    if not 0.0 <= progress <= 1.0:
        raise ValueError(f"progress must be in [0, 1], got {progress}")
    if schedule == "constant":
        return base_lr
    if schedule == "linear":
        return base_lr * (1.0 - progress)
    raise ValueError(f"unknown learning-rate schedule {schedule!r}; choose 'constant' or 'linear'")


# --------------------------------------------------------------------------------------
# rollout storage
# --------------------------------------------------------------------------------------


@dataclass
class MiniBatch:
    obs: torch.Tensor
    latents: torch.Tensor | None
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    means: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    extras: dict[str, torch.Tensor] = field(default_factory=dict)


class RolloutBuffer:
    """One rollout of ``num_steps`` × ``num_envs`` transitions, then GAE and mini-batches.

    ``obs`` are stored as given (the preprocessed policy input). ``extras`` names further
    per-step fields with their trailing shapes (e.g. discriminator observations) that are
    stored and sliced into mini-batches alongside.
    """

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        obs_dim: int,
        action_dim: int,
        latent_dim: int = 0,
        device: torch.device | str = "cpu",
        extras: dict[str, tuple[int, ...]] | None = None,
    ) -> None:
        self.num_steps, self.num_envs = num_steps, num_envs
        self.device = torch.device(device)
        t, n = num_steps, num_envs

        def zeros(*shape: int) -> torch.Tensor:
            return torch.zeros((t, n, *shape), device=self.device)

        self.obs = zeros(obs_dim)
        self.latents = zeros(latent_dim) if latent_dim > 0 else None
        self.actions = zeros(action_dim)
        self.means = zeros(action_dim)
        self.log_probs, self.values, self.rewards = zeros(), zeros(), zeros()
        self.dones, self.boundary_values = zeros(), zeros()
        self.advantages, self.returns = zeros(), zeros()
        self.extras = {k: zeros(*shape) for k, shape in (extras or {}).items()}
        self.step = 0
        self.ready = False

    def reset(self) -> None:
        self.step = 0
        self.ready = False

    @property
    def full(self) -> bool:
        return self.step == self.num_steps

    def add(
        self,
        obs: torch.Tensor,
        sample: ActionSample,
        rewards: torch.Tensor,
        terminated: torch.Tensor,
        truncated: torch.Tensor,
        final_values: torch.Tensor | None = None,
        latents: torch.Tensor | None = None,
        **extras: torch.Tensor,
    ) -> None:
        """Store one step for all envs.

        ``sample`` is the :class:`~unimax.learning.networks.ActionSample` that acted on
        ``obs``. ``final_values`` (N,) is V of each env's final observation and is read only
        where ``truncated`` and not ``terminated``; it may be None when nothing truncated.
        """
        if self.full:
            raise RuntimeError("RolloutBuffer is full; call compute_returns() and reset() first")
        if (self.latents is None) != (latents is None):
            raise ValueError("latents must be given exactly when the buffer has latent_dim > 0")
        if set(extras) != set(self.extras):
            raise ValueError(f"extras must be exactly {sorted(self.extras)}, got {sorted(extras)}")
        i = self.step
        self.obs[i] = obs
        if latents is not None:
            self.latents[i] = latents
        self.actions[i] = sample.actions
        self.means[i] = sample.means
        self.log_probs[i] = sample.log_probs
        self.values[i] = sample.values
        self.rewards[i] = rewards
        term, trunc = terminated.bool(), truncated.bool()
        self.dones[i] = (term | trunc).float()
        bootstrap = trunc & ~term
        if final_values is None:  # only this branch reads a flag back from the device
            if bool(bootstrap.any()):
                raise ValueError("final_values are required for truncated episodes (time limits)")
            self.boundary_values[i] = 0.0
        else:
            self.boundary_values[i] = torch.where(bootstrap, final_values, torch.zeros_like(final_values))
        for k, v in extras.items():
            self.extras[k][i] = v
        self.step += 1

    def compute_returns(self, last_values: torch.Tensor, gamma: float, lam: float) -> None:
        """GAE over the full rollout; ``last_values`` (N,) is V of the observation after the last step."""
        if not self.full:
            raise RuntimeError(f"rollout has {self.step}/{self.num_steps} steps")
        next_values = bootstrap_next_values(self.values, last_values, self.dones, self.boundary_values)
        self.advantages, self.returns = compute_gae(self.rewards, self.values, next_values, self.dones, gamma, lam)
        self.ready = True

    def mini_batches(
        self, num_mini_batches: int, generator: torch.Generator | None = None, extras: Collection[str] | None = None
    ) -> Iterator[MiniBatch]:
        """Shuffle the T·N transitions once and yield ``num_mini_batches`` equal slices.

        ``extras`` names the extra fields the slices carry (None: all). PPO's own losses read
        none, and gathering the wide discriminator samples for every mini-batch costs memory
        traffic on the CPU for nothing unless a latent model reads them."""
        if not self.ready:
            raise RuntimeError("call compute_returns() before drawing mini-batches")
        total = self.num_steps * self.num_envs
        if num_mini_batches <= 0 or total % num_mini_batches != 0:
            raise ValueError(f"{total} transitions do not split into {num_mini_batches} equal mini-batches")
        size = total // num_mini_batches
        perm = torch.randperm(total, generator=generator).to(self.device)

        def flat(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(total, *x.shape[2:])

        fields = {
            "obs": flat(self.obs),
            "actions": flat(self.actions),
            "log_probs": flat(self.log_probs),
            "values": flat(self.values),
            "means": flat(self.means),
            "advantages": flat(self.advantages),
            "returns": flat(self.returns),
        }
        latents = flat(self.latents) if self.latents is not None else None
        if extras is not None and not set(extras) <= set(self.extras):
            raise ValueError(f"no extras {sorted(set(extras) - set(self.extras))} in this buffer; it has {sorted(self.extras)}")
        sliced = {k: flat(v) for k, v in self.extras.items() if extras is None or k in extras}
        for j in range(num_mini_batches):
            idx = perm[j * size : (j + 1) * size]
            yield MiniBatch(
                **{k: v[idx] for k, v in fields.items()},
                latents=None if latents is None else latents[idx],
                extras={k: v[idx] for k, v in sliced.items()},
            )


# --------------------------------------------------------------------------------------
# the update step
# --------------------------------------------------------------------------------------


@dataclass
class PPOConfig:
    """PPO hyperparameters. Defaults follow CleanRL's MuJoCo PPO except where noted."""

    learning_rate: float = 3e-4  # Adam learning rate of the policy and value function
    lr_schedule: LRSchedule = "constant"  # constant, or linear decay to 0 over total_samples
    # a lower rate once the policy stands, replacing the schedule from late_after_samples on
    # (PPO runs hot late in a run: docs/EXPERIMENTS.md, "PPO's learning rate late in the run")
    late_learning_rate: float | None = None
    late_after_samples: int = 0  # transitions (every process's) after which late_learning_rate applies
    # the policy's noise annealed, no longer learned, late in a run: from anneal_log_std_from_samples
    # on, log_std falls linearly to anneal_log_std_to over anneal_log_std_over_samples (ASE and CALM
    # keep it fixed at -2.9; a policy trained at its learned ~0.12 is 5 points less controllable
    # sampled than deterministic: docs/EXPERIMENTS.md, "The policy's noise at the end of a run")
    anneal_log_std_to: float | None = None
    anneal_log_std_from_samples: int = 0  # transitions (every process's) at which the anneal starts
    anneal_log_std_over_samples: int = 0  # transitions it takes (0: at once)
    # the exploration noise as an AR(1) process per environment and action, each step's noise still
    # N(0, sigma^2) (unimax/learning/exploration.py); 0: i.i.d. noise, as PPO has it. At 0.9 from the
    # start the character had not learned to stand by 16M samples (docs/EXPERIMENTS.md, "Exploration
    # noise correlated in time")
    noise_correlation: float = 0.0
    gamma: float = 0.99  # discount factor
    lam: float = 0.95  # GAE lambda
    num_epochs: int = 10  # passes over each rollout per iteration
    num_mini_batches: int = 32  # mini-batches per epoch
    clip: float = 0.2  # surrogate-objective clip range epsilon
    value_clip: float | None = 0.2  # None: unclipped value loss (CALM: clip_value False)
    value_coef: float = 0.25  # on the plain MSE; CleanRL's 0.5 · ½ · MSE
    entropy_coef: float = 0.0  # weight of the entropy bonus
    bound_coef: float = 0.0  # CALM: 10
    action_bound: float = 1.0  # |mean action| beyond which bound_coef penalizes
    max_grad_norm: float | None = 0.5  # None: no clipping (CALM: truncate_grads False)
    normalize_advantages: bool = True  # zero-mean, unit-std advantages per mini-batch
    adam_eps: float = 1e-5  # Adam epsilon
    target_kl: float | None = None  # stop the mini-epochs early above this KL

    def __post_init__(self) -> None:
        if not self.learning_rate > 0:  # CALM's and C·ASE's encoders follow rate / learning_rate
            raise ValueError(f"ppo.learning_rate must be positive, got {self.learning_rate}")
        if self.late_learning_rate is not None and not self.late_learning_rate > 0:
            raise ValueError(f"ppo.late_learning_rate must be positive (or null for none), got {self.late_learning_rate}")
        if self.late_after_samples < 0:
            raise ValueError(f"ppo.late_after_samples must be >= 0, got {self.late_after_samples}")
        if not 0.0 <= self.noise_correlation < 1.0:
            raise ValueError(f"ppo.noise_correlation must be in [0, 1), got {self.noise_correlation}")
        if self.anneal_log_std_from_samples < 0 or self.anneal_log_std_over_samples < 0:
            raise ValueError(
                "ppo.anneal_log_std_from_samples and ppo.anneal_log_std_over_samples must be >= 0, got "
                f"{self.anneal_log_std_from_samples} and {self.anneal_log_std_over_samples}"
            )


class LatentModel(Protocol):
    """A network trained beside the policy, mini-batch by mini-batch: for every mini-batch PPO
    takes its z from :meth:`latents` (CALM: E(window) with gradient, so the actor's and critic's
    losses reach E; C·ASE: the stored z), adds :meth:`loss` of that mini-batch and of the policy's
    evaluation on it (CALM: E's regularizer; C·ASE: its encoder's loss and ASE's diversity loss)
    and steps its ``optimizer`` beside the policy's."""

    optimizer: torch.optim.Optimizer
    extras: tuple[str, ...]  # the buffer's extra fields its latents() and loss() read from a mini-batch

    def latents(self, mb: MiniBatch) -> torch.Tensor: ...

    def loss(self, mb: MiniBatch, evaluation: PolicyEvaluation) -> tuple[torch.Tensor, dict[str, float]]: ...


class PPO:
    """The PPO update of an :class:`ActorCritic` with its own Adam optimizer."""

    def __init__(self, policy: ActorCritic, config: PPOConfig) -> None:
        self.policy = policy
        self.config = config
        params = [p for p in policy.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(params, lr=config.learning_rate, eps=config.adam_eps)
        self.num_updates = 0

    def set_progress(self, progress: float, samples: int = 0) -> float:
        """Set the learning rate for ``progress`` ∈ [0, 1] of training, ``samples`` transitions
        into it (``late_learning_rate`` from ``late_after_samples`` on); returns it."""
        cfg = self.config
        lr = learning_rate_at(cfg.lr_schedule, cfg.learning_rate, progress)
        if cfg.late_learning_rate is not None and samples >= cfg.late_after_samples:
            lr = cfg.late_learning_rate
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        return lr

    def anneal_log_std(self, samples: int, step_samples: int) -> None:
        """Before the rollout that starts ``samples`` transitions in (``step_samples`` per rollout),
        move ``log_std`` onto the anneal's line and stop learning it; nothing before the anneal starts.

        Stateless, so a resumed run continues exactly: each call covers one rollout's share of what
        is left of the anneal, from wherever ``log_std`` stands (its learned value on the first call)."""
        cfg, log_std = self.config, self.policy.log_std
        if cfg.anneal_log_std_to is None or samples < cfg.anneal_log_std_from_samples:
            return
        log_std.requires_grad_(False)  # Adam skips it from here on (its grad stays None)
        end = cfg.anneal_log_std_from_samples + cfg.anneal_log_std_over_samples
        left_before = end - samples + step_samples  # of the anneal, before this rollout's step
        share = 1.0 if left_before <= step_samples else step_samples / left_before
        with torch.no_grad():
            log_std.add_(share * (cfg.anneal_log_std_to - log_std))

    def update(self, buffer: RolloutBuffer, generator: torch.Generator | None = None, latent_model: LatentModel | None = None) -> dict[str, float]:
        """Mini-epochs of clipped-surrogate updates on a rollout whose returns are computed.

        With a ``latent_model`` the mini-batches' latents are recomputed by it (with gradient)
        instead of read from the buffer, and it is trained in the same steps (CALM).

        Advantages are normalized over the whole rollout (rl_games/CALM; CleanRL does it per
        mini-batch), in place in ``buffer.advantages``. With value normalization the
        return statistics are updated with this rollout first, and the value loss is taken
        in normalized units.
        """
        cfg, policy = self.config, self.policy
        if not buffer.ready:
            raise RuntimeError("call buffer.compute_returns() before PPO.update()")
        if cfg.normalize_advantages:
            adv = buffer.advantages
            buffer.advantages = (adv - adv.mean()) / (adv.std() + 1e-8)
        vnorm = policy.value_normalizer
        if vnorm is not None:
            vnorm.update(buffer.returns)

        sums: dict[str, float] = {}
        count = 0
        stop = False
        for _ in range(cfg.num_epochs):
            for mb in buffer.mini_batches(cfg.num_mini_batches, generator, extras=() if latent_model is None else latent_model.extras):
                latents = mb.latents if latent_model is None else latent_model.latents(mb)
                ev = policy.evaluate(mb.obs, mb.actions, latents)
                pl = policy_loss(ev.log_probs, mb.log_probs, mb.advantages, cfg.clip)
                targets, old_values = mb.returns, mb.values
                if vnorm is not None:
                    targets, old_values = vnorm.normalize(targets), vnorm.normalize(old_values)
                vl = value_loss(ev.values, old_values, targets, cfg.value_clip)
                entropy = ev.entropy.mean()
                bl = bound_loss(ev.means, cfg.action_bound) if cfg.bound_coef > 0 else torch.zeros((), device=ev.means.device)
                loss = pl.loss + cfg.value_coef * vl - cfg.entropy_coef * entropy + cfg.bound_coef * bl
                extra: dict[str, float] = {}
                if latent_model is not None:
                    latent_loss, extra = latent_model.loss(mb, ev)
                    loss = loss + latent_loss
                    latent_model.optimizer.zero_grad(set_to_none=True)

                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                grad_norm = _clip_grads(self.optimizer, cfg.max_grad_norm)
                self.optimizer.step()
                if latent_model is not None:
                    extra["latent_grad_norm"] = _clip_grads(latent_model.optimizer, cfg.max_grad_norm)
                    latent_model.optimizer.step()

                stats = {
                    "loss": loss.item(),
                    "policy_loss": pl.loss.item(),
                    "value_loss": vl.item(),
                    "entropy": entropy.item(),
                    "bound_loss": bl.item(),
                    "clip_fraction": pl.clip_fraction.item(),
                    "approx_kl": pl.approx_kl.item(),
                    "grad_norm": grad_norm,
                    **extra,
                }
                for k, v in stats.items():
                    sums[k] = sums.get(k, 0.0) + v
                count += 1
                # in data-parallel training every process stops at the same step: on the mean KL
                if cfg.target_kl is not None and dist_utils.mean_over_processes(pl.approx_kl.item()) > cfg.target_kl:
                    stop = True
            if stop:
                break
        self.num_updates += 1
        out = {k: v / max(count, 1) for k, v in sums.items()}
        out["explained_variance"] = explained_variance(buffer.values.flatten(), buffer.returns.flatten())
        out["learning_rate"] = self.optimizer.param_groups[0]["lr"]
        out["mini_batch_steps"] = float(count)
        return out

    def state_dict(self) -> dict[str, Any]:
        return {
            "policy": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.num_updates = int(state["num_updates"])


def _clip_grads(optimizer: torch.optim.Optimizer, max_norm: float | None) -> float:
    params = [p for g in optimizer.param_groups for p in g["params"] if p.grad is not None]
    if not params:
        return 0.0
    if max_norm is None:
        return float(torch.norm(torch.stack([p.grad.detach().norm() for p in params])))
    return float(nn.utils.clip_grad_norm_(params, max_norm))
