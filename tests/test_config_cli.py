"""One command-line contract for configurations: --preset, --set, --help-config on every command."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from unimax.cli import build_parser, main
from unimax.config_help import describe_config, field_comments, format_config_help
from unimax.encoder.config import EncoderConfig
from unimax.eval.config import EvalConfig
from unimax.learning.unimax_config import UniMaxConfig

# each command that reads a config, with the arguments it needs besides the config flags
CONFIG_COMMANDS = {
    "train": (["train"], UniMaxConfig),
    "eval": (["eval", "oracle", "--out", "o"], EvalConfig),
    "encoder train": (["encoder", "train", "--motions", "m", "--out", "o"], EncoderConfig),
    "encoder compare": (["encoder", "compare"], EncoderConfig),
}


@pytest.mark.parametrize("command", sorted(CONFIG_COMMANDS))
def test_every_config_command_takes_preset_and_repeated_set(command):
    argv, _ = CONFIG_COMMANDS[command]
    args = build_parser().parse_args([*argv, "--preset", "my.yaml", "--set", "a.b=1", "--set", "c=[1, 2]"])
    assert args.preset == "my.yaml" and args.overrides == ["a.b=1", "c=[1, 2]"]


@pytest.mark.parametrize("command", sorted(CONFIG_COMMANDS))
def test_the_old_config_flag_is_gone(command, capsys):
    argv, _ = CONFIG_COMMANDS[command]
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--config", "encoder"])
    assert exit_info.value.code == 2 and "--config" in capsys.readouterr().err


def test_bare_key_value_overrides_are_refused_with_the_new_spelling(capsys):
    # the preset does not exist, so the old parser would have failed later, at loading, with rc 2 and no hint
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--preset", "no-such-preset", "env.num_envs=8"])
    assert exit_info.value.code == 2
    assert "unrecognized arguments: env.num_envs=8; config overrides are given as --set KEY=VALUE" in capsys.readouterr().err


def test_train_help_points_to_help_config(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = capsys.readouterr().out
    assert "--help-config" in out and "every config key" in out and "--set KEY=VALUE" in out


@pytest.mark.parametrize("command", sorted(CONFIG_COMMANDS))
def test_help_config_lists_every_key_with_type_default_and_description(command, capsys):
    _, config_class = CONFIG_COMMANDS[command]
    with pytest.raises(SystemExit) as exit_info:
        main([*command.split(), "--help-config"])  # like --help: the required arguments need not be given
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    rows = describe_config(config_class)
    for row in rows:
        assert f"  {row.key}  {row.type} = " in out, row.key
        assert row.help, f"{config_class.__name__}.{row.key} has no comment to describe it (add one beside the field)"


def test_help_config_shows_choices_nested_keys_and_the_comment():
    text = format_config_help(UniMaxConfig)
    assert "  networks.activation  relu|tanh|elu|silu = 'relu'\n      hidden-layer nonlinearity" in text
    assert "  ppo.value_clip  float|None = 0.2\n" in text
    assert "  skills.progress_space  normalized|raw = 'normalized'\n      where φ is added:" in text


@dataclass
class _Documented:
    """A class whose fields are documented both ways the help reader accepts."""

    plain: int = 1  # a trailing comment
    # a block of comment lines
    # just above the field
    block: list[int] = field(default_factory=lambda: [1])

    silent: bool = False


def test_field_comments_come_from_trailing_comments_or_the_block_above():
    assert field_comments(_Documented) == {"plain": "a trailing comment", "block": "a block of comment lines just above the field"}
