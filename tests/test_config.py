"""Typed configuration: presets, overrides, and errors that name the bad key."""

from dataclasses import dataclass, field
from typing import Literal

import pytest

from unimax.config import ConfigError, load_config, parse_overrides


@dataclass
class Inner:
    lr: float = 1e-3
    layers: list[int] = field(default_factory=lambda: [64, 64])


@dataclass
class Outer:
    name: str = "x"
    envs: int = 4
    mode: Literal["a", "b"] = "a"
    fast: bool = False
    inner: Inner = field(default_factory=Inner)


def test_defaults_and_overrides():
    cfg = load_config(Outer, overrides=["envs=8", "inner.lr=0.5", "inner.layers=[1,2]", "fast=true", "mode=b"])
    assert cfg.envs == 8 and cfg.inner.lr == 0.5 and cfg.inner.layers == [1, 2] and cfg.fast is True and cfg.mode == "b"


def test_preset_file(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("envs: 16\ninner:\n  lr: 0.1\n")
    cfg = load_config(Outer, p, ["inner.lr=0.2"])
    assert cfg.envs == 16 and cfg.inner.lr == 0.2 and cfg.inner.layers == [64, 64]


def test_unknown_key_in_preset_is_named(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("inner:\n  lrr: 0.1\n")
    with pytest.raises(ConfigError, match=r"p.yaml.*unknown key 'inner.lrr'.*did you mean 'lr'"):
        load_config(Outer, p)


def test_unknown_override_is_named():
    with pytest.raises(ConfigError, match=r"command line.*unknown key 'nmae'"):
        load_config(Outer, overrides=["nmae=y"])


def test_wrong_types_are_named():
    with pytest.raises(ConfigError, match="'envs' must be an integer"):
        load_config(Outer, overrides=["envs=many"])
    with pytest.raises(ConfigError, match=r"'mode' must be one of \['a', 'b'\]"):
        load_config(Outer, overrides=["mode=c"])
    with pytest.raises(ConfigError, match="'fast' must be a boolean"):
        load_config(Outer, overrides=["fast=3"])
    with pytest.raises(ConfigError, match=r"'inner' must be a mapping"):
        load_config(Outer, overrides=["inner=3"])


def test_missing_preset_lists_known():
    with pytest.raises(ConfigError, match="no preset 'nope'"):
        load_config(Outer, "nope")


def test_override_syntax():
    assert parse_overrides(["a.b.c=1", "d=x"]) == {"a": {"b": {"c": 1}}, "d": "x"}
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["novalue"])


def test_a_preset_with_broken_yaml_names_the_file_and_line(tmp_path):
    from unimax.config import ConfigError, load_config
    from unimax.learning.unimax_config import UniMaxConfig

    bad = tmp_path / "bad.yaml"
    bad.write_text("ppo:\n  learning_rate: 0.1\n   clip: [0.2\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: not valid YAML at line 3, column \d+"):
        load_config(UniMaxConfig, bad)
