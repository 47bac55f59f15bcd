"""PPO building blocks: hand-computed losses and GAE, storage, normalization, a learning check."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from unimax.learning.networks import ActionSample, ActorCritic
from unimax.learning.normalizer import ReturnScaler, RunningMeanStd
from unimax.learning.ppo import (
    PPO,
    PPOConfig,
    RolloutBuffer,
    bootstrap_next_values,
    bound_loss,
    compute_gae,
    learning_rate_at,
    policy_loss,
    value_loss,
)

# -- GAE ------------------------------------------------------------------------------


def test_gae_matches_hand_computation():
    gamma, lam = 0.9, 0.8
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [1.0], [1.5]])
    next_values = torch.tensor([[1.0], [1.5], [2.0]])
    dones = torch.zeros(3, 1)
    d = [1 + 0.9 * 1.0 - 0.5, 2 + 0.9 * 1.5 - 1.0, 3 + 0.9 * 2.0 - 1.5]  # 1.4, 2.35, 3.3
    a2 = d[2]
    a1 = d[1] + 0.72 * a2
    a0 = d[0] + 0.72 * a1
    adv, ret = compute_gae(rewards, values, next_values, dones, gamma, lam)
    assert torch.allclose(adv[:, 0], torch.tensor([a0, a1, a2]))
    assert torch.allclose(ret, adv + values)


def test_gae_does_not_leak_across_episode_boundaries():
    rewards = torch.tensor([[1.0], [1.0]])
    values = torch.zeros(2, 1)
    next_values = torch.tensor([[0.0], [5.0]])
    dones = torch.tensor([[1.0], [0.0]])  # episode ended after step 0
    adv, _ = compute_gae(rewards, values, next_values, dones, gamma=0.5, lam=1.0)
    assert adv[0, 0].item() == pytest.approx(1.0)  # nothing from step 1 flows back
    assert adv[1, 0].item() == pytest.approx(1.0 + 0.5 * 5.0)


def test_bootstrap_next_values_termination_truncation_and_continuation():
    values = torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])  # (T=2, N=3)
    last = torch.tensor([7.0, 8.0, 9.0])
    dones = torch.tensor([[0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])
    boundary = torch.tensor([[0.0, 0.0, 42.0], [0.0, 0.0, 0.0]])  # env 1 terminated, env 2 truncated at t=0
    nv = bootstrap_next_values(values, last, dones, boundary)
    assert nv.tolist() == [[4.0, 0.0, 42.0], [7.0, 8.0, 0.0]]


def test_rollout_buffer_bootstraps_truncations_from_final_values_only():
    buf = RolloutBuffer(num_steps=1, num_envs=3, obs_dim=2, action_dim=1)
    sample = ActionSample(actions=torch.zeros(3, 1), log_probs=torch.zeros(3), values=torch.zeros(3), means=torch.zeros(3, 1))
    buf.add(
        torch.zeros(3, 2), sample, rewards=torch.ones(3),
        terminated=torch.tensor([False, True, True]), truncated=torch.tensor([False, False, True]),
        final_values=torch.tensor([100.0, 100.0, 100.0]),
    )
    buf.compute_returns(last_values=torch.tensor([10.0, 10.0, 10.0]), gamma=0.5, lam=0.0)
    # env 0 continues: 1 + 0.5·10; env 1 terminated: 1; env 2 terminated *and* truncated: termination wins.
    assert buf.returns[0].tolist() == [6.0, 1.0, 1.0]

    buf = RolloutBuffer(num_steps=1, num_envs=1, obs_dim=2, action_dim=1)
    one = ActionSample(torch.zeros(1, 1), torch.zeros(1), torch.zeros(1), torch.zeros(1, 1))
    with pytest.raises(ValueError, match="final_values"):
        buf.add(torch.zeros(1, 2), one, torch.ones(1), torch.tensor([False]), torch.tensor([True]))
    buf.add(torch.zeros(1, 2), one, torch.ones(1), torch.tensor([False]), torch.tensor([True]), torch.tensor([4.0]))
    buf.compute_returns(torch.tensor([10.0]), gamma=0.5, lam=0.0)
    assert buf.returns[0].tolist() == [3.0]  # 1 + 0.5·V(final obs), not the reset obs' 10


def test_mini_batches_cover_every_transition_once_and_carry_extras():
    t, n = 4, 3
    buf = RolloutBuffer(t, n, obs_dim=1, action_dim=1, latent_dim=2, extras={"disc": (5,)})
    for i in range(t):
        ids = torch.arange(n, dtype=torch.float32) + 10 * i
        s = ActionSample(ids.unsqueeze(-1), ids, ids, ids.unsqueeze(-1))
        buf.add(ids.unsqueeze(-1), s, torch.zeros(n), torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool),
                latents=ids.unsqueeze(-1).repeat(1, 2), disc=ids.unsqueeze(-1).repeat(1, 5))
    buf.compute_returns(torch.zeros(n), 0.99, 0.95)
    seen = []
    for mb in buf.mini_batches(4, torch.Generator().manual_seed(0)):
        assert mb.obs.shape == (3, 1) and mb.latents.shape == (3, 2) and mb.extras["disc"].shape == (3, 5)
        assert torch.equal(mb.obs[:, 0], mb.latents[:, 1]) and torch.equal(mb.obs[:, 0], mb.extras["disc"][:, 4])
        seen += mb.obs[:, 0].tolist()
    assert sorted(seen) == sorted(float(i * 10 + j) for i in range(t) for j in range(n))
    with pytest.raises(ValueError, match="equal mini-batches"):
        next(buf.mini_batches(5))
    # only the named extras are sliced, from the same shuffle (so a run draws exactly as before)
    lean = list(buf.mini_batches(4, torch.Generator().manual_seed(0), extras=()))
    full = list(buf.mini_batches(4, torch.Generator().manual_seed(0)))
    assert all(mb.extras == {} and torch.equal(mb.obs, f.obs) for mb, f in zip(lean, full))
    assert set(next(buf.mini_batches(4, extras=("disc",))).extras) == {"disc"}
    with pytest.raises(ValueError, match="no extras \\['frame'\\]"):
        next(buf.mini_batches(4, extras=("frame",)))


# -- losses ---------------------------------------------------------------------------


def test_clipped_surrogate_hand_values():
    old = torch.zeros(3)
    new = torch.log(torch.tensor([1.5, 0.5, 1.1]))
    adv = torch.tensor([1.0, 1.0, -1.0])
    terms = policy_loss(new, old, adv, clip=0.2)
    # A=1, r=1.5 → min(1.5, 1.2) = 1.2; A=1, r=0.5 → 0.5; A=−1, r=1.1 → −1.1 (inside the clip range)
    assert terms.loss.item() == pytest.approx((-1.2 - 0.5 + 1.1) / 3)
    assert terms.clip_fraction.item() == pytest.approx(2 / 3)
    r = torch.tensor([1.5, 0.5, 1.1])
    assert terms.approx_kl.item() == pytest.approx(((r - 1) - r.log()).mean().item())


def test_surrogate_gradient_vanishes_beyond_the_clip():
    new = torch.log(torch.tensor([1.5])).requires_grad_(True)
    policy_loss(new, torch.zeros(1), torch.tensor([1.0]), clip=0.2).loss.backward()
    assert new.grad.item() == 0.0


def test_value_loss_hand_values():
    values, old, returns = torch.tensor([1.0, 3.0]), torch.tensor([0.0, 2.5]), torch.tensor([2.0, 2.0])
    assert value_loss(values, old, returns).item() == pytest.approx(1.0)
    # clipped predictions: [0.5, 3.0] → errors [2.25, 1.0]; pessimistic max with [1, 1]
    assert value_loss(values, old, returns, clip=0.5).item() == pytest.approx((2.25 + 1.0) / 2)


def test_bound_loss_hand_values():
    means = torch.tensor([[1.5, -2.0, 0.3], [0.0, 0.9, -1.0]])
    assert bound_loss(means).item() == pytest.approx((0.25 + 1.0 + 0.0) / 2)
    assert bound_loss(torch.tensor([[0.5]]), bound=0.25).item() == pytest.approx(0.0625)


def test_learning_rate_schedules():
    assert learning_rate_at("constant", 2e-5, 0.7) == 2e-5
    assert learning_rate_at("linear", 3e-4, 0.0) == 3e-4
    assert learning_rate_at("linear", 3e-4, 0.5) == pytest.approx(1.5e-4)
    assert learning_rate_at("linear", 3e-4, 1.0) == 0.0
    with pytest.raises(ValueError):
        learning_rate_at("cosine", 1e-3, 0.1)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        learning_rate_at("linear", 1e-3, 1.5)


# -- normalization --------------------------------------------------------------------


def test_running_mean_std_matches_numpy_over_batches_and_round_trips():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(1000, 4)) * np.array([1, 10, 0.1, 1])
    rms = RunningMeanStd(4)
    for chunk in np.array_split(data, [1, 7, 300, 301, 999]):
        rms.update(torch.as_tensor(chunk))
    assert np.allclose(rms.mean.numpy(), data.mean(0))
    assert np.allclose(rms.var.numpy(), data.var(0))
    assert rms.count.item() == 1000
    restored = RunningMeanStd(4)
    restored.load_state_dict(rms.state_dict())
    x = torch.randn(5, 4)
    assert torch.equal(restored.normalize(x), rms.normalize(x))
    assert torch.allclose(rms.denormalize(rms.normalize(x)), x, atol=1e-5)
    clipped = RunningMeanStd(1, clip=2.0)
    clipped.update(torch.tensor([[0.0], [2.0]]))  # mean 1, std 1
    assert clipped.normalize(torch.tensor([[10.0], [-10.0]])).tolist() == [[2.0], [-2.0]]


def test_return_scaler_divides_by_discounted_return_std():
    scaler = ReturnScaler(num_envs=1, gamma=0.0, clip=None)  # γ=0: the "return" is the reward itself
    out = [scaler(torch.tensor([r]), torch.tensor([False])).item() for r in (1.0, 3.0)]
    assert out[0] == pytest.approx(1.0 / math.sqrt(1e-8))  # variance 0 after one sample
    assert out[1] == pytest.approx(3.0 / 1.0)  # rewards {1, 3}: std 1


def test_actor_critic_state_dict_carries_observation_statistics():
    ac = ActorCritic(3, 2, actor_hidden=(8,), critic_hidden=(8,))
    ac.preprocess(torch.randn(50, 3) * 5 + 2, update=True)
    other = ActorCritic(3, 2, actor_hidden=(8,), critic_hidden=(8,))
    other.load_state_dict(ac.state_dict())
    x = torch.randn(4, 3)
    assert torch.equal(other.preprocess(x), ac.preprocess(x))
    assert "obs_normalizer.mean" in ac.state_dict() and "log_std" in ac.state_dict()


# -- the policy -----------------------------------------------------------------------


def test_actor_critic_conditions_on_z_and_checks_shapes():
    torch.manual_seed(0)
    ac = ActorCritic(obs_dim=4, action_dim=2, latent_dim=3, actor_hidden=(16,), critic_hidden=(16,), actor_out_gain=1.0)
    obs = torch.randn(5, 4)
    z1, z2 = torch.randn(5, 3), torch.randn(5, 3)
    assert not torch.allclose(ac.action_mean(obs, z1), ac.action_mean(obs, z2))
    assert ac.value(obs, z1).shape == (5,)
    with pytest.raises(ValueError, match="z of shape"):
        ac.action_mean(obs)
    with pytest.raises(ValueError, match="z of shape"):
        ac.action_mean(obs, torch.randn(5, 2))
    with pytest.raises(ValueError, match="obs of size"):
        ac.preprocess(torch.randn(5, 3))


def test_latent_scale_gives_z_unit_variance_components_at_the_input():
    """√d·z for unit vectors z in d dimensions has per-component variance 1, like normalized observations."""
    from unimax.learning.networks import latent_scale_for

    d = 64
    z = torch.nn.functional.normalize(torch.randn(20000, d, generator=torch.Generator().manual_seed(0)), dim=-1)
    assert latent_scale_for("sqrt_dim", d) == 8.0 and latent_scale_for("unit", d) == 1.0
    with pytest.raises(ValueError, match="latent scale"):
        latent_scale_for("big", d)
    net = ActorCritic(5, 2, latent_dim=d, actor_hidden=[4], critic_hidden=[4], latent_scale=latent_scale_for("sqrt_dim", d))
    inputs = net._inputs(torch.zeros(20000, 5), z)
    assert torch.equal(inputs[:, 5:], z * 8.0)
    assert inputs[:, 5:].var(dim=0).mean().item() == pytest.approx(1.0, abs=0.03)  # the raw unit vector's: 1/64


def test_fixed_and_learned_log_std():
    fixed = ActorCritic(2, 3, actor_hidden=(4,), critic_hidden=(4,))
    assert torch.allclose(fixed.log_std, torch.full((3,), -2.9))
    assert all(p is not fixed.log_std for p in fixed.parameters())
    learned = ActorCritic(2, 3, actor_hidden=(4,), critic_hidden=(4,), log_std_init=0.0, learn_log_std=True)
    assert any(p is learned.log_std for p in learned.parameters())


def test_act_log_probs_match_the_gaussian_and_seeding_is_deterministic():
    ac = ActorCritic(2, 3, actor_hidden=(4,), critic_hidden=(4,), log_std_init=-1.0)
    obs = torch.randn(6, 2)
    a = ac.act(obs, generator=torch.Generator().manual_seed(3))
    b = ac.act(obs, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a.actions, b.actions)
    dist = torch.distributions.Normal(a.means, math.exp(-1.0))
    assert torch.allclose(a.log_probs, dist.log_prob(a.actions).sum(-1))
    ev = ac.evaluate(obs, a.actions)
    assert torch.allclose(ev.log_probs, a.log_probs, atol=1e-6)
    assert torch.equal(ac.act(obs, deterministic=True).actions, a.means)


def test_value_normalization_reports_values_in_return_units():
    ac = ActorCritic(2, 1, actor_hidden=(4,), critic_hidden=(4,), normalize_values=True)
    ac.value_normalizer.update(torch.tensor([10.0, 30.0]))  # mean 20, std 10
    obs = torch.randn(3, 2)
    assert torch.allclose(ac.value(obs), ac.raw_value(obs) * 10.0 + 20.0, atol=1e-4)


# -- the update step ------------------------------------------------------------------


def _bandit_iteration(ppo: PPO, gen: torch.Generator, targets: torch.Tensor, n: int = 256) -> float:
    """One rollout of a contextual bandit: reward −‖a − target(z)‖², every step terminal."""
    ac = ppo.policy
    buf = RolloutBuffer(1, n, obs_dim=2, action_dim=2, latent_dim=2)
    obs = ac.preprocess(torch.randn(n, 2, generator=gen), update=True)
    which = torch.randint(2, (n,), generator=gen)
    z = torch.nn.functional.one_hot(which, 2).float()
    s = ac.act(obs, z, generator=gen)
    reward = -(s.actions - targets[which]).square().sum(-1)
    buf.add(obs, s, reward, torch.ones(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool), latents=z)
    buf.compute_returns(torch.zeros(n), ppo.config.gamma, ppo.config.lam)
    ppo.update(buf, gen)
    return float((ac.act(obs, z, deterministic=True).actions - targets[which]).square().sum(-1).mean())


def _train_bandit(iterations: int) -> tuple[float, float, torch.Tensor]:
    targets = torch.tensor([[0.5, -0.5], [-0.5, 0.5]])
    torch.manual_seed(0)
    ac = ActorCritic(2, 2, latent_dim=2, actor_hidden=(32,), critic_hidden=(32,), log_std_init=-1.0, activation="tanh")
    ppo = PPO(ac, PPOConfig(learning_rate=1e-2, num_epochs=4, num_mini_batches=2, bound_coef=1.0))
    gen = torch.Generator().manual_seed(1)
    errors = [_bandit_iteration(ppo, gen, targets, n=128) for _ in range(iterations)]
    return errors[0], errors[-1], torch.cat([p.detach().flatten() for p in ac.parameters()])


def test_ppo_learns_a_z_conditioned_bandit():
    first, last, _ = _train_bandit(15)
    assert last < 0.1 * first  # the optimum depends on z; the policy finds both


def test_ppo_update_is_deterministic_given_seeds():
    _, last, params = _train_bandit(2)
    _, last2, params2 = _train_bandit(2)
    assert last2 == last and torch.equal(params, params2)


def test_the_late_learning_rate_replaces_the_schedule_from_its_sample_count():
    ac = ActorCritic(2, 2, latent_dim=2, actor_hidden=(8,), critic_hidden=(8,))
    ppo = PPO(ac, PPOConfig(learning_rate=2e-4, lr_schedule="linear", late_learning_rate=5e-5, late_after_samples=1000))
    assert ppo.set_progress(0.5, samples=999) == pytest.approx(1e-4)
    assert ppo.set_progress(0.5, samples=1000) == pytest.approx(5e-5)
    assert ppo.optimizer.param_groups[0]["lr"] == pytest.approx(5e-5)
    with pytest.raises(ValueError, match="late_learning_rate"):
        PPOConfig(late_learning_rate=0.0)


def test_the_log_std_anneal_follows_its_line_and_stops_learning_it():
    """From the first call at or past 1000 samples (100 per rollout) log_std leaves its learned
    value (-1.0, at 900) on a straight line that reaches -3.0 at 1000 + 1000 samples and stays."""
    torch.manual_seed(0)
    ac = ActorCritic(2, 2, latent_dim=2, actor_hidden=(8,), critic_hidden=(8,), log_std_init=-1.0, learn_log_std=True)
    ppo = PPO(ac, PPOConfig(anneal_log_std_to=-3.0, anneal_log_std_from_samples=1000, anneal_log_std_over_samples=1000))
    ppo.anneal_log_std(900, 100)
    assert ac.log_std.requires_grad and torch.equal(ac.log_std, torch.full((2,), -1.0))
    for samples in range(1000, 2400, 100):
        ppo.anneal_log_std(samples, 100)
        expected = -1.0 - 2.0 * min(1.0, (samples - 900) / 1100)
        torch.testing.assert_close(ac.log_std.detach(), torch.full((2,), expected), atol=1e-6, rtol=0)
    assert not ac.log_std.requires_grad
    actor_before = [p.detach().clone() for p in ac.actor.parameters()]
    gen = torch.Generator().manual_seed(1)
    _bandit_iteration(ppo, gen, torch.tensor([[0.5, -0.5], [-0.5, 0.5]]), n=64)
    assert torch.equal(ac.log_std, torch.full((2,), -3.0))  # the update no longer moves it ...
    assert any(not torch.equal(a, p) for a, p in zip(actor_before, ac.actor.parameters()))  # ... but trains the actor


def test_a_log_std_anneal_over_no_samples_sets_it_at_once():
    ac = ActorCritic(2, 2, actor_hidden=(8,), critic_hidden=(8,), log_std_init=-1.6, learn_log_std=True)
    ppo = PPO(ac, PPOConfig(anneal_log_std_to=-2.9, anneal_log_std_from_samples=500))
    ppo.anneal_log_std(520, 64)
    assert torch.equal(ac.log_std, torch.full((2,), -2.9))
    with pytest.raises(ValueError, match="anneal_log_std_over_samples"):
        PPOConfig(anneal_log_std_over_samples=-1)


def test_update_reports_stats_and_ppo_state_round_trips():
    torch.manual_seed(0)
    ac = ActorCritic(2, 2, latent_dim=2, actor_hidden=(8,), critic_hidden=(8,))
    ppo = PPO(ac, PPOConfig(num_epochs=1, num_mini_batches=2, max_grad_norm=1e-3, lr_schedule="linear"))
    assert ppo.set_progress(0.5) == pytest.approx(1.5e-4)
    _bandit_iteration(ppo, torch.Generator().manual_seed(0), torch.zeros(2, 2), n=8)
    clone = PPO(ActorCritic(2, 2, latent_dim=2, actor_hidden=(8,), critic_hidden=(8,)), ppo.config)
    clone.load_state_dict(ppo.state_dict())
    assert clone.num_updates == 1
    for a, b in zip(clone.policy.state_dict().values(), ppo.policy.state_dict().values()):
        assert torch.equal(a, b)


def test_gradient_norm_is_clipped():
    from unimax.learning.ppo import _clip_grads

    lin = torch.nn.Linear(3, 1)
    opt = torch.optim.SGD(lin.parameters(), lr=1.0)
    (lin(torch.full((1, 3), 100.0)).sum()).backward()
    before = _clip_grads(opt, max_norm=0.5)
    after = torch.norm(torch.stack([p.grad.norm() for p in lin.parameters()]))
    assert before > 0.5 and after.item() == pytest.approx(0.5, rel=1e-5)
