"""PD control sanity on the warrior: standing, tracking with a pinned root, holding crouched poses.

Run with ``-s`` to see the numbers (they are also the issue-3 report's numbers).
"""

from __future__ import annotations

import pytest
import torch

from unimax.character.kinematics import local_rotations_from_dofs
from unimax import rotations as rot
from unimax.motion.manifest import load_motion_file
from unimax.motion.motion_lib import MotionLib
from unimax.sim.mujoco_backend import MujocoBatchSim

SIM_HZ, CONTROL_HZ = 120.0, 30.0
SUBSTEPS = int(SIM_HZ / CONTROL_HZ)


def standing_state(character, n: int):
    q = torch.as_tensor(character.standing_qpos(), dtype=torch.float32)
    z3 = torch.zeros(n, 3)
    return dict(
        root_pos=q[0:3].expand(n, 3),
        root_rot=rot.wxyz_to_xyzw(q[3:7]).expand(n, 4),
        root_vel=z3,
        root_ang_vel=z3,
        dof_pos=q[7:].expand(n, character.num_dofs),
        dof_vel=torch.zeros(n, character.num_dofs),
    )


def lib_of(sword_shield_dir, character, names):
    clips = [load_motion_file(sword_shield_dir / f"RL_Avatar_{n}_Motion.npy") for n in names]
    return MotionLib(clips, character)


def test_default_pose_with_zero_targets_stands_for_five_seconds(warrior):
    sim = MujocoBatchSim(warrior, 2, threads=1, sim_hz=SIM_HZ)
    sim.set_state(None, **standing_state(warrior, 2))
    z0 = sim.state().root_pos[:, 2].clone()
    sim.set_pd_targets(torch.zeros(2, warrior.num_dofs))
    heights = []
    for _ in range(int(5 * CONTROL_HZ)):
        sim.step(SUBSTEPS)
        heights.append(sim.state().root_pos[:, 2].clone())
    dev = (torch.stack(heights) - z0).abs().max().item()
    print(f"\nstanding 5 s: max root height change {dev * 100:.2f} cm")
    assert dev < 0.02


def track_pinned(sim, lib, clip: int, seconds: float | None = None):
    """Root set to the reference every substep; PD target = reference joints one control step ahead.

    Returns per-joint geodesic errors (frames, joints) in degrees at the control steps.
    """
    ch = sim.character
    ids = torch.tensor([0])
    duration = float(lib.durations[clip]) if seconds is None else min(seconds, float(lib.durations[clip]))
    steps = int(duration * CONTROL_HZ) - 1
    clip_t = torch.tensor([clip])
    s = lib.state(clip_t, torch.zeros(1, dtype=torch.float64))
    sim.set_state(ids, s.root_pos, s.root_rot, s.root_vel, s.root_ang_vel, s.dof_pos, s.dof_vel)
    joint_bodies = [j.body_index for j in ch.joints]
    errors = []
    dt = 1.0 / SIM_HZ
    for k in range(steps):
        t_next = torch.tensor([(k + 1) / CONTROL_HZ], dtype=torch.float64)
        sim.set_pd_targets(lib.state(clip_t, t_next).dof_pos)
        for j in range(SUBSTEPS):
            r = lib.state(clip_t, torch.tensor([k / CONTROL_HZ + j * dt], dtype=torch.float64))
            sim.set_state(ids, root_pos=r.root_pos, root_rot=r.root_rot, root_vel=r.root_vel, root_ang_vel=r.root_ang_vel)
            sim.step(1)
        ref = lib.state(clip_t, t_next)
        q_sim = local_rotations_from_dofs(ch, sim.state().dof_pos)[:, joint_bodies]
        q_ref = local_rotations_from_dofs(ch, ref.dof_pos)[:, joint_bodies]
        errors.append(torch.rad2deg(rot.quat_angle_between(q_sim, q_ref))[0])
    return torch.stack(errors)


@pytest.mark.slow
def test_pinned_root_tracks_sword_shield_clips(sword_shield_dir, warrior):
    names = ["Atk_SlashDown", "Atk_SlashRight", "Atk_2xCombo01", "RunForward", "Shield_BlockUp"]
    lib = lib_of(sword_shield_dir, warrior, names)
    sim = MujocoBatchSim(warrior, 1, threads=1, sim_hz=SIM_HZ)
    print()
    means = {}
    for i, name in enumerate(names):
        err = track_pinned(sim, lib, i, seconds=3.0)
        means[name] = err.mean().item()
        print(f"pinned-root tracking {name:16s}: mean {err.mean():5.2f} deg, max {err.max():6.2f} deg over {err.shape[0]} steps x {err.shape[1]} joints")
    assert means["Atk_SlashDown"] < 10.0 and means["Atk_SlashRight"] < 10.0
    assert max(means.values()) < 15.0


def test_crouched_idle_frames_holding_their_pose(sword_shield_dir, warrior):
    """Information: how long a crouched idle frame stays up with PD targets at its own joints."""
    lib = lib_of(sword_shield_dir, warrior, ["Idle_Battle", "Idle_Ready", "Idle_Alert", "Shield_BlockCrouch"])
    n = lib.num_clips
    s = lib.state(torch.arange(n), torch.zeros(n, dtype=torch.float64))
    sim = MujocoBatchSim(warrior, n, threads=1, sim_hz=SIM_HZ)
    zero = torch.zeros(n, 3)
    sim.set_state(None, s.root_pos, s.root_rot, zero, zero, s.dof_pos, torch.zeros_like(s.dof_vel))
    sim.set_pd_targets(s.dof_pos)
    z0 = s.root_pos[:, 2]
    up_for = torch.full((n,), 5.0)
    for k in range(int(5 * CONTROL_HZ)):
        sim.step(SUBSTEPS)
        fell = (sim.state().root_pos[:, 2] < z0 - 0.25) & (up_for == 5.0)
        up_for[fell] = (k + 1) / CONTROL_HZ
    print()
    for name, t, z in zip(lib.clip_names, up_for.tolist(), z0.tolist()):
        print(f"holding frame 0 of {name:40s} (root {z:.2f} m): stays up {t:.2f} s" + (" (all 5 s)" if t >= 5.0 else ""))
    # regression bound, not a goal: none collapses at once
    assert (up_for > 0.3).all()


def _held_beyond_upper_limit(model, character, joint: str, seconds: float = 1.0) -> float:
    """Degrees beyond its upper range limit at which ``joint`` comes to rest with its PD target at the action maximum (root pinned in the air)."""
    import math

    import mujoco
    import numpy as np

    offset, scale = (np.asarray(x) for x in character.pd_target_offset_scale())
    i = character.dof_names.index(joint)
    q0 = np.asarray(character.standing_qpos(), dtype=np.float64)
    q0[2] += 0.5
    d = mujoco.MjData(model)
    d.qpos[:] = q0
    d.ctrl[:] = q0[7:]
    d.ctrl[i] = offset[i] + scale[i]
    for _ in range(int(seconds / model.opt.timestep)):
        d.qpos[:7], d.qvel[:6] = q0[:7], 0.0
        mujoco.mj_step(model, d)
    return math.degrees(d.qpos[7 + i] - character.dof_upper[i])


@pytest.mark.parametrize("joint", ["left_hip_z", "right_ankle_x"])
def test_hard_joint_limits_stop_a_saturated_servo_at_the_range(warrior, joint):
    # MuJoCo's default (soft) limits let the hip's servo (kp 500, 200 N m) push ~7 deg through the
    # range, as the soft constraint's impedance (0.9-0.95) only resists part of the force; the hard
    # setting (time constant 2 timesteps, impedance 0.99-0.999) stops it at the range
    from unimax.sim.model import build_sim_model

    soft = _held_beyond_upper_limit(build_sim_model(warrior, 150.0), warrior, joint)
    hard = _held_beyond_upper_limit(build_sim_model(warrior, 150.0, joint_limits="hard"), warrior, joint)
    assert soft > 4.0 and abs(hard) < 0.5, (soft, hard)


def test_the_default_pose_stands_under_hard_joint_limits(warrior):
    sim = MujocoBatchSim(warrior, 2, threads=1, sim_hz=150.0, joint_limits="hard")
    sim.set_state(None, **standing_state(warrior, 2))
    z0 = sim.state().root_pos[:, 2].clone()
    sim.set_pd_targets(torch.zeros(2, warrior.num_dofs))
    for _ in range(int(5 * CONTROL_HZ)):
        sim.step(5)
    assert (sim.state().root_pos[:, 2] - z0).abs().max().item() < 0.02


def test_joint_limits_are_refused_by_name():
    from unimax.character import load_character
    from unimax.sim.model import build_sim_model

    from unimax.config import ConfigError
    from unimax.envs.config import CharacterEnvConfig

    with pytest.raises(ValueError, match="joint_limits"):
        build_sim_model(load_character("warrior"), 150.0, joint_limits="rigid")
    with pytest.raises(ConfigError, match="env.joint_limits"):
        CharacterEnvConfig(joint_limits="rigid")
