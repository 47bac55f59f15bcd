"""Atomic checkpoints and exact resume.

A checkpoint holds everything a run needs to continue as if never stopped: model and
optimizer states, normalizers, counters, and every random number generator (torch,
numpy, python, and any ``torch.Generator`` the caller owns). It is written to a temp
file in the same folder, fsynced, then renamed over the old one, so a kill at any
moment leaves either the previous or the new checkpoint, never a torn one.
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from unimax.atomic import atomic_path
from unimax.torch_files import safe_torch_load


def _numpy_state_to_plain(state: tuple) -> dict[str, Any]:
    name, keys, pos, has_gauss, cached = state
    return {"name": name, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos), "has_gauss": int(has_gauss), "cached": float(cached)}


def _numpy_state_from_plain(d: dict[str, Any]) -> tuple:
    return (d["name"], d["keys"].numpy().astype(np.uint32), d["pos"], d["has_gauss"], d["cached"])


def rng_state(generators: dict[str, torch.Generator] | None = None) -> dict[str, Any]:
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": _numpy_state_to_plain(np.random.get_state()),
        "python": random.getstate(),
    }
    for name, gen in (generators or {}).items():
        state[f"gen:{name}"] = gen.get_state()
    return state


def restore_rng_state(state: dict[str, Any], generators: dict[str, torch.Generator] | None = None) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(_numpy_state_from_plain(state["numpy"]))
    random.setstate(state["python"])
    for name, gen in (generators or {}).items():
        key = f"gen:{name}"
        if key not in state:
            raise KeyError(f"checkpoint has no state for generator '{name}' (has: {sorted(k[4:] for k in state if k.startswith('gen:'))})")
        gen.set_state(state[key])


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` with ``torch.save`` atomically (:func:`unimax.atomic.atomic_path`)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            torch.save(payload, f)
    return path


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    return safe_torch_load(path, "checkpoint", map_location)
