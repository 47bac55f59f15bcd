"""One Stage-1 run end to end: windows -> training -> artifact, metrics.json, report and figures."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import yaml

from unimax.character import load_character
from unimax.encoder.artifact import artifact_from_training, save_encoder_artifact
from unimax.encoder.config import EncoderConfig
from unimax.encoder.diagnostics import distinct_classes
from unimax.encoder.features import WindowDataset, build_window_dataset
from unimax.encoder.report import build_metrics, format_report, summary_of
from unimax.encoder.train import train_encoder
from unimax.finite_json import dumps_finite
from unimax.data.sources import resolve_motion_source
from unimax.motion.motion_lib import MotionLib

METRICS_FILE = "metrics.json"
REPORT_FILE = "report.txt"


def load_windows(motions: str | Path, character: str, cfg: EncoderConfig) -> WindowDataset:
    lib = MotionLib.from_path(resolve_motion_source(str(motions)), load_character(character))
    f = cfg.features
    return build_window_dataset(lib, f.name, f.window_frames, f.fps, f.stride_frames)


def train_and_write(data: WindowDataset, cfg: EncoderConfig, out: str | Path, progress: bool = True) -> dict[str, Any]:
    """Train ``cfg.train.method`` on ``data`` and write everything into ``out``; returns the metrics."""
    from unimax.encoder import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(dataclasses.asdict(cfg), sort_keys=False))
    result = train_encoder(data, cfg, progress=progress)
    metrics = build_metrics(data, result, cfg)
    artifact = artifact_from_training(data, cfg, result.method, result.centers, result.model, summary_of(metrics))
    save_encoder_artifact(artifact, out)
    (out / METRICS_FILE).write_text(dumps_finite(metrics, indent=1))
    (out / REPORT_FILE).write_text(format_report(metrics) + "\n")

    u, ua = metrics["uniformity"], metrics["uniformity_all"]
    label = f"{result.method} encoder, {data.num_classes} clips"
    plots.plot_counts(ua["counts"], data.clip_names, u["samples_per_center"], ua["floor_std"], out / "counts.png", f"{label}: sphere points per center (std {ua['std']:.1f}, all centers)")
    if result.features is not None:
        plots.plot_pca(result.features, data.labels, result.centers, data.clip_names, data.durations, out / "pca.png", f"{label}: window features, PCA", u["classes"])
    if result.history:
        plots.plot_curves(result.history, out / "curves.png", label)
        plots.plot_uniformity_curve(result.history, u["floor_std"], out / "uniformity_curve.png", f"{label}: uniformity over training")
    return metrics


def replot_pca(run_dir: str | Path, motions: str | Path, character: str) -> Path:
    """Redraw ``pca.png`` of a trained run from its artifact and the motions (refused if they differ)."""
    from unimax.encoder import plots
    from unimax.encoder.artifact import load_encoder_artifact

    run_dir = Path(run_dir)
    artifact = load_encoder_artifact(run_dir)
    data = load_windows(motions, character, artifact.config)
    artifact.check_features(data)
    features = artifact.encode(data.windows())
    label = f"{artifact.method} encoder, {data.num_classes} clips"
    distinct = distinct_classes(data.num_classes, data.duplicate_groups)
    return plots.plot_pca(features, data.labels, artifact.centers, data.clip_names, data.durations, run_dir / "pca.png", f"{label}: window features, PCA", distinct)


def read_metrics(run_dir: str | Path) -> dict[str, Any]:
    path = Path(run_dir)
    path = path / METRICS_FILE if path.is_dir() else path
    if not path.exists():
        raise FileNotFoundError(f"no {METRICS_FILE} in {run_dir} (train with: unimax encoder train --out {run_dir})")
    return json.loads(path.read_text())
