"""One motion-source rule (unimax.data.sources): trainer, evaluator and environment read a spec alike."""

from __future__ import annotations

from pathlib import Path

import pytest

from unimax.data.sources import resolve_motion_source
from unimax.motion.builtin_clips import MANIFEST_PATH
from unimax.motion.motion_lib import MotionLib

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


class _Loaded(Exception):
    """Raised by the patched MotionLib.from_path: carries the path an entry point resolved."""


@pytest.fixture
def capture_path(monkeypatch):
    def from_path(cls, path, character, **kwargs):
        raise _Loaded(Path(path))

    monkeypatch.setattr(MotionLib, "from_path", classmethod(from_path))


def _trainer(spec: str) -> Path:
    from unimax.config import load_config
    from unimax.learning.unimax_config import UniMaxConfig
    from unimax.learning.unimax_trainer import UniMaxTrainer

    UniMaxTrainer(load_config(UniMaxConfig, "cpu-small", [f"motions={spec}", "torch_threads=1"]), quiet=True)
    raise AssertionError("the trainer loaded no motions")


def _evaluator(spec: str) -> Path:
    from unimax.eval.config import EvalConfig
    from unimax.eval.loading import load_motions

    load_motions(EvalConfig(motions=spec))
    raise AssertionError("the evaluator loaded no motions")


def _environment(spec: str) -> Path:
    from unimax.envs.character_env import CharacterEnv
    from unimax.envs.config import CharacterEnvConfig

    CharacterEnv(CharacterEnvConfig(motion_file=spec, num_envs=1, threads=1, init_mode="start"))
    raise AssertionError("the environment loaded no motions")


ENTRY_POINTS = {"trainer": _trainer, "eval": _evaluator, "env": _environment}


def _resolved(entry: str, spec: str) -> Path:
    with pytest.raises(_Loaded) as got:
        ENTRY_POINTS[entry](spec)
    return got.value.args[0]


def _specs(monkeypatch) -> dict[str, Path]:
    specs = {"": MANIFEST_PATH, "builtin": MANIFEST_PATH, str(MANIFEST_PATH.parent): MANIFEST_PATH.parent}
    if (SHARED / "ase_sword_shield" / "SHA256SUMS").is_file():
        monkeypatch.setenv("UNIMAX_DATA", str(SHARED))
        specs["ase-sword-shield"] = specs["ase_sword_shield"] = SHARED / "ase_sword_shield"
    return specs


def test_the_three_entry_points_resolve_a_spec_to_the_same_path(capture_path, monkeypatch):
    for spec, expected in _specs(monkeypatch).items():
        got = {entry: _resolved(entry, spec) for entry in ENTRY_POINTS}
        assert set(got.values()) == {expected}, f"spec {spec!r}: {got}"


@pytest.mark.parametrize("entry", sorted(ENTRY_POINTS))
def test_an_unknown_spec_is_refused_alike(capture_path, entry):
    with pytest.raises(FileNotFoundError, match=r"motions 'no_such_motions' is neither an existing path nor a known dataset name \(ase-sword-shield.*\) or 'builtin'"):
        ENTRY_POINTS[entry]("no_such_motions")


def test_a_dataset_not_fetched_says_how_to_fetch_it(monkeypatch, tmp_path):
    monkeypatch.setenv("UNIMAX_DATA", str(tmp_path))
    with pytest.raises(FileNotFoundError, match=r"ase_sword_shield.*unimax data fetch ase-sword-shield"):
        resolve_motion_source("ase-sword-shield")


def test_a_path_wins_over_a_name(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "builtin").mkdir()
    (tmp_path / "ase-sword-shield").mkdir()
    assert resolve_motion_source("ase-sword-shield") == Path("ase-sword-shield")
    assert resolve_motion_source("builtin") == MANIFEST_PATH  # "" and builtin are names, tested first


def test_defaults_kept(capture_path, monkeypatch):
    """What users rely on: the trainer's "" is the built-in clips, eval's default is the Sword&Shield set,
    and a default-pose environment given nothing loads nothing."""
    from unimax.envs.character_env import CharacterEnv
    from unimax.envs.config import CharacterEnvConfig
    from unimax.eval.config import EvalConfig

    assert EvalConfig().motions == "ase-sword-shield"
    assert _resolved("trainer", "") == MANIFEST_PATH
    env = CharacterEnv(CharacterEnvConfig(num_envs=1, threads=1, init_mode="default"))
    assert env.motion_lib is None
