"""The one thread-count context manager and the one JSON finite-cleaner."""

from __future__ import annotations

import json

import pytest
import torch

from unimax.finite_json import dumps_finite, finite
from unimax.torch_threads import torch_threads


def test_torch_threads_sets_the_count_for_the_block_and_restores_it_even_on_error():
    before = torch.get_num_threads()
    inside = before + 1
    with pytest.raises(RuntimeError):
        with torch_threads(inside):
            assert torch.get_num_threads() == inside
            raise RuntimeError("boom")
    assert torch.get_num_threads() == before
    with torch_threads(0):
        assert torch.get_num_threads() == before


def test_non_finite_numbers_become_null_and_the_text_is_strict_json():
    data = {"a": float("nan"), "b": [1.0, float("inf"), (2, -float("inf"))], "c": "nan", "d": 3}
    assert finite(data) == {"a": None, "b": [1.0, None, [2, None]], "c": "nan", "d": 3}
    text = dumps_finite(data, indent=1)
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}")) == finite(data)
