"""Train unimax's PPO on a Gymnasium MuJoCo task and print the final mean episodic return.

    python benchmarks/ppo_gymnasium.py --env Hopper-v5 --steps 1000000 --out runs/ppo_hopper

The last line printed is ``final_mean_episodic_return=<value>``: the mean return of the
last 10 training episodes (stochastic policy), the quantity CleanRL's benchmark tables
report for ``ppo_continuous_action`` at 1M steps. Needs the ``rl`` extra (Gymnasium):
``pip install -e '.[rl]'``; without it the script says so and exits 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gym_ppo import GymPPOConfig, train  # noqa: E402  (beside this file; gymnasium is imported only when training)

MISSING_GYMNASIUM = "benchmarks/ppo_gymnasium.py needs gymnasium: pip install -e '.[rl]'"


def gymnasium_available() -> bool:
    """Whether the ``rl`` extra is installed (a fresh ``pip install -e .`` has no Gymnasium)."""
    import importlib.util

    return importlib.util.find_spec("gymnasium") is not None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--num-envs", type=int, default=1)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--out", type=Path, default=None, help="folder for config, episodes.csv, checkpoint")
    args = parser.parse_args(argv)
    if not gymnasium_available():
        print(MISSING_GYMNASIUM, file=sys.stderr)
        return 2

    config = GymPPOConfig(
        env_id=args.env, total_steps=args.steps, num_envs=args.num_envs, seed=args.seed, torch_threads=args.threads
    )
    print(f"config: {dataclasses.asdict(config)}", flush=True)
    result = train(config, out_dir=args.out, log=lambda line: print(line, flush=True))
    print(
        f"steps={result.steps} wall_seconds={result.wall_seconds:.0f} episodes={len(result.episode_returns)} "
        f"eval_mean_return(deterministic,{config.eval_episodes} eps)={result.eval_mean_return:.1f}"
    )
    print(f"final_mean_episodic_return={result.final_mean_return:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
