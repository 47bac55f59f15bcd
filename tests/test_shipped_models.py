"""The controllers committed under ``models/`` still do what their card (models/README.md) says.

A change to the environment, the observation or the physics that silently breaks a shipped
controller would otherwise show up only as a character collapsing in a new user's demo. Each
model is rolled out deterministically for 10 s from every clip's first frame, conditioned on the
clip's center, and must stay up on every clip but at most one (the cards report all clips up for
both models). Deterministic actions are reproducible on one machine; the one clip of margin is for
another CPU's floating point, and for ss12 it is still the issue's 90% bar (11 of 12).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import SS12_MODEL

BUILTIN_MODEL = Path(__file__).resolve().parents[1] / "models" / "builtin"
MAX_CLIPS_DOWN = 1


def _survival(model: Path, lib) -> dict:
    from unimax.eval.config import SurvivalConfig
    from unimax.eval.survival import model_survival

    return model_survival(str(model), lib, SurvivalConfig(steps=300, rollouts_per_clip=1, sampled_actions=False), sim_threads=1, log=lambda *_: None)


def test_the_shipped_builtin_controller_stays_up_on_every_builtin_clip():
    if not (BUILTIN_MODEL / "checkpoint.pt").is_file():
        pytest.skip(f"{BUILTIN_MODEL} is not here (models/README.md says whether one ships)")
    from unimax.character import load_character
    from unimax.motion.builtin_clips import builtin_manifest
    from unimax.motion.motion_lib import MotionLib

    lib = MotionLib.from_path(builtin_manifest(), load_character("warrior"))
    m = _survival(BUILTIN_MODEL, lib)
    fallen = [name for name, rate in m["per_clip"].items() if rate < 1.0]
    assert len(fallen) <= MAX_CLIPS_DOWN, f"models/builtin falls within 10 s on {fallen} ({m['per_clip_seconds_up']})"
    assert m["sim_failures"] == 0


def test_the_shipped_ss12_controller_stays_up_on_every_ss12_clip(ss12_model):
    from unimax.character import load_character
    from unimax.eval.loading import read_checkpoint
    from unimax.motion.motion_lib import MotionLib

    model, motions = ss12_model
    lib = MotionLib.from_path(motions, load_character(read_checkpoint(f"{model}/checkpoint.pt")["character"]))
    m = _survival(Path(model), lib)
    fallen = [name for name, rate in m["per_clip"].items() if rate < 1.0]
    assert len(fallen) <= MAX_CLIPS_DOWN, f"models/ss12 falls within 10 s on {fallen} ({m['per_clip_seconds_up']})"
    assert m["sim_failures"] == 0
