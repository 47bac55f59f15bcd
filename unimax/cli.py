"""The ``unimax`` command.

Each command group lives next to the code it drives and exposes
``register(subparsers)``; this file only lists them, so adding a command never
means editing someone else's module.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from unimax.config import ConfigError

# (module, help) — each module defines register(subparsers) that adds one sub-command
COMMAND_MODULES: list[str] = [
    "unimax.data.commands",
    "unimax.motion.commands",
    "unimax.encoder.commands",
    "unimax.learning.commands",
    "unimax.learning.judge",
    "unimax.learning.z_reading",
    "unimax.learning.feature_reading",
    "unimax.learning.pack",
    "unimax.demo",
    "unimax.eval.commands",
    "unimax.eval.compare_commands",
    "unimax.tasks.commands",
    "unimax.viz.policy_video",
    "unimax.export.commands",
    "unimax.apps.commands",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="unimax", description="Uniformly distributed skill embeddings for simulated characters.")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        # bare key=value was `unimax train`'s old override spelling; every command now takes --set
        hint = "; config overrides are given as --set KEY=VALUE" if any("=" in a and not a.startswith("-") for a in unknown) else ""
        parser.error(f"unrecognized arguments: {' '.join(unknown)}{hint}")
    try:
        return int(args.func(args) or 0)
    except (ConfigError, FileNotFoundError, ValueError) as err:
        print(f"unimax: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
