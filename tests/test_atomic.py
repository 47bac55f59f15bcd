"""Artifacts appear whole or not at all (unimax.atomic)."""

from __future__ import annotations

import pytest

from unimax.atomic import atomic_path, atomic_write_text, remove_stale_temporaries


def test_a_failed_writer_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "report.md"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half of the new")
            raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.md"]


def test_a_finished_writer_replaces_the_file_with_normal_permissions(tmp_path):
    target = tmp_path / "sub" / "video.mp4"
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent and tmp.suffix == ".mp4" and not target.exists()
        tmp.write_bytes(b"frames")
    assert target.read_bytes() == b"frames"
    assert target.stat().st_mode & 0o777 != 0o600  # mkstemp's own mode would hide the file from others


def test_only_our_temporaries_are_stale(tmp_path):
    """What a kill -9 mid-write leaves (named as atomic_path names it) goes; the user's files stay."""
    stale = [tmp_path / ".checkpoint.pt.a1b2c3d4.tmp.pt", tmp_path / ".scalars.csv.zz_9y8x7.tmp.csv", tmp_path / ".state.q1w2e3r4.tmp"]
    mine = [tmp_path / ".hidden", tmp_path / "notes.tmp", tmp_path / ".config.tmpl", tmp_path / ".x.short.tmp"]
    for p in stale + mine:
        p.write_text("")
    assert sorted(remove_stale_temporaries(tmp_path)) == sorted(stale)
    assert not any(p.exists() for p in stale) and all(p.exists() for p in mine)
