"""The reconstruction score (paper Eq. 8) on tiny synthetic motions with hand-computed values."""

from __future__ import annotations

import math

import pytest
import torch

from unimax.eval.features import FrameFeatures, frame_features
from unimax.eval.reconstruction import (
    ScoreConstants,
    best_match,
    closest_reference,
    coverage_summary,
    pair_scores,
    reconstruction_scores,
    score_histogram,
    sensitivity,
)
from unimax import rotations as rot

IDENTITY = torch.tensor([0.0, 0.0, 0.0, 1.0])


def frames(body_pos, root_vel, root_rot=None) -> FrameFeatures:
    """Features of frames given as lists: body_pos (N, B, 3), root_vel (N, 3)."""
    bp = torch.as_tensor(body_pos, dtype=torch.float64)
    rv = torch.as_tensor(root_vel, dtype=torch.float64)
    rr = IDENTITY.double().expand(bp.shape[0], 4) if root_rot is None else torch.as_tensor(root_rot, dtype=torch.float64)
    return frame_features(bp, rr, rv)


def yaw(theta: float) -> torch.Tensor:
    return torch.tensor([0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)], dtype=torch.float64)


def test_hand_computed_score():
    # two bodies; the generated frame moves body 1 by 10 cm and the root is 0.2 m/s faster
    ref = frames([[[0, 0, 1.0], [0, 0, 1.5]]], [[1.0, 0, 0]])
    gen = frames([[[0, 0, 1.0], [0, 0.1, 1.5]]], [[1.2, 0, 0]])
    c = ScoreConstants()
    # mean squared body error = (0 + 0.01) / 2 = 0.005 -> r_jp = exp(-40 * 0.005) = exp(-0.2)
    # squared velocity error = 0.04 -> r_v = exp(-10 * 0.04) = exp(-0.4)
    expected = 0.5 * math.exp(-0.2) + 0.5 * math.exp(-0.4)
    assert expected == pytest.approx(0.744525, abs=1e-6)
    assert float(pair_scores(ref, gen, c)[0, 0]) == pytest.approx(expected, abs=1e-6)  # features are float32
    assert float(reconstruction_scores(ref, gen, c)[0]) == pytest.approx(expected, abs=1e-5)


def test_score_is_max_over_generated_frames_and_exact_match_is_one():
    ref = frames([[[0, 0, 1.0], [0, 0, 1.5]], [[0, 0, 0.9], [0.3, 0, 1.2]]], [[0, 0, 0], [0.5, 0, 0]])
    far = frames([[[0, 0, 0.2], [1.0, 0, 0.2]]], [[3.0, 0, 0]])  # lying on the floor, moving fast
    near = frames([[[0, 0, 1.0], [0, 0, 1.5]]], [[0, 0, 0]])  # exactly reference frame 0
    gen = FrameFeatures.cat([far, near])
    c = ScoreConstants()
    s = reconstruction_scores(ref, gen, c)
    assert float(s[0]) == pytest.approx(1.0, abs=1e-5)
    # reference frame 1 against `near`: errors (0.01 + 0.09 + 0.09) / 2 = 0.095 m², 0.25 (m/s)²
    expected1 = 0.5 * math.exp(-40 * 0.095) + 0.5 * math.exp(-10 * 0.25)
    assert float(s[1]) == pytest.approx(expected1, abs=1e-5)
    assert float(reconstruction_scores(ref, far, c)[0]) < 0.01
    m = closest_reference(gen, ref, c)
    assert m.index.tolist() == [1, 0]  # the fast floor frame is (barely) closest to the moving one


def test_weights_and_constants_are_applied():
    ref = frames([[[0, 0, 1.0]]], [[0, 0, 0]])
    gen = frames([[[0, 0, 1.2]]], [[0.5, 0, 0]])  # 0.04 m², 0.25 (m/s)²
    c = ScoreConstants(k_pose=10.0, k_vel=2.0, w_pose=0.8, w_vel=0.2)
    expected = 0.8 * math.exp(-10 * 0.04) + 0.2 * math.exp(-2 * 0.25)
    assert float(reconstruction_scores(ref, gen, c)[0]) == pytest.approx(expected, abs=1e-5)
    pose_only = ScoreConstants(w_vel=0.0, w_pose=1.0)
    assert float(reconstruction_scores(ref, gen, pose_only)[0]) == pytest.approx(math.exp(-40 * 0.04), abs=1e-5)
    with pytest.raises(ValueError, match="w_pose"):
        ScoreConstants(w_pose=0.0, w_vel=0.0)
    with pytest.raises(ValueError, match="k_vel"):
        ScoreConstants(k_vel=-1.0)


def _random_motion(n: int, b: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    body = torch.randn(n, b, 3, generator=g, dtype=torch.float64) * 0.3 + torch.tensor([0.0, 0.0, 0.9], dtype=torch.float64)
    body[:, 0] = torch.randn(n, 3, generator=g, dtype=torch.float64) * 0.5 + torch.tensor([0.0, 0.0, 0.9], dtype=torch.float64)
    q = rot.quat_normalize(torch.randn(n, 4, generator=g, dtype=torch.float64))
    vel = torch.randn(n, 3, generator=g, dtype=torch.float64)
    return body, q, vel


def test_invariant_to_world_position_and_heading_but_not_height():
    ref_b, ref_q, ref_v = _random_motion(40, 5, 0)
    # generated frames: noisy copies of the reference ones (5 cm, 0.2 m/s), so both terms matter
    g = torch.Generator().manual_seed(1)
    pick = torch.randint(0, 40, (300,), generator=g)
    gen_b = ref_b[pick] + 0.05 * torch.randn(300, 5, 3, generator=g, dtype=torch.float64)
    gen_q, gen_v = ref_q[pick], ref_v[pick] + 0.2 * torch.randn(300, 3, generator=g, dtype=torch.float64)
    ref = frame_features(ref_b, ref_q, ref_v)
    c = ScoreConstants()
    base = reconstruction_scores(ref, frame_features(gen_b, gen_q, gen_v), c)
    assert base.min() > 0.3  # the test compares informative numbers, not a row of zeros

    theta = 1.234
    qz = yaw(theta).expand(gen_q.shape)
    moved_b = rot.quat_rotate(qz[:, None].expand(gen_b.shape[:2] + (4,)), gen_b) + torch.tensor([12.5, -40.0, 0.0], dtype=torch.float64)
    moved = frame_features(moved_b, rot.quat_mul(qz, gen_q), rot.quat_rotate(qz, gen_v))
    assert torch.allclose(reconstruction_scores(ref, moved, c), base, atol=2e-5)

    # each generated frame moved and turned differently: still the same scores
    g = torch.Generator().manual_seed(7)
    thetas = torch.rand(300, generator=g, dtype=torch.float64) * 2 * math.pi
    qs = torch.stack([torch.zeros_like(thetas), torch.zeros_like(thetas), torch.sin(thetas / 2), torch.cos(thetas / 2)], -1)
    shifts = torch.cat([torch.randn(300, 2, generator=g, dtype=torch.float64) * 100, torch.zeros(300, 1, dtype=torch.float64)], 1)
    each_b = rot.quat_rotate(qs[:, None].expand(gen_b.shape[:2] + (4,)), gen_b) + shifts[:, None]
    each = frame_features(each_b, rot.quat_mul(qs, gen_q), rot.quat_rotate(qs, gen_v))
    assert torch.allclose(reconstruction_scores(ref, each, c), base, atol=2e-5)

    # lifting the character changes what it looks like (a fallen pose is not a standing one)
    lifted = frame_features(gen_b + torch.tensor([0.0, 0.0, 0.5], dtype=torch.float64), gen_q, gen_v)
    assert (reconstruction_scores(ref, lifted, c) < base - 0.1).all()


@pytest.mark.parametrize("threads", [1, 2])
def test_chunked_computation_equals_the_definition(threads):
    ref_b, ref_q, ref_v = _random_motion(333, 4, 2)
    gen_b, gen_q, gen_v = _random_motion(2100, 4, 3)
    ref, gen = frame_features(ref_b, ref_q, ref_v), frame_features(gen_b, gen_q, gen_v)
    c = ScoreConstants()
    full = pair_scores(ref, gen, c)
    m = best_match(ref, gen, c, with_index=True, query_chunk=50, key_chunk=300, threads=threads)
    assert torch.allclose(m.score.double(), full.max(1).values, atol=1e-5)
    assert torch.equal(m.index, full.argmax(1))
    back = closest_reference(gen, ref, c, query_chunk=64, key_chunk=100, threads=threads)
    assert torch.allclose(back.score.double(), full.max(0).values, atol=1e-5)
    assert (back.index == full.argmax(0)).double().mean() > 0.999  # ties at float32 resolution aside


def test_far_frames_underflow_to_zero_without_nan():
    ref = frames([[[0, 0, 1.0]]], [[0, 0, 0]])
    gen = frames([[[50.0, 0, 30.0]]], [[80.0, 0, 0]])  # exp(-40*...) and exp(-10*6400) underflow
    s = reconstruction_scores(ref, gen, ScoreConstants())
    assert torch.isfinite(s).all() and float(s[0]) < 1e-30


def test_coverage_summary_and_histogram_by_hand():
    scores = torch.tensor([0.9, 0.2, 0.6, 0.51, 0.5, 0.05])
    clips = torch.tensor([0, 0, 0, 1, 1, 1])
    s = coverage_summary(scores, clips, ["a", "b"], threshold=0.5, bins=10)
    assert s["coverage"] == pytest.approx(3 / 6)
    assert s["per_clip"]["a"]["coverage"] == pytest.approx(2 / 3)
    assert s["per_clip"]["b"]["coverage"] == pytest.approx(1 / 3)  # 0.5 itself is not > 0.5
    assert s["clip_coverage_mean"] == pytest.approx(0.5)
    assert sum(s["histogram"]["counts"]) == 6
    h = score_histogram(torch.tensor([0.0, 0.05, 0.1, 0.95, 1.0]), bins=10)
    assert h["counts"][0] == 2 and h["counts"][1] == 1 and h["counts"][9] == 2


def test_sensitivity_is_monotone_in_the_constants():
    ref_b, ref_q, ref_v = _random_motion(200, 4, 4)
    gen_b, gen_q, gen_v = _random_motion(800, 4, 5)
    ref, gen = frame_features(ref_b, ref_q, ref_v), frame_features(gen_b, gen_q, gen_v)
    c = ScoreConstants(threshold=0.3)
    rows = sensitivity(ref, gen, c, [0.25, 4.0])
    for which in ("k_pose", "k_vel"):
        cov = [r["coverage"] for r in sorted((r for r in rows if r["varied"] == which), key=lambda r: r["factor"])]
        assert cov == sorted(cov, reverse=True)  # stricter constants never cover more
        assert cov[0] > cov[-1]
