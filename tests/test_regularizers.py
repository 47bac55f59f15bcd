"""The bounded motion costs of unimax.learning.regularizers against hand-computed values."""

from __future__ import annotations

import math

import torch

from unimax.learning.regularizers import action_rate, saturating_cost


def test_saturating_cost_values_and_bounds():
    x = torch.tensor([0.0, 0.1, 1.0, 1e6])
    cost = saturating_cost(x, weight=0.3, scale=10.0)
    expected = torch.tensor([0.0, 0.3 * (math.exp(-1.0) - 1.0), 0.3 * (math.exp(-10.0) - 1.0), -0.3])
    torch.testing.assert_close(cost, expected)
    assert bool((saturating_cost(x, 0.0, 10.0) == 0).all())


def test_action_rate_by_hand_with_clamping_and_an_episode_boundary():
    # one environment, 2 action dimensions, 4 steps; the episode ends at step 1
    actions = torch.tensor([[[0.0, 0.0]], [[0.5, -0.5]], [[2.0, 0.0]], [[1.0, 1.0]]])
    dones = torch.tensor([[0.0], [1.0], [0.0], [0.0]])
    rate = action_rate(actions, dones)
    # step 0: nothing before; step 1: ((0.5)² + (0.5)²)/2; step 2: a new episode; step 3: clamp(2) = 1 -> ((0)² + (1)²)/2
    torch.testing.assert_close(rate, torch.tensor([[0.0], [0.25], [0.0], [0.5]]))


def test_constant_actions_cost_nothing():
    actions = torch.full((5, 3, 4), 0.7)
    assert bool((action_rate(actions, torch.zeros(5, 3)) == 0).all())
