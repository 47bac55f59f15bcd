"""The paper's ablations (Sec. 7.4, Fig. 10) as presets: cpu-ss12 with exactly the ablated keys changed."""

from __future__ import annotations

from typing import Any

import pytest

from unimax.config import load_config, resolve_preset, to_dict
from unimax.encoder.config import METHODS
from unimax.learning.unimax_config import UniMaxConfig


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _differences(a: UniMaxConfig, b: UniMaxConfig) -> dict[str, tuple[Any, Any]]:
    fa, fb = _flatten(to_dict(a)), _flatten(to_dict(b))
    return {k: (fa[k], fb[k]) for k in fa if fa[k] != fb[k]}


BASE = load_config(UniMaxConfig, "cpu-ss12")


@pytest.mark.parametrize(
    "preset, expected",
    [
        ("cpu-ss12-no-ee", {"skills.center_prob": 1.0, "out": "runs/unimax_cpu_ss12_no_ee"}),
        ("cpu-ss12-random-centers", {"encoder": "runs/encoder_ss12_random", "out": "runs/unimax_cpu_ss12_random_centers"}),
    ],
)
def test_ablation_differs_from_cpu_ss12_only_in_its_keys(preset, expected):
    diff = _differences(BASE, load_config(UniMaxConfig, preset))
    assert {k: new for k, (_, new) in diff.items()} == expected
    assert BASE.skills.center_prob == 0.5  # the base really has Embedding Expansion


def test_ablation_presets_say_what_they_ablate():
    for name in ("cpu-ss12-no-ee", "cpu-ss12-random-centers"):
        text = resolve_preset(name).read_text()
        assert "Figure 10" in text and "Section 7.4" in text, name
    assert "--method random" in resolve_preset("cpu-ss12-random-centers").read_text()
    assert "random" in METHODS  # the stage-1 method the random-centers preset's comment runs
