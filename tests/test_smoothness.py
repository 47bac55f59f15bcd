"""Action smoothness measures against analytic signals."""

from __future__ import annotations

import math

import pytest
import torch

from unimax.eval.smoothness import clip_actions, high_frequency_share, mean_action_rate

DT = 1.0 / 30.0


def _sines(freq_hz: float, steps: int = 90, amplitude: float = 0.5) -> torch.Tensor:
    t = torch.arange(steps, dtype=torch.float64) * DT
    return (amplitude * torch.sin(2 * math.pi * freq_hz * t))[None, :, None].float()  # (1, T, 1)


def test_slow_and_fast_sines_fall_on_the_two_sides_of_the_cutoff():
    # 90 steps at 30 Hz: 1 Hz and 10 Hz are exact bins, so the spectrum has no leakage
    assert high_frequency_share(_sines(1.0), DT).item() == pytest.approx(0.0, abs=1e-6)
    assert high_frequency_share(_sines(10.0), DT).item() == pytest.approx(1.0, abs=1e-6)
    both = torch.cat([_sines(1.0), _sines(10.0)], dim=2)  # two action dimensions, equal power
    assert high_frequency_share(both, DT).item() == pytest.approx(0.5, abs=1e-6)


def test_alternating_actions_have_the_analytic_rate_and_all_power_at_nyquist():
    a = torch.tensor([0.2, -0.2] * 45)[None, :, None]  # flips every step: change 0.4, squared 0.16
    assert mean_action_rate(a).item() == pytest.approx(0.16)
    assert high_frequency_share(a, DT).item() == pytest.approx(1.0)
    ramp = torch.linspace(0.0, 0.9, 10)[None, :, None]  # 0.1 per step
    assert mean_action_rate(ramp).item() == pytest.approx(0.01, rel=1e-5)


def test_clip_actions_invert_the_pd_target_map():
    offset, scale = torch.tensor([0.1, -0.2]), torch.tensor([2.0, 0.5])
    a = torch.tensor([[0.3, -0.6]])
    torch.testing.assert_close(clip_actions(offset + scale * a, offset, scale), a)
