"""DeepMimic motions on our humanoid: the frame conversion against MuJoCo and hand-computed
poses, the refusal of malformed files, and the 22 real clips (skipped when ../shared/data is absent)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import shared_path

from unimax import rotations as rot
from unimax.motion import deepmimic_io as D
from unimax.motion.check import check_clip, mujoco_body_positions, qpos_trajectory
from unimax.motion.clip import MotionFormatError
from unimax.motion.manifest import load_motion_file, resolve_dataset
from unimax.motion.motion_lib import MotionLib, convert_clip

# DeepMimic's humanoid3d joint order and types (its character file's facts), parents by name
JOINTS = [
    ("root", "none", None), ("chest", "spherical", "root"), ("neck", "spherical", "chest"),
    ("right_hip", "spherical", "root"), ("right_knee", "revolute", "right_hip"), ("right_ankle", "spherical", "right_knee"),
    ("right_shoulder", "spherical", "chest"), ("right_elbow", "revolute", "right_shoulder"), ("right_wrist", "fixed", "right_elbow"),
    ("left_hip", "spherical", "root"), ("left_knee", "revolute", "left_hip"), ("left_ankle", "spherical", "left_knee"),
    ("left_shoulder", "spherical", "chest"), ("left_elbow", "revolute", "left_shoulder"), ("left_wrist", "fixed", "left_elbow"),
]
WIDTH = 1 + 7 + sum(D.PARAM_SIZES[t] for _, t, _ in JOINTS[1:])
COLUMN = {}  # first frame column of each joint
_c = 8
for _name, _kind, _ in JOINTS[1:]:
    COLUMN[_name] = _c
    _c += D.PARAM_SIZES[_kind]


def _skeleton_doc(humanoid) -> dict:
    """A character file with our humanoid's own offsets written back in DeepMimic's y-up axes."""
    names = [n for n, _, _ in JOINTS]
    joints = []
    for i, (name, kind, parent) in enumerate(JOINTS):
        x, y, z = humanoid.local_offsets[humanoid.body_names.index(D.DEEPMIMIC_TO_HUMANOID[name])] if i else (0.0, 0.0, 0.0)
        joints.append({"ID": i, "Name": name, "Type": kind, "Parent": -1 if parent is None else names.index(parent),
                       "AttachX": x, "AttachY": z, "AttachZ": -y, "AttachThetaX": 0, "AttachThetaY": 0, "AttachThetaZ": 0})
    return {"Skeleton": {"Joints": joints}, "BodyDefs": [], "DrawShapeDefs": []}


def _rest_frame(duration: float = 1 / 30) -> list[float]:
    frame = [duration, 0.0, 0.9, 0.0, 1.0, 0.0, 0.0, 0.0]
    for name, kind, _ in JOINTS[1:]:
        frame += {"spherical": [1.0, 0.0, 0.0, 0.0], "revolute": [0.0], "fixed": []}[kind]
    return frame


@pytest.fixture
def tree(tmp_path, humanoid):
    """DeepMimic's data/ layout in tmp: characters/humanoid3d.txt and a motions/ folder."""
    (tmp_path / "characters").mkdir()
    (tmp_path / "motions").mkdir()
    (tmp_path / "characters" / "humanoid3d.txt").write_text(json.dumps(_skeleton_doc(humanoid)))
    return tmp_path


def _write_motion(tree: Path, frames, loop="wrap", name="humanoid3d_test.txt", **extra) -> Path:
    path = tree / "motions" / name
    path.write_text(json.dumps({"Loop": loop, "Frames": frames, **extra}))
    return path


def _quat_wxyz(axis, angle) -> list[float]:
    s = math.sin(angle / 2)
    return [math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s]


# ----------------------------------------------------------------- conversion


def test_known_pose_lands_where_hand_computation_and_mujoco_put_it(tree, humanoid):
    """Root 90 deg about DeepMimic's up, right knee -90 deg (DeepMimic's flexion sign): our root turns
    about z, the knee dof is +90 deg, and the foot sits one shin length behind the knee."""
    frames = [_rest_frame(), _rest_frame()]
    for f in frames:
        f[1:4] = [1.0, 0.9, 2.0]  # DeepMimic (x forward, y up, z right)
        f[4:8] = _quat_wxyz((0, 1, 0), math.pi / 2)
        f[COLUMN["right_knee"]] = -math.pi / 2
    clip = load_motion_file(_write_motion(tree, frames))
    np.testing.assert_allclose(clip.root_translation[0], [1.0, -2.0, 0.9], atol=1e-12)  # ours: x forward, y left, z up
    yaw = rot.quat_from_axis_angle(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), torch.tensor(math.pi / 2, dtype=torch.float64))
    np.testing.assert_allclose(clip.local_rotation[0, 0], yaw.numpy(), atol=1e-12)

    fr = convert_clip(clip, humanoid)
    knee = humanoid.dof_names.index("right_knee")
    assert fr.dof_pos[0, knee] == pytest.approx(math.pi / 2, abs=1e-9)
    assert np.abs(np.delete(fr.dof_pos[0], knee)).max() < 1e-9

    sim = mujoco_body_positions(humanoid, qpos_trajectory(fr.root_pos, fr.root_rot, fr.dof_pos))[0]
    b = humanoid.body_names.index
    shin = -humanoid.local_offsets[b("right_foot")][2]
    # facing +y after the yaw: "behind" is -y
    np.testing.assert_allclose(sim[b("right_foot")] - sim[b("right_shin")], [0.0, -shin, 0.0], atol=1e-9)
    thigh = humanoid.local_offsets[b("right_shin")][2]
    hip = humanoid.local_offsets[b("right_thigh")]
    np.testing.assert_allclose(sim[b("right_shin")], [1.0 - hip[1], -2.0 + hip[0], 0.9 + thigh], atol=1e-9)


@pytest.mark.parametrize(("axis", "ours_axis"), [((1, 0, 0), (1, 0, 0)), ((0, 1, 0), (0, 0, 1)), ((0, 0, 1), (0, -1, 0))])
def test_spherical_axes_map_to_ours(tree, humanoid, axis, ours_axis):
    frames = [_rest_frame(), _rest_frame()]
    for f in frames:
        f[COLUMN["chest"] : COLUMN["chest"] + 4] = _quat_wxyz(axis, 0.3)
    clip = load_motion_file(_write_motion(tree, frames))
    expected = rot.quat_from_axis_angle(torch.tensor(ours_axis, dtype=torch.float64), torch.tensor(0.3, dtype=torch.float64))
    np.testing.assert_allclose(clip.local_rotation[0, clip.node_names.index("torso")], expected.numpy(), atol=1e-12)


def test_random_poses_match_mujoco_kinematics(tree, humanoid):
    """Any pose the hinges can take survives file -> clip -> qpos: the file's skeleton and MuJoCo agree."""
    g = np.random.default_rng(0)
    frames = []
    for _ in range(12):
        f = _rest_frame()
        for name, kind, _ in JOINTS[1:]:
            c = COLUMN[name]
            if kind == "spherical":
                q = g.normal(size=4)
                f[c : c + 4] = (q / np.linalg.norm(q) * g.uniform(0.7, 1.3)).tolist()  # unnormalized, as in the files
            elif kind == "revolute":
                f[c] = float(g.uniform(-2.5, 0.0))
        frames.append(f)
    clip = load_motion_file(_write_motion(tree, frames))
    assert clip.meta["quat_norm_deviation"] > 0.05
    assert check_clip(clip, humanoid).fk_error_cm < 1e-8


def test_loop_flag_and_uniform_rate(tree):
    frames = [_rest_frame(0.033332), _rest_frame(0.033333), _rest_frame(0.0)]
    wrap = load_motion_file(_write_motion(tree, frames, loop="wrap", name="a.txt"))
    once = load_motion_file(_write_motion(tree, frames, loop="none", name="b.txt"))
    assert wrap.meta["loop"] is True and once.meta["loop"] is False
    assert not wrap.meta["resampled"] and wrap.num_frames == 3
    assert wrap.fps == pytest.approx(2 / 0.066665)


def test_irregular_frames_are_resampled_on_a_uniform_grid(tree):
    """Durations 0.1, 0.2, 0.1: a root moving at 1 m/s lands on the 0.1-s grid exactly."""
    durations = [0.1, 0.2, 0.1, 0.0]
    frames, t = [], 0.0
    for d in durations:
        f = _rest_frame(d)
        f[1] = t
        frames.append(f)
        t += d
    clip = load_motion_file(_write_motion(tree, frames))
    assert clip.meta["resampled"] and clip.num_frames == 5 and clip.fps == pytest.approx(10.0)
    np.testing.assert_allclose(clip.root_translation[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-12)


# ------------------------------------------------------------------- refusals


def _valid(tree) -> dict:
    return {"Loop": "wrap", "Frames": [_rest_frame(), _rest_frame()]}


def _set(doc, path, value):
    obj = doc
    for key in path[:-1]:
        obj = obj[key]
    obj[path[-1]] = value
    return doc


BAD_MOTIONS = [
    ("not_json", lambda d: "{'Frames': ", "not a JSON DeepMimic motion"),
    ("nan", lambda d: json.dumps(d).replace("0.9", "NaN", 1), "non-finite number NaN"),
    ("overflow", lambda d: json.dumps(d).replace("0.9", "1e400", 1), r"'Frames\[0\]\[2\]' must be a finite number, got inf"),
    ("top_list", lambda d: json.dumps([d]), "expected a JSON object"),
    ("no_frames", lambda d: json.dumps({"Loop": "wrap"}), "field 'Frames' must be a list"),
    ("frames_dict", lambda d: json.dumps(_set(d, ["Frames"], {"0": 1})), "field 'Frames' must be a list"),
    ("one_frame", lambda d: json.dumps(_set(d, ["Frames"], d["Frames"][:1])), "at least 2 frames, has 1"),
    ("short_frame", lambda d: json.dumps(_set(d, ["Frames", 1], d["Frames"][1][:-1])), rf"'Frames\[1\]' must hold {WIDTH} numbers .* got {WIDTH - 1} values"),
    ("frame_not_list", lambda d: json.dumps(_set(d, ["Frames", 1], "x")), r"'Frames\[1\]' must hold .* got str"),
    ("string_value", lambda d: json.dumps(_set(d, ["Frames", 1, 5], "1")), r"'Frames\[1\]\[5\]' must be a finite number, got '1'"),
    ("bool_value", lambda d: json.dumps(_set(d, ["Frames", 0, 9], True)), r"'Frames\[0\]\[9\]' must be a finite number, got True"),
    ("negative_duration", lambda d: json.dumps(_set(d, ["Frames", 0, 0], -0.1)), r"'Frames\[0\]\[0\]' \(duration\) must be positive"),
    ("zero_quaternion", lambda d: json.dumps(_set(d, ["Frames", 1], d["Frames"][1][:4] + [0.0] * 4 + d["Frames"][1][8:])), r"'Frames\[1\]\[4:8\]' is no rotation"),
    ("bad_loop", lambda d: json.dumps(_set(d, ["Loop"], "bounce")), "field 'Loop' is 'bounce'"),
    ("deep_nesting", lambda d: "[" * 100_000 + "]" * 100_000, "not a JSON DeepMimic motion"),
]


@pytest.mark.parametrize(("label", "mutate", "message"), BAD_MOTIONS, ids=[b[0] for b in BAD_MOTIONS])
def test_malformed_motion_is_refused_naming_file_and_field(tree, label, mutate, message):
    path = tree / "motions" / f"bad_{label}.txt"
    path.write_text(mutate(_valid(tree)))
    with pytest.raises(MotionFormatError, match=message) as info:
        load_motion_file(path)
    assert str(path) in str(info.value)


def test_non_utf8_and_oversized_files_are_refused(tree, monkeypatch):
    path = tree / "motions" / "latin1.txt"
    path.write_bytes(json.dumps(_valid(tree)).encode() + b"\xff")
    with pytest.raises(MotionFormatError, match=r"latin1\.txt: not UTF-8"):
        load_motion_file(path)
    big = _write_motion(tree, [_rest_frame()] * 200, name="big.txt")
    monkeypatch.setattr(D, "MAX_FILE_BYTES", 10_000)  # above the character file's size, below the motion's
    with pytest.raises(MotionFormatError, match=r"big\.txt: .* bytes is more than a DeepMimic motion may have \(10,000\)"):
        load_motion_file(big)


BAD_SKELETONS = [
    ("no_skeleton", lambda s: {"BodyDefs": []}, r"'Skeleton\.Joints' must be a non-empty list"),
    ("unknown_joint", lambda s: _set(s, ["Skeleton", "Joints", 3, "Name"], "tail"), r"'Skeleton\.Joints\[3\]\.Name' is 'tail'"),
    ("repeated_joint", lambda s: _set(s, ["Skeleton", "Joints", 3, "Name"], "chest"), r"'Skeleton\.Joints\[3\]\.Name' repeats joint 'chest'"),
    ("planar", lambda s: _set(s, ["Skeleton", "Joints", 4, "Type"], "planar"), r"'Skeleton\.Joints\[4\]\.Type' is 'planar'"),
    ("late_parent", lambda s: _set(s, ["Skeleton", "Joints", 2, "Parent"], 5), r"'Skeleton\.Joints\[2\]\.Parent' is 5"),
    ("rotated_frame", lambda s: _set(s, ["Skeleton", "Joints", 6, "AttachThetaY"], 0.1), r"'Skeleton\.Joints\[6\]\.AttachThetaY' is not 0"),
    ("bad_offset", lambda s: _set(s, ["Skeleton", "Joints", 6, "AttachX"], "0.1"), r"'Skeleton\.Joints\[6\]\.AttachX' must be a finite number"),
]


@pytest.mark.parametrize(("label", "mutate", "message"), BAD_SKELETONS, ids=[b[0] for b in BAD_SKELETONS])
def test_malformed_character_file_is_refused(tree, humanoid, label, mutate, message):
    skeleton = tree / "characters" / "humanoid3d.txt"
    skeleton.write_text(json.dumps(mutate(_skeleton_doc(humanoid))))
    with pytest.raises(MotionFormatError, match=message) as info:
        load_motion_file(_write_motion(tree, _valid(tree)["Frames"]))
    assert str(skeleton) in str(info.value)


def test_a_motion_without_its_character_file_says_where_it_looked(tmp_path):
    path = tmp_path / "humanoid3d_walk.txt"
    path.write_text(json.dumps({"Loop": "wrap", "Frames": [_rest_frame(), _rest_frame()]}))
    with pytest.raises(FileNotFoundError, match=r"humanoid3d_walk\.txt: no DeepMimic character file .*characters/humanoid3d\.txt"):
        load_motion_file(path)


def test_folder_scan_takes_motions_and_skips_other_text(tree):
    _write_motion(tree, _valid(tree)["Frames"], name="humanoid3d_a.txt")
    (tree / "motions" / "README.txt").write_text("not a motion\n")
    assert [e.path.name for e in resolve_dataset(tree / "motions")] == ["humanoid3d_a.txt"]


# ---------------------------------------------------------------- real clips

@pytest.fixture(scope="module")
def deepmimic_manifest(tmp_path_factory):
    from unimax.data.clips_manifest import write_clips_manifest
    from unimax.data.fetch import get_dataset, load_manifest

    root = shared_path("deepmimic_humanoid")
    out = tmp_path_factory.mktemp("dm") / "deepmimic.yaml"
    write_clips_manifest(get_dataset("deepmimic-humanoid"), root, load_manifest("deepmimic-humanoid"), out)
    return root, out


def test_all_22_clips_convert_exactly_and_keep_their_loop_flag(deepmimic_manifest, humanoid):
    root, manifest = deepmimic_manifest
    entries = resolve_dataset(manifest)
    assert len(entries) == 22
    lib = MotionLib.from_path(manifest, humanoid)
    assert lib.num_clips == 22 and all(n.startswith("humanoid3d_") for n in lib.clip_names)
    for entry, clip in zip(entries, lib.clips):
        raw = json.loads(entry.path.read_text())
        assert clip.meta["loop"] == (raw["Loop"] == "wrap"), clip.name
        report = check_clip(clip, humanoid)
        assert report.fk_error_cm < 1e-6, (clip.name, report.fk_error_cm)
        assert report.lowest_body_height > -0.1, (clip.name, report.lowest_body, report.lowest_body_height)
    walk = lib.clip_index("humanoid3d_walk")
    assert lib.clips[walk].fps == pytest.approx(30.0, rel=1e-3) and lib.windows_per_clip()[walk] >= 1
    feet = [humanoid.body_names.index(b) for b in ("left_foot", "right_foot")]
    start, n = int(lib.clip_start[walk]), int(lib.num_frames[walk])
    assert 0.0 < float(lib.frames.body_pos[start : start + n, feet, 2].min()) < 0.1  # ankles just above the ground: z is up
