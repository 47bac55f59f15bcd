"""The vectorized character environment: actions, observations, histories, starts, terminations."""

from __future__ import annotations

import math

import pytest
import torch

from unimax.config import ConfigError, load_config
from unimax.envs.character_env import CharacterEnv
from unimax.envs.config import CharacterEnvConfig
from unimax.envs.observations import discriminator_observation_from_state, policy_observation
from unimax import rotations as rot

from conftest import HoldZeroTargets


def make(warrior, lib=None, **kw) -> CharacterEnv:
    kw.setdefault("num_envs", 8)
    kw.setdefault("threads", 1)
    if lib is None:
        kw.setdefault("init_mode", "default")
    return CharacterEnv(CharacterEnvConfig(**kw), motion_lib=lib, character=warrior)


def test_config_loads_with_preset_and_overrides():
    cfg = load_config(CharacterEnvConfig, "env_warrior", ["num_envs=16", "init_mode=random", "disc_history=2"])
    assert (cfg.num_envs, cfg.init_mode, cfg.disc_history, cfg.substeps) == (16, "random", 2, 5)
    assert load_config(CharacterEnvConfig).episode_length == 300
    with pytest.raises(ConfigError, match="unknown key"):
        load_config(CharacterEnvConfig, None, ["num_env=3"])
    with pytest.raises(ConfigError, match="must be one of"):
        load_config(CharacterEnvConfig, None, ["init_mode=sometimes"])
    with pytest.raises(ConfigError, match="integer multiple"):
        CharacterEnvConfig(sim_hz=100.0, control_hz=30.0)


def test_reset_and_step_shapes_and_pd_targets(warrior):
    env = make(warrior)
    obs = env.reset()
    assert obs.shape == (8, env.obs_size) == (8, 253) and obs.dtype == torch.float32
    a = torch.linspace(-2, 2, 8 * env.num_actions).reshape(8, -1)
    obs, rew, term, trunc, info = env.step(a)
    offset, scale = (torch.as_tensor(x) for x in warrior.pd_target_offset_scale())
    assert torch.allclose(env.sim._ctrl, offset + scale * a.double().clamp(-1, 1), atol=1e-5)  # actions clamped to [-1, 1]
    assert obs.shape == (8, 253) and rew.shape == (8,) and term.dtype == torch.bool and trunc.dtype == torch.bool
    assert info["disc_obs"].shape == (8, 10, env.disc_obs_size) == (8, 10, 140)
    assert info["final_obs"].shape == obs.shape and torch.isfinite(obs).all()
    with pytest.raises(ValueError, match="actions must have shape"):
        env.step(torch.zeros(3, env.num_actions))


def test_reference_pose_read_back_gives_motionlib_discriminator_observation(warrior, sword_shield_lib):
    """Demonstration and simulation observations agree: set reference states, read them back.

    At the clips' frames MotionLib's body positions are forward kinematics of its joint
    angles, as in the simulator. Between frames MotionLib interpolates body positions
    linearly (as ASE's motion lib does) while the simulator computes them from the
    interpolated joints, so only the key-body part may differ there (by up to a few cm).
    """
    lib = sword_shield_lib
    n = 64
    env = make(warrior, lib, num_envs=n, init_mode="random", disc_history=3)
    g = torch.Generator().manual_seed(0)
    clips = torch.randint(0, lib.num_clips, (n,), generator=g)
    frames = (torch.rand(n, generator=g) * (lib.num_frames[clips] - 1)).floor()
    times = frames.double() / lib.fps[clips]
    env.reset_envs(None, clip_ids=clips, times=times)
    expected = discriminator_observation_from_state(warrior, lib.state(clips, times))
    diff = (env.disc_obs[:, 0] - expected).abs().max().item()
    print(f"\nsim read-back vs MotionLib discriminator observation at clip frames: max |diff| = {diff:.2e} ({n} states)")
    assert diff < 1e-4
    # the history behind an RSI start is the reference motion itself (ASE)
    for k in (1, 2):
        past = discriminator_observation_from_state(warrior, lib.state(clips, times - k / 30.0))
        assert (env.disc_obs[:, k] - past).abs().max() < 1e-5
    # positions and rotations of the policy observation also agree (velocities come from different estimators)
    s = lib.state(clips, times)
    ref = policy_observation(s.body_pos, s.body_rot, s.body_vel, s.body_ang_vel)
    nb = warrior.num_bodies
    pos_rot = slice(0, 1 + 3 * (nb - 1) + 6 * nb)
    assert (env.obs[:, pos_rot] - ref[:, pos_rot]).abs().max() < 1e-4
    assert torch.equal(env.clip_ids, clips) and torch.allclose(env.motion_times, times)

    between = lib.sample_times(clips, generator=g)
    env.reset_envs(None, clip_ids=clips, times=between)
    d = (env.disc_obs[:, 0] - discriminator_observation_from_state(warrior, lib.state(clips, between))).abs()
    keys = 3 * len(warrior.key_body_names)
    print(f"between frames: max |diff| {d[:, :-keys].max():.2e} without key bodies, {d[:, -keys:].max():.2e} on key bodies (interpolation)")
    assert d[:, :-keys].max() < 1e-4


def test_history_is_a_moving_window_and_default_starts_repeat_the_first_frame(warrior):
    env = make(warrior, disc_history=4)
    first = env.disc_obs.clone()
    assert torch.equal(first, first[:, :1].expand_as(first))  # default start: current frame repeated
    frames = [first[:, 0]]
    g = torch.Generator().manual_seed(1)
    for _ in range(5):
        _, _, term, trunc, info = env.step(0.1 * torch.randn(8, env.num_actions, generator=g))
        assert not (term | trunc).any()
        frames.insert(0, info["disc_obs"][:, 0].clone())
        expected = torch.stack((frames + [frames[-1]] * 4)[:4], dim=1)
        assert torch.equal(info["disc_obs"], expected)


def test_fall_terminates_from_the_second_step_and_is_reset(warrior):
    env = make(warrior, num_envs=2)
    lying = rot.quat_from_axis_angle(torch.tensor([[0.0, 1.0, 0.0]]), torch.tensor([math.pi / 2]))  # on its front
    z = torch.zeros(1, 3)
    env.sim.set_state(torch.tensor([1]), torch.tensor([[0.0, 0.0, 0.105]]), lying, z, z, torch.zeros(1, warrior.num_dofs), torch.zeros(1, warrior.num_dofs))
    assert env.sim.state().contact[1].any(), "test setup: the torso touches the floor"
    zero = torch.zeros(2, env.num_actions)
    _, _, term, trunc, _ = env.step(zero)
    assert not term.any(), "the first step of an episode never terminates (ASE)"
    for step in range(2, 31):
        obs, _, term, trunc, info = env.step(zero)
        if term.any():
            break
    assert term.tolist() == [False, True] and not trunc.any(), f"no termination after {step} steps"
    assert env.progress.tolist() == [step, 0]
    assert not torch.equal(info["final_obs"][1], obs[1])  # the terminal observation is kept
    assert torch.equal(info["final_obs"][0], obs[0])
    assert info["final_obs"][1, 0] < 0.3  # root height of the lying character
    # the terminal disc frame is in this step's history; the next step starts from the reset frame
    assert info["disc_obs"][1, 0, 0] < 0.3 and env.disc_obs[1, 0, 0] > 0.8


def test_foot_slip_is_zero_for_planted_feet_and_the_squared_speed_of_sliding_ones(warrior):
    """info["foot_slip"]: mean over the feet of contact · |v_xy|²; standing still ~0; the same pose
    launched sideways at 1.5 m/s: friction stops the soles within the step (the body tips over them),
    so its feet still move, but slowly."""
    env = make(warrior, num_envs=2)
    standing = torch.as_tensor(warrior.standing_qpos(), dtype=torch.float32)
    pos, quat = standing[None, 0:3], rot.wxyz_to_xyzw(standing[None, 3:7])
    dofs = standing[None, 7:]
    hold = HoldZeroTargets(warrior).action  # PD targets 0 rad: the default pose, which stands
    for ids, vel in ((torch.tensor([0]), [0.0, 0.0, 0.0]), (torch.tensor([1]), [0.0, 1.5, 0.0])):
        env.sim.set_state(ids, pos, quat, torch.tensor([vel]), torch.zeros(1, 3), dofs, torch.zeros_like(dofs))
    feet = list(warrior.contact_body_indices)
    _, _, term, _, info = env.step(hold.expand(2, -1))
    frame = env.sim.state()
    assert not term.any() and frame.contact[0, feet].all() and frame.contact[1, feet].any(), "test setup: the characters stand"
    slip = info["foot_slip"]
    assert slip.shape == (2,) and float(slip[0]) < 1e-3, slip
    by_hand = (frame.contact[1, feet].float() * frame.body_vel[1, feet, :2].square().sum(-1)).mean()
    assert float(slip[1]) == pytest.approx(float(by_hand), rel=1e-6) and 10 * float(slip[0]) < float(slip[1]) < 0.1, slip


def test_termination_rules(warrior):
    """'and' (ASE) needs a non-foot contact and a low non-foot body; 'or' either."""
    for rule, expected in (("and", [False, False]), ("or", [True, True])):
        env = make(warrior, num_envs=2, termination_rule=rule, termination_height=1.5)  # everything below 1.5 m counts as low
        zero = torch.zeros(2, env.num_actions)
        env.step(zero)
        _, _, term, _, _ = env.step(zero)
        assert term.tolist() == expected, rule
    env = make(warrior, num_envs=2, early_termination=False, termination_height=1.5, termination_rule="or")
    env.step(torch.zeros(2, env.num_actions))
    assert not env.step(torch.zeros(2, env.num_actions))[2].any()


def test_episode_length_truncates_and_motion_times_advance(warrior, sword_shield_lib):
    env = make(warrior, sword_shield_lib, num_envs=4, episode_length=3, init_mode="start", early_termination=False)
    assert torch.all(env.motion_times == 0) and env.from_reference.all()
    zero = torch.zeros(4, env.num_actions)
    for k in range(1, 3):
        _, _, term, trunc, info = env.step(zero)
        assert not trunc.any()
        assert torch.allclose(env.motion_times, torch.full((4,), k / 30.0, dtype=torch.float64))
    _, _, term, trunc, info = env.step(zero)
    assert trunc.all() and not term.any()
    assert torch.allclose(info["motion_times"], torch.full((4,), 0.1, dtype=torch.float64))
    assert torch.all(env.progress == 0) and torch.all(env.motion_times == 0)


def test_forced_resets_with_chosen_clip_and_time(warrior, sword_shield_lib):
    lib = sword_shield_lib
    env = make(warrior, lib, num_envs=4, init_mode="default")
    assert not env.from_reference.any() and torch.all(env.motion_times == 0)
    assert ((env.clip_ids >= 0) & (env.clip_ids < lib.num_clips)).all()  # default starts are labelled with a clip too
    clip = lib.clip_index("Atk_SlashDown")
    env.reset_envs(torch.tensor([1, 3]), clip_ids=torch.tensor([clip, clip]), times=torch.tensor([0.5, 1.0]))
    assert env.clip_ids[[1, 3]].tolist() == [clip, clip] and env.from_reference.tolist() == [False, True, False, True]
    assert torch.allclose(env.motion_times[[1, 3]], torch.tensor([0.5, 1.0], dtype=torch.float64))
    s = lib.state(torch.tensor([clip]), torch.tensor([1.0], dtype=torch.float64))
    assert torch.allclose(env.sim.state().dof_pos[3], s.dof_pos[0], atol=1e-6)
    env.reset_envs(torch.tensor([2]), clip_ids=torch.tensor([clip]), default_pose=True)
    assert not env.from_reference[2] and env.clip_ids[2] == clip
    with pytest.raises(IndexError):
        env.reset_envs(torch.tensor([0]), clip_ids=torch.tensor([lib.num_clips]))


def test_hybrid_starts_mix_reference_and_default(warrior, sword_shield_lib):
    env = make(warrior, sword_shield_lib, num_envs=200, init_mode="hybrid", hybrid_prob=0.5, disc_history=2)
    frac = env.from_reference.float().mean().item()
    assert 0.35 < frac < 0.65
    assert torch.all(env.motion_times[~env.from_reference] == 0)
    assert (env.motion_times[env.from_reference] > 0).float().mean() > 0.9
    from unimax.motion.builtin_clips import MANIFEST_PATH
    from unimax.motion.manifest import read_manifest

    given_none = make(warrior, None, init_mode="hybrid")  # motion_file "": the built-in clips (unimax.data.sources)
    assert given_none.motion_lib.clip_names == [e.path.stem for e in read_manifest(MANIFEST_PATH)]


def test_blown_up_simulation_terminates_its_episode_only(warrior):
    """A blow-up ends the episode like a fall (terminated, nothing to bootstrap from): its terminal
    observation is the standing fallback pose the backend reset it to, worth a fresh start."""
    env = make(warrior, num_envs=3)
    env.sim.set_state(torch.tensor([2]), dof_vel=torch.full((1, warrior.num_dofs), 1e7))
    obs, _, term, trunc, info = env.step(torch.zeros(3, env.num_actions))
    assert info["sim_failed"].tolist() == [False, False, True]
    assert term.tolist() == [False, False, True] and not trunc.any()
    assert env.sim.num_failures == 1 and torch.isfinite(obs).all()
    obs, _, term, trunc, info = env.step(torch.zeros(3, env.num_actions))
    assert not info["sim_failed"].any() and torch.isfinite(obs).all()


def test_same_seed_same_rollout(warrior, sword_shield_lib):
    outs = []
    for _ in range(2):
        env = make(warrior, sword_shield_lib, num_envs=6, init_mode="hybrid", seed=7)
        g = torch.Generator().manual_seed(3)
        for _ in range(3):
            obs, *_ = env.step(torch.rand(6, env.num_actions, generator=g) * 2 - 1)
        outs.append(obs.clone())
    assert torch.equal(outs[0], outs[1])


def test_compiled_observations_match_eager_through_resets(warrior, sword_shield_lib):
    """compile_observations (the benchmark's setting) changes speed, not numbers: same seed, same actions,
    same observations, discriminator histories and resets as eager code, reference starts included."""
    envs = [make(warrior, sword_shield_lib, num_envs=6, init_mode="hybrid", seed=7, disc_history=3, compile_observations=c) for c in (False, True)]
    g = torch.Generator().manual_seed(3)
    resets = 0
    for _ in range(30):
        a = torch.rand(6, warrior.num_dofs, generator=g) * 2 - 1
        (obs0, _, te0, tr0, info0), (obs1, _, te1, tr1, info1) = (env.step(a) for env in envs)
        assert torch.equal(te0, te1) and torch.equal(tr0, tr1)
        torch.testing.assert_close(obs1, obs0, atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(info1["disc_obs"], info0["disc_obs"], atol=1e-4, rtol=1e-4)
        resets += int((te0 | tr0).sum())
    assert resets > 0 and bool(envs[0].from_reference.any()), "test setup: reference-state resets must happen"


def test_frame_history_ring_buffer():
    from unimax.envs.history import FrameHistory

    h = FrameHistory(num_envs=2, length=3, frame_size=1)
    for k in range(1, 6):  # push frames 1..5: newest first
        h.push(torch.full((2, 1), float(k)))
        assert h.view()[:, : min(k, 3), 0].tolist() == [list(range(k, max(k - 3, 0), -1))] * 2
    assert h.view().untyped_storage().data_ptr() == h._buf.untyped_storage().data_ptr()  # a view, no copy
    h.fill(torch.tensor([1]), torch.tensor([[[9.0], [8.0], [7.0]]]))
    assert h.view()[:, :, 0].tolist() == [[5.0, 4.0, 3.0], [9.0, 8.0, 7.0]]
    h.push(torch.tensor([[6.0], [10.0]]))
    assert h.view()[:, :, 0].tolist() == [[6.0, 5.0, 4.0], [10.0, 9.0, 8.0]]
    h.set_newest(torch.tensor([0]), torch.tensor([[-1.0]]))
    assert h.view()[:, 0, 0].tolist() == [-1.0, 10.0]
