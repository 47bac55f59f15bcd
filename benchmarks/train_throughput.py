"""UniMax trainer throughput next to the simulation-only throughput of the same environments, per preset.

    python benchmarks/train_throughput.py --envs 1024

For each preset (default: ``cpu-small`` at its own environment count, then ``cpu-ss12`` at
``--envs``), in one process and on the same data: (a) the environments stepped with random
actions (what physics + observations cost), (b) full trainer iterations (rollout with the
policy, style rewards, PPO and discriminator updates), with where the trainer's time goes.
Then the samples per hour of the last preset against the first, and ``ratio: X`` last
(trainer / simulation of the last preset).

The measurements run in ``--rounds`` interleaved rounds (every preset's (a) then (b), then the
next round) and each figure is the median over rounds: a shared machine's speed drifts by
±15% from one iteration to the next, and measuring (a) once before (b) let that drift into
the ratio.

Data: the ``ss12`` Sword&Shield subset when ``--motions``/``--encoder`` are given (see
unimax/presets/cpu-ss12.yaml), else the built-in clips with a quickly trained encoder.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import torch

from unimax.config import load_config
from unimax.learning.unimax_config import UniMaxConfig
from unimax.learning.unimax_trainer import UniMaxTrainer
from unimax.torch_threads import torch_threads


def sim_only(trainer: UniMaxTrainer, steps: int) -> float:
    """Samples/s of the trainer's environments under uniform random actions."""
    env = trainer.env
    g = torch.Generator().manual_seed(0)
    env.step(torch.rand(env.num_envs, env.num_actions, generator=g) * 2 - 1)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(torch.rand(env.num_envs, env.num_actions, generator=g) * 2 - 1)
    return steps * env.num_envs / (time.perf_counter() - t0)


def trainer_rate(trainer: UniMaxTrainer, iterations: int, warm_up: bool = True) -> tuple[float, dict[str, float]]:
    """Samples/s of whole iterations, and each section's share of their time."""
    if warm_up:
        trainer.iterate()
    shares: dict[str, float] = {}
    t0 = time.perf_counter()
    for _ in range(iterations):
        stats = trainer.iterate()
        for key, value in stats.items():
            if key.startswith("time/") and key not in ("time/collect_s", "time/update_s"):
                shares[key[5:-2]] = shares.get(key[5:-2], 0.0) + value
    total = time.perf_counter() - t0
    samples = iterations * trainer.samples_per_iteration
    return samples / total, {k: v / total for k, v in shares.items()}


def builtin_encoder(folder: str) -> str:
    from unimax.cli import main
    from unimax.motion.builtin_clips import builtin_manifest

    main(["encoder", "train", "--motions", str(builtin_manifest()), "--out", folder, "--epochs", "200", "--quiet"])
    return folder


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--presets",
        nargs="+",
        default=["cpu-small", "cpu-ss12"],
        help="compared presets, each NAME or NAME:key=value,key=value (e.g. cpu-ss12:ppo.num_epochs=1); the last one's ratio is printed last",
    )
    p.add_argument("--envs", type=int, default=1024, help="environments of every preset after the first (the first keeps its own)")
    p.add_argument("--motions", default="", help="dataset (e.g. runs/ss12/manifest.yaml); default: the built-in clips")
    p.add_argument("--encoder", default="", help="its stage-1 artifact (default: trained here on the built-in clips)")
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--sim-steps", type=int, default=32)
    p.add_argument("--rounds", type=int, default=3, help="interleaved measurement rounds; each figure is their median")
    args = p.parse_args()
    if bool(args.motions) != bool(args.encoder):
        p.error("give --motions and --encoder together (or neither, for the built-in clips)")
    encoder = args.encoder or builtin_encoder(tempfile.mkdtemp(prefix="unimax_bench_encoder_"))
    trainers: dict[str, UniMaxTrainer] = {}
    for i, preset in enumerate(args.presets):
        overrides = [f"motions={args.motions}", f"encoder={encoder}", f"out={tempfile.mkdtemp(prefix='unimax_bench_run_')}"]
        if i > 0:
            overrides.append(f"env.num_envs={args.envs}")
        name, _, extra = preset.partition(":")
        trainers[preset] = UniMaxTrainer(load_config(UniMaxConfig, name, overrides + [kv for kv in extra.split(",") if kv]), quiet=True)
    sims: dict[str, list[float]] = {preset: [] for preset in trainers}  # per round
    trains: dict[str, list[float]] = {preset: [] for preset in trainers}
    shares_per_round: dict[str, list[dict[str, float]]] = {preset: [] for preset in trainers}
    for r in range(args.rounds):
        for preset, trainer in trainers.items():
            with torch_threads(trainer.cfg.torch_threads):  # process-wide: each trainer set it when built
                sim = sim_only(trainer, args.sim_steps)
                rate, shares = trainer_rate(trainer, args.iterations, warm_up=r == 0)
            sims[preset].append(sim)
            trains[preset].append(rate)
            shares_per_round[preset].append(shares)
            print(f"  round {r + 1}/{args.rounds} {preset}: simulation only {sim:7.0f} | trainer {rate:7.0f} samples/s | ratio {rate / sim:.3f}", flush=True)
    rates: dict[str, float] = {}
    ratio = float("nan")
    for preset, trainer in trainers.items():
        cfg = trainer.cfg
        sim, rate = statistics.median(sims[preset]), statistics.median(trains[preset])
        ratio = statistics.median(t / s for t, s in zip(trains[preset], sims[preset]))
        shares = {k: statistics.median(sh[k] for sh in shares_per_round[preset]) for k in shares_per_round[preset][0]}
        trainer.env.close()
        rates[preset] = rate
        sections = ", ".join(f"{k} {v:.0%}" for k, v in shares.items())
        print(
            f"{preset:>10} ({cfg.env.num_envs} envs, actor {cfg.networks.actor_hidden}, {cfg.ppo.num_epochs} PPO epochs): simulation only "
            f"{sim:7.0f} samples/s | trainer {rate:7.0f} samples/s ({rate * 3600 / 1e6:.1f}M/h) | time: {sections} | ratio {ratio:.3f} (median of {args.rounds} rounds)",
            flush=True,
        )
    first, last = args.presets[0], args.presets[-1]
    if first != last:
        print(f"samples per hour, {last} / {first}: {rates[last] / rates[first]:.2f}x")
    print(f"ratio: {ratio:.3f}")


if __name__ == "__main__":
    main()
