"""Throughput of the character environment against raw ``mujoco.batch`` stepping.

    python benchmarks/sim_throughput.py --envs 1024 --threads 2

In one run it measures

(a) raw: ``mujoco.batch.Batch`` on the character's own model, the same number of
    simulations, threads and substeps per control step, fresh random PD targets
    every control step (nothing else);
(b) env: ``CharacterEnv.step`` with random actions in [-1, 1], i.e. PD targets,
    physics, policy observations, discriminator observations with history,
    terminations and resets (hybrid initialization when the Sword&Shield data is
    present beside the repo, else default-pose starts).

A "sample" is one control step of one environment. The two are measured in
alternating rounds and the ratio is the median of the per-round ratios, so that load
from other processes on a shared machine hits both alike. The last line is
``ratio: X`` (env / raw).
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np
import torch

from unimax.character import load_character
from unimax.envs.character_env import CharacterEnv
from unimax.envs.config import CharacterEnvConfig
from unimax.motion.motion_lib import MotionLib

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ase_sword_shield"


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


class RawBatch:
    """Bare ``mujoco.batch`` stepping with random PD targets."""

    def __init__(self, character, num_envs: int, threads: int, substeps: int, seed: int) -> None:
        self.batch = mujoco.batch.Batch(character.model, nsim=num_envs, nthread=threads)
        self.batch.bind("qpos")[:] = character.standing_qpos()
        self.batch.forward()
        self.ctrl = self.batch.bind("ctrl")
        self.offset, self.scale = character.pd_target_offset_scale()
        self.substeps = substeps
        self.rng = np.random.default_rng(seed)

    def step(self) -> None:
        self.ctrl[:] = self.offset + self.scale * self.rng.uniform(-1.0, 1.0, size=self.ctrl.shape)
        self.batch.step(nstep=self.substeps)


class RandomActions:
    """One ``env.step`` under fresh uniform actions in [-1, 1] per call; counts the resets it caused
    (reading them is a host sync, so a timed call ends with its work done on any device)."""

    def __init__(self, env: CharacterEnv, generator: torch.Generator) -> None:
        self.env, self.generator = env, generator
        self.actions = torch.empty(env.num_envs, env.num_actions)
        self.resets = 0

    def __call__(self) -> None:
        self.actions.uniform_(-1.0, 1.0, generator=self.generator)
        _, _, terminated, truncated, _ = self.env.step(self.actions)
        self.resets += int((terminated | truncated).sum())


def run_for(step, seconds: float) -> tuple[int, float]:
    """Call ``step`` until ``seconds`` have passed; return (calls, elapsed)."""
    calls = 0
    start = time.perf_counter()
    while True:
        step()
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return calls, elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--character", default="warrior")
    parser.add_argument("--substeps", type=int, default=4, help="physics steps per control step (120 Hz / 30 Hz)")
    parser.add_argument("--rounds", type=int, default=10, help="alternating raw/env measurement rounds")
    parser.add_argument("--seconds", type=float, default=1.5, help="duration of each measurement in a round")
    parser.add_argument("--motion", default=str(DATA), help="motion dataset for hybrid starts ('' for default-pose starts)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--compile", type=int, default=1, choices=(0, 1), help="torch.compile the observation functions (CharacterEnvConfig.compile_observations)")
    parser.add_argument("--disc-history", type=int, default=CharacterEnvConfig.disc_history, help="discriminator frames per observation (CharacterEnvConfig.disc_history; the paper's pair: 2)")
    parser.add_argument("--torch-threads", type=int, default=CharacterEnvConfig.torch_threads, help="torch threads inside env.step (CharacterEnvConfig.torch_threads)")
    parser.add_argument("--persistent", type=int, default=int(CharacterEnvConfig.persistent_physics), choices=(0, 1), help="one MjData per simulation (CharacterEnvConfig.persistent_physics; the raw reference is never persistent)")
    args = parser.parse_args()

    character = load_character(args.character)
    n = args.envs
    print(f"character {character.name}: {character.num_bodies} bodies, {character.num_dofs} DoF; envs {n}, threads {args.threads}, "
          f"substeps {args.substeps}, torch threads {torch.get_num_threads()}")

    motion_lib = None
    if args.motion and Path(args.motion).exists():
        motion_lib = MotionLib.from_path(args.motion, character)
        print(f"motions: {motion_lib.num_clips} clips from {args.motion} (hybrid starts)")
    else:
        print("motions: none (default-pose starts)")

    m0 = rss_mb()
    raw = RawBatch(character, n, args.threads, args.substeps, args.seed)
    raw.step()
    m1 = rss_mb()
    cfg = dict(
        character=args.character,
        num_envs=n,
        threads=args.threads,
        sim_hz=120.0,
        control_hz=120.0 / args.substeps,
        init_mode="hybrid" if motion_lib is not None else "default",
        seed=args.seed,
        torch_threads=args.torch_threads,
        disc_history=args.disc_history,
        persistent_physics=bool(args.persistent),
    )
    # memory of the environment itself (an eager one: torch.compile's one-off memory is not per environment)
    probe = CharacterEnv(CharacterEnvConfig(**cfg), motion_lib=motion_lib, character=character)
    probe.step(torch.zeros(n, probe.num_actions))
    m2 = rss_mb()
    del probe
    gc.collect()
    cfg = CharacterEnvConfig(**cfg, compile_observations=bool(args.compile))
    t0 = time.perf_counter()
    env = CharacterEnv(cfg, motion_lib=motion_lib, character=character)
    env_step = RandomActions(env, torch.Generator().manual_seed(args.seed))
    for _ in range(3):  # with compile_observations the first calls compile (row counts vary: dynamic shapes)
        env_step()
    print(f"env ready in {time.perf_counter() - t0:.1f} s (compile_observations={bool(args.compile)}, torch threads in step: {cfg.torch_threads})")

    raw_rates, env_rates, ratios = [], [], []
    env_calls = 0
    for r in range(args.rounds):
        calls, dt = run_for(raw.step, args.seconds)
        raw_rate = calls * n / dt
        calls, dt = run_for(env_step, args.seconds)
        env_calls += calls
        env_rate = calls * n / dt
        raw_rates.append(raw_rate)
        env_rates.append(env_rate)
        ratios.append(env_rate / raw_rate)
        print(f"round {r}: raw {raw_rate:9.0f}  env {env_rate:9.0f}  ratio {env_rate / raw_rate:.3f}")

    per_1024 = 1024.0 / n
    print(f"raw mujoco.batch: {statistics.median(raw_rates):.0f} samples/s (median of rounds; physics steps/s x{args.substeps})")
    print(f"env step:         {statistics.median(env_rates):.0f} samples/s (median of rounds; incl. observations, "
          f"discriminator observations, resets: {env_step.resets} resets in {env_calls + 3} steps, {env.sim.num_failures} failed simulations)")
    print(f"memory per 1024 envs: raw batch {(m1 - m0) * per_1024:.1f} MB, env (batch + buffers) {(m2 - m1) * per_1024:.1f} MB")
    print(f"ratio: {statistics.median(ratios):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
