"""Wall time of Stage-1 training on the full Sword&Shield set on 2 CPU threads.

    python benchmarks/encoder_train.py                 # 2000 epochs, the paper's count
    python benchmarks/encoder_train.py --epochs 100    # a quick estimate

It trains exactly what ``unimax encoder train`` trains (default config, diagnostics
snapshots included) and reports the window build time, the time per epoch and the
total. The last line printed is ``encoder_train_seconds_2000_epochs=<value>``: the
measured total, or, with ``--epochs`` below 2000, the per-epoch time × 2000.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from unimax.config import load_config  # noqa: E402
from unimax.config_cli import add_config_arguments  # noqa: E402
from unimax.encoder.config import EncoderConfig  # noqa: E402
from unimax.encoder.run import load_windows  # noqa: E402
from unimax.encoder.train import train_encoder, training_labels  # noqa: E402
from unimax.torch_threads import torch_threads  # noqa: E402

DEFAULT_MOTIONS = Path(__file__).resolve().parents[2] / "shared" / "data" / "ase_sword_shield"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--motions", type=Path, default=DEFAULT_MOTIONS)
    parser.add_argument("--epochs", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--method", default="classification", choices=["classification", "metric"])
    add_config_arguments(parser, EncoderConfig)
    args = parser.parse_args(argv)
    if not args.motions.exists():
        print(f"Sword&Shield data not found at {args.motions}; pass --motions", file=sys.stderr)
        return 2

    cfg = load_config(EncoderConfig, args.preset, [f"train.epochs={args.epochs}", f"train.threads={args.threads}", f"train.method={args.method}", *args.overrides])
    t0 = time.perf_counter()
    with torch_threads(args.threads):  # the window features too, not only the training (train.threads)
        data = load_windows(args.motions, "warrior", cfg)
    build = time.perf_counter() - t0
    print(f"{data.num_classes} clips, {data.num_windows} windows; window features built in {build:.1f} s", flush=True)
    print(f"network {cfg.network}", flush=True)
    load_before = os.getloadavg()[0]
    cpu0 = time.process_time()
    result = train_encoder(data, cfg, progress=True)
    cpu = time.process_time() - cpu0
    per_epoch = result.seconds / result.epochs
    # other jobs on the same cores stretch wall time; CPU time / threads is what the run itself used
    print(f"load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after ({os.cpu_count()} cores); process CPU {cpu:.1f} s = {cpu / args.threads:.1f} s per thread")
    labels = training_labels(data, cfg)  # identical clips merged into one class unless train.merge_identical_clips=false
    acc = float((result.logits.argmax(1) == labels).double().mean()) if result.logits is not None else float("nan")
    print(f"{result.epochs} epochs in {result.seconds:.1f} s = {1000 * per_epoch:.1f} ms/epoch on {args.threads} threads; final window accuracy {acc:.4f}")
    total = result.seconds if result.epochs >= 2000 else per_epoch * 2000
    kind = "measured" if result.epochs >= 2000 else f"extrapolated from {result.epochs} epochs"
    print(f"encoder_train_seconds_2000_epochs={total:.1f} ({kind})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
