"""``unimax compare``: the measures of several evaluations (and the paper's) in one table and figure."""

from __future__ import annotations

import argparse
from pathlib import Path

from unimax.eval.comparison import load_entries, paper_dataset, paper_entries
from unimax.eval.comparison_report import markdown, write_comparison


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="one table + bar figure of coverage, completeness, controllability and diversity of several evaluations, with their budgets and the paper's numbers",
        description="Read the metrics.json of each evaluation folder (unimax eval --out DIR; a folder of such folders adds each) "
        "or the scalars.csv of a run folder, and write comparison.md and comparison.png. Missing measures show as —.",
    )
    p.add_argument("paths", nargs="+", metavar="RUN_OR_EVAL_DIR", help="an evaluation folder (or its metrics.json), or a run folder")
    p.add_argument("--out", required=True, help="folder for comparison.md and comparison.png")
    p.add_argument("--no-paper", action="store_true", help="leave out the paper's rows")
    p.set_defaults(func=run_compare)


def run_compare(args: argparse.Namespace) -> int:
    entries, datasets = load_entries(args.paths)
    if not args.no_paper:
        entries += paper_entries(paper_dataset(datasets))
    md, png = write_comparison(entries, Path(args.out))
    print(markdown(entries))
    print(f"wrote {md} and {png}")
    return 0
