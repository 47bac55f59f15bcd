"""``unimax export MODEL --format onnx --out DIR``: the model's networks for engines without torch."""

from __future__ import annotations

import argparse

FORMATS = ("onnx",)


def _run(args: argparse.Namespace) -> int:
    if args.format not in FORMATS:
        raise ValueError(f"--format {args.format!r}: supported formats are {', '.join(FORMATS)}")
    try:
        import onnx  # noqa: F401
    except ImportError:
        raise ValueError("ONNX export needs the 'onnx' package: pip install 'unimax[export]'") from None
    from unimax.export.onnx_export import export_onnx, load_source

    src = load_source(args.model, args.motions, args.encoder)
    payload = export_onnx(src, args.out)
    print(f"wrote {', '.join(n['file'] for n in payload['networks'].values())} and unimax_export.json to {args.out}")
    if args.no_check:
        return 0
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        print("parity not checked: onnxruntime is not installed (pip install 'unimax[export]')")
        return 0
    from unimax.export.parity import check_parity

    report = check_parity(src, args.out, steps=args.check_steps, threads=args.threads)
    for role, numbers in report.items():
        diffs = ", ".join(f"{k} {v:.2e}" for k, v in numbers.items() if k != "inputs")
        what = "drift after" if role == "closed_loop_floor" else "max |onnx - torch|"
        print(f"parity {role}: {what} {diffs} ({numbers['inputs']})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="a model's controller and encoder as ONNX files plus a JSON sidecar, checked against torch")
    p.add_argument("model", help="model folder (unimax pack), run folder or checkpoint.pt")
    p.add_argument("--format", default="onnx", help="export format (onnx)")
    p.add_argument("--out", required=True, help="folder to write the networks, the sidecar and the parity files into")
    p.add_argument("--motions", default=None, help="the checkpoint's motions (manifest, folder or file): clip durations for the progress clock")
    p.add_argument("--encoder", default=None, help="encoder artifact (default: the one the checkpoint names, or encoder.pt beside it)")
    p.add_argument("--no-check", action="store_true", help="skip the onnxruntime-vs-torch parity check and the reference rollout")
    p.add_argument("--check-steps", type=int, default=120, help="control steps of the parity rollouts (default 120 = 4 s)")
    p.add_argument("--threads", type=int, default=0, help="simulation threads for the parity rollouts (0: all CPUs)")
    p.set_defaults(func=_run)
