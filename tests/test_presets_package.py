"""Presets ship as package data: an installed (non-editable) unimax resolves them from any directory.

The real install is in ``.ci/run`` (``pip install --target`` of this tree, then a preset
resolved from another directory); these checks are the fast part of the same contract.
"""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

import unimax
from unimax.config import PRESET_DIR, load_config, preset_names, resolve_preset

PACKAGE = Path(unimax.__file__).resolve().parent
REPO = PACKAGE.parent


def test_presets_live_inside_the_package():
    assert PRESET_DIR.is_relative_to(PACKAGE)
    assert {"cpu-small", "cpu-ss12", "paper", "encoder"} <= set(preset_names())


def test_every_preset_is_listed_as_package_data():
    globs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["unimax"]
    for preset in PRESET_DIR.glob("*.yaml"):
        rel = preset.relative_to(PACKAGE).as_posix()
        assert any(fnmatch.fnmatch(rel, g) for g in globs), f"{rel} is not in pyproject's package-data; an installed unimax would lack it"


def test_there_is_one_preset_folder():
    assert not (REPO / "configs").exists(), "presets live in unimax/presets only; configs/ would be a second copy"


def test_a_preset_resolves_by_name_from_another_directory(tmp_path, monkeypatch):
    from unimax.learning.unimax_config import UniMaxConfig

    monkeypatch.chdir(tmp_path)
    assert resolve_preset("cpu-ss12") == PRESET_DIR / "cpu-ss12.yaml"
    assert load_config(UniMaxConfig, "cpu-ss12").env.num_envs == 1024
