"""What tells the policy's transitions from the dataset's? Separability of each part of D's observation.

An adversarial style reward is only as useful as what the discriminator bases it on. If one part of
its observation alone separates the policy's transitions from the data's, D can pay on that part and
ignore the rest: the policy is then graded on it, whatever else it does. This fits, for each part of
the discriminator frame (:func:`unimax.envs.observations.discriminator_frame_layout`: root height,
root rotation, root velocities, joint rotations, joint velocities, key bodies), over the frames of
D's history, a logistic regression on the standardized features and their squares (so a difference
in spread counts, not only one in mean) and reports its accuracy on held-out transitions: 0.5 is
indistinguishable, 1.0 is separable by that part alone. Beside it, the median norm of the part on
each side, which says in what direction they differ.

    unimax judge-features runs/x [--deterministic] --out runs/x/features
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from unimax.envs.observations import discriminator_frame_layout
from unimax.learning.checkpoint import read_trainer_checkpoint
from unimax.learning.judge import register_rollout_reading, judging_trainer


@dataclass
class FeatureRow:
    part: str
    dims: int
    accuracy: float  # held-out accuracy of a logistic regression on the part alone (0.5: no difference)
    data_norm: float  # median norm of the part over the dataset's transitions
    policy_norm: float  # the same over the policy's


def separability(a: Tensor, b: Tensor, generator: torch.Generator, holdout: float = 0.3, squares: bool = True, l2: float = 1e-4) -> float:
    """Held-out accuracy of a logistic regression telling rows of ``a`` (N, d) from rows of ``b`` (M, d).

    The classes are balanced by subsampling the larger one; features are standardized on the
    training split; with ``squares`` the squared standardized features are added, so that two
    sets differing only in spread are separable too."""
    n = min(a.shape[0], b.shape[0])
    a = a[torch.randperm(a.shape[0], generator=generator)[:n]].double()
    b = b[torch.randperm(b.shape[0], generator=generator)[:n]].double()
    x, y = torch.cat([a, b]), torch.cat([torch.zeros(n), torch.ones(n)]).double()
    order = torch.randperm(2 * n, generator=generator)
    x, y = x[order], y[order]
    k = int(round((1.0 - holdout) * 2 * n))
    mu, sd = x[:k].mean(0), x[:k].std(0).clamp_min(1e-8)
    x = (x - mu) / sd
    if squares:
        x = torch.cat([x, x.square() - 1.0], dim=1)
    w = torch.zeros(x.shape[1], dtype=torch.float64, requires_grad=True)
    bias = torch.zeros(1, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w, bias], max_iter=200, line_search_fn="strong_wolfe")

    def closure() -> Tensor:
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(x[:k] @ w + bias, y[:k]) + l2 * w.square().sum()
        loss.backward()
        return loss

    opt.step(closure)
    with torch.no_grad():
        return float(((x[k:] @ w + bias > 0).double() == y[k:]).double().mean())


def part_separability(data: Tensor, policy: Tensor, layout: dict[str, slice], generator: torch.Generator) -> list[FeatureRow]:
    """One :class:`FeatureRow` per part of ``layout`` and one for the whole frame; ``data`` (N, H, F), ``policy`` (M, H, F)."""
    rows = []
    parts = {**layout, "all": slice(0, data.shape[-1])}
    for name, sl in parts.items():
        a, b = data[:, :, sl].reshape(data.shape[0], -1), policy[:, :, sl].reshape(policy.shape[0], -1)
        rows.append(FeatureRow(name, a.shape[1], separability(a, b, generator), float(a.norm(dim=1).median()), float(b.norm(dim=1).median())))
    return rows


def read_features(run: str | Path, policy: str | None = None, num_envs: int = 96, steps: int = 300, data_samples: int = 20000,
                  deterministic: bool = False, seed: int = 7) -> list[FeatureRow]:
    """:func:`part_separability` of ``run``'s policy (or ``policy``, a checkpoint or snapshot) against the run's dataset.

    The policy acts ``steps`` control steps in ``num_envs`` environments (resets as in training);
    the dataset's transitions are drawn as D's positives are (:meth:`unimax.learning.skills.DemoSampler.sample`)."""
    final = read_trainer_checkpoint(str(run))
    if final["config"].get("skills", {}).get("progress_space", "normalized") != "normalized":
        raise ValueError(f"{run}: judge-features reads runs whose progress encoding is concatenated after normalization "
                         "(skills.progress_space: normalized); in 'raw' space it is added to the frames themselves")
    trainer, _, _ = judging_trainer(run, policy, deterministic=deterministic, num_envs=num_envs, horizon=steps, seed=seed, final=final)
    trainer.collect(update_normalizer=False)
    data, _, _ = trainer.source.demos.sample(data_samples, trainer.generator)
    h, f = data.shape[1:]
    obs = trainer.buffer.extras["disc_obs"]
    frames = obs.reshape(-1, obs.shape[-1])[:, : h * f].reshape(-1, h, f)  # [frames | progress]: the frames
    rows = part_separability(data.float(), frames.float(), discriminator_frame_layout(trainer.character), torch.Generator().manual_seed(seed))
    trainer.env.close()
    return rows


def format_features(rows: list[FeatureRow]) -> str:
    lines = ["part of D's frame (all history frames)   dims  held-out accuracy  median norm: data / policy"]
    lines += [f"{r.part:>38}  {r.dims:5d}  {r.accuracy:17.3f}  {r.data_norm:8.2f} / {r.policy_norm:.2f}" for r in rows]
    return "\n".join(lines)


def write_features(rows: list[FeatureRow], out: str | Path) -> Path:
    """``features.csv`` and ``features.png`` (accuracy per part) in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "features.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["part", "dims", "accuracy", "data_norm_median", "policy_norm_median"])
        for r in rows:
            w.writerow([r.part, r.dims, f"{r.accuracy:.4f}", f"{r.data_norm:.4f}", f"{r.policy_norm:.4f}"])
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.barh([r.part for r in rows][::-1], [r.accuracy for r in rows][::-1], color="tab:blue")
    ax.axvline(0.5, color="k", lw=0.8, ls="--")
    ax.set_xlim(0.4, 1.0)
    ax.set_xlabel("held-out accuracy telling policy from data (0.5: indistinguishable)")
    ax.set_title("what tells the policy's transitions from the dataset's", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "features.png", dpi=110)
    plt.close(fig)
    return out / "features.png"


def register(sub: argparse._SubParsersAction) -> None:
    register_rollout_reading(sub, "judge-features", "which parts of the discriminator's observation tell the run's policy from the data",
                             "features.csv and features.png", read_features, format_features, write_features)
