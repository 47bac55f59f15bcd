"""Train our PPO on standard Gymnasium tasks, to check it against published results.

The driver of ``benchmarks/ppo_gymnasium.py`` (a check of :mod:`unimax.learning.ppo`, not part
of the library, which never needs Gymnasium to train a character).

The humanoid environments have no reference return to compare with; Gymnasium's MuJoCo
tasks do (CleanRL's ``ppo_continuous_action``). This driver wires the generic pieces —
:class:`ActorCritic`, :class:`RolloutBuffer`, :class:`PPO`, :class:`ReturnScaler` — to a
``gymnasium.vector.SyncVectorEnv`` with CleanRL's MuJoCo settings (64-64 tanh networks,
learned log-std, observation normalization clipped at 10, reward scaling, 2048-step
rollouts, 32 mini-batches, 10 epochs, linearly annealed lr 3e-4). Unlike CleanRL it
bootstraps time-limit truncations from the final observation's value.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from unimax.learning.checkpoint import save_checkpoint
from unimax.torch_threads import torch_threads
from unimax.learning.networks import Activation, ActorCritic
from unimax.learning.normalizer import ReturnScaler
from unimax.learning.ppo import PPO, PPOConfig, RolloutBuffer


def _cleanrl_ppo() -> PPOConfig:
    return PPOConfig(learning_rate=3e-4, lr_schedule="linear", num_epochs=10, num_mini_batches=32)


@dataclass
class GymPPOConfig:
    env_id: str = "Hopper-v5"
    total_steps: int = 1_000_000
    num_envs: int = 1
    num_steps: int = 2048  # per env per rollout
    seed: int = 1
    hidden: tuple[int, ...] = (64, 64)
    activation: Activation = "tanh"
    log_std_init: float = 0.0
    learn_log_std: bool = True
    obs_clip: float = 10.0
    scale_rewards: bool = True
    reward_clip: float = 10.0
    ppo: PPOConfig = field(default_factory=_cleanrl_ppo)
    torch_threads: int = 1
    eval_episodes: int = 10
    log_every: int = 10  # iterations between progress lines


@dataclass
class GymPPOResult:
    steps: int
    wall_seconds: float
    episode_steps: list[int]
    episode_returns: list[float]
    final_mean_return: float  # mean of the last 10 training episodes
    eval_mean_return: float  # deterministic (mean-action) evaluation after training


def make_vector_env(env_id: str, num_envs: int):
    """A SyncVectorEnv that resets finished envs within the same step.

    With ``SAME_STEP`` autoreset the returned observation of a finished env is already the
    next episode's first one; the final observation arrives in ``info["final_obs"]``.
    """
    import gymnasium as gym

    def thunk():
        return gym.wrappers.RecordEpisodeStatistics(gym.make(env_id))

    return gym.vector.SyncVectorEnv(
        [thunk for _ in range(num_envs)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
    )


def _final_values(policy: ActorCritic, info: dict, bootstrap: np.ndarray, num_envs: int) -> torch.Tensor | None:
    """V(final obs) for the envs that were truncated (not terminated) at this step."""
    if not bootstrap.any():
        return None
    idx = np.nonzero(bootstrap)[0]
    final = torch.as_tensor(np.stack([info["final_obs"][i] for i in idx]), dtype=torch.float32)
    values = torch.zeros(num_envs)
    values[torch.as_tensor(idx)] = policy.value(policy.preprocess(final))
    return values


def _finished_episodes(info: dict) -> list[float]:
    final = info.get("final_info")
    if not final or "episode" not in final:
        return []
    mask = final["_episode"]
    return [float(r) for r in final["episode"]["r"][mask]]


def evaluate(policy: ActorCritic, env_id: str, episodes: int, seed: int) -> float:
    """Mean return of the mean action, normalizer frozen."""
    import gymnasium as gym

    env = gym.make(env_id)
    low, high = env.action_space.low, env.action_space.high
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done, total = False, 0.0
        while not done:
            with torch.no_grad():
                x = policy.preprocess(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))
                action = policy.act(x, deterministic=True).actions[0].numpy()
            obs, reward, term, trunc, _ = env.step(np.clip(action, low, high))
            total += float(reward)
            done = term or trunc
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def train(
    config: GymPPOConfig, out_dir: Path | None = None, log: Callable[[str], None] = print
) -> GymPPOResult:
    """Train PPO on ``config.env_id`` for ``config.total_steps`` environment steps (on ``config.torch_threads`` threads)."""
    with torch_threads(config.torch_threads):
        return _train(config, out_dir, log)


def _train(config: GymPPOConfig, out_dir: Path | None, log: Callable[[str], None]) -> GymPPOResult:
    torch.manual_seed(config.seed)
    np.random.seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)

    envs = make_vector_env(config.env_id, config.num_envs)
    obs_dim = int(np.prod(envs.single_observation_space.shape))
    action_dim = int(np.prod(envs.single_action_space.shape))
    low, high = envs.single_action_space.low, envs.single_action_space.high
    n, t_len, cfg = config.num_envs, config.num_steps, config.ppo

    policy = ActorCritic(
        obs_dim, action_dim, latent_dim=0, actor_hidden=config.hidden, critic_hidden=config.hidden,
        activation=config.activation, log_std_init=config.log_std_init, learn_log_std=config.learn_log_std,
        normalize_obs=True, obs_clip=config.obs_clip,
    )
    ppo = PPO(policy, cfg)
    buffer = RolloutBuffer(t_len, n, obs_dim, action_dim)
    scaler = ReturnScaler(n, cfg.gamma, clip=config.reward_clip) if config.scale_rewards else None

    iterations = config.total_steps // (n * t_len)
    if iterations == 0:
        raise ValueError(f"total_steps={config.total_steps} is less than one rollout of {n * t_len} steps")
    obs_np, _ = envs.reset(seed=config.seed)
    episode_steps: list[int] = []
    episode_returns: list[float] = []
    global_step = 0
    start = time.time()
    writer, csv_file = None, None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.json").write_text(json.dumps(asdict(config), indent=2))
        csv_file = (out_dir / "episodes.csv").open("w", newline="")
        writer = csv.writer(csv_file)
        writer.writerow(["global_step", "episodic_return"])

    for it in range(iterations):
        ppo.set_progress(it / iterations)
        buffer.reset()
        for _ in range(t_len):
            obs = policy.preprocess(torch.as_tensor(obs_np, dtype=torch.float32), update=True)
            sample = policy.act(obs, generator=generator)
            obs_np, reward, term, trunc, info = envs.step(np.clip(sample.actions.numpy(), low, high))
            global_step += n
            rewards = torch.as_tensor(reward, dtype=torch.float32)
            term_t, trunc_t = torch.as_tensor(term), torch.as_tensor(trunc)
            if scaler is not None:
                rewards = scaler(rewards, term_t | trunc_t)
            with torch.no_grad():
                final_values = _final_values(policy, info, trunc & ~term, n)
            buffer.add(obs, sample, rewards, term_t, trunc_t, final_values)
            for r in _finished_episodes(info):
                episode_steps.append(global_step)
                episode_returns.append(r)
                if writer is not None:
                    writer.writerow([global_step, f"{r:.3f}"])
        with torch.no_grad():
            last_values = policy.value(policy.preprocess(torch.as_tensor(obs_np, dtype=torch.float32)))
        buffer.compute_returns(last_values, cfg.gamma, cfg.lam)
        stats = ppo.update(buffer, generator)
        if (it + 1) % config.log_every == 0 or it + 1 == iterations:
            recent = episode_returns[-10:]
            mean_r = float(np.mean(recent)) if recent else float("nan")
            sps = global_step / (time.time() - start)
            log(
                f"iter {it + 1}/{iterations} step {global_step} return(last10) {mean_r:.1f} "
                f"v_loss {stats['value_loss']:.3f} kl {stats['approx_kl']:.4f} "
                f"clipfrac {stats['clip_fraction']:.3f} ev {stats['explained_variance']:.3f} "
                f"lr {stats['learning_rate']:.2e} sps {sps:.0f}"
            )
            if csv_file is not None:
                csv_file.flush()
    envs.close()
    if csv_file is not None:
        csv_file.close()
    wall = time.time() - start
    final = float(np.mean(episode_returns[-10:])) if episode_returns else float("nan")
    eval_return = evaluate(policy, config.env_id, config.eval_episodes, seed=config.seed + 10_000)
    if out_dir is not None:
        save_checkpoint(out_dir / "checkpoint.pt", {"ppo": ppo.state_dict(), "config": asdict(config)})
    return GymPPOResult(global_step, wall, episode_steps, episode_returns, final, eval_return)
