"""How often random PD targets blow up the simulation, per physics rate.

    python benchmarks/sim_stability.py --motions runs/ss12/manifest.yaml --character warrior --sim-hz 120 150

Every clip's first frame starts ``--rollouts-per-clip`` characters; each gets a fresh uniform
action in [-1, 1] (a PD target anywhere in its joint's range) every control step for ``--steps``
steps, with no early termination. A blow-up (|qpos| or |qvel| beyond the environment's limit, or
MuJoCo's own error) is what the backend resets and counts. A policy's exploration early in
training is like this; a rate at which random targets never blow up leaves nothing to exploit.
The explicit PD stiffness is what limits the step (docs/EXPERIMENTS.md, "Simulation blow-ups").
The last line is ``blow-ups: X% of rollouts at R Hz`` for the last rate given.
"""

from __future__ import annotations

import argparse
import time

import torch

from unimax.character import load_character
from unimax.data.sources import resolve_motion_source
from unimax.envs.character_env import CharacterEnv
from unimax.envs.config import CharacterEnvConfig
from unimax.motion.motion_lib import MotionLib


def rollouts_with_blowups(lib: MotionLib, sim_hz: float, per_clip: int, steps: int, threads: int, seed: int) -> tuple[torch.Tensor, float]:
    """(per-clip share of rollouts with at least one blow-up, seconds) under random actions."""
    n = per_clip * lib.num_clips
    cfg = CharacterEnvConfig(
        character=lib.character.name, num_envs=n, threads=threads, sim_hz=sim_hz, episode_length=steps + 1, init_mode="start", early_termination=False, seed=seed,
    )
    env = CharacterEnv(cfg, motion_lib=lib, character=lib.character)
    clips = torch.arange(lib.num_clips).repeat_interleave(per_clip)
    env.reset_envs(None, clip_ids=clips, times=torch.zeros(n, dtype=torch.float64), default_pose=False)
    gen = torch.Generator().manual_seed(seed)
    failed = torch.zeros(n, dtype=torch.bool)
    start = time.perf_counter()
    try:
        for _ in range(steps):
            _, _, _, _, info = env.step(torch.rand(n, env.num_actions, generator=gen) * 2 - 1)
            failed |= info["sim_failed"]
    finally:
        env.close()
    return failed.reshape(lib.num_clips, per_clip).float().mean(1), time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--motions", default="builtin", help="a manifest, motion file or dataset name (unimax.data.sources)")
    ap.add_argument("--character", default="warrior")
    ap.add_argument("--sim-hz", type=float, nargs="+", default=[120.0, 150.0], help="physics rates (multiples of the 30 Hz control rate)")
    ap.add_argument("--rollouts-per-clip", type=int, default=16)
    ap.add_argument("--steps", type=int, default=150, help="control steps per rollout (30 per second)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    lib = MotionLib.from_path(resolve_motion_source(args.motions), load_character(args.character))
    line = ""
    for hz in args.sim_hz:
        per_clip, seconds = rollouts_with_blowups(lib, hz, args.rollouts_per_clip, args.steps, args.threads, args.seed)
        worst = per_clip.argsort(descending=True)[:3].tolist()
        print(f"{hz:g} Hz: {100 * per_clip.mean():.0f}% of {per_clip.numel() * args.rollouts_per_clip} rollouts blew up ({seconds:.1f} s); "
              f"worst clips: {', '.join(f'{lib.clip_names[i]} {100 * per_clip[i]:.0f}%' for i in worst)}")
        line = f"blow-ups: {100 * per_clip.mean():.1f}% of rollouts at {hz:g} Hz"
    print(line)


if __name__ == "__main__":
    main()
