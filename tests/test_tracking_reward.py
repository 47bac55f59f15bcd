"""The imitation reward for center-conditioned environments (unimax.learning.tracking)."""

from __future__ import annotations

import math

import pytest
import torch

from unimax.envs.character_env import CharacterEnv
from unimax.envs.config import CharacterEnvConfig
from unimax.envs.observations import discriminator_frame_layout
from unimax.learning.tracking import TERMS, TrackingReward
from unimax.learning.unimax_trainer import BUILTIN_MANIFEST, UniMaxTrainer
from unimax.motion.motion_lib import MotionLib

from test_unimax_trainer import _config, builtin_encoder  # noqa: F401 (fixture)


@pytest.fixture(scope="module")
def builtin_lib(warrior) -> MotionLib:
    return MotionLib.from_path(BUILTIN_MANIFEST, warrior)


def test_a_simulated_reference_start_earns_the_full_reward(warrior, builtin_lib):
    """MuJoCo put in the clip's state at a frame reads back the clip's frame: error ~0, reward ~1."""
    lib = builtin_lib
    n = 16
    env = CharacterEnv(CharacterEnvConfig(num_envs=n, threads=1, init_mode="random"), motion_lib=lib, character=warrior)
    g = torch.Generator().manual_seed(0)
    clips = torch.randint(0, lib.num_clips, (n,), generator=g)
    times = (torch.rand(n, generator=g) * (lib.num_frames[clips] - 1)).floor().double() / lib.fps[clips]
    env.reset_envs(None, clip_ids=clips, times=times)
    track = TrackingReward(lib, warrior)
    terms = track.terms(env.disc_obs[:, 0], clips, times)
    assert min(float(t.min()) for t in terms.values()) > 1.0 - 1e-4
    r = track(env.disc_obs[:, 0], clips, times, torch.ones(n, dtype=torch.bool))
    assert float(r.min()) > 1.0 - 1e-4
    # the frame of another clip at the same time earns less
    other = (clips + 1) % lib.num_clips
    assert float(track(env.disc_obs[:, 0], other, times, torch.ones(n, dtype=torch.bool)).max()) < 0.99


def test_reward_is_deepmimics_weighted_sum_of_exponentials(warrior, builtin_lib):
    """Offsets of known size in each part of the frame give DeepMimic's terms by hand."""
    lib = builtin_lib
    track = TrackingReward(lib, warrior, sharpness=0.5)
    assert sum(w for w, _ in TERMS.values()) == pytest.approx(1.0)
    parts = discriminator_frame_layout(warrior)
    assert parts["key"].stop == 140 and parts["joints"].stop - parts["joints"].start == 6 * 13
    clips = torch.tensor([0, 1])
    times = torch.tensor([0.5, 1.0], dtype=torch.float64)
    ref = track.reference(clips, times)
    moved = ref.clone()
    moved[:, parts["key"]] += 0.1  # 18 coordinates 0.1 m off: e_key = 0.18
    moved[:, parts["dof_vel"]] += 1.0  # 31 joint velocities 1 rad/s off: e_vel = 31
    moved[:, parts["height"]] += 0.2  # e_root = 0.04
    moved[1, parts["joints"]] += 0.1  # second row only: e_pose = 0.5 · 78 · 0.01 = 0.39
    r = track(moved, clips, times, torch.ones(2, dtype=torch.bool))
    k = 0.5
    common = 0.10 * math.exp(-k * 0.1 * 31) + 0.15 * math.exp(-k * 40 * 0.18) + 0.10 * math.exp(-k * 10 * 0.04)
    expected = torch.tensor([0.65 + common, 0.65 * math.exp(-k * 2 * 0.39) + common])
    torch.testing.assert_close(r, expected.float(), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="frames must be"):
        track(moved[:, :-1], clips, times, torch.ones(2, dtype=torch.bool))


def test_paid_only_on_center_and_inside_the_clip(warrior, builtin_lib):
    lib = builtin_lib
    track = TrackingReward(lib, warrior)
    clips = torch.tensor([0, 0, 0])
    end = float(lib.durations[0])
    times = torch.tensor([end, end, end + 0.1], dtype=torch.float64)
    frames = track.reference(clips, times)  # the clip's last frame: a perfect match everywhere
    r = track(frames, clips, times, torch.tensor([True, False, True]))
    torch.testing.assert_close(r, torch.tensor([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="sharpness"):
        TrackingReward(lib, warrior, sharpness=0.0)


def test_trainer_adds_the_weighted_tracking_reward(builtin_encoder, tmp_path):  # noqa: F811
    """The buffer holds style + w · r_track, r_track from the rollout's own frames, clips, times and conditioning."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "disc.tracking_weight=0.5", "disc.tracking_sharpness=2.0"), quiet=True)
    trainer.collect()
    style = trainer.compute_rewards()
    x = trainer.buffer.extras
    clips = torch.stack(trainer._step_clips)
    expected = trainer.tracking(x["frame"].flatten(0, 1), clips.flatten(), x["motion_time"].flatten().double(), x["on_center"].flatten() > 0.5)
    torch.testing.assert_close(trainer.buffer.rewards, style + 0.5 * expected.reshape(style.shape))
    paid = expected > 0
    assert paid.any(), "cpu-small conditions half of the environments on a center"
    assert not bool((expected[x["on_center"].flatten() < 0.5] != 0).any())
    assert trainer.source_stats["tracking_paid"] == pytest.approx(float(paid.float().mean()))
    # the last step's frames are the environment's current newest frames
    kept = trainer.buffer.dones[-1] == 0
    torch.testing.assert_close(x["frame"][-1][kept], trainer.env.disc_obs[kept, 0])


@pytest.mark.parametrize("key", ["tracking_weight", "travel_weight"])
def test_tracking_needs_unimax(tmp_path, key):
    from unimax.config import ConfigError, load_config
    from unimax.learning.unimax_config import UniMaxConfig

    with pytest.raises(ConfigError, match=f"{key} needs method=unimax"):
        load_config(UniMaxConfig, "cpu-ss12-calm", [f"disc.{key}=1.0", f"out={tmp_path}"])


def test_trainer_adds_the_weighted_travel_reward_alone(builtin_encoder, tmp_path):  # noqa: F811
    """With only disc.travel_weight on, the buffer holds style + w · r_travel, and no tracking term."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "disc.travel_weight=0.7", "disc.travel_scale=0.5"), quiet=True)
    trainer.collect()
    style = trainer.compute_rewards()
    x = trainer.buffer.extras
    clips = torch.stack(trainer._step_clips).flatten()
    expected = trainer.tracking.travel(x["frame"].flatten(0, 1), clips, x["motion_time"].flatten().double(), x["on_center"].flatten() > 0.5, 0.5)
    torch.testing.assert_close(trainer.buffer.rewards, style + 0.7 * expected.reshape(style.shape))
    assert "travel_reward" in trainer.source_stats and "tracking_reward" not in trainer.source_stats


def test_travel_reward_reads_ground_velocity_and_yaw_rate_only(warrior, builtin_lib):
    """r_travel = exp(-scale·(|Δv_xy|² + Δω_z²)) by hand; vertical velocity and roll/pitch rates do not count."""
    track = TrackingReward(builtin_lib, warrior)
    parts = discriminator_frame_layout(warrior)
    clips = torch.tensor([0, 1, 2])
    times = torch.tensor([0.5, 0.5, 0.5], dtype=torch.float64)
    ref = track.reference(clips, times)
    moved = ref.clone()
    vel, ang = parts["root_vel"].start, parts["root_ang_vel"].start
    moved[0, vel] += 0.5  # 0.5 m/s ahead
    moved[0, ang + 2] += 0.3  # 0.3 rad/s of yaw: error 0.25 + 0.09
    moved[1, vel + 2] += 1.0  # vertical velocity and roll rate: not travel
    moved[1, ang] += 1.0
    moved[2, vel + 1] += 1.0  # 1 m/s sideways, but not center-conditioned: unpaid
    on_center = torch.tensor([True, True, False])
    r = track.travel(moved, clips, times, on_center, scale=2.0)
    assert r.tolist() == pytest.approx([math.exp(-2.0 * 0.34), 1.0, 0.0], abs=1e-5)
    late = track.travel(ref, clips, times + 100.0, torch.ones(3, dtype=torch.bool), scale=2.0)
    assert late.tolist() == [0.0, 0.0, 0.0]  # after the clip's end the progress encoding is void: unpaid
