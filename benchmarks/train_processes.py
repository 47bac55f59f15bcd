"""Trainer samples/s in one process against the same environments split over K processes.

    python benchmarks/train_processes.py --motions runs/ss12/manifest.yaml --encoder runs/encoder_ss12

Why: two independent 1-thread training runs side by side on 2 cores log more samples/s together
than one 2-thread run, so data-parallel processes (:mod:`unimax.learning.distributed`: gradients
averaged, normalizers merged) might buy one run more samples per hour. Both runs here train the
same preset on the same total environment count and the same transitions per gradient step
(K processes x N/K environments, each mini-batch and discriminator batch 1/K as big, averaged
over the K processes), so their samples/s compare at an equal algorithm: (a) one process, N
environments, ``--threads`` threads; (b) ``torchrun`` K processes, N/K environments and one
thread each. ``ratio: X`` last: (b) / (a). Measured on 2 cores: docs/EXPERIMENTS.md
("Data-parallel processes on 2 cores").
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile

from unimax.config import load_config
from unimax.learning import distributed as dist_utils
from unimax.learning.unimax_config import UniMaxConfig
from unimax.learning.unimax_trainer import UniMaxTrainer

from train_throughput import trainer_rate  # noqa: E402  (beside this file: python benchmarks/X.py puts benchmarks/ on sys.path)

RESULT = re.compile(r"trainer samples/s: ([0-9.]+)")


def measure(preset: str, overrides: list[str], iterations: int) -> float:
    """Samples/s of the whole run (every process) over ``iterations`` trainer iterations after one warm-up."""
    trainer = UniMaxTrainer(load_config(UniMaxConfig, preset, overrides), quiet=True)
    rate, _ = trainer_rate(trainer, iterations)  # every iteration's all-reduces keep the processes in step
    trainer.env.close()
    return rate


def overrides_for(args: argparse.Namespace, processes: int, threads: int) -> list[str]:
    """The preset's settings at ``args.envs`` environments split over ``processes``, ``threads`` each."""
    cfg = load_config(UniMaxConfig, args.preset, args.set)
    if args.envs % processes or cfg.disc.batch_size % processes or cfg.disc.replay_capacity % processes:
        raise SystemExit(f"--envs {args.envs}, disc.batch_size and disc.replay_capacity must divide by --processes {processes}")
    return [
        f"motions={args.motions}", f"encoder={args.encoder}", f"out={tempfile.mkdtemp(prefix='unimax_bench_procs_')}",
        f"env.num_envs={args.envs // processes}", f"disc.batch_size={cfg.disc.batch_size // processes}",
        f"disc.replay_capacity={cfg.disc.replay_capacity // processes}", f"torch_threads={threads}", f"env.threads={threads}", *args.set,
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="cpu-ss12")
    p.add_argument("--motions", required=True, help="dataset, e.g. runs/ss12/manifest.yaml")
    p.add_argument("--encoder", required=True, help="its stage-1 artifact, e.g. runs/encoder_ss12")
    p.add_argument("--envs", type=int, default=1024, help="environments in all")
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--threads", type=int, default=2, help="threads of the single-process reference")
    p.add_argument("--iterations", type=int, default=4)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a preset override for both runs, e.g. 'networks.actor_hidden=[512,256]'")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)  # one rank of the torchrun part
    args = p.parse_args()
    if args.worker:
        rate = measure(args.preset, overrides_for(args, dist_utils.world_size(), 1), args.iterations)
        if dist_utils.rank() == 0:
            print(f"trainer samples/s: {rate:.1f}", flush=True)
        dist_utils.shutdown()
        return

    single = measure(args.preset, overrides_for(args, 1, args.threads), args.iterations)
    print(f"1 process x {args.threads} threads, {args.envs} envs: {single:7.0f} samples/s", flush=True)
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={args.processes}", __file__, "--worker",
        "--preset", args.preset, "--motions", args.motions, "--encoder", args.encoder, "--envs", str(args.envs), "--iterations", str(args.iterations),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    found = RESULT.search(proc.stdout)
    if proc.returncode != 0 or not found:
        raise SystemExit(f"torchrun failed (rc {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    split = float(found.group(1))
    print(f"{args.processes} processes x 1 thread, {args.envs // args.processes} envs each: {split:7.0f} samples/s", flush=True)
    print(f"ratio: {split / single:.3f}")


if __name__ == "__main__":
    main()
