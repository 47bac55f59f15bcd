"""Conditional discriminator: hand-computed loss terms, gradient penalty, reward, replay."""

from __future__ import annotations

import math

import pytest
import torch

from unimax.learning.discriminator import (
    ConditionalDiscriminator,
    DiscriminatorLossConfig,
    PolicySampleReplay,
    discriminator_loss,
    gradient_penalty,
    style_reward,
)


def softplus(x: float) -> float:
    return math.log1p(math.exp(x))


def _linear_disc() -> ConditionalDiscriminator:
    """logit = 1·s_t − 1·s_{t+1} + 2·z + 0.5 (1-D frames, pair history, 1-D z)."""
    disc = ConditionalDiscriminator(frame_dim=1, latent_dim=1, num_frames=2, hidden=(), normalize_obs=False)
    with torch.no_grad():
        disc.logit_layer.weight.copy_(torch.tensor([[1.0, -1.0, 2.0]]))
        disc.logit_layer.bias.fill_(0.5)
    return disc


def _batch():
    pos = (torch.tensor([[1.0, 0.0]]), torch.tensor([[0.5]]))  # logit 2.5
    mis = (torch.tensor([[0.0, 1.0]]), torch.tensor([[-0.5]]))  # logit −1.5
    pol = (torch.tensor([[2.0, 2.0]]), torch.tensor([[0.25]]))  # logit 1.0
    return pos, mis, pol


def test_paper_loss_terms_by_hand():
    disc = _linear_disc()
    (po, pz), (mo, mz), (qo, qz) = _batch()
    out = discriminator_loss(disc, po, pz, mo, mz, qo, qz, DiscriminatorLossConfig())
    assert out.bce_positive.item() == pytest.approx(softplus(-2.5))  # −log σ(2.5)
    assert out.bce_mismatch.item() == pytest.approx(softplus(-1.5))  # −log(1 − σ(−1.5))
    assert out.bce_policy.item() == pytest.approx(softplus(1.0))  # −log(1 − σ(1))
    assert out.grad_penalty.item() == pytest.approx(2.0)  # ‖(1, −1)‖², z excluded
    assert out.logit_reg.item() == pytest.approx(6.0) and out.weight_decay.item() == pytest.approx(6.0)
    expected = softplus(-2.5) + softplus(-1.5) + softplus(1.0) + 5 * 2.0 + 0.01 * 6.0 + 1e-4 * 6.0
    assert out.total.item() == pytest.approx(expected)
    assert out.positive_accuracy.item() == 1.0 and out.negative_accuracy.item() == 0.5


def test_calm_reduction_pools_the_negatives():
    disc = _linear_disc()
    (po, pz), (mo, mz), (qo, qz) = _batch()
    cfg = DiscriminatorLossConfig(grad_penalty=0.0, logit_reg=0.0, weight_decay=0.0, reduction="calm")
    out = discriminator_loss(disc, po, pz, mo, mz, qo, qz, cfg)
    assert out.total.item() == pytest.approx(0.5 * (softplus(-2.5) + 0.5 * (softplus(-1.5) + softplus(1.0))))
    # without mismatched pairs the mismatch term is 0
    out = discriminator_loss(disc, po, pz, None, None, qo, qz, DiscriminatorLossConfig(0.0, 0.0, 0.0))
    assert out.bce_mismatch.item() == 0.0
    assert out.total.item() == pytest.approx(softplus(-2.5) + softplus(1.0))


def test_relu_network_logit_and_gradient_penalty_by_hand():
    disc = ConditionalDiscriminator(frame_dim=1, latent_dim=1, num_frames=2, hidden=(2,), normalize_obs=False)
    lin1 = disc.trunk[0]
    with torch.no_grad():
        lin1.weight.copy_(torch.tensor([[1.0, 0.0, 1.0], [0.0, 1.0, -1.0]]))
        lin1.bias.copy_(torch.tensor([0.0, 0.5]))
        disc.logit_layer.weight.copy_(torch.tensor([[2.0, -3.0]]))
        disc.logit_layer.bias.fill_(0.1)
    obs = torch.tensor([[1.0, 2.0], [1.0, -2.0]])
    z = torch.tensor([[0.5], [0.5]])
    logits = disc(obs, z)
    assert logits[0].item() == pytest.approx(2 * 1.5 - 3 * 2.0 + 0.1)  # both units active
    assert logits[1].item() == pytest.approx(2 * 1.5 + 0.1)  # second unit off (pre-activation −2)
    x = obs.clone().requires_grad_(True)
    gp = gradient_penalty(disc.logits_from_preprocessed(x, disc.condition(obs, z)), x)
    assert gp.item() == pytest.approx((13.0 + 4.0) / 2)  # ∇ = (2, −3) and (2, 0)
    cfg = DiscriminatorLossConfig(grad_penalty=1.0, logit_reg=0.0, weight_decay=1.0)
    out = discriminator_loss(disc, obs, z, None, None, obs, z, cfg)
    assert out.weight_decay.item() == pytest.approx(4.0 + 13.0)
    assert out.grad_penalty.item() == pytest.approx(8.5)


def test_gradient_penalty_of_a_linear_discriminator_is_the_weight_norm():
    torch.manual_seed(0)
    disc = ConditionalDiscriminator(frame_dim=5, latent_dim=3, num_frames=2, hidden=(), normalize_obs=False)
    w_state = disc.logit_layer.weight[0, :10].detach()
    x = torch.randn(7, 10, requires_grad=True)
    gp = gradient_penalty(disc.logits_from_preprocessed(x, disc.condition(x.detach(), torch.randn(7, 3))), x)
    assert gp.item() == pytest.approx(w_state.square().sum().item(), rel=1e-6)
    # the penalty is differentiable: its gradient w.r.t. the weights is 2w on the state part
    gp.backward()
    assert torch.allclose(disc.logit_layer.weight.grad[0, :10], 2 * w_state, atol=1e-6)


def test_style_reward_is_stable_and_equals_minus_log_one_minus_d():
    logits = torch.tensor([0.0, -3.0, 2.0, 1e4, -1e4, 80.0])
    r = style_reward(logits, scale=2.0)
    assert torch.isfinite(r).all()
    assert r[0].item() == pytest.approx(2 * math.log(2.0))
    for i in (1, 2):
        d = torch.sigmoid(logits[i]).item()
        assert r[i].item() == pytest.approx(-2 * math.log(1 - d), rel=1e-6)
    assert r[3].item() == pytest.approx(2e4) and r[4].item() == pytest.approx(0.0, abs=1e-30)
    assert r[5].item() == pytest.approx(160.0)  # naive −log(1 − σ(80)) would be inf
    capped = style_reward(torch.tensor([50.0]), scale=2.0, max_unscaled=-math.log(1e-4))
    assert capped.item() == pytest.approx(-2 * math.log(1e-4))


def test_history_shapes_and_shared_per_frame_normalization():
    disc = ConditionalDiscriminator(frame_dim=3, latent_dim=2, num_frames=4, hidden=(8,))
    frames = torch.randn(100, 4, 3) * torch.tensor([1.0, 10.0, 0.1]) + 5.0
    disc.update_normalizer(frames)
    flat = frames.reshape(100, 12)
    x = disc.preprocess(flat)
    assert x.shape == (100, 12)
    per_frame = x.reshape(-1, 3)  # every frame of the history shares one set of statistics
    assert torch.allclose(per_frame.mean(0), torch.zeros(3), atol=1e-4)
    assert torch.allclose(per_frame.std(0, unbiased=False), torch.ones(3), atol=1e-3)
    z = torch.randn(100, 2)
    assert torch.equal(disc(frames, z), disc(flat, z))
    with pytest.raises(ValueError, match="discriminator observations"):
        disc(torch.randn(5, 9), torch.randn(5, 2))
    with pytest.raises(ValueError, match="z of shape"):
        disc(flat, torch.randn(100, 3))


def test_progress_input_is_added_after_normalization_and_kept_out_of_the_statistics():
    """[frames | φ] samples: the input is normalize(frames) + φ, and φ never moves the normalizer."""
    disc = ConditionalDiscriminator(frame_dim=3, latent_dim=2, num_frames=2, hidden=(8,), progress_input=True)
    assert disc.sample_dim == 12 and disc.obs_dim == 6
    g = torch.Generator().manual_seed(0)
    frames = torch.randn(200, 6, generator=g) * torch.tensor([0.1, 1.0, 3.0] * 2) + 2.0
    phi = torch.randn(200, 6, generator=g)
    disc.update_normalizer(torch.cat([frames, phi], 1))
    plain = ConditionalDiscriminator(frame_dim=3, latent_dim=2, num_frames=2, hidden=(8,))
    plain.update_normalizer(frames)
    assert torch.equal(disc.obs_normalizer.mean, plain.obs_normalizer.mean) and torch.equal(disc.obs_normalizer.var, plain.obs_normalizer.var)
    assert torch.allclose(disc.preprocess(torch.cat([frames, phi], 1)), plain.preprocess(frames) + phi, atol=1e-6)
    with pytest.raises(ValueError, match=r"\[frames \| encodings\]"):
        disc.preprocess(frames)


def test_the_stage_condition_enters_beside_z_outside_the_gradient_penalty():
    """A linear D on [frames | φ] with stage_inputs=2: the logit reads φ's newest-frame dims twice
    (added to the state and beside z), the gradient penalty sees only the state's weights."""
    disc = ConditionalDiscriminator(frame_dim=3, latent_dim=1, num_frames=2, hidden=(), normalize_obs=False, progress_input=True, stage_inputs=2)
    w_state, w_z, w_stage = torch.tensor([1.0, -2.0, 0.5, 0.0, 1.0, 3.0]), torch.tensor([4.0]), torch.tensor([-5.0, 7.0])
    with torch.no_grad():
        disc.logit_layer.weight.copy_(torch.cat([w_state, w_z, w_stage])[None])
        disc.logit_layer.bias.zero_()
    g = torch.Generator().manual_seed(0)
    frames, phi, z = torch.randn(5, 6, generator=g), torch.randn(5, 6, generator=g), torch.randn(5, 1, generator=g)
    logits = disc(torch.cat([frames, phi], 1), z)
    expected = (frames + phi) @ w_state + z[:, 0] * w_z + phi[:, :2] @ w_stage  # frame 0 (the newest) leads
    torch.testing.assert_close(logits, expected)
    x = (frames + phi).requires_grad_(True)
    gp = gradient_penalty(disc.logits_from_preprocessed(x, disc.condition(torch.cat([frames, phi], 1), z)), x)
    assert gp.item() == pytest.approx(float(w_state.square().sum()))
    cfg = DiscriminatorLossConfig(grad_penalty=1.0, logit_reg=0.0, weight_decay=0.0)
    sample = torch.cat([frames, phi], 1)
    assert discriminator_loss(disc, sample, z, None, None, sample, z, cfg).grad_penalty.item() == pytest.approx(gp.item())
    with pytest.raises(ValueError, match="stage_inputs"):
        ConditionalDiscriminator(frame_dim=3, latent_dim=1, stage_inputs=2)  # no progress input to read


def test_discriminator_learns_to_use_z():
    """Same motion, matched vs mismatched z: D can only separate them by reading z."""
    torch.manual_seed(0)
    disc = ConditionalDiscriminator(frame_dim=2, latent_dim=2, num_frames=2, hidden=(16,))
    gen = torch.Generator().manual_seed(0)
    n = 64  # small tensors: torch stays single-threaded, fast on a busy machine
    clip_a = torch.randn(n, 4, generator=gen) * 0.1 + 1.0
    z_a, z_b = torch.tensor([[1.0, 0.0]]).expand(n, 2), torch.tensor([[0.0, 1.0]]).expand(n, 2)
    policy = torch.randn(n, 4, generator=gen)
    disc.update_normalizer(torch.cat([clip_a, policy]))
    opt = torch.optim.Adam(disc.parameters(), lr=1e-2)
    cfg = DiscriminatorLossConfig(grad_penalty=0.1)
    for _ in range(60):
        out = discriminator_loss(disc, clip_a, z_a, clip_a, z_b, policy, z_a, cfg)
        opt.zero_grad()
        out.total.backward()
        opt.step()
    with torch.no_grad():
        assert (disc(clip_a, z_a) > 0).float().mean() > 0.95
        assert (disc(clip_a, z_b) < 0).float().mean() > 0.95


def test_replay_fifo_eviction_and_sampling():
    buf = PolicySampleReplay(capacity=5, obs_dim=2, latent_dim=1)
    ids = torch.arange(3, dtype=torch.float32)
    assert buf.add(ids.unsqueeze(1).repeat(1, 2), ids.unsqueeze(1)) == 3 and len(buf) == 3
    more = torch.arange(3, 7, dtype=torch.float32)
    buf.add(more.unsqueeze(1).repeat(1, 2), more.unsqueeze(1))
    assert len(buf) == 5 and buf.total_seen == 7
    assert sorted(buf.latents[:, 0].tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]  # 0 and 1, the oldest, evicted
    obs, z = buf.sample(5, torch.Generator().manual_seed(0))
    assert sorted(z[:, 0].tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0] and torch.equal(obs[:, 0], z[:, 0])
    obs, z = buf.sample(12, torch.Generator().manual_seed(0))
    assert obs.shape == (12, 2) and set(z[:, 0].tolist()) <= {2.0, 3.0, 4.0, 5.0, 6.0}
    big = torch.arange(100, 120, dtype=torch.float32)  # a batch larger than the store: a random subset
    buf.add(big.unsqueeze(1).repeat(1, 2), big.unsqueeze(1), torch.Generator().manual_seed(1))
    assert len(buf) == 5 and all(100 <= v < 120 for v in buf.latents[:, 0].tolist())
    restored = PolicySampleReplay(capacity=5, obs_dim=2, latent_dim=1)
    restored.load_state_dict(buf.state_dict())
    assert torch.equal(restored.obs, buf.obs) and (restored.head, len(restored)) == (buf.head, len(buf))
    with pytest.raises(RuntimeError):
        PolicySampleReplay(3, 2, 1).sample(1)
    with pytest.raises(ValueError):
        buf.add(torch.zeros(2, 3), torch.zeros(2, 1))


def test_replay_keep_probability_once_full():
    buf = PolicySampleReplay(capacity=100, obs_dim=1, latent_dim=1, keep_prob=0.05)
    gen = torch.Generator().manual_seed(0)
    assert buf.add(torch.zeros(100, 1), torch.zeros(100, 1), gen) == 100  # filling is unconditional
    written = buf.add(torch.ones(1000, 1), torch.ones(1000, 1), gen)
    assert 30 < written < 75  # ≈ 50 of 1000 kept
    assert int(buf.obs.sum().item()) == written  # the kept ones overwrote exactly that many old slots
    assert len(buf) == 100 and buf.total_seen == 1100
