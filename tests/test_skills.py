"""Which skill an environment performs, and which clips may serve as its mismatched negatives."""

from __future__ import annotations

import pytest
import torch

from unimax.learning.skills import SkillSampler, skill_classes


def _centers(n: int, twins: list[tuple[int, int]]) -> torch.Tensor:
    c = torch.nn.functional.normalize(torch.randn(n, 8, generator=torch.Generator().manual_seed(0)), dim=-1)
    for a, b in twins:
        c[b] = c[a]  # stage 1 merges byte-identical clips into one class with one center
    return c


def test_skill_classes_join_shared_centers_and_duplicate_groups():
    centers = _centers(5, twins=[(0, 3)])
    assert skill_classes(centers).tolist() == [0, 1, 2, 0, 3]
    # twins kept apart by stage 1 (distinct centers) are still one skill when their data are identical
    assert skill_classes(_centers(5, twins=[]), duplicate_groups=[[1, 4]]).tolist() == [0, 1, 2, 3, 1]


def test_mismatches_never_come_from_the_same_class_and_cover_all_others():
    centers = _centers(5, twins=[(0, 3)])
    sampler = SkillSampler(centers, torch.ones(5), center_prob=0.5, kappa=50.0, stage_length=0.5)
    clips = torch.tensor([0, 3, 1] * 4000)
    others = sampler.other_clips(clips, torch.Generator().manual_seed(1))
    for clip, allowed in ((0, {1, 2, 4}), (3, {1, 2, 4}), (1, {0, 2, 3, 4})):
        drawn = others[clips == clip]
        assert set(drawn.tolist()) == allowed, clip
        counts = torch.bincount(drawn, minlength=5)[sorted(allowed)].double()
        assert (counts / counts.sum() - 1 / len(allowed)).abs().max() < 0.03  # uniform over the allowed ones


def test_a_dataset_of_one_skill_has_no_mismatches():
    sampler = SkillSampler(_centers(2, twins=[(0, 1)]), torch.ones(2), center_prob=0.5, kappa=50.0, stage_length=0.5)
    with pytest.raises(ValueError, match="two distinct skills"):
        sampler.other_clips(torch.tensor([0, 1]), torch.Generator().manual_seed(0))
