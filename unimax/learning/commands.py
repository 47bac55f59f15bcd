"""``unimax train``: stage 2, the UniMax low-level controller."""

from __future__ import annotations

import argparse

from unimax.config import load_config
from unimax.config_cli import add_config_arguments
from unimax.learning.unimax_config import UniMaxConfig


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the low-level UniMax controller (stage 2)")
    add_config_arguments(p, UniMaxConfig, default_preset="cpu-small", example="env.num_envs=128 --set out=runs/x")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt exactly (logs after it are cut back)")
    p.add_argument("--overwrite", action="store_true", help="delete the run already in OUT and start clean (without it, an OUT that holds a run is refused)")
    p.add_argument("--max-iterations", type=int, default=None, help="stop after this many iterations (checkpointed)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run_train)


def run_train(args: argparse.Namespace) -> int:
    from unimax.learning import distributed as dist_utils
    from unimax.learning.unimax_trainer import train_from_config

    cfg = load_config(UniMaxConfig, args.preset, args.overrides)
    try:
        trainer = train_from_config(cfg, resume=args.resume, overwrite=args.overwrite, quiet=args.quiet, max_iterations=args.max_iterations)
        trainer.env.close()
    finally:
        dist_utils.shutdown()
    print(f"checkpoint: {trainer.out / 'checkpoint.pt'}  samples: {trainer.samples}  iterations: {trainer.iteration}")
    return 0
