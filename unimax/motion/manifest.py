"""Datasets of clips: ASE manifests (``motions: - file: …, weight: …``), folders, single files."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from unimax.atomic import atomic_write_text
from unimax.config import read_yaml_file
from unimax.motion.clip import MotionClip, MotionFormatError
from unimax.motion.deepmimic_io import load_deepmimic_motion, looks_like_deepmimic_motion
from unimax.motion.npz_io import load_npz_motion
from unimax.motion.poselib_io import load_poselib_motion

MOTION_SUFFIXES = (".npy", ".npz", ".txt")  # .txt: DeepMimic's JSON motions


@dataclass(frozen=True)
class ManifestEntry:
    path: Path
    weight: float


def short_clip_name(stem: str) -> str:
    """RL_Avatar_Atk_Stab_Motion -> Atk_Stab (the ASE files' prefix and suffix dropped)."""
    stem = stem[len("RL_Avatar_") :] if stem.startswith("RL_Avatar_") else stem
    return stem[: -len("_Motion")] if stem.endswith("_Motion") else stem


def load_motion_file(path: str | Path) -> MotionClip:
    """Read one clip, choosing the reader by suffix."""
    path = Path(path)
    if path.suffix == ".npy":
        return load_poselib_motion(path)
    if path.suffix == ".npz":
        return load_npz_motion(path)
    if path.suffix == ".txt":
        return load_deepmimic_motion(path)
    raise MotionFormatError(f"{path}: unknown motion file type '{path.suffix}' (expected one of {MOTION_SUFFIXES})")


def read_manifest(path: str | Path) -> list[ManifestEntry]:
    """Parse an ASE-style YAML manifest; paths are relative to the manifest's folder."""
    path = Path(path)
    data = read_yaml_file(path, MotionFormatError)
    if not isinstance(data, dict) or "motions" not in data:
        raise MotionFormatError(f"{path}: a manifest needs a top-level 'motions' list")
    motions = data["motions"]
    if not isinstance(motions, list) or not motions:
        raise MotionFormatError(f"{path}: 'motions' must be a non-empty list")
    entries = []
    for i, item in enumerate(motions):
        if not isinstance(item, dict) or "file" not in item:
            raise MotionFormatError(f"{path}: motions[{i}] needs a 'file' key")
        unknown = set(item) - {"file", "weight"}
        if unknown:
            raise MotionFormatError(f"{path}: motions[{i}] has unknown key(s) {sorted(unknown)}")
        weight = item.get("weight", 1.0)
        if not isinstance(weight, (int, float)) or isinstance(weight, bool) or not math.isfinite(weight) or weight < 0:
            raise MotionFormatError(f"{path}: motions[{i}].weight must be a finite non-negative number, got {weight!r}")
        entries.append(ManifestEntry(path.parent / str(item["file"]), float(weight)))
    if sum(e.weight for e in entries) <= 0:
        raise MotionFormatError(f"{path}: every weight is 0; at least one clip must have a positive weight to be sampled")
    return entries


def write_manifest(files: list[Path], out: str | Path, comment: str, relative: bool = False) -> Path:
    """Write a manifest of ``files`` (equal weights) atomically: by absolute path, or with
    ``relative`` by paths from the manifest's folder (a dataset's own manifest moves with it)."""
    out = Path(out)
    base = out.parent.resolve()
    rows = [{"file": str(Path(f).resolve().relative_to(base) if relative else Path(f).resolve()), "weight": 1.0} for f in files]
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, f"# {comment}\n" + yaml.safe_dump({"motions": rows}, sort_keys=False))
    return out


def resolve_dataset(path: str | Path) -> list[ManifestEntry]:
    """A manifest, a folder of clips (equal weights; its single manifest if it has one), or one file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no motion file, folder or manifest at {path}")
    if path.is_dir():
        manifests = sorted(path.glob("*.yaml")) + sorted(path.glob("*.yml"))
        if len(manifests) == 1:
            return read_manifest(manifests[0])
        files = sorted(p for p in path.iterdir() if p.suffix in MOTION_SUFFIXES and (p.suffix != ".txt" or looks_like_deepmimic_motion(p)))
        if not files:
            raise FileNotFoundError(f"{path}: folder holds no {MOTION_SUFFIXES} motion files")
        return [ManifestEntry(p, 1.0) for p in files]
    if path.suffix in (".yaml", ".yml"):
        return read_manifest(path)
    return [ManifestEntry(path, 1.0)]


def load_dataset(path: str | Path) -> tuple[list[MotionClip], list[float]]:
    entries = resolve_dataset(path)
    return [load_motion_file(e.path) for e in entries], [e.weight for e in entries]
