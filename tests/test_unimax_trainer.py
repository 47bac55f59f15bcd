"""The UniMax trainer on the built-in clips: it runs, it learns something, it resumes exactly."""

from pathlib import Path

import pytest
import torch

from unimax.config import load_config
from unimax.encoder.artifact import EncoderDatasetMismatch
from unimax.learning.checkpoint import load_checkpoint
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


def test_resume_is_exact(builtin_encoder, tmp_path):
    """Four iterations straight == two, checkpoint, a fresh process state, two more."""
    straight = UniMaxTrainer(_config(builtin_encoder, tmp_path / "a"), quiet=True)
    straight.train(max_iterations=4)

    first = UniMaxTrainer(_config(builtin_encoder, tmp_path / "b"), quiet=True)
    first.train(max_iterations=2)
    del first
    torch.manual_seed(12345)  # disturb the global RNG: resume must restore it
    resumed = UniMaxTrainer(_config(builtin_encoder, tmp_path / "b"), quiet=True)
    resumed.load_state_dict(load_checkpoint(tmp_path / "b" / "checkpoint.pt"))
    resumed.train(max_iterations=2)

    assert resumed.iteration == straight.iteration == 4
    for (name, a), (_, b) in zip(straight.policy.state_dict().items(), resumed.policy.state_dict().items()):
        assert torch.equal(a, b), f"policy {name} differs after resume"
    for (name, a), (_, b) in zip(straight.disc.state_dict().items(), resumed.disc.state_dict().items()):
        assert torch.equal(a, b), f"discriminator {name} differs after resume"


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
