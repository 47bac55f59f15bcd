"""The one command-line contract for a configuration: ``--preset NAME|FILE``, ``--set KEY=VALUE``, ``--help-config``.

Every command that reads a config dataclass (``unimax train``, ``unimax eval``,
``unimax encoder train|compare``, the benchmarks) adds its flags here, so a preset and an
override are spelled the same everywhere. Overrides are a repeatable flag rather than bare
``key=value`` positionals because ``eval`` and ``encoder compare`` already take positionals
(checkpoints, run folders), where a path containing ``=`` would be ambiguous.
"""

from __future__ import annotations

import argparse
from typing import Any

from unimax.config import preset_names


class _HelpConfig(argparse.Action):
    """Print the config keys and exit, like ``--help`` (so required flags need not be given)."""

    def __init__(self, option_strings: list[str], dest: str, config_class: type, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)
        self.config_class = config_class

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: str | None = None) -> None:
        from unimax.config_help import format_config_help

        print(format_config_help(self.config_class))
        parser.exit()


def add_config_arguments(parser: argparse.ArgumentParser, config_class: type, default_preset: str | None = None, example: str = "") -> None:
    """Add ``--preset``, ``--set`` (into ``args.preset``, ``args.overrides``) and ``--help-config`` for ``config_class``."""
    default = f" (default: {default_preset})" if default_preset else " (default: none, the built-in defaults)"
    parser.add_argument("--preset", default=default_preset, metavar="NAME|FILE", help=f"a shipped preset ({', '.join(preset_names())}) or a YAML path{default}")
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override one config key, repeatable" + (f", e.g. --set {example}" if example else "") + "; --help-config lists the keys",
    )
    parser.add_argument("--help-config", action=_HelpConfig, config_class=config_class, help="list every config key with its type, default and description, then exit")
