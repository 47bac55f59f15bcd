"""benchmarks/ppo_gymnasium.py and its driver benchmarks/gym_ppo.py (our PPO on Gymnasium tasks)."""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from unimax.learning.networks import ActorCritic
from unimax.learning.ppo import PPOConfig

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench(monkeypatch):
    """Import a benchmark module by name, as ``python benchmarks/X.py`` would find it and its neighbours."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))

    def load(name: str):
        sys.modules.pop(name, None)
        return importlib.import_module(name)

    return load


def test_without_gymnasium_it_prints_the_install_hint_and_exits_2(bench, monkeypatch, capsys):
    script = bench("ppo_gymnasium")
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # as if the rl extra were not installed
    assert script.main(["--steps", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["benchmarks/ppo_gymnasium.py needs gymnasium: pip install -e '.[rl]'"]


def test_the_library_does_not_carry_the_gymnasium_driver():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("unimax.learning.gym_ppo")


def test_gym_driver_runs_with_time_limit_truncations(bench):
    pytest.importorskip("gymnasium")
    gym_ppo = bench("gym_ppo")

    # Pendulum never terminates and is truncated at 200 steps: exercises the final-obs bootstrap.
    cfg = gym_ppo.GymPPOConfig(env_id="Pendulum-v1", total_steps=512, num_envs=2, num_steps=128, eval_episodes=1,
                               ppo=PPOConfig(num_epochs=1, num_mini_batches=2), log_every=1000, torch_threads=2)
    threads = torch.get_num_threads()
    result = gym_ppo.train(cfg, log=lambda _: None)
    assert torch.get_num_threads() == threads != 2  # its thread count is scoped to the run
    assert result.steps == 512 and len(result.episode_returns) == 2
    assert all(-2000.0 < r < 0.0 for r in result.episode_returns)
    assert math.isfinite(result.eval_mean_return)


def test_gym_driver_bootstraps_from_the_final_observation_not_the_reset_one(bench):
    final_values = bench("gym_ppo")._final_values

    ac = ActorCritic(2, 1, actor_hidden=(4,), critic_hidden=(4,))
    final = np.array([None, np.array([3.0, -1.0]), np.array([5.0, 5.0])], dtype=object)
    info = {"final_obs": final, "_final_obs": np.array([False, True, True])}
    # env 1 was truncated; env 2 terminated (no bootstrap); env 0 is mid-episode
    values = final_values(ac, info, np.array([False, True, False]), num_envs=3)
    expected = ac.value(ac.preprocess(torch.tensor([[3.0, -1.0]])))
    assert values[0] == 0.0 and values[2] == 0.0 and values[1].item() == pytest.approx(expected.item())
    assert final_values(ac, info, np.zeros(3, dtype=bool), num_envs=3) is None
