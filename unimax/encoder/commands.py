"""``unimax encoder train | report | compare`` (registered by ``unimax.cli``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from unimax.config import flag_overrides, load_config
from unimax.config_cli import add_config_arguments
from unimax.encoder.config import METHODS, EncoderConfig

COMPARE_ORDER = ("classification", "metric", "random")


def _add_training_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--motions", required=True, help="a manifest (.yaml), a folder of clips, one clip file, builtin, or a dataset name (ase-sword-shield)")
    p.add_argument("--out", required=True, help="run folder (encoder.pt, metrics.json, report.txt, *.png)")
    p.add_argument("--epochs", type=int, default=None, help="training epochs (default 2000, the paper's)")
    p.add_argument("--character", default="warrior", help="humanoid, warrior, or an MJCF path")
    add_config_arguments(p, EncoderConfig, example="network.hidden=[256,256]")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def register(sub: argparse._SubParsersAction) -> None:
    enc = sub.add_parser("encoder", help="Stage 1: the classification-based encoder and its uniformity analysis")
    esub = enc.add_subparsers(dest="encoder_command", required=True)

    train = esub.add_parser("train", help="train an encoder and write its artifact, metrics and figures")
    _add_training_args(train)
    train.add_argument("--method", choices=METHODS, default=None, help="classification (the paper), metric (mutual-distance baseline), random (random centers)")
    train.set_defaults(func=run_train)

    report = esub.add_parser("report", help="print the diagnostics of a trained run folder")
    report.add_argument("run", help="run folder written by 'unimax encoder train'")
    report.add_argument("--json", action="store_true", help="print metrics.json (without the per-epoch history)")
    report.add_argument("--replot", action="store_true", help="redraw pca.png from the artifact (needs --motions)")
    report.add_argument("--motions", default=None, help="the run's motions, for --replot")
    report.add_argument("--character", default="warrior")
    report.set_defaults(func=run_report)

    compare = esub.add_parser("compare", help="the methods' uniformity statistics side by side with the noise floor")
    compare.add_argument("runs", nargs="*", help="existing run folders to tabulate (instead of training)")
    compare.add_argument("--motions", default=None, help="train every method on these motions into OUT/<method>")
    compare.add_argument("--out", default=None, help="folder holding one run per method")
    compare.add_argument("--epochs", type=int, default=None)
    compare.add_argument("--character", default="warrior")
    add_config_arguments(compare, EncoderConfig, example="network.hidden=[256,256]")
    compare.add_argument("--seed", type=int, default=None)
    compare.add_argument("--threads", type=int, default=None)
    compare.add_argument("--retrain", action="store_true", help="train a method again even if OUT/<method>/metrics.json exists")
    compare.add_argument("--json", action="store_true")
    compare.add_argument("--quiet", action="store_true")
    compare.set_defaults(func=run_compare)


def _config(args: argparse.Namespace, method: str | None) -> EncoderConfig:
    overrides = list(args.overrides) + flag_overrides(args, {"epochs": "train.epochs", "seed": "train.seed", "threads": "train.threads"})
    if method is not None:
        overrides.append(f"train.method={method}")
    return load_config(EncoderConfig, args.preset, overrides)


def run_train(args: argparse.Namespace) -> int:
    from unimax.encoder.report import format_report
    from unimax.encoder.run import load_windows, train_and_write

    cfg = _config(args, args.method)
    data = load_windows(args.motions, args.character, cfg)
    if not args.quiet:
        print(f"{data.num_classes} clips, {data.num_windows} windows of {data.window_frames}×{data.feature_dim} '{data.feature_name}' features; method {cfg.train.method}")
    metrics = train_and_write(data, cfg, args.out, progress=not args.quiet)
    print(format_report(metrics))
    print(f"\nwrote {Path(args.out) / 'encoder.pt'}, metrics.json, report.txt and figures in {args.out}")
    return 0


def _without_history(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "history"}


def run_report(args: argparse.Namespace) -> int:
    from unimax.encoder.report import format_report
    from unimax.encoder.run import read_metrics

    metrics = read_metrics(args.run)
    if args.replot:
        if not args.motions:
            raise ValueError("--replot needs --motions (the windows are re-encoded from the clips)")
        from unimax.encoder.run import replot_pca

        print(f"wrote {replot_pca(args.run, args.motions, args.character)}")
    print(json.dumps(_without_history(metrics), indent=1) if args.json else format_report(metrics))
    return 0


def run_compare(args: argparse.Namespace) -> int:
    from unimax.encoder.report import format_comparison
    from unimax.encoder.run import METRICS_FILE, load_windows, read_metrics, train_and_write

    if args.runs and args.motions:
        raise ValueError("give either run folders or --motions/--out, not both")
    if args.runs:
        runs = [read_metrics(r) for r in args.runs]
    else:
        if not (args.motions and args.out):
            raise ValueError("compare needs run folders, or --motions and --out to train every method")
        out = Path(args.out)
        runs = []
        data = None
        for method in COMPARE_ORDER:
            run_dir = out / method
            if (run_dir / METRICS_FILE).exists() and not args.retrain:
                runs.append(read_metrics(run_dir))
                continue
            cfg = _config(args, method)
            if data is None:
                data = load_windows(args.motions, args.character, cfg)
            if not args.quiet:
                print(f"training {method} → {run_dir}")
            runs.append(train_and_write(data, cfg, run_dir, progress=not args.quiet))
    hashes = {m["dataset_hash"] for m in runs}
    if len(hashes) > 1:
        raise ValueError(f"runs were trained on different datasets ({len(hashes)} dataset hashes); compare runs of one dataset")
    table = format_comparison(runs)
    if args.json:
        print(json.dumps([{k: _without_history(m)[k] for k in ("method", "uniformity", "uniformity_all", "cosines") } for m in runs], indent=1))
    else:
        print(table)
    if args.out and not args.runs:
        (Path(args.out) / "compare.md").write_text(table + "\n")
    return 0
