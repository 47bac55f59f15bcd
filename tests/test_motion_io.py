"""Reading poselib files safely, our .npz format, and manifests."""

import pickle
from pathlib import Path

import numpy as np
import pytest

from unimax.motion.clip import MotionClip, MotionFormatError
from unimax.motion.manifest import load_dataset, read_manifest, resolve_dataset
from unimax.motion.npz_io import load_npz_motion, save_npz_motion
from unimax.motion.poselib_io import UnsafePickleError, load_poselib_motion


def _write_object_npy(path: Path, obj) -> None:
    arr = np.empty((), dtype=object)
    arr[()] = obj
    np.save(path, arr, allow_pickle=True)


class _Evil:
    """Unpickling this would run os.system."""

    def __reduce__(self):
        import os

        return (os.system, ("touch /tmp/unimax_pwned_by_pickle",))


def test_malicious_pickle_is_refused(tmp_path):
    marker = Path("/tmp/unimax_pwned_by_pickle")
    marker.unlink(missing_ok=True)
    path = tmp_path / "evil.npy"
    _write_object_npy(path, {"rotation": _Evil()})
    with pytest.raises(UnsafePickleError, match=r"evil\.npy.*posix\.system|evil\.npy.*os\.system|evil\.npy.*nt\.system"):
        load_poselib_motion(path)
    assert not marker.exists(), "the pickle's code ran"


def test_pickle_builtins_are_refused(tmp_path):
    path = tmp_path / "evil2.npy"
    with open(path, "wb") as f:
        f.write(b"\x93NUMPY\x01\x00")
        header = "{'descr': '|O', 'fortran_order': False, 'shape': (), }"
        header = header + " " * (118 - len(header)) + "\n"
        f.write(len(header).to_bytes(2, "little") + header.encode())
        f.write(pickle.dumps(eval, protocol=2))
    with pytest.raises(UnsafePickleError, match=r"evil2.npy.*builtin_*\.eval"):
        load_poselib_motion(path)


def test_truncated_file_names_file(tmp_path, sword_shield_dir):
    src = (sword_shield_dir / "RL_Avatar_Atk_SlashDown_Motion.npy").read_bytes()
    bad = tmp_path / "cut.npy"
    bad.write_bytes(src[: len(src) // 2])
    with pytest.raises(MotionFormatError, match="cut.npy"):
        load_poselib_motion(bad)


def test_all_sword_shield_clips_load(sword_shield_dir):
    clips, weights = load_dataset(sword_shield_dir / "dataset_reallusion_sword_shield.yaml")
    assert len(clips) == 87 and len(weights) == 87
    for c in clips:
        assert c.node_names[0] == "pelvis" and c.num_joints == 17
        assert 29.8 < c.fps < 30.001 and c.num_frames >= 40
        assert c.global_velocity is not None


def test_poselib_matches_numpy_pickle_load(sword_shield_dir):
    """Our restricted reader returns exactly what numpy's unrestricted loader does."""
    path = sword_shield_dir / "RL_Avatar_Atk_SlashDown_Motion.npy"
    ref = np.load(path, allow_pickle=True).item()  # trusted file, for comparison only
    clip = load_poselib_motion(path)
    assert np.array_equal(clip.local_rotation, ref["rotation"]["arr"])
    assert np.array_equal(clip.root_translation, ref["root_translation"]["arr"])
    assert clip.node_names == list(ref["skeleton_tree"]["node_names"])
    assert clip.fps == float(ref["fps"])


def _tiny_clip(frames: int = 5) -> MotionClip:
    rotation = np.zeros((frames, 2, 4))
    rotation[..., 3] = 1.0
    return MotionClip(
        name="tiny",
        fps=30.0,
        node_names=["pelvis", "torso"],
        parent_indices=np.array([-1, 0]),
        local_translation=np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.2]]),
        root_translation=np.linspace([0, 0, 1.0], [1, 0, 1.0], frames),
        local_rotation=rotation,
    )


def test_npz_roundtrip(tmp_path):
    clip = _tiny_clip()
    path = save_npz_motion(clip, tmp_path / "tiny.npz")
    back = load_npz_motion(path)
    assert back.name == "tiny" and back.node_names == clip.node_names and back.fps == 30.0
    assert np.array_equal(back.local_rotation, clip.local_rotation)
    assert np.array_equal(back.root_translation, clip.root_translation)
    assert back.global_velocity is None
    assert not list(tmp_path.glob(".*tmp")), "temporary file left behind"


def test_npz_missing_field_is_named(tmp_path):
    path = tmp_path / "bad.npz"
    np.savez(path, format=np.array("unimax-motion-1"), fps=np.array(30.0))
    with pytest.raises(MotionFormatError, match=r"bad.npz.*node_names"):
        load_npz_motion(path)


def test_clip_validation_names_field():
    clip = _tiny_clip()
    with pytest.raises(MotionFormatError, match="rotation"):
        MotionClip(**{**clip.__dict__, "local_rotation": clip.local_rotation * 2.0})
    with pytest.raises(MotionFormatError, match="fps"):
        MotionClip(**{**clip.__dict__, "fps": 0.0})


def test_manifest_parsing(tmp_path):
    save_npz_motion(_tiny_clip(), tmp_path / "a.npz")
    (tmp_path / "m.yaml").write_text('motions:\n  - file: "a.npz"\n    weight: 0.5\n')
    entries = read_manifest(tmp_path / "m.yaml")
    assert entries[0].path == tmp_path / "a.npz" and entries[0].weight == 0.5
    assert resolve_dataset(tmp_path)[0].weight == 0.5  # a folder with one manifest uses it
    (tmp_path / "bad.yaml").write_text('motions:\n  - file: "a.npz"\n    wieght: 1\n')
    with pytest.raises(MotionFormatError, match=r"bad.yaml.*wieght"):
        read_manifest(tmp_path / "bad.yaml")
    with pytest.raises(FileNotFoundError, match="nowhere"):
        resolve_dataset(tmp_path / "nowhere")


@pytest.mark.parametrize(
    "body,match",
    [
        ("motions:\n  - file: a.npz\n    weight: .nan\n", r"motions\[0\].weight must be a finite"),
        ("motions:\n  - file: a.npz\n    weight: .inf\n", r"motions\[0\].weight must be a finite"),
        ("motions:\n  - file: a.npz\n    weight: 0\n", "every weight is 0"),
        ("motions:\n  - file: a.npz\n   weight: 1\n  bad", r"not valid YAML at line \d+, column \d+"),
    ],
)
def test_manifest_refuses_unusable_weights_and_broken_yaml(tmp_path, body, match):
    (tmp_path / "m.yaml").write_text(body)
    with pytest.raises(MotionFormatError, match=f"m.yaml: {match}"):
        read_manifest(tmp_path / "m.yaml")
