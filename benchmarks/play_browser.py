"""``unimax play`` watched by headless Chromium: frames per second served, key-to-skill latency,
and the stage-1 encoder's label of the window after each key.

    python benchmarks/play_browser.py                                   # models/ss12 with its data, else the clip player
    python benchmarks/play_browser.py --model models/builtin --motions builtin
    python benchmarks/play_browser.py --clips                           # the clip player on the built-in clips

The page is served in this process (the app's real-time loop in a thread, as ``unimax play``
runs it) and Chromium draws it in software WebGL on the same machine, so the two share the
cores. Each skill key waits for the previous skill's start (and its 2-s window's label),
then ``--between`` seconds. Writes ``OUT/play.png`` (the page before the first key) and
``OUT/play_browser.json``. Needs the ``play`` extra and Debian's ``chromium chromium-driver``.
The last line printed is ``play_fps=<fps served> key_to_skill_ms=<median> encoder_correct=<k>/<n>``.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import sys
import threading
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from unimax.apps.browser_check import find_browser, play_in_browser  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SS12 = (REPO / "models" / "ss12", REPO / "runs" / "ss12" / "manifest.yaml")
SS12_SKILLS = ("RL_Avatar_Atk_2xCombo01_Motion", "RL_Avatar_RunLeft_Motion", "RL_Avatar_Atk_3xCombo01_Motion")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default=None, help="model folder (default: models/ss12 when its data is here)")
    ap.add_argument("--motions", default=None)
    ap.add_argument("--clips", action="store_true", help="the clip player (no model)")
    ap.add_argument("--skills", nargs="*", default=None, help="clip names (or indices) to press in turn (default: three the model performs)")
    ap.add_argument("--between", type=float, default=1.0, help="seconds after each skill's label before the next key")
    ap.add_argument("--from-reset", action="store_true", help="press P R KEY P for each skill (start it from the default pose; latency is then key to server only)")
    ap.add_argument("--out", default="runs/play_browser")
    args = ap.parse_args()

    browser, driver, why = find_browser()
    if why:
        print(f"skipped: {why}")
        return 2
    import torch

    from unimax.apps.play import SKILL_KEYS, PlayApp, build_world

    torch.set_num_threads(1)
    model, motions = args.model, args.motions
    if model is None and not args.clips and SS12[0].joinpath("checkpoint.pt").is_file() and SS12[1].is_file():
        model, motions = str(SS12[0]), str(SS12[1])
    world = build_world(None if args.clips else model, motions)
    names = args.skills or ([n for n in SS12_SKILLS if n in world.lib.clip_names] if world.simulated else world.lib.clip_names[1:4])
    clips = [int(n) if str(n).isdigit() else world.session.clip_index(n) for n in names]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = PlayApp(world, port=port, verbose=False)
    loop = threading.Thread(target=app.run, kwargs={"seconds": 1800.0}, daemon=True)
    loop.start()
    try:
        report = play_in_browser(app, [(SKILL_KEYS[c], c, args.from_reset) for c in clips], args.out, browser, driver, between_s=args.between)
    finally:
        app.close()
        loop.join(timeout=10.0)
        world.close()
    report.update(world=world.describe(), load_average=os.getloadavg())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "play_browser.json").write_text(json.dumps(report, indent=2, default=str))
    print(f"page connected {report['connected']}, {report['skin_pixels']} skin-coloured pixels in {report['screenshot']}")
    for p in report["presses"]:
        lat = p.get("key_to_skill_step_s")
        print(f"  key {p['key']}{' (from reset)' if p['from_reset'] else ''} -> {p['name']}: started {p['started']}, key->server {1000 * p.get('key_to_server_s', float('nan')):.0f} ms, "
              f"key->first conditioned step {1000 * (lat if lat is not None else float('nan')):.0f} ms, "
              f"key->first frame sent {1000 * (p.get('key_to_first_frame_s') or float('nan')):.0f} ms; encoder label {p.get('encoder_label', '—')}")
    print(f"{report['fps_served']:.1f} frames/s served over {report['watched_s']:.0f} s; server {report['server_cpu_ms_per_frame']:.1f} CPU-ms per frame "
          f"({report['server_cpu_s_per_s']:.2f} cores), browser painted {report['browser_fps_painted']:.1f} frames/s on {report['browser_cpu_s_per_s']:.2f} cores; load average {report['load_average'][0]:.1f} on {report['cores']} cores")
    lats = [p["key_to_skill_step_s"] for p in report["presses"] if p.get("key_to_skill_step_s") is not None]
    labelled = [p for p in report["presses"] if "encoder_label" in p]
    correct = sum(p["encoder_label"] == p["name"] for p in labelled)
    print(f"play_fps={report['fps_served']:.1f} key_to_skill_ms={1000 * statistics.median(lats) if lats else float('nan'):.0f} encoder_correct={correct}/{len(labelled)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
