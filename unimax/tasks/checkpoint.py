"""The high-level trainer's checkpoint: its own format, with the frozen controller inside.

The controller's policy weights travel in every checkpoint (``llc``, ~1 MB for ``models/ss12``),
so a trained task policy evaluates and resumes without the controller's original file, and
can never be paired with another controller by accident.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from unimax.learning.checkpoint import read_formatted_checkpoint

TASK_FORMAT = "unimax.task/1"


def read_task_checkpoint(spec: str | Path) -> dict[str, Any]:
    """A ``unimax train-task`` checkpoint (file or run folder); the error names the file and what it holds instead."""
    return read_formatted_checkpoint(spec, TASK_FORMAT, "high-level task checkpoint", "; `unimax train-task` writes them")
