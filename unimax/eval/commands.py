"""``unimax eval``: the paper's evaluation protocols on a checkpoint or a reference policy."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from unimax.config import ConfigError, flag_overrides, load_config
from unimax.config_cli import add_config_arguments
from unimax.eval.config import PROTOCOLS, EvalConfig
from unimax.eval.subjects import REFERENCE_SUBJECTS

QUICK_OVERRIDES = [
    "coverage.num_rollouts=64",
    "coverage.steps=300",
    "diversity.num_characters=32",
    "diversity.steps=150",
    "completeness.steps=150",
    "controllability.steps=120",
    "uniformity.samples_per_center=200",
    "uniformity.repeats=1",
    "score.sensitivity_factors=[0.5,2.0]",
]


def register(sub: argparse._SubParsersAction) -> None:
    listing = "\n".join(f"  {k}: {v}" for k, v in REFERENCE_SUBJECTS.items())
    p = sub.add_parser(
        "eval",
        help="evaluate a low-level policy with the paper's protocols (coverage, diversity, completeness, ...)",
        description=f"Run the paper's evaluation protocols and write report.md, metrics.json and PNG figures.\n\nreference policies (usable as CHECKPOINT):\n{listing}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("checkpoints", nargs="+", metavar="CHECKPOINT", help="a trained checkpoint (file or run folder) or a reference policy name; several share one report")
    p.add_argument("--protocol", default="all", help=f"all, or a comma list of {', '.join(PROTOCOLS)}")
    p.add_argument("--out", required=True, help="report folder (e.g. runs/eval_<name>)")
    p.add_argument("--motions", default=None, help="dataset: a folder, manifest or file, builtin, or a dataset name (default: config 'motions', ase-sword-shield)")
    p.add_argument("--encoder", default=None, help="Stage-1 encoder artifact (encoder.pt or its run folder)")
    add_config_arguments(p, EvalConfig, example="coverage.num_rollouts=64")
    p.add_argument("--quick", action="store_true", help="small protocol sizes for a smoke run (" + ", ".join(QUICK_OVERRIDES) + ")")
    p.add_argument("--sim-threads", type=int, default=None, help="mujoco.batch worker threads (default: config sim_threads)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run_eval)


def parse_protocols(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if items == ["all"]:
        return list(PROTOCOLS)
    bad = [t for t in items if t not in PROTOCOLS]
    if bad or not items:
        raise ConfigError(f"--protocol: unknown {bad or text!r}; use 'all' or a comma list of {', '.join(PROTOCOLS)}")
    return items


def build_config(args: argparse.Namespace) -> EvalConfig:
    overrides = (list(QUICK_OVERRIDES) if args.quick else []) + list(args.overrides)
    overrides += flag_overrides(args, {"motions": "motions", "encoder": "encoder", "sim_threads": "sim_threads", "seed": "seed"})
    return load_config(EvalConfig, args.preset, overrides)


def run_eval(args: argparse.Namespace) -> int:
    from unimax.eval.loading import checkpoints_character, load_motions, load_skill_space, load_subject
    from unimax.eval.report import evaluate, summary_rows, text_table, write_report

    cfg = build_config(args)
    if not cfg.character:  # the checkpoints' own character, so a humanoid run needs no --set character=
        cfg = dataclasses.replace(cfg, character=checkpoints_character(args.checkpoints))
    protocols = parse_protocols(args.protocol)
    log = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    lib = load_motions(cfg)
    space = load_skill_space(cfg, lib, args.checkpoints)
    subjects = [load_subject(spec, lib, space, cfg) for spec in args.checkpoints]
    names = [s.name for s in subjects]
    if len(set(names)) < len(names):
        raise SystemExit(f"unimax eval: two checkpoints would share a name in the report ({', '.join(sorted({n for n in names if names.count(n) > 1}))}); give distinct run folders or files")
    out = Path(args.out)
    metrics = evaluate(subjects, lib, space, cfg, protocols, out, log)
    report, mfile = write_report(metrics, out)
    header, rows = summary_rows(metrics)
    if args.json:
        print(json.dumps({"header": header, "rows": rows, "report": str(report), "metrics": str(mfile), "figures": metrics["figures"]}, indent=1))
    else:
        print(text_table(header, rows))
        print(f"\nwrote {report}, {mfile} and {len(metrics['figures'])} figures in {out}")
    return 0
