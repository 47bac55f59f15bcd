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
    "unimax.learning.pack",
    "unimax.demo",
    "unimax.eval.commands",
    "unimax.viz.policy_video",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="unimax", description="Uniformly distributed skill embeddings for simulated characters.")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, FileNotFoundError, ValueError) as err:
        print(f"unimax: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
