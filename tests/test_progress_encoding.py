"""Interval motion-progress encoding: stages, masking, hand-checked sinusoid values."""

from __future__ import annotations

import math

import pytest
import torch

from unimax.learning.progress_encoding import (
    progress_embedded_state,
    progress_encoding,
    sinusoidal_encoding,
    stage_index,
)

DT = 1.0 / 30.0  # policy step


def test_control_steps_fall_into_the_right_stage():
    steps = torch.arange(0, 46)
    times = steps.to(torch.float64) * DT  # accumulated like an environment clock
    stages = stage_index(times, stage_length=0.5)
    assert stages[:15].eq(0).all() and stages[15:30].eq(1).all() and stages[30:45].eq(2).all()
    assert stages[45].item() == 3
    # a clock summed step by step drifts below k·l; the tolerance keeps it in stage k
    clock = torch.tensor(sum([DT] * 15), dtype=torch.float64)
    assert clock.item() < 0.5 and stage_index(clock.reshape(1), 0.5).item() == 1


def test_reference_state_initialization_offset_counts():
    # an episode started 1.2 s into the clip is in stage 2 (l = 0.5) from its first step,
    # and reaches stage 3 at t = 1.5 s, i.e. after 9 steps
    times = 1.2 + torch.arange(0, 10, dtype=torch.float64) * DT
    stages = stage_index(times, 0.5)
    assert stages[:9].eq(2).all() and stages[9].item() == 3


def test_hand_checked_values_for_stage_zero_and_one():
    pe = progress_encoding(
        times=torch.tensor([0.0, 0.25, 0.5]), clip_durations=torch.tensor([2.0, 2.0, 2.0]),
        use_progress_mask=torch.tensor([True, True, True]), dim=4, stage_length=0.5,
    )
    stage0 = [0.0, 1.0, 0.0, 1.0]  # sin 0, cos 0, sin 0, cos 0
    stage1 = [math.sin(1.0), math.cos(1.0), math.sin(1.0 / 100.0), math.cos(1.0 / 100.0)]  # 10000^(2/4) = 100
    assert torch.allclose(pe[0], torch.tensor(stage0)) and torch.allclose(pe[1], torch.tensor(stage0))
    assert torch.allclose(pe[2], torch.tensor(stage1))
    odd = sinusoidal_encoding(torch.tensor([1]), 5)[0]  # odd dimension: the last column is a sine
    expected = [math.sin(1), math.cos(1), math.sin(10000 ** -0.4), math.cos(10000 ** -0.4), math.sin(10000 ** -0.8)]
    assert torch.allclose(odd, torch.tensor(expected, dtype=torch.float64))


def test_encoding_is_zero_after_the_clip_ends():
    pe = progress_encoding(
        times=torch.tensor([0.9, 1.0, 1.0 - 1e-9, 1.3]), clip_durations=torch.tensor([1.0, 1.0, 1.0, 1.0]),
        use_progress_mask=torch.ones(4, dtype=torch.bool), dim=6, stage_length=0.25,
    )
    assert pe[0].abs().sum() > 0
    assert pe[1:].abs().sum() == 0  # t ≥ L (t within 1e-6 s of L counts as L)


def test_encoding_is_zero_where_z_is_not_the_center():
    times = torch.tensor([0.1, 0.1, 0.7])
    pe = progress_encoding(times, torch.full((3,), 5.0), torch.tensor([True, False, False]), dim=3, stage_length=0.5)
    assert pe[0].abs().sum() > 0 and pe[1:].abs().sum() == 0


def test_progress_embedded_state_adds_in_the_state_dimension():
    states = torch.randn(2, 7, dtype=torch.float64)
    out = progress_embedded_state(states, torch.tensor([0.0, 0.0]), torch.tensor([1.0, 1.0]),
                                  torch.tensor([True, False]), stage_length=1.0)
    assert torch.allclose(out[0] - states[0], sinusoidal_encoding(torch.tensor([0]), 7)[0])
    assert torch.equal(out[1], states[1])
    assert out.dtype == torch.float64


def test_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match="must all be"):
        progress_encoding(torch.zeros(3), torch.zeros(2), torch.ones(3, dtype=torch.bool), 4, 0.5)
    with pytest.raises(ValueError, match="stage_length"):
        stage_index(torch.zeros(1), 0.0)
    with pytest.raises(ValueError, match=">= 0"):
        stage_index(torch.tensor([-0.1]), 0.5)


def test_table_lookup_matches_direct_encoding():
    from unimax.learning.progress_encoding import ProgressEncodingTable, progress_embedded_state

    g = torch.Generator().manual_seed(0)
    durations = torch.tensor([1.4, 3.0, 6.2], dtype=torch.float64)
    clips = torch.randint(0, 3, (500,), generator=g)
    times = torch.rand(500, generator=g, dtype=torch.float64) * 7.0
    times[:10] = torch.arange(10, dtype=torch.float64) * 0.5  # exact stage boundaries
    mask = torch.rand(500, generator=g) < 0.5
    states = torch.randn(500, 253, generator=g)
    table = ProgressEncodingTable(durations, 0.5)
    direct = progress_embedded_state(states, times, durations[clips], mask, 0.5)
    assert torch.allclose(table.encode(states, times, clips, mask), direct, atol=1e-6)


def test_table_lookup_follows_its_inputs_device():
    """A GPU run's environments hand over times, clip ids and states on their device, while the table is
    built from the CPU motion library. The meta device stands in for a GPU here: it checks every operand's
    device without computing, so a table left on the CPU fails as it would on CUDA."""
    from unimax.learning.progress_encoding import ProgressEncodingTable

    table = ProgressEncodingTable(torch.tensor([1.4, 3.0], dtype=torch.float64), 0.5)
    meta = torch.device("meta")
    clips = torch.zeros(8, dtype=torch.long, device=meta)
    out = table.encode(torch.zeros(8, 5, device=meta), torch.zeros(8, dtype=torch.float64, device=meta), clips, torch.ones(8, dtype=torch.bool, device=meta))
    assert out.device == meta and out.shape == (8, 5)
    assert table.table(5).device.type == "cpu"  # the CPU's own copy is still there for CPU callers
