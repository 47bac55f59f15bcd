"""The imitation reward for center-conditioned environments (unimax.learning.tracking)."""

from __future__ import annotations

import math

import pytest
import torch

from unimax.envs.character_env import CharacterEnv
from unimax.envs.config import CharacterEnvConfig
from unimax.envs.observations import discriminator_frame_layout
from unimax.learning.tracking import TERMS, TrackingReward, TravelWindow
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


def _oscillating(steps: int, period: int, phase: float) -> torch.Tensor:
    """(steps, 1, 3) forward speed 1 + sin, sideways 0, yaw rate sin: a gait cycle of ``period`` steps."""
    k = torch.arange(steps, dtype=torch.float32)
    wave = torch.sin(2.0 * math.pi * k / period + phase)
    return torch.stack([1.0 + wave, torch.zeros(steps), wave], dim=-1)[:, None]


def test_travel_window_pays_a_gait_out_of_phase_that_travels_like_the_clip():
    """Antiphase oscillations with equal means: ~0 frame by frame, exactly 1 at each whole cycle of the running mean."""
    sim, ref = _oscillating(30, 10, 0.0), _oscillating(30, 10, math.pi)
    paid, dones = torch.ones(30, 1, dtype=torch.bool), torch.zeros(30, 1, dtype=torch.bool)
    r = TravelWindow(1, window=1.0, control_dt=1.0 / 30.0)(sim, ref, paid, dones, scale=1.0)
    for cycle_end in (9, 19, 29):  # the mean of whole cycles: (1, 0, 0) for both
        assert float(r[cycle_end, 0]) == pytest.approx(1.0, abs=1e-5)
    frame_by_frame = torch.exp(-(sim - ref).square().sum(-1))
    assert float(frame_by_frame.mean()) < 0.3 < float(r.mean())


def test_travel_window_constant_error_resets_at_episode_ends_and_carries_across_rollouts():
    """A constant 1 m/s error pays exp(−scale); an episode end starts the mean afresh; two rollouts = one."""
    sim = torch.tensor([1.0, 0.0, 0.0]).expand(10, 2, 3).clone()
    ref = torch.tensor([2.0, 0.0, 0.0]).expand(10, 2, 3).clone()
    sim[5:, 1] = ref[5:, 1]  # env 1 is reset after step 4 and tracks exactly from then on
    paid = torch.ones(10, 2, dtype=torch.bool)
    dones = torch.zeros(10, 2, dtype=torch.bool)
    dones[4, 1] = True
    whole = TravelWindow(2, 0.5, 1.0 / 30.0)(sim, ref, paid, dones, scale=0.5)
    assert whole[:, 0].tolist() == pytest.approx([math.exp(-0.5)] * 10)
    assert whole[5:, 1].tolist() == pytest.approx([1.0] * 5)  # nothing of the old episode's error is left
    split = TravelWindow(2, 0.5, 1.0 / 30.0)
    halves = torch.cat([split(sim[:5], ref[:5], paid[:5], dones[:5], 0.5), split(sim[5:], ref[5:], paid[5:], dones[5:], 0.5)])
    torch.testing.assert_close(halves, whole)


def test_travel_window_pays_nothing_unpaid_and_becomes_a_moving_average():
    """Unpaid steps pay 0 and restart the mean; after the window the mean is an EMA with rate dt/window."""
    window = TravelWindow(1, window=2.0 / 30.0, control_dt=1.0 / 30.0)  # rate 1/2 once two steps are in
    sim = torch.tensor([[0.0, 0, 0], [4.0, 0, 0], [2.0, 0, 0], [8.0, 0, 0], [0.0, 0, 0]])[:, None]
    ref = torch.zeros(5, 1, 3)
    paid = torch.tensor([False, True, True, True, True])[:, None]
    r = window(sim, ref, paid, torch.zeros(5, 1, dtype=torch.bool), scale=0.01)
    means = [4.0, 3.0, 5.5, 2.75]  # 4; (4+2)/2; 3 + (8-3)/2; 5.5 + (0-5.5)/2
    assert r[:, 0].tolist() == pytest.approx([0.0] + [math.exp(-0.01 * m * m) for m in means])


def test_trainer_pays_the_windowed_travel_reward(builtin_encoder, tmp_path):  # noqa: F811
    """disc.travel_window > 0: the buffer holds style + w · the running-mean r_travel of the rollout's own frames."""
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, "disc.travel_weight=0.7", "disc.travel_window=0.5"), quiet=True)
    trainer.collect()
    style = trainer.compute_rewards()
    x, t, n = trainer.buffer.extras, trainer.buffer.num_steps, trainer.buffer.num_envs
    clips, times, on_center = torch.stack(trainer._step_clips).flatten(), x["motion_time"].flatten().double(), x["on_center"].flatten() > 0.5
    sim, ref = trainer.tracking.travel_velocities(x["frame"].flatten(0, 1), clips, times)
    paid = trainer.tracking.paid(clips, times, on_center).reshape(t, n)
    expected = TravelWindow(n, 0.5, trainer.env.dt)(sim.reshape(t, n, 3), ref.reshape(t, n, 3), paid, trainer.buffer.dones > 0.5, 1.0)
    torch.testing.assert_close(trainer.buffer.rewards, style + 0.7 * expected)
    assert bool(paid.any()) and 0.0 < trainer.source_stats["travel_reward"] <= 1.0


def test_mean_travel_of_straight_clips_is_their_root_displacement_over_time(sword_shield_dir, warrior, tmp_path):
    """Against the raw root translation: a clip that does not turn travels, in its heading frame, at its net
    displacement over its duration (the mean of the discriminator frames' velocities, every control step)."""
    import numpy as np

    names = ["RunForward", "RunLeft", "RunRight", "WalkForward01"]
    manifest = tmp_path / "straight.yaml"
    manifest.write_text("motions:\n" + "".join(f"- file: {sword_shield_dir / f'RL_Avatar_{n}_Motion.npy'}\n" for n in names))
    lib = MotionLib.from_path(manifest, warrior)
    mean = TrackingReward(lib, warrior).mean_travel(1.0 / 30.0)
    assert mean.shape == (4, 3)
    for i, clip in enumerate(lib.clips):
        root = np.asarray(clip.root_translation)
        net_speed = float(np.linalg.norm(root[-1, :2] - root[0, :2])) / float(lib.durations[i])
        assert net_speed > 0.5, clip.name  # they do travel
        assert float(mean[i, :2].norm()) == pytest.approx(net_speed, rel=0.05), clip.name
        assert abs(float(mean[i, 2])) < 0.05, clip.name  # and do not turn


def test_travel_vmf_pays_the_vmf_environments_against_their_clips_mean_travel(builtin_encoder, tmp_path):  # noqa: F811
    """disc.travel_vmf: center-conditioned steps as before (the clip's frame, inside the clip), and every
    vMF-conditioned step too, against its clip's mean travel."""
    extra = ("disc.travel_weight=0.7", "disc.travel_window=0.5", "disc.travel_vmf=true")
    trainer = UniMaxTrainer(_config(builtin_encoder, tmp_path, *extra), quiet=True)
    torch.testing.assert_close(trainer.clip_travel, trainer.tracking.mean_travel(trainer.env.dt))
    trainer.collect()
    style = trainer.compute_rewards()
    x, t, n = trainer.buffer.extras, trainer.buffer.num_steps, trainer.buffer.num_envs
    clips, times, on_center = torch.stack(trainer._step_clips).flatten(), x["motion_time"].flatten().double(), x["on_center"].flatten() > 0.5
    sim, ref = trainer.tracking.travel_velocities(x["frame"].flatten(0, 1), clips, times)
    ref = torch.where(on_center[:, None], ref, trainer.clip_travel[clips])
    paid = (trainer.tracking.paid(clips, times, on_center) | ~on_center).reshape(t, n)
    assert bool((~on_center).any()) and bool(paid.reshape(-1)[~on_center].all())
    expected = TravelWindow(n, 0.5, trainer.env.dt)(sim.reshape(t, n, 3), ref.reshape(t, n, 3), paid, trainer.buffer.dones > 0.5, 1.0)
    torch.testing.assert_close(trainer.buffer.rewards, style + 0.7 * expected)


def test_travel_vmf_needs_a_windowed_travel_term(tmp_path):
    from unimax.config import ConfigError, load_config
    from unimax.learning.unimax_config import UniMaxConfig

    with pytest.raises(ConfigError, match="disc.travel_vmf"):
        load_config(UniMaxConfig, "cpu-ss12", ["disc.travel_vmf=true", "disc.travel_weight=1.0", f"out={tmp_path}"])
