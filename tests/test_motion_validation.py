"""Motion files that cannot be right are refused at read time, naming the file and the field.

Issue 17's adversarial cases: object or string fields in ``.npz`` files, NaN skeleton
offsets, implausible frame rates, non-finite velocities, and bodies of a clip that the
character lacks (dropped, so at least said).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unimax.motion.clip import MAX_FPS, MIN_FPS, MotionClip, MotionFormatError
from unimax.motion.npz_io import load_npz_motion, save_npz_motion
from unimax.motion.poselib_io import load_poselib_motion

FLOAT_FIELDS = ("local_translation", "root_translation", "rotation", "global_velocity", "global_angular_velocity")


def _fields(frames: int = 5) -> dict[str, np.ndarray]:
    """The arrays of a valid two-joint ``.npz`` motion, velocities included."""
    rotation = np.zeros((frames, 2, 4))
    rotation[..., 3] = 1.0
    return {
        "format": np.array("unimax-motion-1"),
        "name": np.array("tiny"),
        "fps": np.array(30.0),
        "node_names": np.array(["pelvis", "torso"]),
        "parent_indices": np.array([-1, 0]),
        "local_translation": np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.2]]),
        "root_translation": np.linspace([0, 0, 1.0], [1, 0, 1.0], frames),
        "rotation": rotation,
        "global_velocity": np.zeros((frames, 2, 3)),
        "global_angular_velocity": np.zeros((frames, 2, 3)),
    }


def _npz(tmp_path: Path, **changes) -> Path:
    path = tmp_path / "clip.npz"
    np.savez(path, **{**_fields(), **changes})  # np.savez pickles object arrays: what a hostile writer would send
    return path


def _poselib(tmp_path: Path, fps=30.0, **changes) -> Path:
    """A poselib ``SkeletonMotion`` file (the layout of the ASE files) with some arrays replaced."""
    f = {**_fields(), **changes}
    tree = {"node_names": ["pelvis", "torso"], "parent_indices": {"arr": f["parent_indices"]}, "local_translation": {"arr": f["local_translation"]}}
    data = {
        "__name__": "SkeletonMotion",
        "is_local": True,
        "fps": fps,
        "skeleton_tree": tree,
        "rotation": {"arr": f["rotation"]},
        "root_translation": {"arr": f["root_translation"]},
        "global_velocity": {"arr": f["global_velocity"]},
        "global_angular_velocity": {"arr": f["global_angular_velocity"]},
    }
    arr = np.empty((), dtype=object)
    arr[()] = data
    path = tmp_path / "clip.npy"
    np.save(path, arr, allow_pickle=True)
    return path


def test_valid_files_load(tmp_path):
    assert load_npz_motion(_npz(tmp_path)).fps == 30.0
    assert load_poselib_motion(_poselib(tmp_path)).global_velocity is not None


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("touch /tmp/unimax_pwned_by_npz",))


def test_npz_object_field_is_refused_without_unpickling(tmp_path):
    marker = Path("/tmp/unimax_pwned_by_npz")
    marker.unlink(missing_ok=True)
    evil = np.empty((2,), dtype=object)
    evil[:] = [_Evil(), _Evil()]
    path = _npz(tmp_path, node_names=evil)
    with pytest.raises(MotionFormatError, match=r"clip\.npz: field 'node_names' .*object"):
        load_npz_motion(path)
    assert not marker.exists(), "the .npz's pickle ran"


@pytest.mark.parametrize(
    "field, value",
    [
        ("fps", np.array("thirty")),
        ("rotation", np.full((5, 2, 4), "0.5")),  # unit quaternions, as strings
        ("root_translation", np.array([[0, 0, 1]] * 5, dtype=object)),
        ("parent_indices", np.array([-1.5, 0.5])),
        ("node_names", np.array([1, 2])),
        ("format", np.array(7)),
    ],
)
def test_npz_field_of_the_wrong_kind_names_file_and_field(tmp_path, field, value):
    with pytest.raises(MotionFormatError, match=rf"clip\.npz: field '{field}'"):
        load_npz_motion(_npz(tmp_path, **{field: value}))


@pytest.mark.parametrize("field", FLOAT_FIELDS)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_float_fields_are_refused(tmp_path, field, bad):
    value = _fields()[field].copy()
    value.flat[1] = bad
    with pytest.raises(MotionFormatError, match=rf"clip\.npz: field '{field}' contains"):
        load_npz_motion(_npz(tmp_path, **{field: value}))
    with pytest.raises(MotionFormatError, match=rf"clip\.npy: field '{field}' contains"):
        load_poselib_motion(_poselib(tmp_path, **{field: value}))


def test_nan_skeleton_offset_is_refused_at_read_time(tmp_path):
    """The skeleton offsets (poselib ``skeleton_tree.local_translation``) used to pass and surface as an FK error."""
    offsets = np.array([[0.0, 0.0, 1.0], [np.nan, 0.0, 0.2]])
    with pytest.raises(MotionFormatError, match=r"clip\.npy: field 'local_translation' contains NaN"):
        load_poselib_motion(_poselib(tmp_path, local_translation=offsets))
    with pytest.raises(MotionFormatError, match=r"clip\.npz: field 'local_translation' contains NaN"):
        load_npz_motion(_npz(tmp_path, local_translation=offsets))


@pytest.mark.parametrize("fps", [1e-6, 0.0, -30.0, float("nan"), float("inf"), 1e9, MIN_FPS * 0.99, MAX_FPS * 1.01])
def test_implausible_fps_is_refused_at_read_time(tmp_path, fps):
    with pytest.raises(MotionFormatError, match=r"clip\.npz: field 'fps' is .* frames per second"):
        load_npz_motion(_npz(tmp_path, fps=np.array(fps)))
    with pytest.raises(MotionFormatError, match=r"clip\.npy: field 'fps' is .* frames per second"):
        load_poselib_motion(_poselib(tmp_path, fps=fps))


@pytest.mark.parametrize("fps", [MIN_FPS, 24.0, 120.0, MAX_FPS])
def test_plausible_fps_loads(tmp_path, fps):
    assert load_npz_motion(_npz(tmp_path, fps=np.array(fps))).fps == fps


def test_string_fps_in_poselib_is_refused(tmp_path):
    with pytest.raises(MotionFormatError, match=r"clip\.npy: field 'fps' must be a number"):
        load_poselib_motion(_poselib(tmp_path, fps="30"))


def test_roundtrip_keeps_velocities(tmp_path):
    clip = load_npz_motion(_npz(tmp_path))
    back = load_npz_motion(save_npz_motion(clip, tmp_path / "again.npz"))
    assert isinstance(back, MotionClip) and np.array_equal(back.global_velocity, clip.global_velocity)


def test_bodies_the_character_lacks_are_named_when_dropped(humanoid, warrior):
    """Warrior-skeleton clips (sword, shield) on the humanoid: the two bodies are ignored, and the user is told."""
    from unimax.motion.builtin_clips import builtin_manifest
    from unimax.motion.manifest import load_dataset
    from unimax.motion.motion_lib import DroppedBodiesWarning, MotionLib

    clips, _ = load_dataset(builtin_manifest())
    with pytest.warns(DroppedBodiesWarning, match=rf"{len(clips)} clip\(s\).* bodies \['sword', 'shield'\] .*character 'humanoid'") as record:
        lib = MotionLib(clips[:2] + clips[2:], humanoid)
    assert len(record) == 1, "one warning per dataset, not one per clip"
    assert lib.num_clips == len(clips)

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", DroppedBodiesWarning)
        MotionLib(clips[:1], warrior)  # same skeleton: nothing dropped, nothing said
