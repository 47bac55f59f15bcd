"""``unimax motion check`` and ``unimax motion render``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from unimax.character import load_character
from unimax.motion.check import ClipReport, check_clip
from unimax.motion.clip import MotionFormatError
from unimax.motion.manifest import load_motion_file, resolve_dataset


def register(sub: argparse._SubParsersAction) -> None:
    motion = sub.add_parser("motion", help="inspect and render motion clips")
    msub = motion.add_subparsers(dest="motion_command", required=True)

    check = msub.add_parser("check", help="per-clip FK error, joint ranges (angles over range; rotation out of reach), lowest body")
    check.add_argument("path", help="a motion file, a folder of clips, or a manifest (.yaml)")
    check.add_argument("--character", default="warrior", help="humanoid, warrior, or an MJCF path")
    check.add_argument("--fk-tolerance-cm", type=float, default=1.0, help="fail if any clip's max FK error exceeds this")
    check.add_argument("--json", action="store_true", help="print one JSON object per clip")
    check.set_defaults(func=run_check)

    render = msub.add_parser("render", help="play a clip kinematically on the character (MP4) or a contact sheet (PNG)")
    render.add_argument("path", help="a motion file")
    render.add_argument("--out", required=True, help="FILE.mp4 or FILE.png")
    render.add_argument("--character", default="warrior")
    render.add_argument("--width", type=int, default=480)
    render.add_argument("--height", type=int, default=360)
    render.add_argument("--fps", type=float, default=30.0)
    render.set_defaults(func=run_render)


def check_dataset(path: str | Path, character_name: str) -> tuple[list[ClipReport], list[str]]:
    """Check every clip; unreadable clips are returned as error strings, never raised."""
    character = load_character(character_name)
    reports: list[ClipReport] = []
    errors: list[str] = []
    for entry in resolve_dataset(path):
        try:
            reports.append(check_clip(load_motion_file(entry.path), character))
        except (MotionFormatError, FileNotFoundError, OSError) as err:
            errors.append(str(err))
    return reports, errors


def format_reports(reports: list[ClipReport]) -> str:
    header = f"{'clip':<44} {'frames':>6} {'fps':>6} {'dur s':>6} {'FK cm':>8} {'angles over range (deg)':>30} {'out of reach (deg)':>26} {'lowest body (m)':>24}"
    lines = [header, "-" * len(header)]
    for r in reports:
        limit = f"{r.worst_limit_joint} {r.worst_limit_violation_deg:.1f}" if r.worst_limit_joint != "-" else "-"
        reach = f"{r.worst_unreachable_joint} {r.worst_unreachable_deg:.1f}" if r.worst_unreachable_joint != "-" else "-"
        lines.append(
            f"{r.name:<44} {r.frames:>6d} {r.fps:>6.2f} {r.duration:>6.2f} {r.fk_error_cm:>8.5f} {limit:>30} {reach:>26} {r.lowest_body + ' ' + format(r.lowest_body_height, '.3f'):>24}"
        )
    return "\n".join(lines)


def run_check(args: argparse.Namespace) -> int:
    reports, errors = check_dataset(args.path, args.character)
    if args.json:
        for r in reports:
            print(json.dumps(r.as_dict()))
    else:
        print(format_reports(reports))
    bad = [r for r in reports if not r.fk_error_cm <= args.fk_tolerance_cm]
    for err in errors:
        print(f"unreadable: {err}", file=sys.stderr)
    if reports:
        worst = max(reports, key=lambda r: r.fk_error_cm)
        print(f"\n{len(reports)} clips read, {len(errors)} unreadable; worst FK error {worst.fk_error_cm:.6f} cm ({worst.name}); tolerance {args.fk_tolerance_cm} cm")
    for r in bad:
        print(f"FK error over tolerance: {r.name} {r.fk_error_cm:.4f} cm", file=sys.stderr)
    return 1 if errors or bad or not reports else 0


def run_render(args: argparse.Namespace) -> int:
    from unimax.viz.render import render_clip_file

    out = render_clip_file(args.path, args.out, character_name=args.character, width=args.width, height=args.height, fps=args.fps)
    print(f"wrote {out}")
    return 0
