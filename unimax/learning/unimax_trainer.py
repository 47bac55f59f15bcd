"""Stage 2: the UniMax low-level controller π(a | s̃, z) trained with a conditional discriminator.

The same loop trains the CALM and C·ASE baselines (``method: calm``, ``method: case``): only
where z comes from (and what D reads of it, and what besides D's verdict rewards the policy)
differs, which :mod:`unimax.learning.skill_source` answers (steps 1 and 4 below are UniMax's).

One iteration:
1. roll out ``horizon`` control steps in every environment; each environment performs
   one clip m, conditioned on u_m (with motion-progress encoding) or on z ~ vMF(u_m, κ);
2. reward every transition with the style reward −log(1 − D(s̃_t, s̃_t+1, z));
3. one PPO update of the policy and value function;
4. discriminator steps on dataset transitions of m with z from m's cluster (positives),
   the same transitions with z from another clip's cluster (mismatches), and policy
   transitions with their own z, fresh and replayed (paper Eq. 1).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from unimax.atomic import atomic_write_text
from unimax.character import load_character
from unimax.encoder.artifact import load_encoder_artifact
from unimax.envs.character_env import CharacterEnv
from unimax.learning import distributed as dist_utils
from unimax.learning.checkpoint import read_trainer_checkpoint, restore_rng_state, rng_state, save_checkpoint, seed_everything, trainer_identity
from unimax.learning.exploration import CorrelatedNoise
from unimax.learning.discriminator import ConditionalDiscriminator, PolicySampleReplay, discriminator_loss, judging, style_reward
from unimax.learning.networks import ActorCritic, latent_scale_for
from unimax.learning.ppo import PPO, RolloutBuffer
from unimax.learning.regularizers import action_rate, saturating_cost
from unimax.learning.run_folder import CHECKPOINT_FILE, OpenMode, RunFolderError, cut_logs_to, open_run_folder
from unimax.learning.run_log import RunLog
from unimax.learning.skill_source import CalmSkills, CaseSkills, ClusterSkills, SkillSource
from unimax.learning.tracking import TrackingReward, TravelWindow
from unimax.learning.unimax_config import METHOD_NAMES, UniMaxConfig, build_policy
from unimax.data.sources import resolve_motion_source
from unimax.motion.builtin_clips import MANIFEST_PATH as BUILTIN_MANIFEST  # noqa: F401 (tests import the path)
from unimax.motion.motion_lib import MotionLib

Tensor = torch.Tensor


def start_at_mean_pose(policy: ActorCritic, dof_pos: Tensor, pd_offset: Tensor, pd_scale: Tensor) -> None:
    """Set the actor's output bias to the action whose PD targets are the dataset's mean pose
    (``networks.init_action: dataset_mean``); the zero action targets the middle of each joint's range."""
    mean_action = ((dof_pos.to(pd_offset.dtype) - pd_offset) / pd_scale).clamp(-1.0, 1.0).mean(dim=0)
    with torch.no_grad():
        policy.actor[-1].bias.copy_(mean_action)


class EpisodeStats:
    """Lengths and returns of finished episodes, overall and per clip, since the last read."""

    def __init__(self, num_clips: int) -> None:
        self._clear(num_clips)

    def _clear(self, num_clips: int) -> None:
        self.lengths: list[float] = []
        self.style: list[float] = []
        self.clip_count = torch.zeros(num_clips)
        self.clip_length = torch.zeros(num_clips)
        self.clip_reward = torch.zeros(num_clips)
        self.clip_steps = torch.zeros(num_clips)

    def add_steps(self, clip_ids: Tensor, rewards: Tensor) -> None:
        self.clip_reward.index_add_(0, clip_ids, rewards.float())
        self.clip_steps.index_add_(0, clip_ids, torch.ones_like(rewards, dtype=torch.float32))

    def add_episodes(self, clip_ids: Tensor, lengths: Tensor) -> None:
        self.lengths.extend(lengths.float().tolist())
        self.clip_count.index_add_(0, clip_ids, torch.ones_like(lengths, dtype=torch.float32))
        self.clip_length.index_add_(0, clip_ids, lengths.float())

    def pop(self) -> dict[str, Any]:
        out = {
            "episode_length": float(np.mean(self.lengths)) if self.lengths else float("nan"),
            "episodes": len(self.lengths),
            "clip_reward": (self.clip_reward / self.clip_steps.clamp(min=1)).tolist(),
            "clip_episode_length": (self.clip_length / self.clip_count.clamp(min=1)).tolist(),
        }
        self._clear(self.clip_count.numel())
        return out


class UniMaxTrainer:
    def __init__(self, cfg: UniMaxConfig, quiet: bool = False) -> None:
        self.cfg = cfg
        self.quiet = quiet
        self._pending_log_lines: list[str] = []  # written to train.log when the run's log opens
        self.out = Path(cfg.out)
        dist_utils.init_from_environment()
        self.rank, self.world = dist_utils.rank(), dist_utils.world_size()
        cfg = dataclasses.replace(cfg, seed=cfg.seed + 1000 * self.rank)  # each process its own rollouts
        if cfg.torch_threads > 0:
            torch.set_num_threads(cfg.torch_threads)
        self.generator = seed_everything(cfg.seed)

        character = load_character(cfg.env.character)
        self.motion_path = resolve_motion_source(cfg.motions)
        self.lib = MotionLib.from_path(self.motion_path, character)
        self.artifact = None  # the stage-1 encoder (UniMax); CALM and C·ASE have none
        if cfg.method == "unimax":
            if not cfg.encoder:
                raise ValueError("encoder: give the stage-1 artifact (unimax encoder train --out DIR, then encoder=DIR)")
            self.artifact = load_encoder_artifact(cfg.encoder, expected_dataset_hash=self.lib.dataset_hash())
        elif cfg.encoder:
            self._pending_log_lines.append(f"method={cfg.method} ({METHOD_NAMES[cfg.method]}) needs no stage-1 encoder: encoder={cfg.encoder} is not used")
        self.env = CharacterEnv(dataclasses.replace(cfg.env, seed=cfg.seed), motion_lib=self.lib, character=character)
        check_trainer_device(self.env.device, cfg.method)
        # the networks, the rollout and the replay follow the environments (MJX: the GPU); the motion
        # library, the skill and demonstration samplers and the one generator stay on the CPU
        self.device = self.env.device
        if self.device.type != "cpu":
            self._pending_log_lines.append(f"environments, networks and rollouts on {self.device}; motion library and sampling on the CPU")
        self.character = character
        n = self.env.num_envs
        self.frames = cfg.env.disc_history
        self.source: SkillSource
        self.skills = None  # UniMax's SkillSampler
        if cfg.method == "calm":
            self.source = CalmSkills(cfg.calm, self.lib, character, n, self.frames, self.env.dt)
        elif cfg.method == "case":
            self.source = CaseSkills(cfg.case, self.lib, character, n, self.frames, self.env.dt, self.env.disc_obs_size)
        else:
            self.source = ClusterSkills(self.artifact, self.lib, character, cfg.skills, self.frames, self.env.dt, cfg.disc.stage_mismatch_share)
            self.skills = self.source.sampler
        e, e_disc = self.source.latent_dim, self.source.disc_latent_dim

        net = cfg.networks
        self.policy = build_policy(net, self.env.obs_size, self.env.num_actions, e)
        if net.init_action == "dataset_mean":
            start_at_mean_pose(self.policy, self.lib.frames.dof_pos, self.env._pd_offset.cpu(), self.env._pd_scale.cpu())
        self.policy.to(self.device)
        self.ppo = PPO(self.policy, cfg.ppo)
        self.progress_normalized = self.source.progress_normalized
        self.disc = ConditionalDiscriminator(
            self.env.disc_obs_size, e_disc, num_frames=self.frames, hidden=net.disc_hidden, activation=net.activation, progress_input=self.progress_normalized,
            latent_scale=latent_scale_for(net.latent_scale, e_disc), dropout=net.disc_dropout, stage_inputs=net.disc_stage_inputs,
            matmul_precision=net.matmul_precision,
        ).to(self.device)
        self.disc_optimizer = torch.optim.Adam(self.disc.parameters(), lr=cfg.disc.learning_rate)
        disc_dim = self.disc.sample_dim
        self.replay = PolicySampleReplay(cfg.disc.replay_capacity, disc_dim, e_disc, keep_prob=cfg.disc.replay_keep_prob, device=self.device)
        # the imitation reward (not the paper's; off unless disc.tracking_weight > 0) needs each step's newest frame, time and conditioning
        imitating = cfg.disc.tracking_weight > 0.0 or cfg.disc.travel_weight > 0.0
        self.tracking = TrackingReward(self.lib, character, cfg.disc.tracking_sharpness) if imitating else None
        windowed = cfg.disc.travel_weight > 0.0 and cfg.disc.travel_window > 0.0
        self.travel_window = TravelWindow(self.env.num_envs, cfg.disc.travel_window, self.env.dt) if windowed else None
        self.clip_travel = self.tracking.mean_travel(self.env.dt) if cfg.disc.travel_vmf else None  # vMF environments' travel target
        tracking_extras = {"frame": (self.env.disc_obs_size,), "motion_time": (), "on_center": ()} if self.tracking else {}
        self.buffer = RolloutBuffer(
            cfg.horizon, n, self.env.obs_size, self.env.num_actions, e, device=self.device,
            extras={"disc_obs": (disc_dim,), "root_height": (), "foot_slip": (), **tracking_extras, **self.source.buffer_extras},
        )

        # every process starts from rank 0's networks and averages gradients from then on
        for module in (self.policy, self.disc, *self.source.modules()):
            dist_utils.broadcast_module(module)
            dist_utils.average_gradients(module)

        self.z, self.use_center = self.source.start(self.env.clip_ids, self.generator)
        self.samples = 0
        self.iteration = 0
        self.wall_s = 0.0  # seconds of training, across resumes
        self.sim_failures = 0
        self.stats = EpisodeStats(self.lib.num_clips)
        self.source_stats: dict[str, float] = {}  # what the skill source logged of the last rollout's rewards
        self.episode_steps = torch.zeros(n, dtype=torch.long, device=self.device)
        # None: i.i.d. noise drawn inside act(), so runs without the option draw exactly as before
        self.noise = CorrelatedNoise(n, self.env.num_actions, cfg.ppo.noise_correlation) if cfg.ppo.noise_correlation > 0 else None

    @property
    def samples_per_iteration(self) -> int:
        """The run's transitions per iteration, over every process (what ``samples`` and ``total_samples`` count)."""
        return self.cfg.horizon * self.env.num_envs * self.world

    # ------------------------------------------------------------------ rollout
    def _policy_input(self, obs: Tensor, times: Tensor, clips: Tensor, use_center: Tensor, update: bool) -> Tensor:
        """Normalized, progress-embedded policy input; ``update`` adds ``obs`` to the normalizer's statistics."""
        if self.progress_normalized:
            return self.source.encode_state(self.policy.preprocess(obs, update=update), times, clips, use_center)
        return self.policy.preprocess(self.source.encode_state(obs, times, clips, use_center), update=update)

    def _frame_times(self, motion_times: Tensor) -> Tensor:
        back = torch.arange(self.frames, dtype=torch.float64, device=motion_times.device) * self.env.dt
        return motion_times.unsqueeze(1) - back

    @torch.no_grad()
    def collect(self, update_normalizer: bool = True) -> None:
        env, buf = self.env, self.buffer
        buf.reset()
        self.source.begin_rollout()
        obs = env.obs
        self._step_clips: list[Tensor] = []
        self._env_seconds = 0.0  # of the rollout, the time inside env.step (physics, observations, resets)
        for _ in range(self.cfg.horizon):
            z, use_center = self.z, self.use_center
            x = self._policy_input(obs, env.motion_times, env.clip_ids, use_center, update=update_normalizer)
            noise = None if self.noise is None else self.noise.next(self.generator)
            sample = self.policy.act(x, z, generator=self.generator, noise=noise)
            t_env = time.perf_counter()
            obs, _, terminated, truncated, info = env.step(sample.actions)
            self._env_seconds += time.perf_counter() - t_env
            clips, times = info["clip_ids"], info["motion_times"]
            self._step_clips.append(clips)
            disc = self.source.disc_samples(info["disc_obs"], self._frame_times(times), clips, use_center)
            final_values = None
            if bool((truncated & ~terminated).any()):
                final_values = self.policy.value(self._policy_input(info["final_obs"], times, clips, use_center, update=False), z)
            tracked = {"frame": info["disc_obs"][:, 0], "motion_time": times.to(torch.float32), "on_center": use_center.to(torch.float32)} if self.tracking else {}
            buf.add(
                x, sample, torch.zeros_like(sample.log_probs), terminated, truncated, final_values,
                latents=z, disc_obs=disc, root_height=info["root_height"], foot_slip=info["foot_slip"], **tracked, **self.source.step_extras(),
            )
            self.sim_failures += int(info["sim_failed"].sum())
            self.episode_steps += 1
            done = terminated | truncated
            if bool(done.any()):
                ids = done.nonzero().squeeze(1)
                self.stats.add_episodes(clips[ids].cpu(), self.episode_steps[ids].cpu())
                self.episode_steps[ids] = 0
                if self.noise is not None:
                    self.noise.restart(ids)
            redrawn = self.source.redraw(done, env.clip_ids, self.generator)
            if redrawn is not None:
                ids, new_z, new_center = redrawn
                self.z = self.z.clone()
                self.use_center = self.use_center.clone()
                self.z[ids], self.use_center[ids] = new_z, new_center
        self.samples += self.samples_per_iteration

    @torch.no_grad()
    def compute_rewards(self) -> Tensor:
        """Style rewards of the whole rollout at once, from the discriminator before its update.

        Returns the style rewards; the buffer trains on what the skill source makes of them (UniMax,
        CALM: themselves; C·ASE: weighted, plus its encoder reward) plus ``disc.alive_bonus`` per step."""
        buf = self.buffer
        t, n = buf.num_steps, buf.num_envs
        latents = buf.latents.reshape(t * n, -1)
        with judging(self.disc):
            logits = self.disc(buf.extras["disc_obs"].reshape(t * n, -1), self.source.disc_condition(latents))
        rewards = style_reward(logits, self.cfg.disc.reward_scale).reshape(t, n)
        trained, stats = self.source.rewards(rewards, buf)
        self.source_stats = {**stats, **self.source.observe_rollout(logits, latents)}
        buf.rewards = trained + self.alive_bonus(buf.extras["root_height"]) + self.tracking_reward() + self.motion_costs()
        return rewards

    def tracking_reward(self) -> Tensor:
        """``disc.tracking_weight`` · r_track + ``disc.travel_weight`` · r_travel (T, N) of the rollout (zeros when
        both are off); see :mod:`unimax.learning.tracking`. Computed on the CPU, where the motion library is."""
        buf, cfg = self.buffer, self.cfg.disc
        if self.tracking is None:
            return torch.zeros(buf.num_steps, buf.num_envs, device=buf.device)
        total = torch.zeros(buf.num_steps, buf.num_envs)
        x = {k: buf.extras[k].cpu() for k in ("frame", "motion_time", "on_center")}
        frames, clips = x["frame"].flatten(0, 1), torch.stack(self._step_clips).cpu().flatten()
        times, on_center = x["motion_time"].flatten().to(torch.float64), x["on_center"].flatten() > 0.5
        paid = self.tracking.paid(clips, times, on_center)
        travel_paid = paid | ~on_center if self.clip_travel is not None else paid  # disc.travel_vmf: the vMF environments too
        self.source_stats["tracking_paid"] = float(paid.to(torch.float32).mean())
        terms = {"tracking_reward": (cfg.tracking_weight, paid, lambda: self.tracking(frames, clips, times, on_center)),
                 "travel_reward": (cfg.travel_weight, travel_paid, lambda: self.travel_reward(frames, clips, times, on_center, travel_paid))}
        for name, (weight, where, compute) in terms.items():
            if weight > 0.0:
                r = compute()
                self.source_stats[name] = float(r[where].mean()) if bool(where.any()) else 0.0  # mean over paid steps
                total += weight * r.reshape(buf.num_steps, buf.num_envs)
        return total.to(buf.device)

    def travel_reward(self, frames: Tensor, clips: Tensor, times: Tensor, on_center: Tensor, paid: Tensor) -> Tensor:
        """(T·N,) r_travel of the rollout: frame by frame, or on running means when ``disc.travel_window`` > 0;
        with ``disc.travel_vmf`` the vMF-conditioned steps are compared with their clip's mean travel."""
        scale = self.cfg.disc.travel_scale
        if self.travel_window is None:
            return self.tracking.travel(frames, clips, times, on_center, scale)
        t, n = self.buffer.num_steps, self.buffer.num_envs
        sim, ref = self.tracking.travel_velocities(frames, clips, times)
        if self.clip_travel is not None:
            ref = torch.where(on_center[:, None], ref, self.clip_travel[clips.long()])
        dones = self.buffer.dones.cpu() > 0.5
        return self.travel_window(sim.reshape(t, n, 3), ref.reshape(t, n, 3), paid.reshape(t, n), dones, scale).flatten()

    def motion_costs(self) -> Tensor:
        """(T, N) ``disc.foot_slip_weight`` and ``disc.action_rate_weight`` costs of the rollout, each
        w·(exp(−k·x) − 1) ∈ [−w, 0] (:mod:`unimax.learning.regularizers`), paid on the rollouts that begin
        at or after ``disc.motion_costs_start_samples``; both x are logged whether or not paid."""
        buf, cfg = self.buffer, self.cfg.disc
        slip = buf.extras["foot_slip"]  # (m/s)² per foot
        rate = action_rate(buf.actions, buf.dones)
        self.source_stats["foot_slip"] = float(slip.mean())
        self.source_stats["action_rate"] = float(rate[1:].mean()) if buf.num_steps > 1 else 0.0  # step 0 is never measured
        rollout_start = self.samples - buf.num_steps * buf.num_envs  # collect() has counted this rollout
        if rollout_start < cfg.motion_costs_start_samples:
            return torch.zeros_like(rate)
        return saturating_cost(slip, cfg.foot_slip_weight, cfg.foot_slip_scale) + saturating_cost(rate, cfg.action_rate_weight, cfg.action_rate_scale)

    def alive_bonus(self, root_height: Tensor) -> Tensor:
        """``disc.alive_bonus`` on every step whose root is at least ``disc.alive_min_root_height`` high."""
        cfg = self.cfg.disc
        if cfg.alive_bonus == 0.0:
            return torch.zeros_like(root_height)
        paid = (root_height >= cfg.alive_min_root_height).to(root_height.dtype)
        self.source_stats["alive_paid"] = float(paid.mean())  # share of steps paid, in the run's scalars
        return cfg.alive_bonus * paid

    # ------------------------------------------------------------------ discriminator
    def update_discriminator(self) -> dict[str, float]:
        cfg, g = self.cfg.disc, self.generator
        buf = self.buffer
        policy_obs_all = buf.extras["disc_obs"].reshape(-1, buf.extras["disc_obs"].shape[-1])
        policy_z_all = self.source.disc_condition(buf.latents.reshape(-1, buf.latents.shape[-1]))
        total = policy_obs_all.shape[0]
        sums: dict[str, float] = {}
        for _ in range(cfg.mini_batches):
            m = cfg.batch_size
            examples = self.source.disc_examples(m, g)  # drawn on the CPU; CALM, C·ASE: no mismatches (mis None)
            pos, z_pos, mis, z_mis = (None if x is None else x.to(self.device) for x in examples)
            fresh = torch.randint(total, (m // 2 if len(self.replay) else m,), generator=g).to(self.device)
            pol_obs, pol_z = policy_obs_all[fresh], policy_z_all[fresh]
            if len(self.replay):
                r_obs, r_z = self.replay.sample(m - fresh.numel(), generator=g)
                pol_obs, pol_z = torch.cat([pol_obs, r_obs]), torch.cat([pol_z, r_z])
            self.disc.update_normalizer(torch.cat([pos, pol_obs]))
            loss = discriminator_loss(self.disc, pos, z_pos, mis, z_mis, pol_obs, pol_z, cfg.loss)
            self.disc_optimizer.zero_grad(set_to_none=True)
            loss.total.backward()
            self.disc_optimizer.step()
            with torch.no_grad(), judging(self.disc):
                acc = {
                    "disc/acc_positive": float((self.disc(pos, z_pos) > 0).float().mean()),
                    "disc/acc_mismatch": float((self.disc(mis, z_mis) < 0).float().mean()) if mis is not None else float("nan"),
                    "disc/acc_policy": float((self.disc(pol_obs, pol_z) < 0).float().mean()),
                }
            for k, v in {**{f"disc/{k}": v for k, v in loss.stats().items()}, **acc}.items():
                sums[k] = sums.get(k, 0.0) + v / cfg.mini_batches
        self.replay.add(policy_obs_all, policy_z_all, generator=g)
        return sums

    # ------------------------------------------------------------------ iteration
    def iterate(self) -> dict[str, float]:
        t0 = time.perf_counter()
        self.ppo.anneal_log_std(self.samples, self.samples_per_iteration)
        rollout_std = float(self.policy.log_std.detach().exp().mean())
        self.collect()
        t_collect = time.perf_counter()
        rewards = self.compute_rewards()
        for step_clips, step_rewards in zip(torch.stack(self._step_clips).cpu(), rewards.cpu()):
            self.stats.add_steps(step_clips, step_rewards)
        with torch.no_grad():
            last_values = self.policy.value(self._policy_input(self.env.obs, self.env.motion_times, self.env.clip_ids, self.use_center, update=False), self.z)
        self.buffer.compute_returns(last_values, self.cfg.ppo.gamma, self.cfg.ppo.lam)
        # the last iteration may end past total_samples (whole rollouts): the schedule stops at 1
        progress = min(1.0, self.samples / self.cfg.total_samples)
        policy_lr = self.ppo.set_progress(progress, self.samples)
        self.source.follow_policy_rate(policy_lr / self.cfg.ppo.learning_rate)
        t_rewards = time.perf_counter()
        latent_model = self.source.latent_model(self.generator, self.policy)  # CALM's and C·ASE's encoders train with the policy
        ppo_stats = self.ppo.update(self.buffer, generator=self.generator, latent_model=latent_model)
        t_ppo = time.perf_counter()
        disc_stats = self.update_discriminator()
        t_end = time.perf_counter()
        self.iteration += 1
        steps = self.samples_per_iteration
        return {
            "style_reward": float(rewards.mean()),
            "sim_failures": float(self.sim_failures),
            # where an iteration's time goes: env.step, the rest of the rollout (policy, skills,
            # discriminator samples), rewards + returns, the PPO update, the discriminator update
            "time/env_step_s": self._env_seconds,
            "time/rollout_other_s": t_collect - t0 - self._env_seconds,
            "time/rewards_s": t_rewards - t_collect,
            "time/ppo_s": t_ppo - t_rewards,
            "time/disc_s": t_end - t_ppo,
            "time/collect_s": t_collect - t0,
            "time/update_s": t_end - t_rewards,
            "samples_per_s": steps / max(t_end - t0, 1e-9),
            "ppo/action_std": rollout_std,  # the rollout's exploration noise, mean over actions
            **{f"ppo/{k}": v for k, v in ppo_stats.items()},
            **disc_stats,
            **self.source_stats,
        }

    # ------------------------------------------------------------------ checkpoints
    def _run_identity(self) -> dict[str, Any]:
        """What every checkpoint and snapshot of this run carries: format, config, progress, skills, dataset."""
        return trainer_identity(
            dataclasses.asdict(self.cfg),
            samples=self.samples,
            iteration=self.iteration,
            centers=self.source.centers(),
            clip_names=self.lib.clip_names,
            dataset_hash=self.lib.dataset_hash(),
            character=self.character.name,
        )

    def state_dict(self) -> dict[str, Any]:
        return {
            **self._run_identity(),
            "sim_failures": self.sim_failures,
            "wall_s": self.wall_s,
            "ppo": self.ppo.state_dict(),
            "disc": self.disc.state_dict(),
            "disc_optimizer": self.disc_optimizer.state_dict(),
            "replay": self.replay.state_dict(),
            "env": self.env.state_dict(),
            "z": self.z.clone(),
            "use_center": self.use_center.clone(),
            "episode_steps": self.episode_steps.clone(),
            **({} if self.noise is None else {"exploration_noise": self.noise.state_dict()}),
            "rng": rng_state({"trainer": self.generator, "env": self.env.generator}),
            **self.source.checkpoint_state(),
        }

    def load_state_dict(self, state: dict[str, Any], source: str = "checkpoint") -> None:
        """Continue from ``state`` (read from ``source``, which errors name)."""
        if state.get("dataset_hash") != self.lib.dataset_hash():
            raise ValueError(f"{source} was trained on another dataset than the configured motions")
        check_resumable(state, dataclasses.asdict(self.cfg), (self.lib.num_clips, self.source.latent_dim), source)
        self.samples, self.iteration, self.sim_failures = int(state["samples"]), int(state["iteration"]), int(state["sim_failures"])
        self.wall_s = float(state.get("wall_s", 0.0))
        self.ppo.load_state_dict(state["ppo"])
        self.disc.load_state_dict(state["disc"])
        self.disc_optimizer.load_state_dict(state["disc_optimizer"])
        self.replay.load_state_dict(state["replay"])
        self.env.load_state_dict(state["env"])
        self.z, self.use_center, self.episode_steps = (state[k].to(self.device, copy=True) for k in ("z", "use_center", "episode_steps"))
        if self.noise is not None and "exploration_noise" in state:  # absent: turned on at this resume, every episode's noise starts fresh
            self.noise.load_state_dict(state["exploration_noise"], source)
        self.source.load_checkpoint_state(state)
        restore_rng_state(state["rng"], {"trainer": self.generator, "env": self.env.generator})

    def log_dir(self) -> Path:
        """Rank 0 logs into the run folder, other processes into ``rankK/`` inside it."""
        return self.out if self.rank == 0 else self.out / f"rank{self.rank}"

    def checkpoint_path(self) -> Path:
        """Rank 0 writes ``checkpoint.pt``; other processes their own environments' ``checkpoint.rankK.pt``."""
        return self.out / (CHECKPOINT_FILE if self.rank == 0 else f"checkpoint.rank{self.rank}.pt")

    def save(self) -> Path:
        return save_checkpoint(self.checkpoint_path(), self.state_dict())

    def save_snapshot(self) -> Path:
        """The policy alone (no optimizer, replay or environments), kept for :mod:`unimax.learning.judge` and evaluation."""
        state = {**self._run_identity(), "snapshot": True, "ppo": {"policy": self.policy.state_dict()}, **self.source.snapshot_state()}
        return save_checkpoint(self.out / "snapshots" / f"iter_{self.iteration:06d}.pt", state)

    # ------------------------------------------------------------------ the run
    def train(self, max_iterations: int | None = None) -> dict[str, float]:
        """Train until ``total_samples`` (or ``max_iterations`` more iterations); checkpoint atomically."""
        cfg = self.cfg
        self.out.mkdir(parents=True, exist_ok=True)
        deadline = time.time() + 60.0 * cfg.time_limit_minutes if cfg.time_limit_minutes > 0 else float("inf")
        log = RunLog(
            self.log_dir(), cfg.total_samples, self.samples, quiet=self.quiet or self.rank > 0,
            deadline=deadline if cfg.time_limit_minutes > 0 else None, initial_wall_s=self.wall_s,
        )
        for line in self._pending_log_lines:
            log.text(line)
        self._pending_log_lines = []
        log.text(f"start: iteration {self.iteration}, samples {self.samples}, envs {self.env.num_envs}, clips {self.lib.num_clips}")
        last: dict[str, float] = {}
        done_iterations = 0
        try:
            while dist_utils.all_agree(  # every process stops at the same iteration, though each reads its own clock
                self.samples < cfg.total_samples and (max_iterations is None or done_iterations < max_iterations) and time.time() < deadline
            ):
                stats = self.iterate()
                self.wall_s = log.wall_s()
                done_iterations += 1
                episodes = self.stats.pop()
                stats["episode_length"] = episodes["episode_length"]
                stats["episodes"] = float(episodes["episodes"])
                last = stats
                if self.iteration % cfg.log_every == 0:
                    log.scalars(self.samples, stats)
                    log.per_clip(self.samples, self.lib.clip_names, episodes)
                log.progress(self.samples, {"len": stats["episode_length"], "rew": stats["style_reward"]})
                if self.iteration % cfg.checkpoint_every == 0:
                    self.save()
                    self._plot()
                if cfg.snapshot_every and self.iteration % cfg.snapshot_every == 0 and self.rank == 0:
                    self.save_snapshot()
            self.save()
            self._plot()
        finally:
            log.close()
        return last

    def _plot(self) -> None:
        from unimax.learning.curves import plot_training_curves

        if self.rank == 0 and (self.out / "scalars.csv").exists():
            plot_training_curves(self.out)


# Settings that shape the networks, the replay samples or the observations a checkpoint's
# state was made for: its weights continue only under the same ones (a section name covers
# every key in it). Everything else (learning rates, schedules, budgets) may change on resume.
FIXED_ON_RESUME = (
    "networks", "env.character", "env.disc_history", "skills.progress_space",
    "method", "calm.window_frames", "calm.latent_dim", "calm.encoder_hidden", "calm.activation",
    "case.latent_dim", "case.encoder_hidden", "case.activation",
)
# a method's own section shapes networks only when that method trains (a UniMax run builds no CALM encoder)
METHOD_SECTIONS = ("calm", "case")
# network settings that do not shape the weights: a run may change them on resume (float32 weights either way)
CHANGEABLE_ON_RESUME = ("networks.matmul_precision",)


def check_trainer_device(env_device: torch.device, method: str) -> None:
    """Refuse the baselines off the CPU: UniMax's trainer follows its environments' device (MJX on a
    GPU), while CALM's and C·ASE's encoders, windows and latent timers are kept on the CPU only."""
    if env_device.type != "cpu" and method != "unimax":
        raise NotImplementedError(
            f"method={method} ({METHOD_NAMES.get(method, method)}) trains on the CPU only, and these environments are on "
            f"{env_device}: train it with env.backend=mujoco (method=unimax follows its environments to a GPU)"
        )


def config_differences(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[tuple[str, Any, Any]]:
    """``(dotted key, old, new)`` for every setting that differs between two nested config dicts."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key, "<absent>"), new.get(key, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += config_differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append((f"{prefix}{key}", a, b))
    return out


def config_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """``key: old -> new`` for every setting that differs between two nested config dicts."""
    return [f"{key}: {a!r} -> {b!r}" for key, a, b in config_differences(old, new)]


def check_resumable(state: dict[str, Any], config: dict[str, Any], centers_shape: tuple[int, ...], source: str) -> None:
    """Refuse, naming every differing key, a resume whose state would not fit this config's networks.

    Without it torch reports a size mismatch of ``actor.0.weight``, which names no setting."""
    fixed = [
        f"{key}: checkpoint {a!r}, config {b!r}"
        for key, a, b in config_differences(state.get("config", {}), config)
        if any(key == f or key.startswith(f + ".") for f in FIXED_ON_RESUME)
        and not (key.split(".")[0] in METHOD_SECTIONS and key.split(".")[0] != config.get("method"))
        and key not in CHANGEABLE_ON_RESUME
    ]
    saved = tuple(state["centers"].shape) if "centers" in state else centers_shape
    if saved != centers_shape:
        fixed.append(f"encoder: checkpoint skill centers {list(saved)}, this encoder's {list(centers_shape)}")
    if fixed:
        raise RunFolderError(
            f"{source}: cannot resume with other network settings than the checkpoint's: {'; '.join(fixed)} "
            "(set them back to resume, or start a new run with --overwrite or another out=)"
        )


def train_from_config(
    cfg: UniMaxConfig, resume: bool = False, quiet: bool = False, max_iterations: int | None = None, overwrite: bool = False
) -> UniMaxTrainer:
    """Open the run folder (new, resumed or overwritten: :mod:`unimax.learning.run_folder`), then train.

    The folder is checked before anything is computed, so a refused or unwritable ``out`` costs nothing."""
    if resume and overwrite:
        raise RunFolderError("--resume continues the run in out=...; --overwrite deletes it: give one of them")
    mode: OpenMode = "resume" if resume else "overwrite" if overwrite else "new"
    dist_utils.init_from_environment()
    if dist_utils.rank() == 0:
        open_run_folder(cfg.out, mode)
    dist_utils.barrier()
    trainer = UniMaxTrainer(cfg, quiet=quiet)
    if resume:
        path = trainer.checkpoint_path()
        state = read_trainer_checkpoint(path)  # options newer than the checkpoint get the values it trained with
        trainer.load_state_dict(state, source=str(path))
        removed = cut_logs_to(trainer.log_dir(), trainer.samples, trainer.iteration)
        note = f"resumed from iteration {trainer.iteration} (samples {trainer.samples})"
        if removed:
            note += "; discarded what was logged after it: " + ", ".join(f"{k} {v}" for k, v in removed.items())
        changes = config_changes(state["config"], dataclasses.asdict(cfg))
        trainer._pending_log_lines += [note] + [f"config changed on resume: {c}" for c in changes]
    if trainer.rank == 0:
        atomic_write_text(trainer.out / "config.yaml", yaml.safe_dump(dataclasses.asdict(cfg), sort_keys=False))
    trainer.train(max_iterations=max_iterations)
    return trainer
