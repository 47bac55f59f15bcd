"""MotionLib against independent references: MuJoCo kinematics, the files' own velocities."""

import math

import mujoco
import numpy as np
import pytest
import torch

from unimax.character.kinematics import dofs_from_local_rotations, forward_kinematics, local_rotations_from_dofs
from unimax import rotations as rot
from unimax.motion.check import check_clip, mujoco_body_positions, qpos_trajectory
from unimax.motion.clip import MotionClip
from unimax.motion.motion_lib import MotionLib, gaussian_smooth


def test_fk_matches_mujoco(warrior):
    g = torch.Generator().manual_seed(0)
    n = 16
    lo, hi = torch.tensor(warrior.dof_lower), torch.tensor(warrior.dof_upper)
    dof = lo + (hi - lo) * torch.rand(n, warrior.num_dofs, generator=g, dtype=torch.float64)
    root_pos = torch.randn(n, 3, generator=g, dtype=torch.float64)
    root_rot = rot.quat_normalize(torch.randn(n, 4, generator=g, dtype=torch.float64))
    pos, quat = forward_kinematics(warrior, root_pos, root_rot, dof)
    data = mujoco.MjData(warrior.model)
    for i in range(n):
        data.qpos[:] = qpos_trajectory(root_pos[i : i + 1].numpy(), root_rot[i : i + 1].numpy(), dof[i : i + 1].numpy())[0]
        mujoco.mj_kinematics(warrior.model, data)
        assert np.allclose(pos[i].numpy(), data.xpos[warrior.body_ids], atol=1e-10)
        mj_quat = rot.wxyz_to_xyzw(torch.as_tensor(data.xquat[warrior.body_ids]))
        assert torch.allclose(rot.quat_angle_between(quat[i], mj_quat), torch.zeros(len(warrior.body_names), dtype=torch.float64), atol=1e-6)


def test_dofs_roundtrip_within_ranges(warrior):
    g = torch.Generator().manual_seed(1)
    lo, hi = torch.tensor(warrior.dof_lower), torch.tensor(warrior.dof_upper)
    # keep away from the Euler singularity |b| = 90 deg, where angles are not unique
    dof = (lo + (hi - lo) * torch.rand(64, warrior.num_dofs, generator=g, dtype=torch.float64)).clamp(-1.4, 1.4)
    back = dofs_from_local_rotations(warrior, local_rotations_from_dofs(warrior, dof))
    assert torch.allclose(back, dof, atol=1e-9)


def test_euler_choice_prefers_joint_ranges(warrior):
    """A rotation whose first Euler solution leaves the range is mapped to the second one."""
    j = next(j for j in warrior.joints if j.name == "right_shoulder")
    sl = j.dof_slice
    target = torch.tensor([-2.5, -2.0, 0.5], dtype=torch.float64)  # b beyond -90 deg: the "second" solution
    dof = torch.zeros(1, warrior.num_dofs, dtype=torch.float64)
    dof[0, sl] = target
    back = dofs_from_local_rotations(warrior, local_rotations_from_dofs(warrior, dof))
    first, _ = rot.euler_xyz_from_quat(local_rotations_from_dofs(warrior, dof)[0, j.body_index])
    assert not torch.allclose(first, target, atol=1e-6), "test needs a case where the first solution differs"
    assert torch.allclose(back[0, sl], target, atol=1e-9)


def test_sword_shield_fk_error_under_tolerance(sword_shield_lib, warrior):
    worst = max(check_clip(c, warrior).fk_error_cm for c in sword_shield_lib.clips[::8])
    assert worst < 1e-3  # cm; the conversion is exact up to float error


def test_velocities_match_stored(sword_shield_lib):
    """Our estimator reproduces the files' stored global velocities (poselib's own recipe)."""
    lib = sword_shield_lib
    lin, ang = [], []
    for i, clip in enumerate(lib.clips):
        sl = slice(int(lib.clip_start[i]), int(lib.clip_start[i] + lib.num_frames[i]))
        lin.append(np.abs(lib.frames.body_vel[sl].double().numpy() - clip.global_velocity).max())
        ang.append(np.abs(lib.frames.body_ang_vel[sl].double().numpy() - clip.global_angular_velocity).max())
    assert max(lin) < 1e-4, max(lin)  # m/s, float32 storage
    assert max(ang) < 0.02, max(ang)  # rad/s; the files' rotations were float32 when velocities were made


def test_root_velocity_integrates_to_displacement(sword_shield_lib):
    lib = sword_shield_lib
    i = lib.clip_index("RunForward")
    sl = slice(int(lib.clip_start[i]), int(lib.clip_start[i] + lib.num_frames[i]))
    vel = lib.frames.root_vel[sl].double()
    disp = vel[:-1].sum(0) / float(lib.fps[i])
    true = lib.frames.root_pos[sl][-1].double() - lib.frames.root_pos[sl][0].double()
    assert torch.linalg.norm(disp - true) < 0.05 * torch.linalg.norm(true)


def test_state_interpolation(sword_shield_lib):
    lib = sword_shield_lib
    ids = torch.tensor([3, 3, 3])
    dt = 1.0 / float(lib.fps[3])
    times = torch.tensor([2 * dt, 2.5 * dt, 3 * dt], dtype=torch.float64)
    s = lib.state(ids, times)
    f = int(lib.clip_start[3])
    assert torch.allclose(s.root_pos[0], lib.frames.root_pos[f + 2], atol=1e-6)
    assert torch.allclose(s.root_pos[2], lib.frames.root_pos[f + 3], atol=1e-6)
    assert torch.allclose(s.root_pos[1], 0.5 * (lib.frames.root_pos[f + 2] + lib.frames.root_pos[f + 3]), atol=1e-6)
    half = rot.quat_angle_between(s.body_rot[1], lib.frames.body_rot[f + 2])
    full = rot.quat_angle_between(lib.frames.body_rot[f + 3], lib.frames.body_rot[f + 2])
    assert torch.allclose(half, full / 2, atol=1e-3)
    # times beyond the clip clamp to its last frame
    end = lib.state(torch.tensor([3]), torch.tensor([1e3], dtype=torch.float64))
    assert torch.allclose(end.root_pos[0], lib.frames.root_pos[f + int(lib.num_frames[3]) - 1])


def test_weighted_clip_sampling(sword_shield_lib):
    lib = sword_shield_lib
    g = torch.Generator().manual_seed(0)
    ids = lib.sample_clips(200_000, generator=g)
    freq = torch.bincount(ids, minlength=lib.num_clips).double() / ids.numel()
    assert torch.allclose(freq, lib.clip_weights, atol=4e-3)
    times = lib.sample_times(ids, generator=g)
    assert (times >= 0).all() and (times <= lib.durations[ids] + 1e-9).all()


def test_windows_every_clip_and_loop_padding(sword_shield_lib):
    lib = sword_shield_lib
    counts = lib.windows_per_clip()
    assert all(c >= 1 for c in counts)
    for i in range(lib.num_clips):
        d = float(lib.durations[i])
        expected = int(math.floor((d - 59 / 30) * 30 + 1e-6)) + 1 if d >= 59 / 30 else int(math.floor(d * 30 + 1e-6))
        assert counts[i] == expected, lib.clip_names[i]
    short = min(range(lib.num_clips), key=lambda i: float(lib.durations[i]))
    assert float(lib.durations[short]) < 1.5  # Dodgle_Left, 1.33 s
    w = lib.window_times(short)
    assert w.shape[1] == 60 and (w <= lib.durations[short] + 1e-9).all()
    # loop padding: the window wraps around to the clip's start
    assert (w[0, 1:] < w[0, :-1]).sum() == 1


def test_windows_of_a_1_4_second_clip(warrior):
    """A synthetic 1.4-s clip (43 frames at 30 fps) is loop-padded to 2-s windows."""
    frames = 43
    rotation = np.zeros((frames, len(warrior.body_names), 4))
    rotation[..., 3] = 1.0
    clip = MotionClip(
        name="short", fps=30.0, node_names=list(warrior.body_names), parent_indices=np.asarray(warrior.parent_indices),
        local_translation=np.asarray(warrior.local_offsets), root_translation=np.tile([0.0, 0.0, 0.89], (frames, 1)), local_rotation=rotation,
    )
    lib = MotionLib([clip], warrior)
    assert abs(float(lib.durations[0]) - 1.4) < 1e-12
    w = lib.window_times(0)
    assert w.shape == (42, 60)
    assert torch.allclose(w[0, :43], torch.arange(43, dtype=torch.float64) / 30)
    assert torch.allclose(w[0, 43:], torch.arange(17, dtype=torch.float64) / 30)


def test_gaussian_smooth_matches_scipy():
    scipy_ndimage = pytest.importorskip("scipy.ndimage")
    x = np.random.default_rng(0).normal(size=(50, 3))
    assert np.allclose(gaussian_smooth(x, 2.0), scipy_ndimage.gaussian_filter1d(x, 2.0, axis=0, mode="nearest"), atol=1e-12)


def test_mujoco_fk_of_converted_clip(sword_shield_lib, warrior):
    clip = sword_shield_lib.clips[0]
    sl = slice(0, int(sword_shield_lib.num_frames[0]))
    f = sword_shield_lib.frames
    qpos = qpos_trajectory(f.root_pos[sl].double().numpy(), f.root_rot[sl].double().numpy(), f.dof_pos[sl].double().numpy())
    sim = mujoco_body_positions(warrior, qpos)
    assert np.abs(sim - f.body_pos[sl].double().numpy()).max() < 1e-5
    file_pos, _ = clip.global_transforms()
    assert np.abs(sim - file_pos.numpy()).max() < 1e-5


def test_dataset_hash_changes_with_data(sword_shield_lib, warrior):
    lib = sword_shield_lib
    sub = MotionLib(lib.clips[:3], warrior)
    assert sub.dataset_hash() != lib.dataset_hash()
    assert sub.dataset_hash() == MotionLib(lib.clips[:3], warrior).dataset_hash()


def test_dof_trajectory_is_exact_and_smoother_than_per_frame_choice(sword_shield_lib, warrior):
    """The Viterbi branch choice reproduces every rotation and moves the hinges less in total."""
    from unimax.character.kinematics import dof_trajectory_from_local_rotations

    for clip in sword_shield_lib.clips[::10]:
        order = [clip.node_names.index(b) for b in warrior.body_names]
        local = torch.as_tensor(clip.local_rotation[:, order])
        track = dof_trajectory_from_local_rotations(warrior, local)
        joints = [j.body_index for j in warrior.joints]
        err = rot.quat_angle_between(local_rotations_from_dofs(warrior, track)[:, joints], rot.quat_normalize(local[:, joints]))
        assert float(err.max()) < 1e-6
        per_frame = torch.as_tensor(np.unwrap(dofs_from_local_rotations(warrior, local).numpy(), axis=0))
        assert float((track[1:] - track[:-1]).abs().sum()) <= float((per_frame[1:] - per_frame[:-1]).abs().sum()) + 1e-9
