"""One way to change torch's intra-op thread count for a block: set it, run, put it back.

``torch.set_num_threads`` is process-wide. A library function that sets it and returns
leaves every later caller (a test, the trainer's other stages) on its setting, so every
scoped change goes through :func:`torch_threads`, which restores the previous count even
when the block raises.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import torch


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads (``n <= 0``: leave the setting), then restore it."""
    previous = torch.get_num_threads()
    if n <= 0 or n == previous:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
