"""The Stage-1 artifact: encoder weights, cluster centers and the identity of their dataset.

Later stages load one file (``encoder.pt``) and get the centers ``u_i`` (one per clip,
in the MotionLib's clip order), the clip names, and an encoder that maps windows of
raw per-frame features to the sphere — to classify rollouts for controllability. The
file stores ``MotionLib.dataset_hash()``; :func:`load_encoder_artifact` refuses a
mismatching dataset, because centers index clips by position and a policy trained on
one clip order would silently mean other skills under another.

Only tensors and plain containers are stored, so ``torch.load(weights_only=True)``
reads it without unpickling code.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from unimax.atomic import atomic_path
from unimax.character.character import Character
from unimax.config import _build
from unimax.encoder.config import EncoderConfig
from unimax.encoder.features import WindowDataset, frame_features, sliding_windows, window_statistics
from unimax.encoder.network import WindowEncoder
from unimax.torch_files import safe_torch_load

Tensor = torch.Tensor
ARTIFACT_FORMAT = "unimax.encoder/1"
ARTIFACT_FILE = "encoder.pt"


class EncoderDatasetMismatch(ValueError):
    """The artifact's centers were built from another dataset (or clip order) than the one given."""


@dataclass
class EncoderArtifact:
    method: str
    centers: Tensor  # (n, E) unit, row i = clip i
    clip_names: list[str]
    dataset_hash: str
    character_name: str
    feature_name: str
    window_frames: int
    fps: float
    stride_frames: int
    duplicate_groups: list[list[int]]
    config: EncoderConfig
    model: WindowEncoder | None = None  # None for random centers
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def num_clips(self) -> int:
        return len(self.clip_names)

    @property
    def embedding_dim(self) -> int:
        return int(self.centers.shape[1])

    def check_dataset(self, dataset_hash: str, source: str = "") -> None:
        if dataset_hash != self.dataset_hash:
            where = f" ({source})" if source else ""
            raise EncoderDatasetMismatch(
                f"encoder artifact{where} was built from dataset {self.dataset_hash[:16]}… ({self.num_clips} clips: "
                f"{', '.join(self.clip_names[:3])}, …) but the motions given hash to {dataset_hash[:16]}…; "
                "retrain the encoder on these motions (unimax encoder train --motions …)"
            )

    def check_features(self, data: WindowDataset, tolerance: float = 1e-3) -> float:
        """Refuse windows whose per-dimension mean/std differ from the encoder's training windows.

        The dataset hash covers the raw clips, not the code that turns them into features:
        a changed MotionLib or observation function keeps the hash but moves the inputs.
        Returns the largest drift (in training standard deviations).
        """
        self.check_dataset(data.dataset_hash)
        if self.model is None:
            return 0.0
        mean, std = window_statistics(data, self.config.features.std_floor)
        ref_std = self.model.input_std
        drift = torch.maximum((mean - self.model.input_mean).abs(), (std - ref_std).abs()) / ref_std
        worst = int(drift.argmax())
        if float(drift[worst]) > tolerance:
            raise EncoderDatasetMismatch(
                f"the '{self.feature_name}' features of these motions differ from the encoder's training features "
                f"(dimension {worst} moved by {float(drift[worst]):.3g} std): the feature pipeline changed since the encoder was trained; retrain it"
            )
        return float(drift.max())

    def check_motion_lib(self, lib, tolerance: float = 1e-3) -> float:
        """:meth:`check_features` on the windows of a MotionLib (built with this artifact's window spec)."""
        from unimax.encoder.features import build_window_dataset

        return self.check_features(build_window_dataset(lib, self.feature_name, self.window_frames, self.fps, self.stride_frames), tolerance)

    def frame_features(self, character: Character, state) -> Tensor:
        """Per-frame features of states, the same function the encoder was trained on."""
        return frame_features(self.feature_name, character, state)

    def _require_model(self) -> WindowEncoder:
        if self.model is None:
            raise ValueError(f"the '{self.method}' artifact has centers but no encoder network to encode windows with")
        return self.model

    @torch.no_grad()
    def encode(self, windows: Tensor) -> Tensor:
        """Raw windows ``(B, window_frames, F)`` -> unit features ``(B, E)``."""
        model = self._require_model()
        model.eval()
        return model(windows.to(torch.float32))

    @torch.no_grad()
    def encode_sequence(self, frames: Tensor) -> Tensor:
        """A ``(T, F)`` sequence of per-frame features (at ``fps``) -> features of its sliding windows ``(T - window_frames + 1, E)``."""
        return self.encode(sliding_windows(frames, self.window_frames, 1))

    @torch.no_grad()
    def predict(self, windows: Tensor, by: str = "auto") -> Tensor:
        """Clip id of each window: the classifier head's argmax, or the nearest center by cosine."""
        z = self.encode(windows)
        model = self._require_model()
        if by == "auto":
            by = "head" if model.head is not None else "center"
        if by == "head":
            return model.logits(z).argmax(1)
        if by == "center":
            return (z @ self.centers.to(z.dtype).T).argmax(1)
        raise ValueError(f"predict(by=...) must be 'auto', 'head' or 'center', got {by!r}")

    def to_state(self) -> dict[str, Any]:
        return {
            "format": ARTIFACT_FORMAT,
            "method": self.method,
            "centers": self.centers.detach().cpu().to(torch.float32),
            "clip_names": list(self.clip_names),
            "dataset_hash": self.dataset_hash,
            "character_name": self.character_name,
            "feature": {"name": self.feature_name, "window_frames": self.window_frames, "fps": float(self.fps), "stride_frames": self.stride_frames},
            "duplicate_groups": [list(g) for g in self.duplicate_groups],
            "config": dataclasses.asdict(self.config),
            "has_head": self.model is not None and self.model.head is not None,
            "feature_dim": None if self.model is None else self.model.feature_dim,
            "model": None if self.model is None else {k: v.detach().cpu() for k, v in self.model.state_dict().items()},
            "summary": self.summary,
        }


def artifact_from_training(data: WindowDataset, cfg: EncoderConfig, method: str, centers: Tensor, model: WindowEncoder | None, summary: dict | None = None) -> EncoderArtifact:
    return EncoderArtifact(
        method=method,
        centers=centers.detach().to(torch.float32),
        clip_names=list(data.clip_names),
        dataset_hash=data.dataset_hash,
        character_name=data.character_name,
        feature_name=data.feature_name,
        window_frames=data.window_frames,
        fps=data.fps,
        stride_frames=data.stride_frames,
        duplicate_groups=[list(g) for g in data.duplicate_groups],
        config=cfg,
        model=model,
        summary=summary or {},
    )


def _artifact_path(path: str | Path) -> Path:
    path = Path(path)
    return path / ARTIFACT_FILE if path.is_dir() else path


def save_encoder_artifact(artifact: EncoderArtifact, path: str | Path) -> Path:
    """Write ``encoder.pt`` (``path`` may be a folder)."""
    path = Path(path)
    if path.is_dir() or path.suffix == "":
        path.mkdir(parents=True, exist_ok=True)
        path = path / ARTIFACT_FILE
    with atomic_path(path) as tmp:
        torch.save(artifact.to_state(), tmp)
    return path


def load_encoder_artifact(path: str | Path, expected_dataset_hash: str | None = None) -> EncoderArtifact:
    """Read an artifact (file or run folder); with ``expected_dataset_hash``, refuse another dataset's."""
    file = _artifact_path(path)
    state = safe_torch_load(file, "encoder artifact")
    if not isinstance(state, dict) or state.get("format") != ARTIFACT_FORMAT:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"{file}: not a unimax encoder artifact (format {got!r}, expected {ARTIFACT_FORMAT!r})")
    cfg = _build(EncoderConfig, state["config"], "", str(file))
    feature = state["feature"]
    model = None
    if state["model"] is not None:
        weights = state["model"]
        model = WindowEncoder(
            cfg.network,
            feature_dim=int(state["feature_dim"]),
            window_frames=int(feature["window_frames"]),
            num_classes=len(state["clip_names"]) if state["has_head"] else 0,
            input_mean=weights["input_mean"],
            input_std=weights["input_std"],
            input_clip=cfg.features.clip,
        )
        model.load_state_dict(weights)
        model.eval()
    artifact = EncoderArtifact(
        method=state["method"],
        centers=state["centers"],
        clip_names=list(state["clip_names"]),
        dataset_hash=state["dataset_hash"],
        character_name=state["character_name"],
        feature_name=feature["name"],
        window_frames=int(feature["window_frames"]),
        fps=float(feature["fps"]),
        stride_frames=int(feature["stride_frames"]),
        duplicate_groups=[list(g) for g in state["duplicate_groups"]],
        config=cfg,
        model=model,
        summary=state.get("summary", {}),
    )
    if expected_dataset_hash is not None:
        artifact.check_dataset(expected_dataset_hash, str(file))
    return artifact
