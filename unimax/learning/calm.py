"""CALM's own terms (Tessler et al. 2023), the baseline UniMax is compared against.

CALM has no stage 1: a motion encoder E, trained with the policy, maps a 2-s window of the
discriminator's per-frame observation to a unit latent z = E(window). Each environment
is conditioned on the encoding of a random dataset window, redrawn every 10–150 control
steps; the conditional discriminator's positives are transitions inside that window paired
with its encoding. Besides the policy's gradient, E is regularized on the hypersphere with
Wang & Isola's (2020) terms: *alignment* (overlapping windows of one clip encode close
together) and *uniformity* (encodings spread over the sphere), ``align + 0.5 · uniform``
weighted 0.1 (NVlabs/CALM ``calm_agent.py``: ``align_loss``, ``uniform_loss``,
``_enc_reg_loss``; ``humanoid_amp.py``: ``fetch_amp_obs_demo_enc_pair``,
``fetch_amp_obs_demo_pair``; ``calm_network_builder.py``: ``eval_enc``).

Windows here are oldest frame first, as stage 1's (``unimax.encoder.features``); CALM stacks
them newest first, which for a flattened-window MLP is only a fixed permutation of the inputs.
Unlike stage 1's loop-padded windows, a window that would start before a clip's first frame
repeats that frame (CALM clamps times at 0), so a clip shorter than 2 s is not wrapped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import torch
from torch import nn

from unimax.learning.networks import Activation, build_mlp
from unimax.learning.normalizer import RunningMeanStd

Tensor = torch.Tensor
#: (clip ids (N,), times (N,) float64 seconds) -> per-frame features (N, F)
FrameFn = Callable[[Tensor, Tensor], Tensor]
HEAD_INIT_SCALE = 0.1  # CALM's ENC_LOGIT_INIT_SCALE: the encoder's last layer starts uniform in ±0.1


@dataclass
class CalmConfig:
    """CALM's settings (``calm_humanoid.yaml``, ``humanoid_calm_sword_shield_getup.yaml``)."""

    window_frames: int = 60  # numAMPEncObsSteps: 2 s at 30 Hz
    encoder_hidden: list[int] = field(default_factory=lambda: [1024, 1024, 512])  # enc units
    activation: Activation = "relu"
    regularization_coef: float = 0.1  # enc_regularization_coeff: weight of align + 0.5·uniform in the total loss
    uniformity_weight: float = 0.5  # of the uniformity term inside the regularizer
    uniformity_t: float = 2.0  # uniform_loss(x, t=2)
    alignment_alpha: float = 2.0  # align_loss(x, y, alpha=2)
    pair_max_shift_s: float = 0.5  # the second window of an alignment pair ends up to 0.5 s later
    latent_steps_min: int = 10  # a new latent every U[min, max) control steps
    latent_steps_max: int = 150


def uniformity_loss(z: Tensor, t: float = 2.0) -> Tensor:
    """log mean_{i<j} exp(-t·‖z_i − z_j‖²): lowest when the unit vectors spread evenly (Wang & Isola)."""
    if z.shape[0] < 2:
        raise ValueError(f"uniformity needs at least 2 encodings, got {z.shape[0]}")
    return torch.pdist(z, p=2).pow(2).mul(-t).exp().mean().log()


def alignment_loss(x: Tensor, y: Tensor, alpha: float = 2.0) -> Tensor:
    """mean ‖x_i − y_i‖^alpha over positive pairs (rows of x and y)."""
    if x.shape != y.shape:
        raise ValueError(f"alignment pairs must have one shape, got {tuple(x.shape)} and {tuple(y.shape)}")
    return torch.linalg.vector_norm(x - y, ord=2, dim=1).pow(alpha).mean()


def encoder_regularization(encoder: Callable[[Tensor], Tensor], windows: Tensor, first: Tensor, second: Tensor, cfg: CalmConfig) -> dict[str, Tensor]:
    """CALM's ``_enc_reg_loss``: uniformity of the encodings of dataset windows, alignment of
    the encodings of overlapping window pairs; ``loss`` = align + uniformity_weight · uniform."""
    uniform = uniformity_loss(encoder(windows), cfg.uniformity_t)
    align = alignment_loss(encoder(first), encoder(second), cfg.alignment_alpha)
    return {"loss": align + cfg.uniformity_weight * uniform, "alignment": align, "uniformity": uniform}


class CalmEncoder(nn.Module):
    """E: a (B, window_frames, F) window of raw per-frame features -> a unit latent (B, E).

    Frames are normalized per feature (CALM reuses the discriminator's per-frame normalizer),
    the window is flattened into an MLP, and the output is L2-normalized (``eval_enc``)."""

    def __init__(self, frame_dim: int, window_frames: int, latent_dim: int, hidden: list[int], activation: Activation = "relu") -> None:
        super().__init__()
        self.frame_dim, self.window_frames = frame_dim, window_frames
        self.normalizer = RunningMeanStd(frame_dim)
        self.mlp = build_mlp(frame_dim * window_frames, hidden, latent_dim, activation)
        head = self.mlp[-1]
        nn.init.uniform_(head.weight, -HEAD_INIT_SCALE, HEAD_INIT_SCALE)
        nn.init.zeros_(head.bias)

    def update_normalizer(self, windows: Tensor) -> None:
        self.normalizer.update(windows.reshape(-1, self.frame_dim))

    def forward(self, windows: Tensor) -> Tensor:
        if tuple(windows.shape[1:]) != (self.window_frames, self.frame_dim):
            raise ValueError(f"CalmEncoder expects windows (B, {self.window_frames}, {self.frame_dim}), got {tuple(windows.shape)}")
        x = self.normalizer(windows.to(torch.float32)).reshape(windows.shape[0], -1)
        return nn.functional.normalize(self.mlp(x), dim=-1)


class CalmWindowSampler:
    """Dataset windows as CALM draws them: a clip (by the dataset's weights, or given), an end
    time, and the ``window_frames`` frames up to it at the control rate."""

    def __init__(self, frame_fn: FrameFn, durations: Tensor, clip_weights: Tensor, window_frames: int, dt: float) -> None:
        self.frame_fn = frame_fn
        self.durations = durations.to(torch.float64)
        self.clip_weights = clip_weights
        self.window_frames = window_frames
        self.dt = dt

    @classmethod
    def from_motion_lib(cls, lib, character, window_frames: int, dt: float, feature: str = "amp") -> "CalmWindowSampler":
        """Windows of stage 1's per-frame features (``amp`` = the discriminator's observation, CALM's enc_amp_obs)."""
        from unimax.encoder.features import frame_features

        return cls(lambda clips, times: frame_features(feature, character, lib.state(clips, times)), lib.durations, lib.clip_weights, window_frames, dt)

    @property
    def span(self) -> float:
        return (self.window_frames - 1) * self.dt

    def end_times(self, clip_ids: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Uniform in [min(duration, span), duration]: a whole window fits unless the clip is shorter."""
        d = self.durations[clip_ids]
        first = d.clamp(max=self.span)
        return first + torch.rand(clip_ids.shape, dtype=torch.float64, generator=generator) * (d - first)

    def window_times(self, end_times: Tensor) -> Tensor:
        """(N, window_frames) times, oldest first, clamped at the clip's start."""
        back = torch.arange(self.window_frames - 1, -1, -1, dtype=torch.float64) * self.dt
        return (end_times[:, None] - back).clamp(min=0.0)

    def windows(self, clip_ids: Tensor, end_times: Tensor) -> Tensor:
        times = self.window_times(end_times)
        flat = self.frame_fn(clip_ids.repeat_interleave(self.window_frames), times.reshape(-1))
        return flat.reshape(clip_ids.shape[0], self.window_frames, -1).to(torch.float32)

    def sample(self, n: int, generator: torch.Generator | None = None, clip_ids: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """(windows (n, W, F), clip ids (n,), end times (n,)); clips drawn by weight unless given."""
        if clip_ids is None:
            clip_ids = torch.multinomial(self.clip_weights, n, replacement=True, generator=generator)
        ends = self.end_times(clip_ids, generator)
        return self.windows(clip_ids, ends), clip_ids, ends

    def sample_pairs(self, n: int, max_shift_s: float, generator: torch.Generator | None = None) -> tuple[Tensor, Tensor]:
        """Alignment pairs: windows of one clip ending at t and at min(t + U(0, max_shift), duration)."""
        first, clips, ends = self.sample(n, generator)
        later = torch.minimum(ends + torch.rand(n, dtype=torch.float64, generator=generator) * max_shift_s, self.durations[clips])
        return first, self.windows(clips, later)

    def transition_end_times(self, clip_ids: Tensor, end_times: Tensor, history: int, generator: torch.Generator | None = None) -> Tensor:
        """Newest-frame times of ``history``-frame discriminator samples inside each window (CALM's
        positives for the window's encoding): up to min(duration, span) − history·dt before its end."""
        room = (self.durations[clip_ids].clamp(max=self.span) - history * self.dt).clamp(min=0.0)
        return end_times - torch.rand(end_times.shape, dtype=torch.float64, generator=generator) * room


class LatentSchedule:
    """When each environment gets a new latent: every U[steps_min, steps_max) control steps."""

    def __init__(self, num_envs: int, steps_min: int, steps_max: int) -> None:
        if not 1 <= steps_min < steps_max:
            raise ValueError(f"latent steps need 1 <= latent_steps_min < latent_steps_max, got {steps_min}, {steps_max}")
        self.steps_min, self.steps_max = steps_min, steps_max
        self.left = torch.zeros(num_envs, dtype=torch.long)

    def reset(self, env_ids: Tensor, generator: torch.Generator | None = None) -> None:
        self.left[env_ids] = torch.randint(self.steps_min, self.steps_max, (env_ids.numel(),), generator=generator)

    def step(self, generator: torch.Generator | None = None) -> Tensor:
        """Count one control step; the ids of the environments whose latent is due now (their timers restart)."""
        self.left -= 1
        due = (self.left <= 0).nonzero().squeeze(1)
        if due.numel():
            self.reset(due, generator)
        return due
