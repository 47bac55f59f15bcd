"""Reading torch files (checkpoints, encoder artifacts) so that a file can never run code.

``torch.load`` with ``weights_only=True`` builds tensors and plain containers only; anything else
in the pickle is refused. Every loader in unimax goes through :func:`safe_torch_load`, so every
refusal names the file and says why in one line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch


def safe_torch_load(path: str | Path, what: str = "checkpoint", map_location: str | torch.device = "cpu") -> Any:
    """``torch.load`` of tensors and plain containers only (``weights_only``: a file never runs code).

    A truncated file, a non-torch file or one that asks to build other objects is refused with
    a ``ValueError`` naming the file and the reason, without torch's advice to load it unsafely."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {what} at {path}")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:
        lines = [line.strip() for line in str(err).splitlines() if line.strip()]
        # torch's message for a refused object: its advice to load unsafely, then the global it refused
        refused = next((line for line in lines if "GLOBAL" in line or "Unsupported global" in line or "WeightsUnpickler error" in line), None)
        if refused is not None:
            reason = f"it asks to build objects other than tensors and plain containers: {refused}"
        else:
            reason = next((line for line in lines if "weights_only" not in line), type(err).__name__)
        raise ValueError(f"{path}: not a readable {what} ({type(err).__name__}: {reason[:200]})") from None
