"""Final diagnostics of one encoder (``metrics.json``) and their text / side-by-side forms.

Uniformity is reported twice: over all n classes, and over the *distinct* clips (each
group of byte-identical clips reduced to one class). Identical clips give identical
windows, hence identical centers, which fall in one Voronoi cell: the all-class
numbers then carry a fixed penalty (one of each pair gets no points) that says
nothing about how well the encoder spreads the clips it *can* tell apart.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from unimax.encoder import diagnostics as diag
from unimax.encoder.config import EncoderConfig
from unimax.encoder.features import WindowDataset
from unimax.encoder.train import TrainResult
from unimax.motion.manifest import short_clip_name


def _find(names: list[str], query: str) -> int | None:
    if query in names:
        return names.index(query)
    hits = [i for i, n in enumerate(names) if query in n]
    if not hits:
        return None
    # prefer an exact match of the short name ("Idle_Alert" over "Idle_Alert(0)")
    exact = [i for i in hits if short_clip_name(names[i]).endswith(query)]
    return (exact or hits)[0]


def build_metrics(data: WindowDataset, result: TrainResult, cfg: EncoderConfig) -> dict[str, Any]:
    n = data.num_classes
    groups = data.duplicate_groups
    distinct = diag.distinct_classes(n, groups)
    uc = cfg.uniformity
    centers = result.centers
    label = f"metric ({cfg.train.metric_loss})" if result.method == "metric" else result.method
    m: dict[str, Any] = {
        "method": result.method,
        "label": label,
        "num_clips": n,
        "num_distinct_clips": len(distinct),
        "num_windows": data.num_windows,
        "embedding_dim": int(centers.shape[1]),
        "dataset_hash": data.dataset_hash,
        "character": data.character_name,
        "feature": {"name": data.feature_name, "dim": data.feature_dim, "window_frames": data.window_frames, "fps": data.fps},
        "epochs": result.epochs,
        "train_seconds": result.seconds,
        "seconds_per_epoch": result.seconds / result.epochs if result.epochs else 0.0,
        "duplicate_groups": [[data.clip_names[i] for i in g] for g in groups],
        "identical_clips_merged": bool(cfg.train.merge_identical_clips and groups),
    }
    m["cosines_all"] = diag.cosine_stats(centers)
    m["cosines"] = diag.cosine_stats(centers[distinct])  # one center per distinct clip: ETF = -1/(distinct - 1)
    m["uniformity_all"] = diag.uniformity(centers, uc.samples_per_center, uc.repeats, uc.seed)
    m["uniformity"] = diag.uniformity(centers[distinct], uc.samples_per_center, uc.repeats, uc.seed)
    m["uniformity"]["classes"] = distinct
    # length bias (paper Fig. 2): do long clips own more of the sphere?
    counts_d = torch.tensor(m["uniformity"]["counts"], dtype=torch.float64)
    dur_d = torch.tensor([data.durations[i] for i in distinct], dtype=torch.float64)
    m["uniformity"]["count_duration_corr"] = float(torch.corrcoef(torch.stack([counts_d, dur_d]))[0, 1])
    m["random_reference"] = diag.random_reference(len(distinct), int(centers.shape[1]), uc.samples_per_center)
    dup_floor = diag.duplicate_floor(n, len(distinct), uc.samples_per_center)
    m["uniformity_all"]["floor_with_duplicates_var"] = dup_floor["var"]
    m["uniformity_all"]["floor_with_duplicates_std"] = dup_floor["std"]

    if result.features is not None:
        z = result.features
        m["nc1"] = diag.nc1(z, data.labels, n)
        nearest = (z @ centers.T).argmax(1)
        m["accuracy_nearest_center"] = diag.accuracy_breakdown(nearest, data.labels, n, groups)
        # features of identical windows are identical, so a duplicate pair's centers coincide exactly
        m["duplicate_center_cosines"] = [float(centers[g[0]] @ centers[g[1]]) for g in groups]
    if result.logits is not None:
        m["accuracy"] = diag.accuracy_breakdown(result.logits.argmax(1), data.labels, n, groups)
        # what the classifier was trained to predict: merged groups count as one class
        a = m["accuracy"]
        a["training_accuracy"] = a["accuracy_duplicates_merged"] if m["identical_clips_merged"] else a["accuracy"]
        w = torch.nn.functional.normalize(result.model.head.weight.detach(), dim=-1)
        m["head_center_alignment"] = float((w * centers).sum(1).mean())  # NC3: classifier rows ∥ centers
        m["head_weight_cosines"] = diag.cosine_stats(w[distinct])
        m["duplicate_head_cosines"] = [float(w[g[0]] @ w[g[1]]) for g in groups]

    neighbours = {}
    for q in cfg.neighbours:
        i = _find(data.clip_names, q)
        if i is not None:
            neighbours[short_clip_name(data.clip_names[i])] = [(short_clip_name(name), cos) for name, cos in diag.nearest_neighbours(centers, data.clip_names, i, 5)]
    m["neighbours"] = neighbours
    counts = m["uniformity_all"]["counts"]
    per_class = data.windows_per_class().tolist()
    m["clips"] = [
        {"name": name, "duration": dur, "windows": per_class[i], "uniformity_count": counts[i]} for i, (name, dur) in enumerate(zip(data.clip_names, data.durations))
    ]
    m["history"] = result.history
    return m


def summary_of(metrics: dict[str, Any]) -> dict[str, Any]:
    """The few numbers stored inside the artifact (no per-epoch history)."""
    keep = {k: metrics[k] for k in ("method", "num_clips", "epochs", "train_seconds", "nc1") if k in metrics}
    keep["uniformity_std"] = metrics["uniformity"]["std"]
    keep["uniformity_var"] = metrics["uniformity"]["var"]
    keep["cos_mean"] = metrics["cosines"]["mean"]
    if "accuracy" in metrics:
        keep["accuracy"] = metrics["accuracy"]["training_accuracy"]
    return keep


def _pct(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.2f}%"


def format_report(m: dict[str, Any]) -> str:
    u, ua = m["uniformity"], m["uniformity_all"]
    c, ca = m["cosines"], m["cosines_all"]
    lines = [
        f"encoder: {m.get('label', m['method'])}  clips {m['num_clips']} ({m['num_distinct_clips']} distinct)  windows {m['num_windows']}  dim {m['embedding_dim']}",
        f"dataset {m['dataset_hash'][:16]}…  character {m['character']}  features {m['feature']['name']} ({m['feature']['dim']}-D × {m['feature']['window_frames']} frames)",
    ]
    if m["epochs"]:
        lines.append(f"training: {m['epochs']} epochs in {m['train_seconds']:.1f} s ({m['seconds_per_epoch'] * 1000:.0f} ms/epoch)")
    if "accuracy" in m:
        a = m["accuracy"]
        classes = "identical clips merged into one class" if m.get("identical_clips_merged") else "one class per clip"
        lines.append(f"training accuracy {_pct(a['training_accuracy'])} on {a['windows']} windows ({classes})")
        lines.append(
            f"per-clip window accuracy {_pct(a['accuracy'])} (ceiling with identical clips {_pct(a['ceiling'])}); "
            f"excluding duplicate clips {_pct(a['accuracy_excl_duplicates'])} of {a['windows_excl_duplicates']}; duplicates merged {_pct(a['accuracy_duplicates_merged'])}"
        )
    if "accuracy_nearest_center" in m:
        a = m["accuracy_nearest_center"]
        lines.append(f"nearest-center accuracy {_pct(a['accuracy'])}; excluding duplicates {_pct(a['accuracy_excl_duplicates'])}")
    if "nc1" in m:
        lines.append(f"NC1 tr(Σ_W Σ_B⁺)/n = {m['nc1']:.3g}")
    if "head_center_alignment" in m:
        lines.append(f"NC3 mean cos(head row, center) = {m['head_center_alignment']:.4f}")
    lines += [
        "",
        f"center cosines (distinct pairs): mean {c['mean']:+.4f} (ETF {c['etf']:+.4f})  std {c['std']:.4f}  min {c['min']:+.4f}  max {c['max']:+.4f}  smallest angle {c['min_angle_deg']:.1f}°",
        f"center cosines (all pairs):      mean {ca['mean']:+.4f}  max {ca['max']:+.4f}  smallest angle {ca['min_angle_deg']:.1f}°",
        "",
        f"uniformity, {u['n']} distinct centers ({u['samples_per_center']}·n points, {u['repeats']} draws): "
        f"std {u['std']:.1f}  var {u['var']:.0f}  (noise floor std {u['floor_std']:.1f}, var {u['floor_var']:.0f}; var/floor {u['var_over_floor']:.2f}; cell-area CV ≈ {u['excess_cv']:.3f})  counts {u['min']:.0f}…{u['max']:.0f}",
        f"random centers for comparison ({m['random_reference']['seeds']} seeds): std {m['random_reference']['std_mean']:.1f} ± {m['random_reference']['std_sd']:.1f}",
        f"uniformity, all {ua['n']} centers: std {ua['std']:.1f}  var {ua['var']:.0f}  (floor std {ua['floor_std']:.1f}; "
        f"{ua['floor_with_duplicates_std']:.1f} for fair cells of the {u['n']} distinct centers); empty cells {ua['empty']}",
    ]
    if "count_duration_corr" in u:
        lines.append(f"correlation of a center's count with its clip's length (distinct clips): {u['count_duration_corr']:+.2f}")
    if m["duplicate_groups"]:
        lines.append("")
        how = "trained as one class, one shared center" if m.get("identical_clips_merged") else "one class each, indistinguishable windows"
        lines.append(f"byte-identical clips ({how}):")
        for i, g in enumerate(m["duplicate_groups"]):
            extra = ""
            if "duplicate_center_cosines" in m:
                extra = f"  center cos {m['duplicate_center_cosines'][i]:.6f}"
            if "duplicate_head_cosines" in m and not m.get("identical_clips_merged"):
                extra += f"  head-row cos {m['duplicate_head_cosines'][i]:+.3f}"
            lines.append(f"  {' = '.join(short_clip_name(x) for x in g)}{extra}")
    if m["neighbours"]:
        lines.append("")
        lines.append("nearest centers by cosine:")
        for q, nn in m["neighbours"].items():
            lines.append(f"  {q:<18} → " + ", ".join(f"{name} ({cos:+.2f})" for name, cos in nn))
    return "\n".join(lines)


def format_comparison(runs: list[dict[str, Any]]) -> str:
    """One markdown table: the methods' uniformity statistics beside the noise floor."""
    header = (
        "| method | n | count std | count var | var/floor | cell-area CV | std (all n) | cos mean | cos std | cos max | min angle | NC1 | window acc (head / nearest center) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    rows = [header]
    for m in runs:
        u, ua, c = m["uniformity"], m["uniformity_all"], m["cosines"]
        acc = m.get("accuracy", m.get("accuracy_nearest_center"))
        acc_value = acc.get("training_accuracy", acc["accuracy"]) if acc else None  # nearest-center runs have no training accuracy
        nc1 = f"{m['nc1']:.3g}" if "nc1" in m else "-"
        rows.append(
            f"| {m.get('label', m['method'])} | {u['n']} | {u['std']:.1f} | {u['var']:.0f} | {u['var_over_floor']:.2f} | {u['excess_cv']:.3f} | {ua['std']:.1f} | "
            f"{c['mean']:+.4f} | {c['std']:.4f} | {c['max']:+.3f} | {c['min_angle_deg']:.1f}° | {nc1} | {_pct(acc_value)} |"
        )
    if runs:
        u, ua, c = runs[0]["uniformity"], runs[0]["uniformity_all"], runs[0]["cosines"]
        ref = runs[0].get("random_reference")
        if ref:
            rows.append(f"| random centers, {ref['seeds']} seeds (mean ± sd) | {u['n']} | {ref['std_mean']:.1f} ± {ref['std_sd']:.1f} | - | - | - | - | - | - | - | - | - | - |")
        rows.append(
            f"| noise floor (fair partition) / simplex ETF | {u['n']} | {u['floor_std']:.1f} | {u['floor_var']:.0f} | 1.00 | 0 | {ua['floor_std']:.1f} | "
            f"{c['etf']:+.4f} (ETF, n={c['n']}) | - | - | - | - | - |"
        )
    return "\n".join(rows)
