"""Shared fixtures: the real Sword&Shield data (skipped when absent) and the built-in characters."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

# Tests use small tensors: one thread avoids torch's thread contention on small CPUs.
torch.set_num_threads(1)

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def shared_path(*parts: str) -> Path:
    """A path under ../shared/data, or skip the test with the reason."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent (the real dataset lives in ../shared/data beside the repo)")
    return path


@pytest.fixture(scope="session")
def sword_shield_dir() -> Path:
    return shared_path("ase_sword_shield")


@pytest.fixture(scope="session")
def ase_mjcf_dir() -> Path:
    return shared_path("ase_mjcf")


@pytest.fixture(scope="session")
def warrior():
    from unimax.character import load_character

    return load_character("warrior")


@pytest.fixture(scope="session")
def humanoid():
    from unimax.character import load_character

    return load_character("humanoid")


@pytest.fixture(scope="session")
def sword_shield_lib(sword_shield_dir, warrior):
    from unimax.motion.motion_lib import MotionLib

    return MotionLib.from_path(sword_shield_dir, warrior)


SS12_MODEL = Path(__file__).resolve().parents[1] / "models" / "ss12"


@pytest.fixture(scope="session")
def ss12_model(sword_shield_dir, tmp_path_factory) -> tuple[str, str]:
    """(models/ss12, its motions): the shipped controller and the ss12 manifest over ../shared/data, or skip."""
    from unimax.data.subset import preset_clips, write_subset_manifest

    if not (SS12_MODEL / "checkpoint.pt").is_file():
        pytest.skip(f"{SS12_MODEL} is not here (models/README.md says how it is made)")
    manifest = tmp_path_factory.mktemp("ss12") / "manifest.yaml"
    write_subset_manifest(str(sword_shield_dir), preset_clips("ss12"), manifest)
    return str(SS12_MODEL), str(manifest)


class HoldZeroTargets:
    """A policy holding PD targets at 0 rad on every hinge: the default pose, which stands (tests/test_sim_pd.py)."""

    def __init__(self, character) -> None:
        offset, scale = character.pd_target_offset_scale()
        self.action = (-torch.as_tensor(offset) / torch.as_tensor(scale)).to(torch.float32)

    def __call__(self, obs, z, clock):
        return self.action.expand(obs.shape[0], -1)
