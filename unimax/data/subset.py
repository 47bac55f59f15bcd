"""A manifest of a few clips of a dataset, e.g. the Sword&Shield subsets a CPU run learns from.

    unimax data subset ase-sword-shield --clips Idle_Battle Atk_SlashDown Atk_Stab \
        Shield_BlockUp Shield_BlockDown --out runs/ss5/manifest.yaml
    unimax data subset ase-sword-shield --preset ss12 --out runs/ss12/manifest.yaml

Named subsets (:data:`SUBSET_PRESETS`) ship as clip names only, never the data. ``ss12`` is
the project's yardstick for comparing settings and methods on a CPU budget (chance
controllability 1/12 = 8.3%); it is chosen to serve every later protocol: diversity
(RunForward, Dodgle_Right), the location and steering tasks (locomotion), the strike task
(attacks) and completeness (two combos).

Clips are named by their short name (``Atk_Stab`` for ``RL_Avatar_Atk_Stab_Motion.npy``),
case-insensitively, or by any part of the file name that picks out exactly one clip. The
manifest lists the files by absolute path, so the licensed data stays where it was
fetched and every command (``encoder train``, ``train``, ``eval``) takes it as ``--motions``.
"""

from __future__ import annotations

from pathlib import Path

from unimax.data.sources import resolve_motion_source
from unimax.motion.manifest import ManifestEntry, resolve_dataset, short_clip_name, write_manifest


SUBSET_PRESETS: dict[str, tuple[str, ...]] = {
    "ss12": (
        "Idle_Battle", "WalkForward01", "RunForward", "RunLeft", "RunRight", "Dodgle_Right",
        "Atk_SlashDown", "Atk_Stab", "Atk_Kick", "Atk_2xCombo01", "Atk_3xCombo01", "Shield_BlockUp",
    ),
}


def preset_clips(name: str) -> list[str]:
    """The clip names of a named subset."""
    if name not in SUBSET_PRESETS:
        raise ValueError(f"unknown subset preset {name!r}; known: {', '.join(sorted(SUBSET_PRESETS))}")
    return list(SUBSET_PRESETS[name])


def pick_clips(entries: list[ManifestEntry], names: list[str], source: str = "dataset") -> list[ManifestEntry]:
    """The entries named by ``names``, in their order: an exact short name wins, else a unique substring."""
    picked = []
    for name in names:
        query = name.lower()
        exact = [e for e in entries if short_clip_name(e.path.stem).lower() == query or e.path.stem.lower() == query]
        hits = exact or [e for e in entries if query in e.path.stem.lower()]
        if len(hits) != 1:
            found = ", ".join(short_clip_name(e.path.stem) for e in hits[:8]) or "none"
            raise ValueError(f"{source}: clip {name!r} must name exactly one clip; matches: {found}")
        if hits[0] in picked:
            raise ValueError(f"{source}: clip {name!r} is listed twice")
        picked.append(hits[0])
    return picked


def write_subset_manifest(source: str, names: list[str], out: str | Path) -> list[ManifestEntry]:
    """Write a manifest of the named clips of ``source`` (a folder, manifest or dataset name), equal weights."""
    if not names:
        raise ValueError("give at least one clip name")
    root = resolve_motion_source(source)
    picked = pick_clips(resolve_dataset(root), names, str(root))
    write_manifest([e.path for e in picked], out, f"{len(picked)} clips of {root.resolve()} (unimax data subset)")
    return picked
