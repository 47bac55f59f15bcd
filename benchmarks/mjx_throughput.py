"""The character environment on the MJX backend against the backend's bare step, at GPU batch sizes.

    python benchmarks/mjx_throughput.py --envs 3072 4096     # on a GPU (benchmarks/gpu_check.sh)
    python benchmarks/mjx_throughput.py --envs 2 --rounds 1 --seconds 0.1   # a CPU smoke run

For each environment count, in one process:

(a) backend: ``MjxSim`` (``unimax.sim.mjx_backend``) stepping the warrior with fresh random PD
    targets every control step, substeps as the presets' 150 Hz / 30 Hz (nothing else);
(b) env: ``CharacterEnv.step`` on that backend with random actions in [-1, 1]: PD targets,
    physics, policy and discriminator observations (2 frames, as ``cpu-ss12``), terminations
    and resets (hybrid starts from ``--motions`` when given, else default-pose starts).

A "sample" is one control step of one environment. (a) and (b) alternate in rounds and each
figure is the median of the rounds; every timed step ends in a device sync (the step's
failure mask read on the host), so the rates are of finished work. The first steps compile
(XLA), and their time is printed separately. The last line is ``ratio: X`` (env / backend)
of the last environment count.

JAX takes 75% of a GPU's memory at its first call unless told otherwise; this script sets
``XLA_PYTHON_CLIENT_PREALLOCATE=false`` (before JAX is imported) so that torch, which holds the
environment's tensors on the same device, finds memory too.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import torch  # noqa: E402

from unimax.character import load_character  # noqa: E402
from unimax.envs.character_env import CharacterEnv  # noqa: E402
from unimax.envs.config import CharacterEnvConfig  # noqa: E402
from unimax.motion.motion_lib import MotionLib  # noqa: E402
from unimax.sim import make_sim  # noqa: E402

from sim_throughput import RandomActions, run_for  # noqa: E402  (benchmarks/, the script's folder)

SIM_HZ, CONTROL_HZ = 150.0, 30.0  # the presets' rates (unimax/envs/config.py)


def rate(step, num_envs: int, seconds: float) -> float:
    """Samples/s of ``step`` (ending in a host sync) called for ``seconds``."""
    calls, elapsed = run_for(step, seconds)
    return calls * num_envs / elapsed


def measure(num_envs: int, motion_lib: MotionLib | None, rounds: int, seconds: float, seed: int) -> float:
    """Print one environment count's rates; return its env / backend ratio (median of rounds)."""
    character = load_character("warrior")
    substeps = int(round(SIM_HZ / CONTROL_HZ))
    gen = torch.Generator().manual_seed(seed)

    t0 = time.perf_counter()
    sim = make_sim("mjx", character, num_envs, sim_hz=SIM_HZ)
    offset, scale = (torch.as_tensor(x, dtype=torch.float32) for x in character.pd_target_offset_scale())

    def backend_step() -> None:
        targets = offset + scale * (torch.rand(num_envs, character.num_dofs, generator=gen) * 2 - 1)
        sim.set_pd_targets(targets)
        bool(sim.step(substeps).any())  # the failure mask on the host: a device sync

    backend_step()
    backend_ready = time.perf_counter() - t0

    cfg = CharacterEnvConfig(
        backend="mjx", num_envs=num_envs, sim_hz=SIM_HZ, control_hz=CONTROL_HZ, disc_history=2,
        init_mode="hybrid" if motion_lib is not None else "default", seed=seed,
    )
    t0 = time.perf_counter()
    env = CharacterEnv(cfg, motion_lib=motion_lib, character=character)
    env_step = RandomActions(env, gen)
    for _ in range(3):  # resets change the rows being written: let every path compile
        env_step()
    env_ready = time.perf_counter() - t0
    print(f"envs {num_envs} on {env.device}: backend compiled in {backend_ready:.1f} s, env in {env_ready:.1f} s", flush=True)

    backend_rates, env_rates = [], []
    for r in range(rounds):
        backend_rates.append(rate(backend_step, num_envs, seconds))
        env_rates.append(rate(env_step, num_envs, seconds))
        print(f"  round {r + 1}/{rounds}: backend {backend_rates[-1]:9.0f} | env {env_rates[-1]:9.0f} samples/s | ratio {env_rates[-1] / backend_rates[-1]:.3f}", flush=True)
    ratio = statistics.median(e / b for e, b in zip(env_rates, backend_rates))
    print(
        f"envs {num_envs}: backend {statistics.median(backend_rates):.0f} samples/s, env {statistics.median(env_rates):.0f} samples/s "
        f"({statistics.median(env_rates) * 3600 / 1e6:.0f}M/h; {env_step.resets} resets, {env.sim.num_failures} failed simulations) | ratio {ratio:.3f}",
        flush=True,
    )
    env.close()
    return ratio


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, nargs="+", default=[3072, 4096])
    p.add_argument("--motions", default="", help="motion source for hybrid starts (a manifest or dataset folder); default: default-pose starts")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seconds", type=float, default=5.0, help="duration of each measurement in a round")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    import jax

    print(f"jax {jax.__version__}, devices {jax.devices()}; torch {torch.__version__}, cuda {torch.cuda.is_available()}", flush=True)
    motion_lib = MotionLib.from_path(args.motions, load_character("warrior")) if args.motions else None
    ratio = float("nan")
    for n in args.envs:
        ratio = measure(n, motion_lib, args.rounds, args.seconds, args.seed)
    print(f"ratio: {ratio:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
