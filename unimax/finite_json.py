"""JSON text of results that may hold NaN or infinity (an empty protocol, a failed fit).

``json.dumps`` writes ``NaN`` and ``Infinity`` by default, which strict JSON readers
(``jq``, browsers, most other languages) refuse. Metrics files are meant to be read by
anything, so a non-finite number is written as ``null``: "no value", which is what it means.
"""

from __future__ import annotations

import json
import math
from typing import Any


def finite(obj: Any) -> Any:
    """``obj`` with every non-finite float (nested in dicts, lists, tuples) replaced by ``None``."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj


def dumps_finite(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`finite` ``(obj)``; ``allow_nan=False`` makes a missed case an error, not bad JSON."""
    return json.dumps(finite(obj), allow_nan=False, **kwargs)
