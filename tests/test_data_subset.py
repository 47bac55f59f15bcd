"""`unimax data subset`: a manifest of named clips that every command reads like the full dataset."""

from __future__ import annotations

import shutil

import pytest

from unimax.data.subset import write_subset_manifest
from unimax.motion.builtin_clips import BUILTIN_DIR
from unimax.motion.manifest import resolve_dataset, short_clip_name


@pytest.fixture()
def folder(tmp_path):
    """The built-in clips under ASE-style file names."""
    for f in BUILTIN_DIR.glob("*.npz"):
        shutil.copy(f, tmp_path / f"RL_Avatar_{f.stem}_Motion.npz")
    return tmp_path


def test_short_names():
    assert short_clip_name("RL_Avatar_Atk_Stab_Motion") == "Atk_Stab"
    assert short_clip_name("squat") == "squat"


def test_subset_keeps_the_order_asked_and_resolves_like_a_dataset(folder, tmp_path):
    out = tmp_path / "sub" / "manifest.yaml"
    picked = write_subset_manifest(str(folder), ["THRUST", "idle", "step_in"], out)
    assert [short_clip_name(e.path.stem) for e in picked] == ["thrust", "idle", "step_in_place"]
    entries = resolve_dataset(out)
    assert [e.path.name for e in entries] == ["RL_Avatar_thrust_Motion.npz", "RL_Avatar_idle_Motion.npz", "RL_Avatar_step_in_place_Motion.npz"]
    assert all(e.path.is_absolute() and e.path.exists() and e.weight == 1.0 for e in entries)


def test_subset_refuses_ambiguous_missing_and_repeated_names(folder, tmp_path):
    out = tmp_path / "m.yaml"
    with pytest.raises(ValueError, match="exactly one clip; matches: .*squat.*step_in_place|exactly one clip; matches: .*step_in_place.*squat"):
        write_subset_manifest(str(folder), ["s"], out)
    with pytest.raises(ValueError, match="'kick' must name exactly one clip; matches: none"):
        write_subset_manifest(str(folder), ["kick"], out)
    with pytest.raises(ValueError, match="listed twice"):
        write_subset_manifest(str(folder), ["idle", "IDLE"], out)
    with pytest.raises(FileNotFoundError, match="neither an existing path nor a known dataset"):
        write_subset_manifest(str(tmp_path / "nowhere"), ["idle"], out)
    assert not out.exists()


def test_ss12_preset_names_twelve_distinct_sword_shield_clips(sword_shield_dir, tmp_path):
    from unimax.cli import main
    from unimax.data.subset import preset_clips

    out = tmp_path / "ss12.yaml"
    assert main(["data", "subset", str(sword_shield_dir), "--preset", "ss12", "--out", str(out)]) == 0
    entries = resolve_dataset(out)
    assert [short_clip_name(e.path.stem) for e in entries] == preset_clips("ss12")
    assert len({e.path.read_bytes() for e in entries}) == 12  # no byte-identical twins among them
    assert main(["data", "subset", str(sword_shield_dir), "--preset", "ss13", "--out", str(out)]) == 2
