"""Training of Stage 1 and of the encoders it is compared with.

- ``classification`` (the paper): softmax cross-entropy over clip labels on the
  L2-normalized features; centers are the renormalized class means.
- ``metric`` (the paper's comparison): the same network without a head, trained to
  maximize the mean squared distance between embeddings of *different* clips. On the
  unit sphere ``|z_i - z_j|² = 2 - 2 z_i·z_j``, so the loss is the mean cosine over
  different-clip pairs, computed exactly from class sums in O(W·E):
  ``Σ_{y_i≠y_j} z_i·z_j = |Σ_i z_i|² - Σ_c |Σ_{i∈c} z_i|²``.
- ``random``: no training; centers are uniform random points (the "non-uniform" ablation).

An epoch is one pass over every window (6819 on Sword&Shield); with ``batch_size: 0``
it is one full-batch Adam step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import torch
from torch.nn import functional as F
from tqdm import tqdm

from unimax.encoder import diagnostics as diag
from unimax.encoder.config import METHODS, EncoderConfig
from unimax.encoder.features import WindowDataset, window_statistics
from unimax.encoder.network import WindowEncoder
from unimax.torch_threads import torch_threads

Tensor = torch.Tensor


@dataclass
class TrainResult:
    method: str
    model: WindowEncoder | None
    centers: Tensor  # (n, E) unit
    features: Tensor | None  # (W, E) final window features (None for random centers)
    logits: Tensor | None  # (W, n) final class logits (classification only)
    history: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    epochs: int = 0


def metric_loss(z: Tensor, labels: Tensor, num_classes: int) -> Tensor:
    """Mean cosine over ordered pairs of embeddings from different clips (lower = farther apart)."""
    total = z.sum(0)
    class_sums = torch.zeros(num_classes, z.shape[1], dtype=z.dtype).index_add_(0, labels, z)
    counts = torch.bincount(labels, minlength=num_classes).to(z.dtype)
    pairs = z.shape[0] ** 2 - (counts**2).sum()
    if pairs <= 0:
        raise ValueError("metric loss needs windows of at least two clips in a batch")
    return (total.dot(total) - (class_sums**2).sum()) / pairs


def build_model(data: WindowDataset, cfg: EncoderConfig, with_head: bool) -> WindowEncoder:
    mean, std = window_statistics(data, cfg.features.std_floor)
    return WindowEncoder(
        cfg.network,
        feature_dim=data.feature_dim,
        window_frames=data.window_frames,
        num_classes=data.num_classes if with_head else 0,
        input_mean=mean,
        input_std=std,
        input_clip=cfg.features.clip,
    )


class _Encoded:
    """Runs the model over all (or some) windows, normalized and gathered once.

    The gathered windows (W, T, F) are kept: projecting frames after the gather costs a
    small dense matmul, where projecting the distinct-frame table first would need a
    scatter-add backward that is several times slower on CPU.
    """

    def __init__(self, model: WindowEncoder, data: WindowDataset) -> None:
        self.model = model
        with torch.no_grad():
            self.windows = model.normalize_frames(data.table)[data.index]

    def __call__(self, ids: Tensor | None = None) -> Tensor:
        x = self.windows if ids is None else self.windows[ids]
        return self.model.embed_projected(self.model.project_frames(x))


def contrastive_loss(z: Tensor, labels: Tensor, anchors: Tensor, margin: float) -> Tensor:
    """Chopra, Hadsell & LeCun (2005) on the sphere, against a subset of anchor windows.

    Same-clip pairs are pulled together (``d²``), different-clip pairs pushed until their
    distance reaches ``margin`` (``max(0, margin - d)²``); ``d = |z_i - z_a|``.
    """
    d2 = (2.0 - 2.0 * z @ z[anchors].T).clamp_min(0.0)
    same = labels[:, None] == labels[anchors][None, :]
    not_self = torch.arange(z.shape[0])[:, None] != anchors[None, :]
    pull = d2[same & not_self]
    push = (margin - (d2[~same] + 1e-12).sqrt()).clamp_min(0.0) ** 2
    return (pull.mean() if pull.numel() else d2.new_zeros(())) + push.mean()


class _Objective:
    """The loss of one method; anchors of the contrastive variant are drawn from a seeded generator."""

    def __init__(self, cfg: EncoderConfig, model: WindowEncoder, labels: Tensor, num_classes: int) -> None:
        tc = cfg.train
        self.method, self.model, self.n, self.cfg = tc.method, model, num_classes, tc
        self.class_weight = None
        if tc.method == "classification" and tc.class_balanced:
            counts = torch.bincount(labels, minlength=num_classes).to(torch.float32)
            present = counts > 0  # merged duplicates leave classes without windows
            self.class_weight = torch.where(present, counts.sum() / (int(present.sum()) * counts.clamp(min=1)), torch.zeros_like(counts))
        self.generator = torch.Generator().manual_seed(tc.seed + 2)

    def _anchors(self, count: int, generator: torch.Generator) -> Tensor:
        return torch.randperm(count, generator=generator)[: self.cfg.metric_anchors]

    def __call__(self, z: Tensor, labels: Tensor, evaluation: bool = False) -> tuple[Tensor, Tensor | None]:
        if self.method == "classification":
            logits = self.model.logits(z)
            return F.cross_entropy(logits, labels, weight=self.class_weight), logits
        if self.cfg.metric_loss == "cosine":
            return metric_loss(z, labels, self.n), None
        # evaluation uses one fixed anchor set so snapshots are comparable
        gen = torch.Generator().manual_seed(self.cfg.seed + 3) if evaluation else self.generator
        return contrastive_loss(z, labels, self._anchors(z.shape[0], gen), self.cfg.metric_margin), None


def training_labels(data: WindowDataset, cfg: EncoderConfig) -> Tensor:
    """The class of every window: its clip, or its duplicate group's first clip when merged."""
    if cfg.train.merge_identical_clips:
        return diag.canonical_labels(data.labels, data.duplicate_groups)
    return data.labels


def _snapshot(epoch: int, objective: _Objective, encode: _Encoded, data: WindowDataset, labels: Tensor, points: Tensor, spc: int, distinct: list[int], t0: float) -> dict:
    """Diagnostics of the current model on every window (no gradient); ``labels`` are the training classes."""
    n = data.num_classes
    with torch.no_grad():
        z = encode()
        loss, logits = objective(z, labels, evaluation=True)
    centers = diag.class_centers(z, data.labels, n)
    row = {"epoch": epoch, "seconds": time.perf_counter() - t0, "loss": float(loss), "nc1": diag.nc1(z, data.labels, n)}
    if logits is not None:
        row["accuracy"] = float((logits.argmax(1) == labels).double().mean())
    cos = diag.cosine_stats(centers[distinct])
    row.update(cos_mean=cos["mean"], cos_std=cos["std"], cos_max=cos["max"])
    # the same sphere points at every snapshot, so the curve shows the centers moving, not sampling noise
    counts_all = diag.assign_counts(centers, points[: spc * n])
    counts = diag.assign_counts(centers[distinct], points[: spc * len(distinct)])
    row["uniformity_std_all"] = diag.count_stats(counts_all)["std"]
    stats = diag.count_stats(counts)
    row["uniformity_var"] = stats["var"]
    row["uniformity_std"] = stats["std"]
    return row


def train_encoder(
    data: WindowDataset,
    cfg: EncoderConfig,
    progress: bool = True,
    on_snapshot: Callable[[dict], None] | None = None,
) -> TrainResult:
    """Train (or draw) the encoder named by ``cfg.train.method``; seeded and deterministic on CPU."""
    tc = cfg.train
    if tc.method not in METHODS:
        raise ValueError(f"train.method must be one of {list(METHODS)}, got {tc.method!r}")
    with torch_threads(tc.threads):
        return _train(data, cfg, progress, on_snapshot)


def _train(data: WindowDataset, cfg: EncoderConfig, progress: bool, on_snapshot: Callable[[dict], None] | None) -> TrainResult:
    tc = cfg.train
    n = data.num_classes
    if tc.method == "random":
        centers = diag.random_centers(n, cfg.network.embedding_dim, tc.seed)
        return TrainResult("random", None, centers, None, None)
    if tc.epochs < 1:
        raise ValueError(f"train.epochs must be >= 1, got {tc.epochs}")

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(tc.seed)
        model = build_model(data, cfg, with_head=tc.method == "classification")
    encode = _Encoded(model, data)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    all_labels = training_labels(data, cfg)
    objective = _Objective(cfg, model, all_labels, n)
    shuffle = torch.Generator().manual_seed(tc.seed + 1)
    spc = cfg.uniformity.samples_per_center
    points = diag.sphere_points(spc * n, cfg.network.embedding_dim, torch.Generator().manual_seed(cfg.uniformity.seed))
    distinct = diag.distinct_classes(n, data.duplicate_groups)
    w = data.num_windows
    batch = w if tc.batch_size <= 0 else min(tc.batch_size, w)

    history: list[dict] = []
    last_uniformity = ""
    t0 = time.perf_counter()
    bar = tqdm(range(1, tc.epochs + 1), unit="epoch", disable=not progress, dynamic_ncols=True, smoothing=0.05)
    for epoch in bar:
        order = torch.arange(w) if batch == w else torch.randperm(w, generator=shuffle)
        correct = 0
        loss_sum = 0.0
        for start in range(0, w, batch):
            ids = order[start : start + batch]
            z = encode(None if batch == w else ids)
            labels = all_labels[ids]
            loss, logits = objective(z, labels)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach()) * ids.numel()
            if logits is not None:
                correct += int((logits.argmax(1) == labels).sum())
        postfix = {"loss": f"{loss_sum / w:.4f}"}
        if tc.method == "classification":
            postfix["acc"] = f"{correct / w:.4f}"
        if epoch % tc.log_every == 0 or epoch == tc.epochs or epoch == 1:
            row = _snapshot(epoch, objective, encode, data, all_labels, points, spc, distinct, t0)
            history.append(row)
            last_uniformity = f"{row['uniformity_std']:.1f}"
            if on_snapshot is not None:
                on_snapshot(row)
        if last_uniformity:
            postfix["uni_std"] = last_uniformity
        bar.set_postfix(postfix, refresh=False)
        if not math.isfinite(loss_sum):
            bar.close()
            raise FloatingPointError(f"{tc.method} encoder loss became {loss_sum} at epoch {epoch}; lower train.lr")
    bar.close()
    seconds = time.perf_counter() - t0

    model.eval()
    with torch.no_grad():
        z = encode()
        logits = model.logits(z) if model.head is not None else None
    centers = diag.class_centers(z, data.labels, n)
    return TrainResult(tc.method, model, centers, z, logits, history, seconds, tc.epochs)
