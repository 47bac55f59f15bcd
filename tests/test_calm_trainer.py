"""The CALM baseline trained by the shared trainer (method=calm) on the built-in clips: it runs
without a stage-1 encoder, resumes exactly, trains E as CALM does, and `unimax eval` reads it."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import pytest
import torch

from unimax.config import load_config
from unimax.learning.checkpoint import load_checkpoint
from unimax.learning.unimax_config import UniMaxConfig
from unimax.learning.unimax_trainer import BUILTIN_MANIFEST, UniMaxTrainer

from test_unimax_trainer import TINY  # the shared tiny trainer sizes

CALM = [
    "method=calm",
    "encoder=",
    "calm.encoder_hidden=[16]",
    "calm.latent_dim=8",
    "calm.regularization_batch=8",
    "calm.disc_windows=4",
    "calm.latent_steps_min=2",  # several redraws inside an 8-step rollout
    "calm.latent_steps_max=6",
]


def _config(out: Path, *extra: str) -> UniMaxConfig:
    return load_config(UniMaxConfig, "cpu-small", [f"out={out}", *TINY, *CALM, *extra])


def test_two_iterations_without_a_stage1_encoder(tmp_path):
    trainer = UniMaxTrainer(_config(tmp_path, "checkpoint_every=1", "snapshot_every=2"), quiet=True)
    assert trainer.artifact is None and trainer.skills is None
    last = trainer.train(max_iterations=2)
    for key in ("style_reward", "ppo/policy_loss", "ppo/calm_alignment", "ppo/calm_uniformity", "ppo/latent_grad_norm", "disc/total", "disc/acc_positive"):
        assert torch.isfinite(torch.tensor(last[key])), key
    assert last["disc/bce_mismatch"] == 0.0  # CALM has no mismatched negatives
    assert trainer.samples == 2 * 8 * 8
    # every z is a unit encoding; CALM conditions on no center
    assert torch.allclose(trainer.z.norm(dim=1), torch.ones(8), atol=1e-5) and not bool(trainer.use_center.any())
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    assert state["config"]["method"] == "calm" and set(state["calm"]) >= {"encoder", "optimizer", "schedule_left", "window_clips", "window_ends"}
    assert state["centers"].shape == (5, 8) and torch.allclose(state["centers"].norm(dim=1), torch.ones(5), atol=1e-5)
    snap = load_checkpoint(tmp_path / "snapshots" / "iter_000002.pt")
    assert set(snap["calm"]) == {"encoder"} and "disc" not in snap


def test_latents_are_redrawn_on_the_schedule_and_at_resets(tmp_path):
    trainer = UniMaxTrainer(_config(tmp_path), quiet=True)
    trainer.collect()
    rows = trainer.buffer.extras["calm_window"].squeeze(-1).long()  # (T, N) row of each step's window
    assert int(rows.max()) >= 8  # new windows were drawn during the rollout (timers of 2-5 steps)
    changed = rows[1:] != rows[:-1]
    latents_changed = (trainer.buffer.latents[1:] != trainer.buffer.latents[:-1]).any(-1)
    assert torch.equal(changed, latents_changed)  # z changes exactly when the window does


def test_the_encoder_follows_the_policys_rate_late_rate_included(tmp_path):
    """CALM trains E at its own rate scaled as the policy's: ×1 at 64 samples, ×0.25 from 100 on."""
    cfg = _config(tmp_path, "ppo.learning_rate=0.001", "calm.learning_rate=0.0004", "ppo.late_learning_rate=0.00025", "ppo.late_after_samples=100")
    trainer = UniMaxTrainer(cfg, quiet=True)
    trainer.iterate()
    assert trainer.source.optimizer.param_groups[0]["lr"] == pytest.approx(4e-4)
    trainer.iterate()
    assert trainer.source.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)


def test_resume_is_exact(tmp_path):
    """Four iterations straight == two, checkpoint, a fresh process state, two more (policy, D and E).

    (Two trainers, not three: the straight run's checkpoint after two iterations is the resume's.)"""
    straight = UniMaxTrainer(_config(tmp_path / "a"), quiet=True)
    straight.train(max_iterations=2)
    (tmp_path / "b").mkdir()
    shutil.copy(tmp_path / "a" / "checkpoint.pt", tmp_path / "b" / "checkpoint.pt")
    straight.train(max_iterations=2)

    torch.manual_seed(12345)  # disturb the global RNG: resume must restore it
    resumed = UniMaxTrainer(_config(tmp_path / "b"), quiet=True)
    resumed.load_state_dict(load_checkpoint(tmp_path / "b" / "checkpoint.pt"))
    resumed.train(max_iterations=2)

    assert resumed.iteration == straight.iteration == 4
    for label, a_mod, b_mod in (
        ("policy", straight.policy, resumed.policy), ("discriminator", straight.disc, resumed.disc), ("encoder", straight.source.encoder, resumed.source.encoder),
    ):
        for (name, a), (_, b) in zip(a_mod.state_dict().items(), b_mod.state_dict().items()):
            assert torch.equal(a, b), f"{label} {name} differs after resume"
    assert torch.equal(straight.z, resumed.z)
    for a, b in zip(straight.source.optimizer.state_dict()["state"].values(), resumed.source.optimizer.state_dict()["state"].values()):
        assert torch.equal(a["exp_avg"], b["exp_avg"])


def test_encoder_is_trained_by_the_policy_loss_and_the_regularizer_not_by_D(tmp_path):
    """As NVlabs/CALM calc_gradients: z re-encoded with gradient for actor and critic, plus the
    regularizer; the discriminator's positives are encoded under no_grad."""
    from unimax.learning.discriminator import discriminator_loss

    trainer = UniMaxTrainer(_config(tmp_path), quiet=True)
    trainer.collect()
    trainer.compute_rewards()
    with torch.no_grad():
        last = trainer.policy.value(trainer._policy_input(trainer.env.obs, trainer.env.motion_times, trainer.env.clip_ids, trainer.use_center, update=False), trainer.z)
    trainer.buffer.compute_returns(last, 0.99, 0.95)
    enc = trainer.source.encoder
    rollout_encoder = copy.deepcopy(enc)
    model = trainer.source.latent_model(trainer.generator, trainer.policy)  # folds the rollout's windows into E's normalizer

    def grad_norm() -> float:
        return float(sum(p.grad.abs().sum() for p in enc.parameters() if p.grad is not None))

    # the policy's loss through z
    mb = next(trainer.buffer.mini_batches(2, trainer.generator))
    z = model.latents(mb)
    rows = mb.extras["calm_window"].squeeze(1).long()
    with torch.no_grad():  # each transition's row of the table is the window its stored z was encoded from
        assert torch.allclose(rollout_encoder(model.table[rows]), mb.latents, atol=1e-5)
        assert torch.allclose(z, enc(model.table[rows]), atol=1e-6)
    enc.zero_grad(set_to_none=True)
    ev = trainer.policy.evaluate(mb.obs, mb.actions, z)
    (ev.log_probs.mean() + ev.values.mean()).backward()
    assert grad_norm() > 0

    # the regularizer
    enc.zero_grad(set_to_none=True)
    reg, stats = model.loss()
    reg.backward()
    assert grad_norm() > 0 and {"calm_alignment", "calm_uniformity"} <= set(stats)

    # the discriminator's loss does not reach E
    enc.zero_grad(set_to_none=True)
    pos, z_pos, mis, z_mis = trainer.source.disc_examples(16, trainer.generator)
    assert mis is None and not z_pos.requires_grad
    obs = trainer.buffer.extras["disc_obs"].reshape(-1, pos.shape[1])[:16]
    discriminator_loss(trainer.disc, pos, z_pos, None, None, obs, trainer.buffer.latents.reshape(-1, z_pos.shape[1])[:16]).total.backward()
    assert grad_norm() == 0

    # one PPO update moves E
    before = [p.detach().clone() for p in enc.parameters()]
    trainer.ppo.update(trainer.buffer, generator=trainer.generator, latent_model=model)
    assert any(not torch.equal(a, p) for a, p in zip(before, enc.parameters()))


def test_eval_reads_a_calm_checkpoint_and_says_what_does_not_apply(tmp_path):
    from unimax.eval.config import EvalConfig
    from unimax.eval.loading import load_motions, load_skill_space, load_subject
    from unimax.eval.report import evaluate
    from unimax.learning.pack import pack_model

    run = tmp_path / "run"
    trainer = UniMaxTrainer(_config(run), quiet=True)
    trainer.train(max_iterations=1)
    model = pack_model(run, tmp_path / "model")
    assert sorted(p.name for p in model.parent.iterdir()) == ["checkpoint.pt"]  # CALM's encoder lives in the checkpoint

    cfg = load_config(EvalConfig, None, [
        f"motions={BUILTIN_MANIFEST}", "sim_threads=1", "coverage.num_rollouts=4", "coverage.steps=20", "score.sensitivity_factors=[]",
        "controllability.steps=70", "controllability.window_stride=10", "uniformity.samples_per_center=10", "uniformity.repeats=1",
    ])
    lib = load_motions(cfg)
    space = load_skill_space(cfg, lib, [str(model.parent)])
    assert space.latents is not None and space.method == "calm"
    subject = load_subject(str(model.parent), lib, space, cfg)
    assert "CALM" in subject.description
    metrics = evaluate([subject], lib, space, cfg, ["coverage", "controllability", "uniformity"], tmp_path / "eval", log=lambda line: None)
    m = metrics["subjects"][subject.name]
    for source in ("sphere", "clip_features"):
        assert 0.0 <= m["coverage"]["sources"][source]["coverage"] <= 1.0, source
    ctrl = m["controllability"]
    assert 0.0 <= ctrl["balanced_accuracy"] <= 1.0 and "E(a random window of clip i)" in ctrl["skill_embeddings"] and "nearest" in ctrl["judge"]
    assert "CALM" in metrics["uniformity"]["skipped"]

    with pytest.raises(ValueError, match="one CALM checkpoint"):
        load_skill_space(cfg, lib, [str(model.parent), str(run)])
