"""``unimax data ...`` commands (registered by ``unimax.cli``)."""

from __future__ import annotations

import argparse
import sys

from unimax.data.fetch import DATASETS, default_data_dir, fetch_dataset, get_dataset


def register(subparsers) -> None:
    data = subparsers.add_parser("data", help="download and verify datasets")
    data_sub = data.add_subparsers(dest="data_command", required=True)

    listing = "\n".join(f"  {k}: {s.description}" for k, s in DATASETS.items())
    fetch = data_sub.add_parser(
        "fetch",
        help="download a dataset and verify every file's SHA-256",
        description=f"Download a dataset and verify every file's SHA-256.\n\ndatasets:\n{listing}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    fetch.add_argument("dataset", choices=sorted(DATASETS), help="dataset to fetch")
    fetch.add_argument(
        "--dest",
        default=None,
        help="target folder (default: $UNIMAX_DATA/<dataset> if UNIMAX_DATA is set, else ~/.cache/unimax/data/<dataset>, e.g. ~/.cache/unimax/data/ase_sword_shield)",
    )
    fetch.add_argument("--base-url", default=None, help="folder URL to download from (default: the dataset's upstream URL)")
    fetch.add_argument("--retries", type=int, default=4, help="retries per file after a dropped/failed transfer (default 4)")
    fetch.add_argument("--timeout", type=float, default=30.0, help="seconds per network operation (default 30)")
    fetch.add_argument("--backoff", type=float, default=0.5, help="first retry pause in seconds, doubled each retry (default 0.5)")
    fetch.set_defaults(func=cmd_fetch)

    subset = data_sub.add_parser("subset", help="write a manifest of a few clips of a dataset (e.g. for a CPU run)")
    subset.add_argument("source", help="dataset name (ase-sword-shield), folder or manifest")
    which = subset.add_mutually_exclusive_group(required=True)
    which.add_argument("--clips", nargs="+", help="short clip names (Atk_Stab) or unique parts of file names")
    which.add_argument("--preset", help="a named subset: ss12 (the 12-clip Sword&Shield benchmark)")
    subset.add_argument("--out", required=True, help="manifest to write (YAML)")
    subset.set_defaults(func=cmd_subset)


def cmd_fetch(args: argparse.Namespace) -> int:
    spec = get_dataset(args.dataset)
    dest = args.dest if args.dest is not None else default_data_dir(spec.dirname)
    result = fetch_dataset(
        spec,
        dest,
        base_url=args.base_url,
        retries=args.retries,
        timeout=args.timeout,
        backoff=args.backoff,
        out=sys.stdout,
    )
    if result.ok:
        return 0
    print(f"unimax: error: {len(result.failed)} of {result.total} files failed (see above)", file=sys.stderr)
    return 1


def cmd_subset(args: argparse.Namespace) -> int:
    from unimax.data.subset import preset_clips, write_subset_manifest
    from unimax.motion.manifest import short_clip_name

    picked = write_subset_manifest(args.source, preset_clips(args.preset) if args.preset else args.clips, args.out)
    print(f"wrote {args.out}: {', '.join(short_clip_name(e.path.stem) for e in picked)}")
    return 0
