"""Correlated exploration noise: each step's noise is N(0, I), consecutive steps correlate by
beta (lag k: beta^k, the AR(1) process's autocorrelation), and a restart forgets the episode before."""

import pytest
import torch

from unimax.learning.exploration import CorrelatedNoise
from unimax.learning.networks import ActorCritic
from unimax.learning.ppo import PPOConfig


def _series(noise: CorrelatedNoise, steps: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.stack([noise.next(g).clone() for _ in range(steps)])  # (T, N, A)


def _lag_correlation(x: torch.Tensor, k: int) -> float:
    a, b = x[:-k].flatten().double(), x[k:].flatten().double()
    return float(torch.corrcoef(torch.stack([a, b]))[0, 1])


@pytest.mark.parametrize("beta", [0.0, 0.5, 0.9])
def test_each_step_is_unit_normal_and_lags_correlate_as_beta_to_the_k(beta):
    x = _series(CorrelatedNoise(4096, 4, beta), 40)
    # every step, the first included, has the stationary distribution (16k draws each: se ~0.008 / 0.011)
    assert x.mean(dim=(1, 2)).abs().max() < 0.05
    assert (x.var(dim=(1, 2)) - 1.0).abs().max() < 0.07
    for k in (1, 2, 5):
        assert _lag_correlation(x, k) == pytest.approx(beta**k, abs=0.02)


def test_a_restart_forgets_the_episode_before_and_leaves_the_others():
    noise = CorrelatedNoise(4096, 2, 0.95)
    g = torch.Generator().manual_seed(1)
    for _ in range(10):
        before = noise.next(g).clone()
    restarted = torch.arange(0, 4096, 2)
    kept = torch.arange(1, 4096, 2)
    noise.restart(restarted)
    after = noise.next(g)
    corr = lambda i: float(torch.corrcoef(torch.stack([before[i].flatten(), after[i].flatten()]))[0, 1])  # noqa: E731
    assert abs(corr(restarted)) < 0.06  # independent: 4096 pairs, se ~0.016
    assert corr(kept) == pytest.approx(0.95, abs=0.01)
    assert after[restarted].var().item() == pytest.approx(1.0, abs=0.07)


def test_the_state_round_trips_and_a_wrong_shape_is_refused():
    a, b = CorrelatedNoise(8, 3, 0.9), CorrelatedNoise(8, 3, 0.9)
    g = torch.Generator().manual_seed(2)
    a.next(g)
    a.restart(torch.tensor([3]))
    b.load_state_dict(a.state_dict())
    ga, gb = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    assert torch.equal(a.next(ga), b.next(gb))
    with pytest.raises(ValueError, match=r"run.ckpt: exploration noise of shape \(8, 3\), this run's is \(4, 3\)"):
        CorrelatedNoise(4, 3, 0.9).load_state_dict(a.state_dict(), "run.ckpt")


@pytest.mark.parametrize("beta", [-0.1, 1.0])
def test_a_correlation_outside_0_1_is_refused_by_name(beta):
    with pytest.raises(ValueError, match="ppo.noise_correlation must be in"):
        PPOConfig(noise_correlation=beta)
    with pytest.raises(ValueError, match="noise correlation must be in"):
        CorrelatedNoise(2, 2, beta)


def test_act_with_given_noise_is_mean_plus_sigma_times_it_and_scores_under_the_policys_gaussian():
    torch.manual_seed(0)
    policy = ActorCritic(5, 3, actor_hidden=[8], critic_hidden=[8], log_std_init=-1.0)
    obs, noise = torch.randn(6, 5), torch.randn(6, 3)
    sample = policy.act(obs, noise=noise)
    torch.testing.assert_close(sample.actions, sample.means + torch.exp(torch.tensor(-1.0)) * noise)
    expected = torch.distributions.Normal(sample.means, torch.exp(torch.tensor(-1.0))).log_prob(sample.actions).sum(-1)
    torch.testing.assert_close(sample.log_probs, expected)
