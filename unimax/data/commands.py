"""``unimax data ...`` commands (registered by ``unimax.cli``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from unimax.data.fetch import DATASETS, DEFAULT_DEADLINE, default_data_dir, fetch_dataset, get_dataset, load_manifest, verify_dataset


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
    fetch.add_argument("--timeout", type=float, default=30.0, help="seconds one network operation may wait (default 30)")
    fetch.add_argument(
        "--deadline", type=float, default=DEFAULT_DEADLINE, help=f"seconds one file may take, all retries included (default {DEFAULT_DEADLINE:g})"
    )
    fetch.add_argument("--backoff", type=float, default=0.5, help="first retry pause in seconds, doubled each retry (default 0.5)")
    fetch.set_defaults(func=cmd_fetch)

    manifest = data_sub.add_parser(
        "manifest",
        help="verify a dataset's folder and write the YAML manifest of its clips (for a copy not fetched by unimax)",
    )
    manifest.add_argument("dataset", choices=sorted(k for k, spec in DATASETS.items() if spec.clips_manifest))
    manifest.add_argument("--dest", default=None, help="the dataset's folder (default: where fetch puts it)")
    manifest.add_argument("--out", required=True, help="manifest to write (YAML; clips listed by absolute path)")
    manifest.set_defaults(func=cmd_manifest)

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
        deadline=args.deadline,
        backoff=args.backoff,
        out=sys.stdout,
    )
    if result.ok:
        return 0
    print(f"unimax: error: {len(result.failed)} of {result.total} files failed (see above)", file=sys.stderr)
    return 1


def cmd_manifest(args: argparse.Namespace) -> int:
    from unimax.data.clips_manifest import write_clips_manifest

    spec = get_dataset(args.dataset)
    folder = Path(args.dest).expanduser() if args.dest is not None else default_data_dir(spec.dirname)
    files = load_manifest(spec)
    problems = verify_dataset(folder, files)
    if problems:
        listed = "; ".join(f"{name}: {why}" for name, why in list(problems.items())[:3])
        raise FileNotFoundError(f"{folder} is not a complete {spec.key} dataset ({len(problems)} of {len(files)} files missing or bad: {listed})")
    written, count = write_clips_manifest(spec, folder, files, args.out)
    print(f"wrote {written}: {count} clips of {folder}")
    return 0


def cmd_subset(args: argparse.Namespace) -> int:
    from unimax.data.subset import preset_clips, write_subset_manifest
    from unimax.motion.manifest import short_clip_name

    picked = write_subset_manifest(args.source, preset_clips(args.preset) if args.preset else args.clips, args.out)
    print(f"wrote {args.out}: {', '.join(short_clip_name(e.path.stem) for e in picked)}")
    return 0
