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


# -- choices are Literal fields, checked by the loader ----------------------------------------------


@pytest.mark.parametrize(
    "key, bad, allowed",
    [
        ("networks.activation", "relu6", "['relu', 'tanh', 'elu', 'silu']"),
        ("skills.progress_space", "normalised", "['normalized', 'raw']"),
        ("env.backend", "mjxx", "['mujoco', 'mjx']"),
        ("env.init_mode", "hybird", "['default', 'start', 'random', 'hybrid']"),
        ("ppo.lr_schedule", "cosine", "['constant', 'linear']"),
        ("networks.latent_scale", "sqrt", "['sqrt_dim', 'unit']"),
        ("disc.loss.reduction", "mean", "['paper', 'calm']"),
    ],
)
def test_a_bad_choice_names_the_key_and_the_allowed_values(key, bad, allowed):
    from unimax.learning.unimax_config import UniMaxConfig

    with pytest.raises(ConfigError) as err:
        load_config(UniMaxConfig, "cpu-small", [f"{key}={bad}"])
    assert f"command line: '{key}' must be one of {allowed}, got '{bad}'" in str(err.value)


def test_a_bad_choice_suggests_the_closest_value(tmp_path):
    from unimax.encoder.config import EncoderConfig

    p = tmp_path / "enc.yaml"
    p.write_text("features:\n  name: ampp\n")
    with pytest.raises(ConfigError, match=r"enc.yaml: 'features.name' must be one of \['amp', 'policy'\], got 'ampp' \(did you mean 'amp'\?\)"):
        load_config(EncoderConfig, p)


# free text: paths, names of data, filters; every other string field must be a Literal of its choices
FREE_TEXT_KEYS = {"motions", "encoder", "out", "character", "env.character", "env.motion_file", "diversity.clips", "completeness.clip_filter", "neighbours"}


def test_no_config_choice_is_a_plain_string():
    from unimax.config_help import describe_config
    from unimax.encoder.config import EncoderConfig
    from unimax.eval.config import EvalConfig
    from unimax.learning.unimax_config import UniMaxConfig

    plain = {row.key for cls in (UniMaxConfig, EvalConfig, EncoderConfig) for row in describe_config(cls) if row.type in ("str", "list[str]")}
    assert plain == FREE_TEXT_KEYS, f"make {sorted(plain - FREE_TEXT_KEYS)} Literal fields (or add them here if they are free text)"


def test_frame_feature_choices_are_the_registered_features():
    from typing import get_args

    from unimax.encoder.config import FrameFeature
    from unimax.encoder.features import FRAME_FEATURES

    assert set(get_args(FrameFeature)) == set(FRAME_FEATURES)
