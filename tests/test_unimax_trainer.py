"""The UniMax trainer on the built-in clips: it runs, it learns something, it resumes exactly."""

from pathlib import Path

import pytest
import torch

from unimax.config import load_config
from unimax.encoder.artifact import EncoderDatasetMismatch
from unimax.learning.checkpoint import load_checkpoint
from unimax.learning.regularizers import action_rate
from unimax.learning.unimax_config import UniMaxConfig
from unimax.learning.unimax_trainer import BUILTIN_MANIFEST, UniMaxTrainer

TINY = [
    "env.num_envs=8",
    "horizon=8",
    "networks.actor_hidden=[32]",
    "networks.critic_hidden=[32]",
    "networks.disc_hidden=[32]",
    "disc.batch_size=32",
    "disc.mini_batches=1",
    "disc.replay_capacity=256",
    "ppo.num_epochs=2",
    "ppo.num_mini_batches=2",
    "torch_threads=1",
    "env.threads=1",
]


@pytest.fixture(scope="module")
def builtin_encoder(tmp_path_factory) -> Path:
    from unimax.cli import main

    out = tmp_path_factory.mktemp("encoder")
    assert main(["encoder", "train", "--motions", str(BUILTIN_MANIFEST), "--out", str(out), "--epochs", "30", "--quiet"]) == 0
    return out


def _config(encoder: Path, out: Path, *extra: str) -> UniMaxConfig:
    return load_config(UniMaxConfig, "cpu-small", [f"encoder={encoder}", f"out={out}", *TINY, *extra])


def test_iteration_produces_finite_statistics(builtin_encoder, tmp_path):
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path), quiet=True)
    stats = trainer.iterate()
    for key in ("style_reward", "ppo/policy_loss", "ppo/value_loss", "disc/total", "disc/acc_positive", "disc/acc_mismatch", "disc/acc_policy"):
        assert torch.isfinite(torch.tensor(stats[key])), key
    assert trainer.samples == 8 * 8
    assert len(trainer.replay) == 64
    # the z of every environment is a unit vector, and centers are used exactly where flagged
    assert torch.allclose(trainer.z.norm(dim=1), torch.ones(8), atol=1e-5)
    centers = trainer.skills.centers[trainer.env.clip_ids]
    is_center = torch.isclose((trainer.z * centers).sum(1), torch.ones(8), atol=1e-6)
    assert torch.equal(is_center, trainer.use_center)


def test_alive_bonus_adds_a_constant_to_the_trained_rewards_only(builtin_encoder, tmp_path):
    """The buffer PPO learns from holds style + bonus; the returned (logged) style reward is D's alone."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "disc.alive_bonus=0.5"), quiet=True)
    trainer.collect()
    style = trainer.compute_rewards()
    logits = trainer.disc(trainer.buffer.extras["disc_obs"].flatten(0, 1), trainer.buffer.latents.flatten(0, 1))
    expected = 2.0 * torch.nn.functional.softplus(logits).reshape(style.shape)  # cpu-small's reward_scale 2
    torch.testing.assert_close(style, expected)
    torch.testing.assert_close(trainer.buffer.rewards, expected + 0.5)


def test_alive_bonus_is_paid_only_above_the_root_height(builtin_encoder, tmp_path):
    """disc.alive_min_root_height: the bonus goes to the steps whose root (MuJoCo's free-joint z) clears it."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "disc.alive_bonus=0.5", "disc.alive_min_root_height=0.8"), quiet=True)
    trainer.collect()
    heights = trainer.buffer.extras["root_height"]
    # the last step's heights are the simulator's state now, wherever no episode was reset on it
    kept = trainer.buffer.dones[-1] == 0
    torch.testing.assert_close(heights[-1][kept], trainer.env.sim.state().root_pos[kept, 2])
    style = trainer.compute_rewards()
    paid = heights >= 0.8
    assert paid.any() and (~paid).any(), "the threshold should split this rollout's steps"
    torch.testing.assert_close(trainer.buffer.rewards - style, 0.5 * paid.to(style.dtype))
    assert trainer.source_stats["alive_paid"] == pytest.approx(float(paid.float().mean()))


def test_foot_slip_cost_is_bounded_and_paid_on_the_logged_slip(builtin_encoder, tmp_path):
    """disc.foot_slip_weight: every step pays w·(exp(−k·slip) − 1) on the environment's foot slip, in [−w, 0]."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "disc.foot_slip_weight=0.4", "disc.foot_slip_scale=4.0"), quiet=True)
    trainer.collect()
    slip = trainer.buffer.extras["foot_slip"]
    assert slip.shape == (8, 8) and bool((slip >= 0).all()) and bool((slip > 0).any()), "an untrained policy's feet slide somewhere"
    style = trainer.compute_rewards()
    cost = trainer.buffer.rewards - style
    torch.testing.assert_close(cost, 0.4 * (torch.exp(-4.0 * slip) - 1.0))
    assert bool((cost <= 0).all()) and bool((cost >= -0.4 - 1e-6).all())
    assert trainer.source_stats["foot_slip"] == pytest.approx(float(slip.mean()))


def test_action_rate_cost_is_paid_on_the_rollouts_own_action_changes(builtin_encoder, tmp_path):
    """disc.action_rate_weight: each step pays w·(exp(−k·r) − 1), r the mean squared change of the clamped
    sampled action since the step before in the same episode, recomputed here from the buffer by hand
    (episode boundaries: tests/test_regularizers.py)."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "disc.action_rate_weight=0.3", "disc.action_rate_scale=10.0"), quiet=True)
    trainer.collect()
    buf = trainer.buffer
    a, t, n = buf.actions.clamp(-1.0, 1.0), buf.num_steps, buf.num_envs
    rate = torch.zeros(t, n)
    for i in range(1, t):
        for j in range(n):
            if buf.dones[i - 1, j] == 0:
                rate[i, j] = float(((a[i, j] - a[i - 1, j]) ** 2).mean())
    style = trainer.compute_rewards()
    torch.testing.assert_close(buf.rewards - style, 0.3 * (torch.exp(-10.0 * rate) - 1.0))
    assert trainer.source_stats["action_rate"] == pytest.approx(float(rate[1:].mean()))
    assert bool((rate[1:] > 0).any()), "sampled actions change from step to step"


def test_motion_costs_start_after_the_given_samples(builtin_encoder, tmp_path):
    """disc.motion_costs_start_samples: rollouts that begin before it pay no cost (but log the action rate),
    the first one that begins at it pays the full cost, as a run resumed there with the cost switched on would."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "disc.action_rate_weight=0.3", "disc.motion_costs_start_samples=64"), quiet=True)
    assert trainer.buffer.num_steps * trainer.buffer.num_envs == 64, "this test assumes 8 steps x 8 environments per rollout"
    trainer.collect()
    style = trainer.compute_rewards()
    torch.testing.assert_close(trainer.buffer.rewards, style)
    assert trainer.source_stats["action_rate"] > 0.0
    trainer.collect()
    style = trainer.compute_rewards()
    rate = action_rate(trainer.buffer.actions, trainer.buffer.dones)
    torch.testing.assert_close(trainer.buffer.rewards - style, 0.3 * torch.expm1(-10.0 * rate))
    assert bool((trainer.buffer.rewards < style).any())


def test_dataset_mean_init_targets_the_mean_pose(builtin_encoder, tmp_path):
    """networks.init_action=dataset_mean: the initial mean action's PD targets are the clips' mean joint angles."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "networks.init_action=dataset_mean"), quiet=True)
    x = trainer._policy_input(trainer.env.obs, trainer.env.motion_times, trainer.env.clip_ids, trainer.use_center, update=False)
    bias = trainer.policy.actor[-1].bias.detach()
    # the output layer starts with gain 0.01, so the mean action is the bias up to a little
    assert (trainer.policy.action_mean(x, trainer.z) - bias).abs().max() < 0.1
    targets = trainer.env._pd_offset + trainer.env._pd_scale * bias
    dataset_mean = trainer.lib.frames.dof_pos.mean(dim=0)
    inside = bias.abs() < 1.0  # joints whose mean pose is reachable without clamping
    torch.testing.assert_close(targets[inside], dataset_mean[inside].to(targets.dtype), atol=1e-5, rtol=0)
    assert inside.sum() > 20


# 64 samples per iteration: the anneal starts at the second rollout and ends at the fourth,
# so the checkpoint after the second falls inside it
LOG_STD_ANNEAL = ["ppo.anneal_log_std_to=-2.9", "ppo.anneal_log_std_from_samples=64", "ppo.anneal_log_std_over_samples=128"]


@pytest.mark.parametrize(
    "extra",
    [[], LOG_STD_ANNEAL, ["disc.stage_mismatch_share=0.5", "networks.disc_stage_inputs=16"], ["ppo.noise_correlation=0.9"], ["networks.matmul_precision=bfloat16"]],
    ids=["default", "log_std_anneal", "staged", "correlated_noise", "bfloat16"],
)
def test_resume_is_exact(builtin_encoder, tmp_path, extra):
    """Four iterations straight == two, checkpoint, a fresh process state, two more."""
    straight = UniMaxTrainer(_config(builtin_encoder, tmp_path / "a", *extra), quiet=True)
    straight.train(max_iterations=4)

    first = UniMaxTrainer(_config(builtin_encoder, tmp_path / "b", *extra), quiet=True)
    first.train(max_iterations=2)
    del first
    torch.manual_seed(12345)  # disturb the global RNG: resume must restore it
    resumed = UniMaxTrainer(_config(builtin_encoder, tmp_path / "b", *extra), quiet=True)
    resumed.load_state_dict(load_checkpoint(tmp_path / "b" / "checkpoint.pt"))
    resumed.train(max_iterations=2)

    assert resumed.iteration == straight.iteration == 4
    for (name, a), (_, b) in zip(straight.policy.state_dict().items(), resumed.policy.state_dict().items()):
        assert torch.equal(a, b), f"policy {name} differs after resume"
    for (name, a), (_, b) in zip(straight.disc.state_dict().items(), resumed.disc.state_dict().items()):
        assert torch.equal(a, b), f"discriminator {name} differs after resume"


def test_a_checkpoint_from_before_matmul_precision_resumes_in_float32_or_switches(builtin_encoder, tmp_path):
    """Old checkpoints carry no networks.matmul_precision: they resume (and evaluate) as they trained."""
    from unimax.learning.checkpoint import read_trainer_checkpoint, save_checkpoint

    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path), quiet=True)
    trainer.train(max_iterations=1)
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    del state["config"]["networks"]["matmul_precision"]
    save_checkpoint(tmp_path / "checkpoint.pt", state)
    upgraded = read_trainer_checkpoint(tmp_path / "checkpoint.pt")
    assert upgraded["config"]["networks"]["matmul_precision"] == "float32"
    resumed = UniMaxTrainer(_config(builtin_encoder, tmp_path), quiet=True)
    resumed.load_state_dict(upgraded)
    assert resumed.iteration == 1
    faster = UniMaxTrainer(_config(builtin_encoder, tmp_path, "networks.matmul_precision=bfloat16"), quiet=True)
    faster.load_state_dict(read_trainer_checkpoint(tmp_path / "checkpoint.pt"))  # the weights are float32 either way: a run may switch
    faster.train(max_iterations=1)
    assert faster.iteration == 2 and faster.policy.matmul_precision == "bfloat16"


def test_the_log_std_anneal_sets_the_rollouts_noise(builtin_encoder, tmp_path):
    """cpu-small learns log_std from -1.6; the anneal takes it to -2.9 by the fourth rollout, and logs each rollout's."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, *LOG_STD_ANNEAL), quiet=True)
    trainer.train(max_iterations=4)
    stds = _scalar_column(tmp_path, "ppo/action_std")
    assert stds[0] == pytest.approx(float(torch.tensor(-1.6).exp()), rel=1e-6)
    assert stds[0] > stds[1] > stds[2] > stds[3] == pytest.approx(float(torch.tensor(-2.9).exp()), rel=1e-6)
    assert torch.equal(trainer.policy.log_std, torch.full_like(trainer.policy.log_std, -2.9))


def _standardized_noise(trainer: UniMaxTrainer) -> tuple[torch.Tensor, torch.Tensor]:
    """The rollout's (actions - means) / sigma (T, N, A) and whether step t ended its episode (T, N)."""
    buf = trainer.buffer
    return (buf.actions - buf.means) / trainer.policy.log_std.detach().exp(), buf.dones.bool()


@pytest.mark.parametrize("beta", [0.0, 0.9])
def test_the_rollouts_noise_correlates_within_episodes_as_configured(builtin_encoder, tmp_path, beta):
    """ppo.noise_correlation = beta: consecutive steps' standardized noise correlates by beta within an
    episode, not across its end; the stored log-probabilities are the policy's Gaussian's."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "env.num_envs=32", "horizon=16", f"ppo.noise_correlation={beta}"), quiet=True)
    trainer.collect()
    eps, done = _standardized_noise(trainer)
    same_episode = ~done[:-1]
    a, b = eps[:-1][same_episode].flatten(), eps[1:][same_episode].flatten()  # ~450 x 31 pairs
    assert float(torch.corrcoef(torch.stack([a, b]))[0, 1]) == pytest.approx(beta, abs=0.05)
    if int(done[:-1].sum()) >= 8:  # episodes end in a fresh draw
        a, b = eps[:-1][done[:-1]].flatten(), eps[1:][done[:-1]].flatten()
        assert abs(float(torch.corrcoef(torch.stack([a, b]))[0, 1])) < 0.3
    buf = trainer.buffer
    expected = torch.distributions.Normal(buf.means, trainer.policy.log_std.detach().exp()).log_prob(buf.actions).sum(-1)
    torch.testing.assert_close(buf.log_probs, expected)


def test_sampled_evaluation_draws_the_noise_the_policy_trained_with(builtin_encoder, tmp_path):
    """A checkpoint trained with correlated noise acts with it when evaluated with sampled actions,
    afresh at each rollout's start; deterministic evaluation has no noise."""
    from unimax.eval.loading import CheckpointPolicy
    from unimax.eval.rollout import SkillClock

    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "ppo.noise_correlation=0.9"), quiet=True)
    state = trainer.state_dict()
    policy = CheckpointPolicy(state, trainer.character, deterministic=False)
    n = 256
    obs, z = trainer.env.obs[:1].expand(n, -1), trainer.z[:1].expand(n, -1)
    clock = SkillClock(torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.bool))
    policy.begin_rollout(n)
    first, second = policy(obs, z, clock), policy(obs, z, clock)
    policy.begin_rollout(n)
    third = policy(obs, z, clock)
    mean = CheckpointPolicy(state, trainer.character, deterministic=True)(obs, z, clock)
    corr = lambda a, b: float(torch.corrcoef(torch.stack([(a - mean).flatten(), (b - mean).flatten()]))[0, 1])  # noqa: E731
    assert corr(first, second) == pytest.approx(0.9, abs=0.03)
    assert abs(corr(second, third)) < 0.05


STAGED = ["disc.stage_mismatch_share=1.0", "networks.disc_stage_inputs=16"]


def test_stage_mismatches_keep_the_transition_and_center_and_change_the_stage(builtin_encoder, tmp_path):
    """With every eligible mismatch a stage mismatch: each positive conditioned on its center (φ ≠ 0)
    comes back as a negative with the same frames and z and the encoding of another stage (decoded
    against an independent sinusoid table); the vMF-conditioned ones stay mismatches of z."""
    from unimax.learning.progress_encoding import sinusoidal_encoding

    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, *STAGED), quiet=True)
    assert float(trainer.lib.durations.min()) >= 2 * trainer.cfg.skills.stage_length  # every built-in clip is eligible
    pos, z_pos, mis, z_mis = trainer.source.disc_examples(512, torch.Generator().manual_seed(3))
    d = trainer.disc.obs_dim
    frame_dim = trainer.disc.frame_dim
    phi_pos, phi_mis = pos[:, d : d + frame_dim].double(), mis[:, d : d + frame_dim].double()  # newest frame's φ
    on_center = phi_pos.abs().sum(1) > 0
    assert 100 < int(on_center.sum()) < 412  # skills.center_prob = 0.5
    table = sinusoidal_encoding(torch.arange(40), frame_dim)

    def stage(phi: torch.Tensor) -> torch.Tensor:
        err, idx = (phi[:, None, :] - table[None]).abs().amax(-1).min(1)
        assert float(err.max()) < 1e-5  # every encoding is exactly some stage's
        return idx

    assert torch.equal(mis[on_center, :d], pos[on_center, :d]) and torch.equal(z_mis[on_center], z_pos[on_center])
    assert bool((stage(phi_mis[on_center]) != stage(phi_pos[on_center])).all())
    assert not torch.isclose(z_mis[~on_center], z_pos[~on_center], atol=1e-3).all(-1).any()  # another clip's z
    stats = trainer.iterate()  # D takes the stage beside z and trains on these negatives
    assert torch.isfinite(torch.tensor([stats["disc/total"], stats["disc/acc_mismatch"]])).all()


def test_stage_settings_need_the_normalized_progress_encoding(builtin_encoder, tmp_path):
    from unimax.config import ConfigError

    with pytest.raises(ConfigError, match="disc_stage_inputs.*progress_space=raw"):
        _config(builtin_encoder, tmp_path, *STAGED, "skills.progress_space=raw")


def test_encoder_of_another_dataset_is_refused(builtin_encoder, tmp_path, sword_shield_dir):
    cfg = _config(builtin_encoder, tmp_path, f"motions={sword_shield_dir / 'RL_Avatar_Atk_SlashDown_Motion.npy'}")
    with pytest.raises(EncoderDatasetMismatch):
        UniMaxTrainer(cfg, quiet=True)


def test_training_logs_and_checkpoints(builtin_encoder, tmp_path):
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "checkpoint_every=1"), quiet=True)
    trainer.train(max_iterations=2)
    assert (tmp_path / "checkpoint.pt").is_file()
    lines = (tmp_path / "scalars.csv").read_text().splitlines()
    assert len(lines) == 3 and "style_reward" in lines[0] and "disc/acc_policy" in lines[0]
    assert (tmp_path / "per_clip.csv").is_file() and (tmp_path / "train.log").is_file()
    assert not list(tmp_path.glob(".checkpoint.pt.*")), "temporary checkpoint left behind"


def test_policy_video_of_a_checkpoint(builtin_encoder, tmp_path):
    from unimax.motion.motion_lib import MotionLib
    from unimax.viz.policy_video import record_policy

    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path), quiet=True)
    trainer.train(max_iterations=1)
    lib = MotionLib.from_path(BUILTIN_MANIFEST, trainer.character)
    try:
        paths = record_policy(str(tmp_path), lib, tmp_path / "video" / "rollouts", steps=3, encoder=str(builtin_encoder), width=64, height=48)
    except Exception as err:  # no GL backend on this machine
        if "GL" in type(err).__name__ or "render" in str(err).lower():
            pytest.skip(f"no offscreen rendering here: {err}")
        raise
    assert [p.suffix for p in paths] == [".mp4", ".png"] and all(p.stat().st_size > 0 for p in paths)


def test_snapshots_and_judging_under_the_final_discriminator(builtin_encoder, tmp_path):
    from unimax.learning.judge import INITIAL, judge_policies, write_judgement

    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "snapshot_every=1", "checkpoint_every=100"), quiet=True)
    trainer.train(max_iterations=2)
    snaps = sorted((tmp_path / "snapshots").glob("*.pt"))
    assert [p.name for p in snaps] == ["iter_000001.pt", "iter_000002.pt"]
    snap = load_checkpoint(snaps[-1])
    assert snap["snapshot"] and "disc" not in snap and "replay" not in snap
    for (name, a), (_, b) in zip(trainer.policy.state_dict().items(), snap["ppo"]["policy"].items()):
        assert torch.equal(a, b), name  # the last snapshot is the final policy
    rows = judge_policies(tmp_path, [INITIAL, str(snaps[-1]), str(tmp_path)], iterations=1)
    assert [r["trained_samples"] for r in rows] == [0, 128, 128]
    # the same policy, the same environments and the same judge give the same score
    assert rows[1]["style_reward"] == rows[2]["style_reward"]
    assert rows[0]["style_reward"] != rows[2]["style_reward"]
    assert all(torch.isfinite(torch.tensor(r["style_reward"])) for r in rows)
    mean_actions = judge_policies(tmp_path, [str(tmp_path)], iterations=1, deterministic=True)[0]
    assert mean_actions["deterministic"] and mean_actions["style_reward"] != rows[2]["style_reward"]
    png = write_judgement(rows, tmp_path / "judged", str(tmp_path))
    assert png.stat().st_size > 0 and len((tmp_path / "judged" / "judge.csv").read_text().splitlines()) == 1 + len(rows)


def test_a_budget_that_is_not_whole_rollouts_ends_cleanly(builtin_encoder, tmp_path):
    """8 envs x 8 steps = 64 samples per iteration; a budget of 100 ends after the second, at 128."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "total_samples=100", "ppo.lr_schedule=linear"), quiet=True)
    trainer.train()
    assert trainer.samples == 128 and trainer.iteration == 2
    assert load_checkpoint(tmp_path / "checkpoint.pt")["samples"] == 128


def test_the_late_learning_rate_takes_over_at_its_sample_count(builtin_encoder, tmp_path):
    """64 samples per iteration: the rate is set after each rollout, so iterations at 64 and
    128 samples use 1e-3 and the one at 192 (>= late_after_samples) uses 1e-5."""
    cfg = _config(builtin_encoder, tmp_path, "total_samples=192", "ppo.learning_rate=0.001", "ppo.late_learning_rate=0.00001", "ppo.late_after_samples=150")
    UniMaxTrainer(cfg, quiet=True).train()
    assert _scalar_column(tmp_path, "ppo/learning_rate") == pytest.approx([1e-3, 1e-3, 1e-5])


# ---------------------------------------------------------------- the run folder (unimax.learning.run_folder)


def _scalar_column(run: Path, name: str) -> list[float]:
    from unimax.learning.run_log import read_scalars

    return read_scalars(run / "scalars.csv")[name]


def test_a_new_run_into_a_run_folder_is_refused_and_overwrite_starts_clean(builtin_encoder, tmp_path):
    from unimax.learning.run_folder import RunFolderError
    from unimax.learning.unimax_trainer import train_from_config

    cfg = _config(builtin_encoder, tmp_path, "snapshot_every=1")
    train_from_config(cfg, quiet=True, max_iterations=3)
    before = (tmp_path / "scalars.csv").read_text()
    with pytest.raises(RunFolderError, match=f"{tmp_path}.*--resume.*--overwrite"):
        train_from_config(cfg, quiet=True, max_iterations=1)
    assert (tmp_path / "scalars.csv").read_text() == before and load_checkpoint(tmp_path / "checkpoint.pt")["iteration"] == 3

    (tmp_path / "notes.txt").write_text("mine")  # not the run's: overwrite must leave it
    train_from_config(cfg, quiet=True, max_iterations=1, overwrite=True)
    assert load_checkpoint(tmp_path / "checkpoint.pt")["iteration"] == 1
    assert _scalar_column(tmp_path, "samples") == [64.0]
    assert [p.name for p in (tmp_path / "snapshots").glob("*.pt")] == ["iter_000001.pt"]
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert "out: " in (tmp_path / "config.yaml").read_text()


def test_resume_after_a_kill_cuts_the_logs_back_to_the_checkpoint(builtin_encoder, tmp_path, monkeypatch):
    """Killed while saving at iteration 4 (checkpoint of iteration 2 on disk): the resumed logs hold every iteration once."""
    from unimax.learning.unimax_trainer import train_from_config

    cfg = _config(builtin_encoder, tmp_path, "checkpoint_every=2", "snapshot_every=1")
    real_save = UniMaxTrainer.save

    def save_or_die(self):
        if self.iteration == 4:
            (self.out / ".checkpoint.pt.k1ll3d_x.tmp.pt").write_bytes(b"")  # what a kill mid-write leaves
            raise KeyboardInterrupt
        return real_save(self)

    monkeypatch.setattr(UniMaxTrainer, "save", save_or_die)
    with pytest.raises(KeyboardInterrupt):
        train_from_config(cfg, quiet=True, max_iterations=5)
    assert _scalar_column(tmp_path, "samples") == [64.0, 128.0, 192.0, 256.0]  # iteration 4's row is written, its save failed
    assert len(list((tmp_path / "snapshots").glob("*.pt"))) == 3
    monkeypatch.setattr(UniMaxTrainer, "save", real_save)

    resumed = train_from_config(_config(builtin_encoder, tmp_path, "checkpoint_every=2", "snapshot_every=1", "ppo.learning_rate=0.001"), resume=True, quiet=True, max_iterations=2)
    assert resumed.iteration == 4
    assert _scalar_column(tmp_path, "samples") == [64.0, 128.0, 192.0, 256.0]
    wall = _scalar_column(tmp_path, "wall_s")
    assert all(b > a for a, b in zip(wall, wall[1:])), f"wall_s must keep growing across the resume: {wall}"
    assert sorted(p.name for p in (tmp_path / "snapshots").glob("*.pt")) == [f"iter_00000{i}.pt" for i in (1, 2, 3, 4)]
    per_clip_samples = {line.split(",")[0] for line in (tmp_path / "per_clip.csv").read_text().splitlines()[1:]}
    assert per_clip_samples == {"64", "128", "192", "256"}
    log = (tmp_path / "train.log").read_text()
    assert "resumed from iteration 2 (samples 128)" in log and "scalars.csv 2, per_clip.csv" in log and "snapshots 1" in log
    assert "config changed on resume: ppo.learning_rate: 0.0002 -> 0.001" in log
    assert not list(tmp_path.glob(".*.tmp")), "a stale temporary survived the resume"


@pytest.mark.parametrize("key", ["checkpoint_every=0", "log_every=0", "snapshot_every=-1", "time_limit_minutes=-1"])
def test_bad_run_schedule_is_a_config_error(builtin_encoder, tmp_path, key):
    from unimax.config import ConfigError

    with pytest.raises(ConfigError, match=key.split("=")[0]):
        _config(builtin_encoder, tmp_path, key)


def test_pack_makes_a_small_model_folder_that_eval_reads_from_anywhere(builtin_encoder, tmp_path, monkeypatch):
    from unimax.cli import main
    from unimax.eval.config import EvalConfig
    from unimax.eval.loading import load_motions, load_skill_space, load_subject
    from unimax.learning.unimax_trainer import train_from_config

    run = tmp_path / "run"
    trainer = train_from_config(_config(builtin_encoder, run), quiet=True, max_iterations=1)
    assert main(["pack", str(run), "--out", str(tmp_path / "models" / "tiny")]) == 0
    model = tmp_path / "models" / "tiny"
    assert sorted(p.name for p in model.iterdir()) == ["checkpoint.pt", "encoder.pt"]
    state = load_checkpoint(model / "checkpoint.pt")
    assert "disc" not in state and "replay" not in state and "env" not in state and state["config"]["encoder"] == "encoder.pt"
    for (name, a), (_, b) in zip(trainer.policy.state_dict().items(), state["ppo"]["policy"].items()):
        assert torch.equal(a, b), name
    assert (model / "checkpoint.pt").stat().st_size < (run / "checkpoint.pt").stat().st_size / 2

    monkeypatch.chdir(tmp_path / "models")  # the encoder is found beside the checkpoint, not from the cwd
    cfg = load_config(EvalConfig, None, [f"motions={BUILTIN_MANIFEST}", "sim_threads=1"])
    lib = load_motions(cfg)
    space = load_skill_space(cfg, lib, ["tiny"])
    assert space.has_encoder and torch.allclose(space.centers, trainer.artifact.centers.float())
    assert load_subject("tiny", lib, space, cfg).trained_samples == trainer.samples


def test_an_unwritable_run_folder_is_refused_before_anything_is_computed(tmp_path):
    from unimax.learning.run_folder import RunFolderError, open_run_folder

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(RunFolderError, match=f"out={blocker / 'run'} cannot be written"):
        open_run_folder(blocker / "run", "new")
    with pytest.raises(RunFolderError, match="has no checkpoint.pt"):
        open_run_folder(tmp_path / "empty", "resume")


def test_resume_with_other_network_sizes_names_the_differing_keys(builtin_encoder, tmp_path):
    """Not torch's size-mismatch traceback: the config keys, the checkpoint's values and the config's."""
    from unimax.learning.run_folder import RunFolderError
    from unimax.learning.unimax_trainer import train_from_config

    train_from_config(_config(builtin_encoder, tmp_path), quiet=True, max_iterations=1)
    before = (tmp_path / "scalars.csv").read_text()
    bigger = _config(builtin_encoder, tmp_path, "networks.actor_hidden=[64,32]", "networks.disc_hidden=[48]", "ppo.learning_rate=0.001")
    with pytest.raises(RunFolderError, match=r"checkpoint\.pt.*networks\.actor_hidden: checkpoint \[32\], config \[64, 32\]; networks\.disc_hidden: checkpoint \[32\], config \[48\]") as err:
        train_from_config(bigger, resume=True, quiet=True, max_iterations=1)
    assert "learning_rate" not in str(err.value), "settings a resume may change are not named"
    assert "\n" not in str(err.value)
    assert (tmp_path / "scalars.csv").read_text() == before, "a refused resume touches nothing"


# ---------------------------------------------------------------- does D read z (unimax.learning.z_reading)


def test_reward_matrix_scores_each_clips_samples_under_every_center():
    """A hand-set D with logit = relu(v·z) + relu(x_0): R[m, n] = mean over clip m's samples of 2·softplus(that)."""
    from unimax.learning.discriminator import ConditionalDiscriminator
    from unimax.learning.z_reading import reward_matrix

    disc = ConditionalDiscriminator(frame_dim=3, latent_dim=4, num_frames=1, hidden=(2,), normalize_obs=False)
    v = torch.tensor([1.0, -2.0, 0.5, 3.0])
    with torch.no_grad():
        first = disc.trunk[0]
        first.weight.zero_(), first.bias.zero_()
        first.weight[0, 3:] = v  # unit 0 reads z
        first.weight[1, 0] = 1.0  # unit 1 reads the first observation
        disc.logit_layer.weight.fill_(1.0), disc.logit_layer.bias.zero_()
    gen = torch.Generator().manual_seed(0)
    samples, centers = torch.randn(10, 3, generator=gen), torch.nn.functional.normalize(torch.randn(3, 4, generator=gen), dim=1)
    clips = torch.tensor([0, 0, 0, 2, 2, 0, 2, 2, 0, 0])  # clip 1 has no samples
    matrix, counts = reward_matrix(disc, lambda z: z, samples, clips, centers, scale=2.0)
    assert counts.tolist() == [6, 0, 4]
    assert torch.isnan(matrix[1]).all()
    for m in (0, 2):
        for n in range(3):
            x = samples[clips == m, 0]
            expected = (2.0 * torch.log1p(torch.exp(torch.relu(v @ centers[n]) + torch.relu(x)))).mean()
            torch.testing.assert_close(matrix[m, n], expected)


def test_own_rank_and_margin_of_a_hand_matrix():
    from unimax.learning.z_reading import ZReading

    m = torch.tensor([[2.0, 1.0, 0.5], [1.5, 1.0, 0.2], [0.1, 0.9, 0.3]])
    assert ZReading.own_rank(m).tolist() == [0, 1, 1]
    torch.testing.assert_close(ZReading.margin(m), torch.tensor([1.0, -0.5, -0.6]))


def test_judge_z_reads_a_run_and_writes_its_matrices(builtin_encoder, tmp_path):
    from unimax.learning.z_reading import format_reading, read_z, write_reading

    UniMaxTrainer(_config(builtin_encoder, tmp_path, "checkpoint_every=1"), quiet=True).train(max_iterations=1)
    reading = read_z(tmp_path, num_envs=10, steps=12, data_samples=500, deterministic=True)
    k = len(reading.clip_names)
    assert reading.policy.shape == reading.data.shape == (k, k)
    assert int(reading.policy_samples.sum()) == 10 * 12  # every policy transition lands in its clip's row
    seen = reading.policy_samples > 0
    assert torch.isfinite(reading.policy[seen]).all() and torch.isnan(reading.policy[~seen]).all()
    assert torch.isfinite(reading.data).all() and (reading.data > 0).all()  # 2·softplus > 0
    assert f"of {k} clips" in format_reading(reading)
    png = write_reading(reading, tmp_path / "z")
    assert png.stat().st_size > 0 and len((tmp_path / "z" / "z_reading.csv").read_text().splitlines()) == 1 + 2 * k * k


def test_separability_finds_a_shift_and_a_spread_and_nothing_where_there_is_none():
    from unimax.learning.feature_reading import separability

    g = torch.Generator().manual_seed(0)
    a = torch.randn(4000, 3, generator=g)
    shifted, spread, same = a + torch.tensor([2.0, 0.0, 0.0]), 5.0 * torch.randn(4000, 3, generator=g), torch.randn(4000, 3, generator=g)
    # N(0,1) vs N(2,1) in one coordinate: the Bayes accuracy is Phi(1) = 0.841
    assert separability(a, shifted, g) == pytest.approx(0.841, abs=0.025)
    # N(0,1) vs N(0,25) in 3-D: the squares tell them apart (the Bayes rule, a sphere of radius 3.2, is right
    # ~96% of the time); a linear rule only finds the wide class's one-sided tail
    assert separability(a, spread, g) > 0.93 and separability(a, spread, g, squares=False) < 0.7
    assert abs(separability(a, same, g) - 0.5) < 0.04


def test_judge_features_reads_every_part_of_a_runs_frames(builtin_encoder, tmp_path):
    from unimax.envs.observations import discriminator_frame_layout
    from unimax.learning.feature_reading import format_features, read_features, write_features

    UniMaxTrainer(_config(builtin_encoder, tmp_path, "checkpoint_every=1"), quiet=True).train(max_iterations=1)
    rows = read_features(tmp_path, num_envs=16, steps=16, data_samples=400)
    from unimax.character import load_character

    layout = discriminator_frame_layout(load_character("warrior"))
    assert [r.part for r in rows] == [*layout, "all"]
    frame = layout["key"].stop  # the parts fill the frame in order
    assert rows[-1].dims % frame == 0 and all(r.dims == rows[-1].dims // frame * (layout[r.part].stop - layout[r.part].start) for r in rows[:-1])
    assert all(0.0 <= r.accuracy <= 1.0 and r.data_norm >= 0.0 and r.policy_norm >= 0.0 for r in rows)
    assert "held-out accuracy" in format_features(rows)
    png = write_features(rows, tmp_path / "f")
    assert png.stat().st_size > 0 and len((tmp_path / "f" / "features.csv").read_text().splitlines()) == 1 + len(rows)


def test_the_trainer_follows_its_environments_off_the_cpu_for_unimax_only():
    """UniMax's trainer moves its networks and rollouts to the environments' device (MJX on a GPU);
    the baselines' encoders and windows stay on the CPU, so they are refused there by name."""
    from unimax.learning.unimax_trainer import check_trainer_device

    for method in ("unimax", "calm", "case"):
        check_trainer_device(torch.device("cpu"), method)  # MuJoCo, and MJX on the CPU (the tiny tests)
    check_trainer_device(torch.device("cuda", 0), "unimax")
    with pytest.raises(NotImplementedError, match=r"method=calm .* on cuda:0: train it with env.backend=mujoco"):
        check_trainer_device(torch.device("cuda", 0), "calm")
