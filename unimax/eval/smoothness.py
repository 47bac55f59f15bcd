"""Action smoothness: does the controller chatter?

Not one of the paper's protocols; measured by the ``locomotion`` protocol beside foot skating. A
controller's actions are PD targets (ASE's map, ``target = offset + scale · a``), so the actions that
would hold a clip's poses are ``(q_clip − offset) / scale``, and the clip's own numbers say how much
a motion that really happened changes its targets. Two numbers per trajectory:

- action rate: the mean over steps and action dimensions of the squared change of the action since
  the step before, the quantity :func:`unimax.learning.regularizers.action_rate` makes a training cost of;
- high-frequency share: of each action dimension's variance over the window (mean removed), the
  share above ``cutoff_hz`` (the clips' motion lives below it; at 30 Hz control 15 Hz is the limit).

A controller that drives its joints with targets flipping back and forth every 33 ms vibrates its
feet along the ground: a shuffle the discriminator's two frames see little of.
"""

from __future__ import annotations

import torch
from torch import Tensor

from unimax.learning.regularizers import action_rate


def clip_actions(dof_pos: Tensor, offset: Tensor, scale: Tensor) -> Tensor:
    """(…, A) the actions whose PD targets are the joint positions ``dof_pos`` (…, A)."""
    return (dof_pos.to(torch.float32) - offset.to(torch.float32)) / scale.to(torch.float32)


def mean_action_rate(actions: Tensor) -> Tensor:
    """(N,) mean squared per-step action change of N action paths (N, T, A), T ≥ 2."""
    if actions.shape[1] < 2:
        raise ValueError(f"an action rate needs at least 2 steps, got {actions.shape[1]}")
    rate = action_rate(actions.transpose(0, 1), torch.zeros(actions.shape[1], actions.shape[0]))  # (T, N), row 0 unmeasured
    return rate[1:].mean(dim=0)


def high_frequency_share(actions: Tensor, dt: float, cutoff_hz: float = 5.0) -> Tensor:
    """(N,) share of the variance of N action paths (N, T, A) above ``cutoff_hz``, from their spectra."""
    x = actions.to(torch.float64)
    x = x - x.mean(dim=1, keepdim=True)
    power = torch.fft.rfft(x, dim=1).abs().square()[:, 1:]  # (N, F, A) without the (removed) mean
    freqs = torch.fft.rfftfreq(x.shape[1], dt)[1:]
    total = power.sum(dim=(1, 2))
    high = power[:, freqs > cutoff_hz].sum(dim=(1, 2))
    return torch.where(total > 0, high / total.clamp(min=1e-30), torch.zeros_like(total))
