"""The built-in clips: right for both characters, standing on the floor, distinct, and reproducible."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import torch

from unimax.cli import main as cli_main
from unimax.motion import builtin_clips as bc
from unimax.motion.balance import distance_outside, support_margins
from unimax.motion.check import check_clip, qpos_trajectory
from unimax.motion.manifest import load_dataset
from unimax.motion.motion_lib import MotionLib, convert_clip, linear_velocity


@pytest.fixture(scope="module")
def shipped():
    clips, weights = load_dataset(bc.builtin_manifest())
    return clips


@pytest.fixture(scope="module")
def regenerated(warrior):
    return bc.author_all(warrior)


def test_manifest_lists_every_authored_clip(shipped):
    assert [c.name for c in shipped] == [s.name for s in bc.CLIPS]
    assert len(shipped) >= 4
    # one clip shorter than a 2-s window, so loop padding has a built-in case
    assert any(c.duration < 2.0 for c in shipped)
    assert all(c.fps == bc.FPS for c in shipped)


def test_clips_use_the_warrior_skeleton(shipped, warrior):
    for clip in shipped:
        assert clip.node_names == warrior.body_names
        np.testing.assert_array_equal(clip.parent_indices, warrior.parent_indices)
        np.testing.assert_allclose(clip.local_translation, warrior.local_offsets, atol=1e-12)
        assert clip.global_velocity is not None and clip.global_angular_velocity is not None


@pytest.mark.parametrize("character_name", ["warrior", "humanoid"])
def test_check_clip_is_clean(shipped, character_name, request):
    character = request.getfixturevalue(character_name)
    for clip in shipped:
        report = check_clip(clip, character)
        assert report.fk_error_cm < 1e-3, (clip.name, report)
        assert report.worst_limit_violation_deg == 0.0, (clip.name, report)
        assert report.worst_limit_joint == "-"
        assert report.worst_unreachable_deg == 0.0 and report.worst_unreachable_joint == "-"


def _lowest_foot_per_frame(clip, character) -> np.ndarray:
    frames = convert_clip(clip, character)
    lows, _ = bc.foot_points(character, qpos_trajectory(frames.root_pos, frames.root_rot, frames.dof_pos))
    return lows.min(axis=1)


@pytest.mark.parametrize("character_name", ["warrior", "humanoid"])
def test_feet_are_on_the_floor(shipped, character_name, request):
    character = request.getfixturevalue(character_name)
    for clip in shipped:
        low = _lowest_foot_per_frame(clip, character)
        # the brief's bound on the minimum over frames ...
        assert -0.002 <= low.min() <= 0.015, (clip.name, low.min())
        # ... and the stronger one the authoring gives: every frame stands, nothing sinks or floats
        assert low.min() >= -0.001 and low.max() <= 0.01, (clip.name, low.min(), low.max())


def test_supporting_foot_barely_slides(shipped, warrior):
    """A foot on the floor on consecutive frames moves < 6 mm per frame (the root follows the stance foot)."""
    for clip in shipped:
        frames = convert_clip(clip, warrior)
        lows, centers = bc.foot_points(warrior, qpos_trajectory(frames.root_pos, frames.root_rot, frames.dof_pos))
        on = (lows[1:] < 0.001) & (lows[:-1] < 0.001)
        step = np.linalg.norm(np.diff(centers[..., :2], axis=0), axis=-1)
        assert step[on].max() < 0.006, (clip.name, step[on].max())


def test_clips_are_statically_balanced(shipped, warrior):
    """The centre of mass stays over the feet on the floor on every frame (eased, slow clips: the
    zero-moment point is near it), so a simulated character can follow each clip without falling.

    Before the weight shift came first, step_in_place lifted a foot with the mass 9 cm outside the
    other and arm_strike stepped out with it 20 cm outside (unimax/motion/balance.py).
    """
    for clip in shipped:
        frames = convert_clip(clip, warrior)
        margins = support_margins(warrior, qpos_trajectory(frames.root_pos, frames.root_rot, frames.dof_pos))
        assert margins.max() <= 0.005, (clip.name, f"{margins.max() * 100:.1f} cm outside at frame {margins.argmax()}")


def test_step_in_place_lifts_each_foot_clear(shipped, warrior):
    """The march is a march: each foot leaves the floor by more than 10 cm in turn."""
    clip = next(c for c in shipped if c.name == "step_in_place")
    frames = convert_clip(clip, warrior)
    lows, _ = bc.foot_points(warrior, qpos_trajectory(frames.root_pos, frames.root_rot, frames.dof_pos))
    assert (lows.max(axis=0) > 0.10).all(), lows.max(axis=0)


@pytest.mark.parametrize("side", ["left", "right"])
def test_weight_shift_keeps_both_soles_level(warrior, side):
    pose = bc._weight_over(side, bc.STANCE_SHIFT)
    dof, euler = bc.channel_curves(bc.ClipSpec("shift", "", 1.0, (bc.Key(0.0, pose), bc.Key(1.0, pose))), warrior)
    lows, _ = bc.foot_points(warrior, qpos_trajectory(np.zeros((dof.shape[0], 3)), bc.root_rotations(euler), dof))
    assert abs(lows[0, 0] - lows[0, 1]) < 0.001, lows[0]


def test_support_margin_is_the_distance_outside_the_polygon():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert distance_outside(np.array([0.5, 0.5]), square) == 0.0
    assert distance_outside(np.array([1.5, 0.5]), square) == pytest.approx(0.5)
    assert distance_outside(np.array([2.0, 2.0]), square) == pytest.approx(np.sqrt(2.0))
    assert distance_outside(np.array([0.5, -0.25]), square) == pytest.approx(0.25)


def test_clips_are_distinct(shipped, warrior):
    """Pairwise mean |joint-angle difference| (over DoFs and 50 phase samples) above 2 degrees, peak above 30.

    Mean over all 31 DoFs dilutes a clip that moves a few joints (idle vs step_in_place: ~3 deg),
    so the peak difference is required too.
    """
    lib = MotionLib(shipped, warrior, dtype=torch.float64)
    phase = torch.linspace(0.0, 1.0, 50, dtype=torch.float64)
    dofs = []
    for i in range(lib.num_clips):
        state = lib.state(torch.full((50,), i, dtype=torch.long), phase * lib.durations[i])
        dofs.append(state.dof_pos.numpy())
    for (i, a), (j, b) in itertools.combinations(enumerate(dofs), 2):
        diff = np.degrees(np.abs(a - b))
        assert diff.mean() > 2.0 and diff.max() > 30.0, (shipped[i].name, shipped[j].name, diff.mean(), diff.max())


def test_regeneration_is_deterministic_and_matches_the_committed_files(shipped, regenerated, warrior):
    again = bc.author_all(warrior)
    for a, b, committed in zip(regenerated, again, shipped):
        assert a.name == b.name == committed.name
        for field in ("root_translation", "local_rotation", "global_velocity", "global_angular_velocity"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{a.name}.{field} differs between two runs")
            # committed on another machine: allow last-bit differences of libm, nothing more
            np.testing.assert_allclose(getattr(a, field), getattr(committed, field), rtol=0, atol=1e-9, err_msg=f"{a.name}.{field}: run `python -m unimax.motion.builtin_clips`")


def test_write_builtin_writes_a_readable_manifest(tmp_path):
    paths = bc.write_builtin(tmp_path)
    assert {p.name for p in paths} == {f"{s.name}.npz" for s in bc.CLIPS} | {"manifest.yaml"}
    clips, weights = load_dataset(tmp_path / "manifest.yaml")
    assert [c.name for c in clips] == [s.name for s in bc.CLIPS] and weights == [1.0] * len(clips)
    assert (tmp_path / "manifest.yaml").read_text() == bc.MANIFEST_PATH.read_text()


def test_stored_velocities_are_the_skeleton_fk_derivatives(shipped):
    clip = shipped[0]
    pos, _ = clip.global_transforms()
    np.testing.assert_allclose(clip.global_velocity, linear_velocity(pos.numpy(), clip.fps), atol=1e-12)
    # a standing clip moves slowly: body speeds well under 3 m/s
    assert np.linalg.norm(clip.global_velocity, axis=-1).max() < 3.0


def test_short_clip_is_loop_padded(shipped, warrior):
    lib = MotionLib(shipped, warrior)
    short = min(range(lib.num_clips), key=lambda i: float(lib.durations[i]))
    times = lib.window_times(short, window_frames=60, fps=30.0)
    assert times.shape[1] == 60 and times.shape[0] >= 1
    assert float(times.max()) <= float(lib.durations[short]) + 1e-9


@pytest.mark.parametrize("character_name", ["warrior", "humanoid"])
def test_cli_motion_check_passes(character_name, capsys):
    rc = cli_main(["motion", "check", str(bc.MANIFEST_PATH), "--character", character_name])
    out = capsys.readouterr().out
    assert rc == 0, out
    for spec in bc.CLIPS:
        assert spec.name in out


def test_out_of_range_angle_is_refused(warrior):
    spec = dataclasses.replace(bc.CLIPS[0], name="bad", keys=(bc.Key(0.0), bc.Key(1.5, {"right_knee": 170.0}), bc.Key(3.0)))
    with pytest.raises(ValueError, match=r"bad: angles outside the joint ranges: right_knee"):
        bc.author_clip(spec, warrior)


def test_euler_ambiguous_angle_is_refused(warrior):
    spec = dataclasses.replace(bc.CLIPS[0], name="bad", keys=(bc.Key(0.0), bc.Key(1.5, {"right_shoulder_y": -120.0}), bc.Key(3.0)))
    with pytest.raises(ValueError, match=r"right_shoulder_y reaches"):
        bc.author_clip(spec, warrior)


def test_unknown_channel_is_refused(warrior):
    spec = dataclasses.replace(bc.CLIPS[0], name="bad", keys=(bc.Key(0.0), bc.Key(3.0, {"right_wing": 1.0})))
    with pytest.raises(ValueError, match=r"unknown channel\(s\) \['right_wing'\]"):
        bc.author_clip(spec, warrior)


def test_cosine_keys_hit_keys_and_never_overshoot():
    kt = np.array([0.0, 1.0, 2.0])
    kv = np.array([[0.0], [10.0], [-5.0]])
    t = np.linspace(0.0, 2.0, 201)
    v = bc._cosine_keys(t, kt, kv)[:, 0]
    assert v[0] == 0.0 and v[100] == 10.0 and v[-1] == -5.0
    assert v.max() <= 10.0 and v.min() >= -5.0
