"""``unimax demo``: one command that shows what unimax does, end to end, on this machine.

The demo is a list of steps (:data:`STEPS`), run in order; each reads and
writes a shared :class:`DemoContext`: it prints progress, writes files under
``--out`` and adds a section to ``report.md``. A failing step is reported and
the next one still runs; the exit code is 1 when any step failed. To extend the
demo (encoder, training, evaluation ...), write ``def step_x(ctx) -> bool`` and
add it to ``STEPS``.
"""

from __future__ import annotations

import argparse
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

REPO_ROOT = Path(__file__).resolve().parents[1]
SHIPPED_BUILTIN_MODEL = REPO_ROOT / "models" / "builtin"  # models/README.md: how it was trained and measured
SWORD_SHIELD_DIRNAME = "ase_sword_shield"
SWORD_SHIELD_DEMO_CLIP = "RL_Avatar_Atk_SlashDown_Motion"
CHECK_CHARACTERS = ("warrior", "humanoid")
FK_TOLERANCE_CM = 1.0  # as `unimax motion check`


@dataclass
class RenderSettings:
    width: int
    height: int
    fps: float
    sheet_frames: int


FULL = RenderSettings(width=480, height=360, fps=30.0, sheet_frames=8)
QUICK = RenderSettings(width=240, height=180, fps=15.0, sheet_frames=4)


@dataclass
class DemoContext:
    out: Path
    quick: bool
    motions: Path | None  # the Sword&Shield folder/manifest, if found
    render: RenderSettings
    sections: list[str] = field(default_factory=list)  # markdown, one per step
    files: list[Path] = field(default_factory=list)

    def log(self, msg: str) -> None:
        print(f"[demo] {msg}", flush=True)

    def add_file(self, path: Path) -> Path:
        self.files.append(Path(path))
        self.log(f"  wrote {path}")
        return path


Step = Callable[[DemoContext], bool]


def find_sword_shield(explicit: str | None) -> Path | None:
    """``--motions``, else the fetched dataset, else ``../shared/data/ase_sword_shield`` beside the repo."""
    if explicit:
        path = Path(explicit).expanduser()
        if not path.exists():
            raise FileNotFoundError(f"--motions {path}: no such file or folder")
        return path
    from unimax.data.fetch import default_data_dir

    for candidate in (default_data_dir(SWORD_SHIELD_DIRNAME), REPO_ROOT.parent / "shared" / "data" / SWORD_SHIELD_DIRNAME):
        if candidate.is_dir() and any(candidate.glob("*.npy")):
            return candidate
    return None


def _check_section(title: str, path: Path, character: str) -> tuple[str, bool]:
    from unimax.motion.commands import check_dataset, format_reports

    reports, errors = check_dataset(path, character)
    ok = bool(reports) and not errors and all(r.fk_error_cm <= FK_TOLERANCE_CM for r in reports)
    worst = max(reports, key=lambda r: r.fk_error_cm) if reports else None
    lines = [f"### {title} on `{character}`", "", f"Source: `{path}`", "", "```", format_reports(reports), "```"]
    if worst is not None:
        verdict = "ok" if worst.fk_error_cm <= FK_TOLERANCE_CM else "OVER TOLERANCE"
        lines.append(f"{len(reports)} clips, worst FK error {worst.fk_error_cm:.6f} cm ({worst.name}; tolerance {FK_TOLERANCE_CM} cm: {verdict}).")
    lines += [f"- unreadable: {e}" for e in errors]
    return "\n".join(lines) + "\n", ok


def step_check_builtin(ctx: DemoContext) -> bool:
    """`unimax motion check` on the built-in clips, on both characters."""
    from unimax.motion.builtin_clips import builtin_manifest

    manifest = builtin_manifest()
    ok = True
    parts = ["## Built-in clips: motion check", ""]
    for character in CHECK_CHARACTERS:
        ctx.log(f"checking built-in clips on {character}")
        text, good = _check_section("Built-in clips", manifest, character)
        parts.append(text)
        ok &= good
    ctx.sections.append("\n".join(parts))
    return ok


def _render_pair(ctx: DemoContext, clip, character, folder: Path) -> None:
    from unimax.viz.render import render_clip

    s = ctx.render
    for suffix in (".mp4", ".png"):
        out = folder / f"{clip.name}{suffix}"
        render_clip(clip, character, out, width=s.width, height=s.height, fps=s.fps, sheet_frames=s.sheet_frames)
        ctx.add_file(out)


def step_render_builtin(ctx: DemoContext) -> bool:
    """Each built-in clip played on the warrior: an MP4 and a PNG contact sheet."""
    from unimax.character import load_character
    from unimax.motion.builtin_clips import builtin_manifest
    from unimax.motion.manifest import load_dataset

    clips, _ = load_dataset(builtin_manifest())
    character = load_character("warrior")
    folder = ctx.out / "builtin"
    for clip in clips:
        ctx.log(f"rendering {clip.name} ({clip.duration:.1f} s)")
        _render_pair(ctx, clip, character, folder)
    lines = ["## Built-in clips: renders", ""] + [f"- `{clip.name}` ({clip.duration:.2f} s): `builtin/{clip.name}.mp4`, `builtin/{clip.name}.png`" for clip in clips]
    ctx.sections.append("\n".join(lines) + "\n")
    return True


def step_sword_shield(ctx: DemoContext) -> bool:
    """With the Sword&Shield set present: check it all and render one slash."""
    if ctx.motions is None:
        ctx.log("Sword&Shield data not found: skipping (run `unimax data fetch ase-sword-shield` or pass --motions)")
        ctx.sections.append("## Sword&Shield\n\nSkipped: the dataset was not found (`unimax data fetch ase-sword-shield`, or `--motions PATH`).\n")
        return True
    from unimax.character import load_character
    from unimax.motion.manifest import load_motion_file, resolve_dataset

    ctx.log(f"checking the Sword&Shield set at {ctx.motions} on warrior")
    text, ok = _check_section("Sword&Shield", ctx.motions, "warrior")
    entries = resolve_dataset(ctx.motions)
    pick = next((e.path for e in entries if e.path.stem == SWORD_SHIELD_DEMO_CLIP), entries[0].path)
    clip = load_motion_file(pick)
    ctx.log(f"rendering {clip.name} ({clip.duration:.1f} s)")
    _render_pair(ctx, clip, load_character("warrior"), ctx.out / "sword_shield")
    text += f"\nRendered `{clip.name}`: `sword_shield/{clip.name}.mp4`, `sword_shield/{clip.name}.png`\n"
    ctx.sections.append("## Sword&Shield\n\n" + text)
    return ok




def step_encoder(ctx: DemoContext) -> bool:
    """Stage 1 on the built-in clips: the classification encoder and its uniformity report."""
    from unimax.cli import main
    from unimax.motion.builtin_clips import builtin_manifest

    epochs = 200 if ctx.quick else 2000
    out = ctx.out / "encoder"
    ctx.log(f"stage 1: training the encoder on the built-in clips ({epochs} epochs)")
    code = main(["encoder", "train", "--motions", str(builtin_manifest()), "--out", str(out), "--epochs", str(epochs), "--quiet"])
    for name in ("pca.png", "counts.png", "curves.png", "report.txt"):
        if (out / name).exists():
            ctx.add_file(out / name)
    report = (out / "report.txt").read_text() if (out / "report.txt").exists() else "(no report)"
    ctx.sections.append("## Stage 1: encoder (built-in clips)\n\n```\n" + report[-2500:] + "\n```\n")
    return code == 0


def step_train(ctx: DemoContext) -> bool:
    """Stage 2: a short cpu-small run of the UniMax controller, with its curves."""
    from unimax.config import load_config
    from unimax.learning.unimax_config import UniMaxConfig
    from unimax.learning.unimax_trainer import train_from_config

    minutes = 1.5 if ctx.quick else 8.0
    ctx.log(f"stage 2: training the UniMax controller (cpu-small preset) for {minutes:g} minutes")
    cfg = load_config(UniMaxConfig, "cpu-small", [f"encoder={ctx.out / 'encoder'}", f"out={ctx.out / 'train'}", f"time_limit_minutes={minutes}", "torch_threads=1"])
    trainer = train_from_config(cfg, quiet=False, overwrite=True)  # the demo owns its folder: a rerun starts clean
    curves = ctx.out / "train" / "training_curves.png"
    if curves.exists():
        ctx.add_file(curves)
    ctx.sections.append(
        f"## Stage 2: UniMax controller (cpu-small, {minutes:g} min)\n\n{trainer.samples:,} samples in {trainer.iteration} iterations; "
        f"checkpoint `train/checkpoint.pt`; curves `train/training_curves.png`.\n"
    )
    return trainer.samples > 0


def step_policy_video(ctx: DemoContext) -> bool:
    """Watch the trained controller perform each built-in clip from its first frame, conditioned on u_i."""
    from unimax.character import load_character
    from unimax.motion.builtin_clips import builtin_manifest
    from unimax.motion.motion_lib import MotionLib
    from unimax.viz.policy_video import record_policy

    lib = MotionLib.from_path(builtin_manifest(), load_character("warrior"))
    ctx.log("rendering the trained controller on every built-in clip")
    for path in record_policy(str(ctx.out / "train"), lib, ctx.out / "policy" / "policy_rollouts", steps=60 if ctx.quick else 120, encoder=str(ctx.out / "encoder"), width=ctx.render.width, height=ctx.render.height):
        ctx.add_file(path)
    return True


def step_shipped_controller(ctx: DemoContext) -> bool:
    """The shipped built-in controller (models/builtin), 10 s from each clip's first frame: video and survival.

    The demo's own stage 2 trains for minutes to show the pipeline; this is what a long run
    of the same pipeline gives on the same clips.
    """
    from unimax.character import load_character
    from unimax.eval.config import SurvivalConfig
    from unimax.eval.survival import model_survival
    from unimax.motion.builtin_clips import builtin_manifest
    from unimax.motion.motion_lib import MotionLib
    from unimax.viz.policy_video import record_policy

    model = SHIPPED_BUILTIN_MODEL
    if not (model / "checkpoint.pt").is_file():
        ctx.log(f"no shipped built-in controller at {model}: skipped")
        ctx.sections.append(f"## Shipped built-in controller\n\nSkipped: none at `{model}` (models/README.md says whether one ships yet).\n")
        return True
    lib = MotionLib.from_path(builtin_manifest(), load_character("warrior"))
    steps = 90 if ctx.quick else 300
    ctx.log(f"the shipped controller {model} on every built-in clip for {steps / 30:.0f} s")
    for path in record_policy(str(model), lib, ctx.out / "shipped" / "builtin_controller", steps=steps, width=ctx.render.width, height=ctx.render.height):
        ctx.add_file(path)
    survival = model_survival(str(model), lib, SurvivalConfig(steps=steps), log=ctx.log)
    per_clip = ", ".join(f"{name} {100 * v:.0f}%" for name, v in survival["per_clip"].items())
    ctx.sections.append(
        f"## Shipped built-in controller (`models/builtin`)\n\nConditioned on each clip's center u_i from its first frame for "
        f"{steps / 30:.0f} s: {100 * survival['survival_rate']:.0f}% of rollouts stay up ({per_clip}). "
        f"Video `shipped/builtin_controller.mp4`, contact sheet `shipped/builtin_controller.png`.\n"
    )
    return True


#: The demo, in order. Later stages append their steps here.
STEPS: list[tuple[str, Step]] = [
    ("check built-in clips", step_check_builtin),
    ("render built-in clips", step_render_builtin),
    ("Sword&Shield data", step_sword_shield),
    ("stage 1: encoder", step_encoder),
    ("stage 2: UniMax controller", step_train),
    ("video of the controller", step_policy_video),
    ("shipped built-in controller", step_shipped_controller),
]


def write_report(ctx: DemoContext, outcomes: list[tuple[str, bool, float]], total_s: float) -> Path:
    lines = [
        "# unimax demo report",
        "",
        f"Mode: {'quick' if ctx.quick else 'full'}; renders {ctx.render.width}x{ctx.render.height} at {ctx.render.fps:g} fps; total {total_s:.1f} s.",
        "",
        "| step | result | time (s) |",
        "| --- | --- | --- |",
    ]
    lines += [f"| {name} | {'ok' if ok else 'FAILED'} | {secs:.1f} |" for name, ok, secs in outcomes]
    lines.append("")
    lines += ctx.sections
    lines += ["## Files", ""]
    lines += [f"- `{p.relative_to(ctx.out) if p.is_relative_to(ctx.out) else p}`" for p in ctx.files]
    path = ctx.out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def run_demo(out: str | Path, quick: bool = False, motions: str | None = None, steps: list[tuple[str, Step]] | None = None) -> int:
    start = time.perf_counter()
    ctx = DemoContext(out=Path(out), quick=quick, motions=find_sword_shield(motions), render=QUICK if quick else FULL)
    ctx.out.mkdir(parents=True, exist_ok=True)
    outcomes: list[tuple[str, bool, float]] = []
    steps = STEPS if steps is None else steps
    for i, (name, step) in enumerate(steps, 1):
        ctx.log(f"step {i}/{len(steps)}: {name}")
        t0 = time.perf_counter()
        try:
            ok = bool(step(ctx))
        except Exception as err:  # a broken step must not hide the others' results
            ok = False
            ctx.log(f"step '{name}' failed: {err!r}")
            ctx.sections.append(f"## {name}\n\nFAILED:\n\n```\n{traceback.format_exc()}```\n")
        outcomes.append((name, ok, time.perf_counter() - t0))
        ctx.log(f"step {i}/{len(steps)}: {name}: {'ok' if ok else 'FAILED'} ({outcomes[-1][2]:.1f} s)")
    total = time.perf_counter() - start
    report = write_report(ctx, outcomes, total)
    ctx.log(f"report: {report}  ({len(ctx.files)} files, {total:.1f} s)")
    return 0 if all(ok for _, ok, _ in outcomes) else 1


def register(sub: argparse._SubParsersAction) -> None:
    demo = sub.add_parser("demo", help="check and render the built-in clips (and Sword&Shield when present); writes report.md")
    demo.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    demo.add_argument("--quick", action="store_true", help="small, low-fps renders for a fast run")
    demo.add_argument("--motions", default=None, help="the Sword&Shield folder or manifest (default: the fetched dataset, or ../shared/data)")
    demo.set_defaults(func=lambda args: run_demo(args.out, quick=args.quick, motions=args.motions))
