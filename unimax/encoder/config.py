"""Typed settings of Stage 1 (the classification-based encoder), filled by ``unimax.config``.

Defaults follow the paper where it speaks (2-s windows, 64-D unit features, Adam at
learning rate 0.01 for 2000 epochs, one class per clip) and otherwise what fits
2000 full-batch epochs of the 87-clip Sword&Shield set on two CPU cores.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

Method = Literal["classification", "metric", "random"]
METHODS: tuple[str, ...] = get_args(Method)
FrameFeature = Literal["amp", "policy"]  # the keys of unimax.encoder.features.FRAME_FEATURES


@dataclass
class FeatureConfig:
    """What one window is: ``window_frames`` per-frame features sampled at ``fps``."""

    name: FrameFeature = "amp"  # per-frame features: the discriminator's observation (amp) or the policy's
    window_frames: int = 60  # 2 s at 30 fps
    fps: float = 30.0  # frame rate the windows are sampled at
    stride_frames: int = 1  # every overlapping window is a sample of its clip
    std_floor: float = 0.01  # constant feature dims (fixed joints) are not blown up by 1/std
    clip: float = 5.0  # normalized inputs are clamped to ±clip (ASE's observation clip)


@dataclass
class NetworkConfig:
    """Window encoder; ``frame_dim`` > 0 inserts a shared per-frame linear projection.

    The projection is a rank constraint on the first layer of the flattened-window MLP
    (each time step's block of weights is ``A_t @ P``): 60·140 = 8400 inputs shrink to
    60·frame_dim, which makes a full-batch epoch several times cheaper than a dense
    8400-wide first layer (``frame_dim: 0``) at no loss of training accuracy.
    """

    arch: Literal["mlp", "conv"] = "mlp"  # mlp: flattened window; conv: temporal convolutions
    frame_dim: int = 16  # per-frame projection size (0: dense first layer over the whole window)
    hidden: list[int] = field(default_factory=lambda: [256])  # hidden sizes after the projection (or the convolutions)
    conv_channels: list[int] = field(default_factory=lambda: [64, 64])  # arch=conv: stride-2 temporal convolutions
    conv_kernel: int = 5  # arch=conv: temporal kernel size
    embedding_dim: int = 64  # size of the unit feature (and of the skill embedding z)
    head_bias: bool = False  # a bias lets the head favour big classes; the feature geometry should do the work


@dataclass
class TrainConfig:
    method: Method = "classification"  # classification (the paper), metric (mutual-distance baseline), random (random centers)
    epochs: int = 2000  # passes over every window
    lr: float = 0.01  # Adam learning rate
    batch_size: int = 0  # 0: full batch (one Adam step per epoch over every window)
    weight_decay: float = 0.0  # Adam weight decay
    class_balanced: bool = False  # weight the loss by 1/windows-of-class (clip lengths differ 40x)
    # Byte-identical clips give identical windows, which no encoder can tell apart (on
    # Sword&Shield: 3 pairs, accuracy ceiling 97.5%). Merged, each group trains as one class
    # (labelled by its first clip) and its clips share one center; false: one class per clip.
    merge_identical_clips: bool = True
    metric_loss: Literal["cosine", "contrastive"] = "cosine"  # method=metric: mean cross-clip cosine, or Chopra et al.'s hinge
    metric_margin: float = 1.4142  # contrastive: push different clips to distance sqrt(2) (orthogonal)
    metric_anchors: int = 512  # contrastive: windows paired with every window per step
    seed: int = 0  # seed of initialization, batches and random centers
    log_every: int = 10  # epochs between diagnostic snapshots (accuracy, NC1, uniformity)
    threads: int = 0  # torch intra-op threads while training (restored afterwards); 0 leaves torch's default


@dataclass
class UniformityConfig:
    """The paper's uniformity measure (Section 7.3): ``samples_per_center`` · n sphere points."""

    samples_per_center: int = 1000  # uniform sphere points per center
    repeats: int = 5  # final report: statistics averaged over this many independent draws
    seed: int = 1234  # seed of the sphere points


@dataclass
class EncoderConfig:
    features: FeatureConfig = field(default_factory=FeatureConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    uniformity: UniformityConfig = field(default_factory=UniformityConfig)
    neighbours: list[str] = field(default_factory=lambda: ["WalkRight01", "4xCombo01", "RunForward", "Idle_Alert"])  # clips whose nearest centers the report lists
