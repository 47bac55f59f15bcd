"""Where stage 2's skill embeddings come from: one interface for the trainer, one class per method.

:class:`~unimax.learning.unimax_trainer.UniMaxTrainer` runs the same loop for every method
(collect → rewards → PPO → discriminator) and asks its skill source only these questions:

* which z each environment starts with, and which environments get a new z after a step;
* how a state or a discriminator history is encoded with motion progress (or not);
* which dataset transitions, with which z, are the discriminator's positives (and mismatches);
* which part of z the discriminator reads, and what the policy is rewarded with besides D's verdict;
* whether a network is trained beside the policy (:class:`~unimax.learning.ppo.LatentModel`);
* what of it a checkpoint, a snapshot and a run's identity (``centers``) carry.

:class:`SkillSource` answers every question the way a method without an opinion would;
:class:`ClusterSkills` is UniMax (paper Sec. 6): z from the stage-1 cluster of the clip an
environment performs, progress encoding where z = u, mismatched negatives. :class:`CalmSkills`
is CALM (Tessler et al. 2023): z = E(a random dataset window), E trained with the policy,
see :mod:`unimax.learning.calm`. :class:`CaseSkills` is C·ASE (Dou et al. 2023): z = [one-hot
skill label | a latent on that label's sphere], D conditioned on the label, ASE's encoder reward
and focal skill sampling, see :mod:`unimax.learning.case`.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from unimax.learning.calm import CalmConfig, CalmEncoder, CalmWindowSampler, LatentSchedule, clip_mean_encodings, encoder_regularization
from unimax.learning.case import (
    CaseConfig, CaseEncoder, FocalSkillSampler, diversity_loss, encoder_loss, mutual_information_reward, skill_condition, split_condition,
)
from unimax.learning.networks import ActorCritic, PolicyEvaluation
from unimax.learning.ppo import LatentModel, MiniBatch, RolloutBuffer
from unimax.learning.skills import DemoSampler, SkillSampler
from unimax.learning.vmf import sample_uniform_sphere

Tensor = torch.Tensor
#: per step of a rollout, the environments whose z changes, their new z and whether each is a center
Redraw = tuple[Tensor, Tensor, Tensor] | None


class SkillSource:
    """The answers a method gives unless it says otherwise: D reads all of z, the policy is rewarded
    with D's verdict alone, nothing trains beside the policy, nothing is checkpointed."""

    buffer_extras: dict[str, tuple[int, ...]] = {}  # per-step fields the rollout buffer stores for the source
    progress_normalized = False  # D's samples are [frames | φ] (UniMax's progress encoding after normalization)
    latent_dim: int

    @property
    def disc_latent_dim(self) -> int:
        """Width of the condition D reads (:meth:`disc_condition`)."""
        return self.latent_dim

    def disc_condition(self, latents: Tensor) -> Tensor:
        """The part of the policy's conditions (N, latent_dim) that D is conditioned on."""
        return latents

    def encode_state(self, states: Tensor, times: Tensor, clips: Tensor, use_center: Tensor) -> Tensor:
        return states

    def disc_samples(self, frames: Tensor, frame_times: Tensor, clips: Tensor, use_center: Tensor) -> Tensor:
        return frames.reshape(frames.shape[0], -1)

    def begin_rollout(self) -> None:
        pass

    def step_extras(self) -> dict[str, Tensor]:
        return {}

    def rewards(self, style: Tensor, buffer: RolloutBuffer) -> tuple[Tensor, dict[str, float]]:
        """The reward PPO trains on (before ``disc.alive_bonus``) from the style reward (T, N); what to log."""
        return style, {}

    def observe_rollout(self, disc_logits: Tensor, latents: Tensor) -> dict[str, float]:
        """D's verdict (T·N logits) on the rollout's transitions and their conditions, before D's update; what to log."""
        return {}

    def latent_model(self, generator: torch.Generator, policy: ActorCritic) -> LatentModel | None:
        """This iteration's :class:`~unimax.learning.ppo.LatentModel`, or None."""
        return None

    def follow_policy_rate(self, factor: float) -> None:
        """Scale this source's own learning rates by ``factor``: the policy's current rate over its base rate."""

    def modules(self) -> list[nn.Module]:
        return []

    def checkpoint_state(self) -> dict[str, Any]:
        return {}

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        pass

    def snapshot_state(self) -> dict[str, Any]:
        return {}


class TrainedEncoderSource(SkillSource):
    """A method whose encoder trains beside the policy with its own Adam (the PPO learning-rate
    schedule, late rate included, applied to it) and whose latents are redrawn on a timer (CALM, C·ASE). Its checkpoint
    section, named after the method, holds the encoder, the optimizer and the timers, plus
    :meth:`_own_state`."""

    section: str  # the method's config section and checkpoint key
    cfg: CalmConfig | CaseConfig
    encoder: nn.Module
    optimizer: torch.optim.Optimizer
    schedule: LatentSchedule

    def follow_policy_rate(self, factor: float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = self.cfg.learning_rate * factor

    def modules(self) -> list[nn.Module]:
        return [self.encoder]

    def checkpoint_state(self) -> dict[str, Any]:
        own = {"encoder": self.encoder.state_dict(), "optimizer": self.optimizer.state_dict(), "schedule_left": self.schedule.left.clone()}
        return {self.section: {**own, **self._own_state()}}

    def load_checkpoint_state(self, state: dict[str, Any]) -> None:
        own = state[self.section]
        self.encoder.load_state_dict(own["encoder"])
        self.optimizer.load_state_dict(own["optimizer"])
        self.schedule.left = own["schedule_left"].clone()
        self._load_own_state(own)

    def _due(self, done: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """(environments whose latent is due now, those of them that were reset) after one control step of
        the timers; a reset restarts its environment's timer (CALM ``_update_latents``, ``env_reset``; C·ASE alike)."""
        ids = self.schedule.step(generator)
        reset = done.nonzero().squeeze(1)
        if reset.numel():
            self.schedule.reset(reset, generator)
            ids = torch.unique(torch.cat([ids, reset]))
        return ids, reset

    def _own_state(self) -> dict[str, Any]:
        """What else of the method's state a checkpoint needs for an exact resume."""
        return {}

    def _load_own_state(self, state: dict[str, Any]) -> None:
        pass


class ClusterSkills(SkillSource):
    """UniMax: z = u_m or z ~ vMF(u_m, κ) for the clip m an environment performs (stage-1 centers)."""

    def __init__(self, artifact, motion_lib, character, skills_cfg, frames: int, dt: float, stage_mismatch_share: float = 0.0) -> None:
        self.artifact = artifact
        self.stage_mismatch_share = float(stage_mismatch_share)
        self.stage_length = float(skills_cfg.stage_length)
        self.sampler = SkillSampler(
            artifact.centers, motion_lib.durations, skills_cfg.center_prob, skills_cfg.kappa, skills_cfg.stage_length, skills_cfg.progress_encoding,
            duplicate_groups=artifact.duplicate_groups,
        )
        self.demos = DemoSampler(motion_lib, character, frames, dt)
        self.progress_normalized = skills_cfg.progress_space == "normalized"  # D's samples are [frames | φ]
        self.latent_dim = int(artifact.embedding_dim)

    def centers(self) -> Tensor:
        return self.artifact.centers

    def encode_state(self, states: Tensor, times: Tensor, clips: Tensor, use_center: Tensor) -> Tensor:
        return self.sampler.encode_state(states, times, clips, use_center)

    def disc_samples(self, frames: Tensor, frame_times: Tensor, clips: Tensor, use_center: Tensor) -> Tensor:
        """Discriminator samples (N, D.sample_dim) of histories (N, H, F): s + φ, or [s | φ] when φ is added after normalization."""
        n = frames.shape[0]
        if self.progress_normalized:
            progress = self.sampler.encode_frames(torch.zeros_like(frames), frame_times, clips, use_center)  # φ alone
            return torch.cat([frames.reshape(n, -1), progress.reshape(n, -1)], dim=1)
        return self.sampler.encode_frames(frames, frame_times, clips, use_center).reshape(n, -1)

    def start(self, clip_ids: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        return self.sampler.embeddings(clip_ids, generator)

    def redraw(self, done: Tensor, clip_ids: Tensor, generator: torch.Generator) -> Redraw:
        """A new z for every environment that was reset (it performs a new clip)."""
        if not bool(done.any()):
            return None
        ids = done.nonzero().squeeze(1)
        z, use_center = self.sampler.embeddings(clip_ids[ids], generator)
        return ids, z, use_center

    def disc_examples(self, m: int, generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor | None, Tensor | None]:
        """Positives (dataset transitions of m with z from m's cluster) and mismatches (the same with another clip's z)."""
        frames, clips, times = self.demos.sample(m, generator)
        z_pos, center_pos = self.sampler.embeddings(clips, generator)
        pos = self.disc_samples(frames, times, clips, center_pos)
        others = self.sampler.other_clips(clips, generator)
        z_mis, center_mis = self.sampler.embeddings(others, generator)
        # a mismatch keeps the dataset transition and its progress (if conditioned on a center)
        mis_times, mis_progress = times, center_mis
        if self.stage_mismatch_share > 0.0:
            staged = self.stage_mismatches(clips, center_pos, generator)
            z_mis = torch.where(staged[:, None], z_pos, z_mis)
            mis_progress = torch.where(staged, center_pos, center_mis)
            mis_times = torch.where(staged[:, None], self.other_stage_times(times, clips), times)
        mis = self.disc_samples(frames, mis_times, clips, mis_progress)
        return pos, z_pos, mis, z_mis

    def stage_mismatches(self, clips: Tensor, center_pos: Tensor, generator: torch.Generator) -> Tensor:
        """Which mismatches are of the stage (``stage_mismatch_share`` of them, drawn among the positives
        conditioned on their center, in clips of at least two stages); the rest are of z."""
        durations = self.sampler.durations[clips].to(torch.float64)
        eligible = center_pos & (durations >= 2 * self.stage_length)
        return eligible & (torch.rand(clips.shape[0], generator=generator) < self.stage_mismatch_share)

    def other_stage_times(self, times: Tensor, clips: Tensor) -> Tensor:
        """Each frame time moved by half its clip, wrapped inside it: a clip of ≥ 2 stages lands in another stage."""
        durations = self.sampler.durations[clips].to(times.dtype)[:, None]
        return torch.remainder(times + durations / 2, durations)


class CalmSkills(TrainedEncoderSource):
    """CALM: each environment's z = E(a random dataset window of any clip), redrawn every
    U[10, 150) control steps and at resets; E is trained with the policy.

    What trains E follows NVlabs/CALM ``calm_agent.py`` (``calc_gradients``): every PPO
    mini-batch re-encodes the windows its transitions were conditioned on, with gradient, and
    feeds those z to the actor and the critic, so the policy's and value function's losses
    reach E; plus ``enc_regularization_coeff · (align + 0.5·uniform)`` (``_enc_reg_loss``).
    The discriminator's loss does *not* reach E: CALM encodes the positives' windows under
    ``torch.no_grad()`` and feeds D the policy's latents detached (``batched_calm_latents``).
    CALM's config sets ``negative_disc_samples: False`` (``calm_humanoid.yaml``): D has no
    mismatched negatives, only positives and policy samples.

    The windows a rollout was conditioned on are kept in a table (the environments' windows at
    its start, then every new one); each step stores its row of the table (``calm_window``), so
    a mini-batch encodes each distinct window once instead of one 60-frame window per sample.
    """

    buffer_extras: dict[str, tuple[int, ...]] = {"calm_window": (1,)}
    section = "calm"

    def __init__(self, cfg: CalmConfig, motion_lib, character, num_envs: int, frames: int, dt: float) -> None:
        self.cfg = cfg
        self.frames = frames
        self.num_envs = num_envs
        self.latent_dim = int(cfg.latent_dim)
        self.sampler = CalmWindowSampler.from_motion_lib(motion_lib, character, cfg.window_frames, dt)
        frame_dim = int(self.sampler.frame_fn.table.shape[1])
        self.encoder = CalmEncoder(frame_dim, cfg.window_frames, cfg.latent_dim, list(cfg.encoder_hidden), cfg.activation)
        self.optimizer = torch.optim.Adam(self.encoder.parameters(), lr=cfg.learning_rate)
        self.schedule = LatentSchedule(num_envs, cfg.latent_steps_min, cfg.latent_steps_max)
        self.window_clips = torch.zeros(num_envs, dtype=torch.long)  # each environment's current window
        self.window_ends = torch.zeros(num_envs, dtype=torch.float64)
        self.windows = torch.zeros(num_envs, cfg.window_frames, frame_dim)
        self.begin_rollout()

    # ---------------------------------------------------------------- what z is
    def centers(self) -> Tensor:
        """CALM has none: each clip's mean encoding stands in (see :func:`~unimax.learning.calm.clip_mean_encodings`)."""
        return clip_mean_encodings(self.encoder, self.sampler)

    @torch.no_grad()
    def encode(self, windows: Tensor) -> Tensor:
        return self.encoder(windows)

    def _draw(self, ids: Tensor, generator: torch.Generator) -> Tensor:
        """New random windows for environments ``ids``; their encodings."""
        windows, clips, ends = self.sampler.sample(ids.numel(), generator)
        self.window_clips[ids], self.window_ends[ids], self.windows[ids] = clips, ends, windows
        self.slot[ids] = self._rows + torch.arange(ids.numel())
        self._rows += ids.numel()
        self._new.append(windows)
        return self.encode(windows)

    def start(self, clip_ids: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        ids = torch.arange(self.num_envs)
        self.schedule.reset(ids, generator)
        windows, clips, ends = self.sampler.sample(self.num_envs, generator)
        self.encoder.update_normalizer(windows)
        self.window_clips, self.window_ends, self.windows = clips, ends, windows
        self.begin_rollout()
        return self.encode(windows), torch.zeros(self.num_envs, dtype=torch.bool)

    def begin_rollout(self) -> None:
        self._start_windows = self.windows.clone()
        self.slot = torch.arange(self.num_envs)
        self._rows = self.num_envs
        self._new: list[Tensor] = []

    def step_extras(self) -> dict[str, Tensor]:
        return {"calm_window": self.slot.to(torch.float32).unsqueeze(1)}

    def redraw(self, done: Tensor, clip_ids: Tensor, generator: torch.Generator) -> Redraw:
        """A new window for every environment whose latent is due, or that was reset (CALM ``_update_latents``, ``env_reset``)."""
        ids, _ = self._due(done, generator)
        if ids.numel() == 0:
            return None
        return ids, self._draw(ids, generator), torch.zeros(ids.numel(), dtype=torch.bool)

    # ---------------------------------------------------------------- the discriminator
    def disc_examples(self, m: int, generator: torch.Generator) -> tuple[Tensor, Tensor, None, None]:
        """Positives: dataset transitions inside random windows, each with its window's encoding (no mismatches)."""
        k = self.cfg.disc_windows or m
        windows, clips, ends = self.sampler.sample(k, generator)
        z = self.encode(windows)  # CALM: under no_grad, D's loss does not train E
        pick = torch.arange(m) if k == m else torch.randint(k, (m,), generator=generator)
        t = self.sampler.transition_end_times(clips[pick], ends[pick], self.frames, generator)
        pos = self.sampler.history(clips[pick], t, self.frames).reshape(m, -1)
        return pos, z[pick], None, None

    # ---------------------------------------------------------------- training E
    def latent_model(self, generator: torch.Generator, policy: ActorCritic) -> "_EncoderUpdate":
        """E's part of this iteration's PPO update; folds the rollout's new windows into E's normalizer first."""
        if self._new:
            self.encoder.update_normalizer(torch.cat(self._new))
        table = torch.cat([self._start_windows, *self._new])
        return _EncoderUpdate(self, table, generator)

    # ---------------------------------------------------------------- checkpoints
    def _own_state(self) -> dict[str, Any]:
        return {"window_clips": self.window_clips.clone(), "window_ends": self.window_ends.clone()}

    def _load_own_state(self, state: dict[str, Any]) -> None:
        self.window_clips, self.window_ends = state["window_clips"].clone(), state["window_ends"].clone()
        self.windows = self.sampler.windows(self.window_clips, self.window_ends)
        self.begin_rollout()

    def snapshot_state(self) -> dict[str, Any]:
        """What evaluating a snapshot needs besides the policy: E, whose encodings are its skills."""
        return {"calm": {"encoder": self.encoder.state_dict()}}


class _EncoderUpdate:
    """:class:`~unimax.learning.ppo.LatentModel` of one iteration: z = E(window) of each transition, and the regularizer."""

    def __init__(self, skills: CalmSkills, table: Tensor, generator: torch.Generator) -> None:
        self.skills, self.table, self.generator = skills, table, generator
        self.optimizer = skills.optimizer
        self.extras = ("calm_window",)

    def latents(self, mb: MiniBatch) -> Tensor:
        rows = mb.extras["calm_window"].squeeze(1).round().long()
        distinct, inverse = torch.unique(rows, return_inverse=True)
        return self.skills.encoder(self.table[distinct])[inverse]

    def loss(self, mb: MiniBatch | None = None, evaluation: PolicyEvaluation | None = None) -> tuple[Tensor, dict[str, float]]:
        """regularization_coef · (align + uniformity_weight · uniform) on fresh dataset windows (CALM ``_enc_reg_loss``)."""
        cfg, sampler, g = self.skills.cfg, self.skills.sampler, self.generator
        windows, _, _ = sampler.sample(cfg.regularization_batch, g)
        first, second = sampler.sample_pairs(cfg.regularization_batch, cfg.pair_max_shift_s, g)
        terms = encoder_regularization(self.skills.encoder, windows, first, second, cfg)
        return cfg.regularization_coef * terms["loss"], {"calm_alignment": float(terms["alignment"].detach()), "calm_uniformity": float(terms["uniformity"].detach())}


class CaseSkills(TrainedEncoderSource):
    """C·ASE: each environment is conditioned on ``[one_hot(y) | z]``, a skill label y (one per clip)
    and a latent z uniform on that label's sphere.

    * y is drawn at every reset by the focal weights, independently of the clip the environment
      was initialized from (CASE ``_reset_ref_state_init``: ``random_y``); z is redrawn at resets
      and every U[latent_steps_min, latent_steps_max) control steps (``_update_latents``).
    * D(s, s' | y) reads the label only; its positives are dataset transitions of a clip drawn by
      the focal weights, with that clip's label (no mismatched negatives, as in C·ASE).
    * The policy's reward is ``disc_reward_weight · style + encoder_reward_weight · max(q·z, 0)``
      (``_combine_rewards``); q and ASE's diversity loss train in every PPO mini-batch
      (:class:`_CaseUpdate`), as ASE's single loss does.
    """

    section = "case"

    def __init__(self, cfg: CaseConfig, motion_lib, character, num_envs: int, frames: int, dt: float, frame_dim: int) -> None:
        self.cfg = cfg
        self.num_envs = num_envs
        self.num_labels = int(motion_lib.num_clips)
        self.latent_dim = self.num_labels + int(cfg.latent_dim)
        self.demos = DemoSampler(motion_lib, character, frames, dt)
        self.encoder = CaseEncoder(frame_dim, frames, self.num_labels, cfg.latent_dim, list(cfg.encoder_hidden), cfg.activation)
        self.optimizer = torch.optim.Adam(self.encoder.parameters(), lr=cfg.learning_rate)
        self.schedule = LatentSchedule(num_envs, cfg.latent_steps_min, cfg.latent_steps_max)
        self.focal = FocalSkillSampler(motion_lib.clip_weights, cfg.focal_forget_rate, cfg.focal_alpha, cfg.focal_floor, cfg.focal_start_iteration, cfg.focal)
        self.labels = torch.zeros(num_envs, dtype=torch.long)
        self._new_samples: list[Tensor] = []

    # ---------------------------------------------------------------- what z is
    @property
    def disc_latent_dim(self) -> int:
        return self.num_labels

    def disc_condition(self, latents: Tensor) -> Tensor:
        return latents[:, : self.num_labels]

    def centers(self) -> Tensor:
        """C·ASE has none; one condition per clip for whatever asks for one: its label with one fixed
        latent on the sphere (the normalized all-ones vector). `unimax eval` samples latents instead."""
        fixed = nn.functional.normalize(torch.ones(1, self.cfg.latent_dim), dim=1).expand(self.num_labels, -1)
        return skill_condition(torch.arange(self.num_labels), fixed, self.num_labels)

    def _conditions(self, labels: Tensor, generator: torch.Generator) -> Tensor:
        return skill_condition(labels, sample_uniform_sphere(labels.numel(), self.cfg.latent_dim, generator), self.num_labels)

    def start(self, clip_ids: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        ids = torch.arange(self.num_envs)
        self.schedule.reset(ids, generator)
        self.labels = self.focal.sample(self.num_envs, generator)
        return self._conditions(self.labels, generator), torch.zeros(self.num_envs, dtype=torch.bool)

    def redraw(self, done: Tensor, clip_ids: Tensor, generator: torch.Generator) -> Redraw:
        """A new z where one is due; a new label and z for every environment that was reset."""
        ids, reset = self._due(done, generator)
        if reset.numel():
            self.labels[reset] = self.focal.sample(reset.numel(), generator)
        if ids.numel() == 0:
            return None
        return ids, self._conditions(self.labels[ids], generator), torch.zeros(ids.numel(), dtype=torch.bool)

    # ---------------------------------------------------------------- the discriminator and the rewards
    def disc_examples(self, m: int, generator: torch.Generator) -> tuple[Tensor, Tensor, None, None]:
        """Positives: dataset transitions of clips drawn by the focal weights, with their labels (no mismatches)."""
        frames, clips, _ = self.demos.sample(m, generator, clips=self.focal.sample(m, generator))
        return frames.reshape(m, -1), nn.functional.one_hot(clips, self.num_labels).to(torch.float32), None, None

    def rewards(self, style: Tensor, buffer: RolloutBuffer) -> tuple[Tensor, dict[str, float]]:
        """disc_reward_weight · style + encoder_reward_weight · scale · max(q(s, s', y)·z, 0)."""
        cfg = self.cfg
        t, n = style.shape
        samples = buffer.extras["disc_obs"].reshape(t * n, -1)
        labels, z = split_condition(buffer.latents.reshape(t * n, -1), self.num_labels)
        self.encoder.update_normalizer(samples)  # the rollout's transitions are q's inputs from now on
        with torch.no_grad():
            mi = mutual_information_reward(self.encoder(samples, labels), z, cfg.encoder_reward_scale).reshape(t, n)
        return cfg.disc_reward_weight * style + cfg.encoder_reward_weight * mi, {"case/encoder_reward": float(mi.mean())}

    def observe_rollout(self, disc_logits: Tensor, latents: Tensor) -> dict[str, float]:
        """Focal skill sampling: fold D(s, s' | y) of the rollout into the label weights."""
        labels, _ = split_condition(latents, self.num_labels)
        self.focal.update(torch.sigmoid(disc_logits), labels)
        w = self.focal.weights
        return {"case/focal_weight_min": float(w.min()), "case/focal_weight_max": float(w.max())}

    # ---------------------------------------------------------------- training q
    def latent_model(self, generator: torch.Generator, policy: ActorCritic) -> "_CaseUpdate":
        return _CaseUpdate(self, policy, generator)

    # ---------------------------------------------------------------- checkpoints
    def _own_state(self) -> dict[str, Any]:
        return {"labels": self.labels.clone(), "focal": self.focal.state_dict()}

    def _load_own_state(self, state: dict[str, Any]) -> None:
        self.labels = state["labels"].clone()
        self.focal.load_state_dict(state["focal"])


class _CaseUpdate:
    """:class:`~unimax.learning.ppo.LatentModel` of one iteration: the stored z, q's loss and ASE's diversity loss."""

    def __init__(self, skills: CaseSkills, policy: ActorCritic, generator: torch.Generator) -> None:
        self.skills, self.policy, self.generator = skills, policy, generator
        self.optimizer = skills.optimizer
        self.extras = ("disc_obs",)

    def latents(self, mb: MiniBatch) -> Tensor:
        return mb.latents

    def loss(self, mb: MiniBatch, evaluation: PolicyEvaluation) -> tuple[Tensor, dict[str, float]]:
        """encoder_coef · -E[q·z] on the mini-batch's transitions, + diversity_coef · ASE's diversity loss."""
        cfg, n = self.skills.cfg, self.skills.num_labels
        labels, z = split_condition(mb.latents, n)
        q_loss = encoder_loss(self.skills.encoder(mb.extras["disc_obs"], labels), z)
        total, stats = cfg.encoder_coef * q_loss, {"case_encoder_loss": float(q_loss.detach())}
        if cfg.diversity_coef > 0:
            other = sample_uniform_sphere(labels.numel(), cfg.latent_dim, self.generator)
            other_means = self.policy.action_mean(mb.obs, skill_condition(labels, other, n))
            div = diversity_loss(evaluation.means, other_means, z, other, cfg.diversity_target)
            total = total + cfg.diversity_coef * div
            stats["case_diversity_loss"] = float(div.detach())
        return total, stats
