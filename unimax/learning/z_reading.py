"""Does the discriminator read z? The reward every skill's z gives to every clip's transitions.

A conditional D pays the policy for performing the skill it was asked for only if its reward
depends on z. This scores two sets of transitions with every clip's center u_n:

* **data**: dataset transitions of clip m (with m's own progress encoding), as D's positives
  (n = m) and mismatches (n ≠ m) are built in training;
* **policy**: the policy's transitions while it performed clip m (its environment's clip, z from
  m's cluster), re-scored with every u_n.

``R[m, n]`` is the mean style reward. A D that reads z has the largest entry of each row on the
diagonal; ``own rank`` counts the other z that pay more than the clip's own. The policy matrix
answers a question the evaluation's judge (the stage-1 encoder) cannot: whether the policy's
motion under z_m is, to the discriminator that trains it, more like clip m than like the others.

    unimax judge-z runs/x --out runs/x/z_reading
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from unimax.learning.checkpoint import read_trainer_checkpoint
from unimax.learning.discriminator import judging, style_reward
from unimax.learning.judge import register_rollout_reading, judging_trainer
from unimax.motion.manifest import short_clip_name


@dataclass
class ZReading:
    """Reward matrices (K, K): rows the clip performed / of the data, columns the center D is given."""

    clip_names: list[str]
    policy: Tensor
    data: Tensor
    policy_samples: Tensor  # (K,) policy transitions per row

    @staticmethod
    def own_rank(matrix: Tensor) -> Tensor:
        """(K,) how many other centers pay more than the row's own (0: the own z pays most)."""
        return (matrix > matrix.diagonal().unsqueeze(1)).sum(1)

    @staticmethod
    def margin(matrix: Tensor) -> Tensor:
        """(K,) own-z reward minus the best other z's."""
        others = matrix.clone()
        others.fill_diagonal_(float("-inf"))
        return matrix.diagonal() - others.max(1).values


@torch.no_grad()
def reward_matrix(disc, condition, samples: Tensor, clips: Tensor, centers: Tensor, scale: float) -> tuple[Tensor, Tensor]:
    """(R (K, K), samples per row (K,)): mean ``scale``·softplus(D(sample, condition(u_n))) over the samples of clip m.

    Rows without samples are NaN. ``condition`` maps centers to D's conditioning (the skill source's ``disc_condition``).
    """
    k = centers.shape[0]
    out = torch.full((k, k), float("nan"))
    counts = torch.bincount(clips, minlength=k)
    with judging(disc):
        for m in range(k):
            rows = samples[clips == m]
            if rows.shape[0] == 0:
                continue
            for n in range(k):
                z = condition(centers[n].expand(rows.shape[0], -1))
                out[m, n] = style_reward(disc(rows, z), scale).mean()
    return out, counts


def read_z(run: str | Path, policy: str | None = None, num_envs: int = 96, steps: int = 300, data_samples: int = 20000,
           deterministic: bool = False, seed: int = 7) -> ZReading:
    """Both matrices for ``run``'s discriminator; the policy is ``run``'s own unless ``policy`` names a checkpoint or snapshot.

    The policy acts for ``steps`` control steps in each of ``num_envs`` environments (one rollout, resets as in
    training), long enough that most transitions are far from the reset states."""
    final = read_trainer_checkpoint(str(run))
    method = final["config"].get("method", "unimax")
    if method != "unimax":  # refused before any environment is built
        raise ValueError(f"{run}: unimax judge-z reads UniMax runs (z from stage-1 clusters); this run's method is {method}")
    trainer, cfg, _ = judging_trainer(run, policy, deterministic=deterministic, num_envs=num_envs, horizon=steps, seed=seed, final=final)
    source, centers = trainer.source, trainer.source.centers()
    trainer.collect(update_normalizer=False)
    samples = trainer.buffer.extras["disc_obs"].reshape(-1, trainer.buffer.extras["disc_obs"].shape[-1])
    clips = torch.stack(trainer._step_clips).reshape(-1)
    policy_matrix, counts = reward_matrix(trainer.disc, source.disc_condition, samples, clips, centers, cfg.disc.reward_scale)
    frames, data_clips, times = source.demos.sample(data_samples, trainer.generator)
    positives = source.disc_samples(frames, times, data_clips, torch.ones_like(data_clips, dtype=torch.bool))
    data_matrix, _ = reward_matrix(trainer.disc, source.disc_condition, positives, data_clips, centers, cfg.disc.reward_scale)
    trainer.env.close()
    return ZReading(list(trainer.lib.clip_names), policy_matrix, data_matrix, counts)


def format_reading(r: ZReading) -> str:
    names = [short_clip_name(n) for n in r.clip_names]
    width = max(len(n) for n in names)
    lines = []
    for title, m in (("policy transitions while performing the row's clip", r.policy), ("dataset transitions of the row's clip", r.data)):
        rank, margin = ZReading.own_rank(m), ZReading.margin(m)
        lines.append(f"\n{title}: mean style reward under each clip's center (columns)")
        lines.append(" " * width + " " + " ".join(f"{n[:6]:>6}" for n in names) + "  own rank  margin")
        for i, name in enumerate(names):
            lines.append(f"{name:>{width}} " + " ".join(f"{float(v):6.2f}" for v in m[i]) + f"  {int(rank[i]):8d}  {float(margin[i]):+6.2f}")
        lines.append(f"own z pays most on {int((rank == 0).sum())} of {len(names)} clips")
    return "\n".join(lines)


def write_reading(r: ZReading, out: str | Path) -> Path:
    """``z_reading.csv`` (one row per matrix entry) and ``z_reading.png`` (both matrices) in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "z_reading.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["transitions", "clip", "center_of", "style_reward"])
        for kind, m in (("policy", r.policy), ("data", r.data)):
            for i, a in enumerate(r.clip_names):
                for j, b in enumerate(r.clip_names):
                    w.writerow([kind, a, b, f"{float(m[i, j]):.6f}"])
    names = [short_clip_name(n) for n in r.clip_names]
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.6))
    for ax, m, title in ((axes[0], r.policy, "policy performing the row's clip"), (axes[1], r.data, "dataset transitions of the row's clip")):
        im = ax.imshow(m.numpy(), cmap="viridis")
        ax.set_xticks(range(len(names)), names, rotation=90, fontsize=7)
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.set_xlabel("center given to D")
        ax.set_title(f"{title}\nown z pays most on {int((ZReading.own_rank(m) == 0).sum())} of {len(names)}", fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle("style reward by the run's discriminator", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "z_reading.png", dpi=110)
    plt.close(fig)
    return out / "z_reading.png"


def register(sub: argparse._SubParsersAction) -> None:
    register_rollout_reading(sub, "judge-z", "does the run's discriminator read z? rewards of every clip's transitions under every clip's center",
                             "z_reading.csv and z_reading.png", read_z, format_reading, write_reading)
