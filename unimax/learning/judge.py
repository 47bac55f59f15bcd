"""Style reward under one fixed discriminator: did the policy's motion improve, or only its judge?

The style reward logged during training comes from a discriminator that learns beside the
policy. It can fall while the policy improves, because the judge becomes stricter (its
conditional accuracy on dataset transitions rises from chance to ~90% in a CPU run). To
measure the policy alone, every policy here acts in the same fresh environments (same
seed, same starts and skills, normalizers frozen) and one discriminator (the run's final
one) scores all of their transitions.

    unimax judge runs/x --policies init runs/x/snapshots/iter_000200.pt runs/x

A run's own discriminator is biased against its own late policies (it was trained on
their samples); to judge run y, pass another run of the same dataset and settings as
``run``: ``unimax judge runs/x --policies init runs/y/snapshots/*.pt runs/y --out runs/judge_y``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any, Callable

import torch

from unimax.config import _build
from unimax.learning.checkpoint import read_trainer_checkpoint
from unimax.learning.unimax_config import UniMaxConfig

INITIAL = "init"  # the policy the run started from (rebuilt from its seed)


def judging_trainer(run: str | Path, policy: str | None = None, deterministic: bool = False, num_envs: int | None = None,
                    horizon: int | None = None, seed: int | None = None, final: dict | None = None, quiet: bool = True):
    """(trainer, config, the policy's checkpoint or None for ``INITIAL``): fresh environments of ``run``'s config with ``run``'s final discriminator and ``policy``
    (a checkpoint or snapshot; ``INITIAL``: the untrained one; None: ``run``'s own). ``deterministic`` sets the
    policy's std to e^-20 (its mean action); ``num_envs``, ``horizon`` and ``seed`` replace the run's."""
    from unimax.learning.unimax_trainer import UniMaxTrainer

    final = final if final is not None else read_trainer_checkpoint(str(run))
    if final["config"].get("method") == "calm":
        raise ValueError(
            f"{run}: unimax judge scores UniMax runs only; a CALM policy's z comes from its own encoder, which a snapshot "
            "would have to bring into the judge's rollouts (not implemented). Evaluate CALM snapshots with `unimax eval`."
        )
    cfg = _build(UniMaxConfig, final["config"], "", str(run))
    cfg = dataclasses.replace(cfg, out=str(Path(run) / "judge"))
    if num_envs is not None:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=num_envs))
    if horizon is not None:
        cfg = dataclasses.replace(cfg, horizon=horizon)
    if seed is not None:
        cfg = dataclasses.replace(cfg, seed=seed)
    trainer = UniMaxTrainer(cfg, quiet=quiet)  # the config's seed: the same environments, starts and skills for every policy
    state = None
    if policy != INITIAL:
        state = final if policy is None else read_trainer_checkpoint(policy)
        if state.get("dataset_hash") != final["dataset_hash"]:
            raise ValueError(f"{policy} was trained on another dataset than {run}")
        space, run_space = state["config"]["skills"]["progress_space"], final["config"]["skills"]["progress_space"]
        if space != run_space:
            raise ValueError(f"{policy} adds its progress encoding in {space!r} space, {run} in {run_space!r}: the judge would feed it the wrong input")
        trainer.policy.load_state_dict(state["ppo"]["policy"])
    trainer.disc.load_state_dict(final["disc"])
    if deterministic:
        with torch.no_grad():
            trainer.policy.log_std.fill_(-20.0)
    return trainer, cfg, state


def judge_policies(run: str | Path, policies: list[str], iterations: int = 4, deterministic: bool = False, quiet: bool = True) -> list[dict]:
    """Mean style reward per step and episode length of each policy, all scored by ``run``'s discriminator.

    ``deterministic`` acts with each policy's mean action (its std set to e^-20), which
    compares what the policies learned apart from how much exploration noise they carry.
    """
    final = read_trainer_checkpoint(str(run))
    rows = []
    for spec in policies:
        trainer, _, state = judging_trainer(run, spec, deterministic=deterministic, final=final, quiet=quiet)
        rewards, lengths = [], []
        for _ in range(iterations):
            trainer.collect(update_normalizer=spec == INITIAL)  # the untrained policy learns its statistics as in training
            rewards.append(trainer.compute_rewards().mean())
            lengths.extend(trainer.stats.lengths)
            trainer.stats.pop()
        samples = 0 if state is None else int(state.get("samples", 0))
        rows.append({
            "policy": spec,
            "trained_samples": samples,
            "style_reward": float(torch.stack(rewards).mean()),
            "episode_length": float(torch.tensor(lengths).mean()) if lengths else float("nan"),
            "episodes": len(lengths),
            "deterministic": deterministic,
        })
    return rows


def write_judgement(rows: list[dict], out: str | Path, judge: str) -> Path:
    """``judge.csv`` and ``judge.png`` (style reward and episode length against trained samples) in ``out``."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "judge.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    x = [r["trained_samples"] / 1e6 for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, key, label in ((axes[0], "style_reward", "style reward per step"), (axes[1], "episode_length", "episode length (judge's rollouts)")):
        ax.plot(x, [r[key] for r in rows], "o-")
        ax.set_xlabel("trained samples (millions)")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(f"every policy scored by one fixed discriminator: {judge}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "judge.png", dpi=120)
    plt.close(fig)
    return out / "judge.png"


def register_rollout_reading(sub: argparse._SubParsersAction, name: str, help: str, outputs: str,
                             read: Callable[..., Any], format_reading: Callable[[Any], str], write: Callable[[Any, str], Path]) -> None:
    """A command that rolls out one policy of a run, reads it with the run's own D and prints (and with --out writes) the reading:
    ``read(run, policy, num_envs=, steps=, deterministic=)``, ``format_reading(reading)``, ``write(reading, out)`` (judge-z, judge-features)."""
    p = sub.add_parser(name, help=help)
    p.add_argument("run", help="UniMax training run folder (its checkpoint.pt supplies the discriminator, config and policy)")
    p.add_argument("--policy", default=None, help="another checkpoint or snapshot to roll out (default: the run's own policy)")
    p.add_argument("--envs", type=int, default=96, help="environments of the policy's rollouts")
    p.add_argument("--steps", type=int, default=300, help="control steps of the policy in each environment (one rollout)")
    p.add_argument("--deterministic", action="store_true", help="mean actions instead of sampled ones (as in training)")
    p.add_argument("--out", default=None, help=f"folder for {outputs} (default: print the table only)")

    def run(args: argparse.Namespace) -> int:
        reading = read(args.run, args.policy, num_envs=args.envs, steps=args.steps, deterministic=args.deterministic)
        print(format_reading(reading))
        if args.out:
            print(f"wrote {write(reading, args.out)}")
        return 0

    p.set_defaults(func=run)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("judge", help="score policies of a run with one fixed discriminator (the run's final one)")
    p.add_argument("run", help="training run folder (its checkpoint.pt supplies the discriminator and config)")
    p.add_argument("--policies", nargs="+", default=None, help=f"checkpoints or snapshots to score; '{INITIAL}' = the untrained policy (default: {INITIAL}, the snapshots, the run)")
    p.add_argument("--iterations", type=int, default=4, help="rollouts of `horizon` steps in every environment per policy")
    p.add_argument("--deterministic", action="store_true", help="mean actions instead of sampled ones (as in training)")
    p.add_argument("--out", default=None, help="folder for judge.csv and judge.png (default: print the table only)")
    p.set_defaults(func=run_judge)


def run_judge(args: argparse.Namespace) -> int:
    policies = args.policies or [INITIAL, *sorted(str(p) for p in (Path(args.run) / "snapshots").glob("*.pt")), args.run]
    rows = judge_policies(args.run, policies, iterations=args.iterations, deterministic=args.deterministic)
    print("| policy | trained samples | style reward (final D) | episode length | episodes |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['policy']} | {r['trained_samples']:,} | {r['style_reward']:.4f} | {r['episode_length']:.1f} | {r['episodes']} |")
    if args.out:
        print(f"wrote {write_judgement(rows, args.out, str(args.run))}")
    return 0
