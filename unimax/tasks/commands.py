"""``unimax train-task`` and ``unimax eval-task``: high-level task policies over a frozen controller."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from unimax.config import flag_overrides, load_config
from unimax.config_cli import add_config_arguments
from unimax.tasks.config import TaskEvalConfig, TaskTrainConfig


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train-task", help="train a high-level task policy (location, steering, strike) over a frozen UniMax controller")
    add_config_arguments(p, TaskTrainConfig, default_preset="cpu-task", example="env.num_envs=128 --set out=runs/task_location")
    p.add_argument("--task", choices=("location", "steering", "strike"), default=None, help="the task (default: config task.name)")
    p.add_argument("--llc", default=None, metavar="CHECKPOINT", help="the frozen low-level controller: checkpoint, run or model folder (default: config llc)")
    p.add_argument("--style", default=None, metavar="CLIP", help="style clip (a name or unique part of one): adds r^S = u^T z")
    p.add_argument("--w-style", type=float, default=None, metavar="W", help="w_S, the style reward's weight (default: config reward.style_weight)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt exactly (logs after it are cut back)")
    p.add_argument("--overwrite", action="store_true", help="delete the run already in OUT and start clean")
    p.add_argument("--max-iterations", type=int, default=None, help="stop after this many iterations (checkpointed)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run_train_task)

    e = sub.add_parser("eval-task", help="success rate, time to success and style adherence of a train-task policy; MP4 + contact sheet")
    e.add_argument("checkpoint", help="a train-task run folder or its checkpoint.pt")
    e.add_argument("--out", required=True, help="report folder: metrics.json, report.md, rollouts.mp4, rollouts.png")
    add_config_arguments(e, TaskEvalConfig, example="change_steps=150")
    e.set_defaults(func=run_eval_task)


def run_train_task(args: argparse.Namespace) -> int:
    from unimax.tasks.trainer import train_task_from_config

    overrides = list(args.overrides) + flag_overrides(args, {"task": "task.name", "llc": "llc", "style": "reward.style_clip", "w_style": "reward.style_weight"})
    cfg = load_config(TaskTrainConfig, args.preset, overrides)
    trainer = train_task_from_config(cfg, resume=args.resume, overwrite=args.overwrite, quiet=args.quiet, max_iterations=args.max_iterations)
    trainer.task_env.close()
    print(f"checkpoint: {trainer.out / 'checkpoint.pt'}  samples: {trainer.samples}  iterations: {trainer.iteration}")
    return 0


def run_eval_task(args: argparse.Namespace) -> int:
    from unimax.atomic import atomic_write_text
    from unimax.finite_json import dumps_finite
    from unimax.tasks.evaluate import evaluate_task

    cfg = load_config(TaskEvalConfig, args.preset, args.overrides)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    metrics, rollouts = evaluate_task(args.checkpoint, cfg, log=lambda line: print(line, file=sys.stderr, flush=True))
    if cfg.video_envs > 0:
        metrics["video"] = [str(p) for p in render_rollouts(rollouts, out / "rollouts", cfg.video_envs, cfg.video_size)]
    atomic_write_text(out / "metrics.json", dumps_finite(metrics, indent=1))
    atomic_write_text(out / "report.md", report_markdown(metrics))
    print(f"wrote {out / 'metrics.json'} and {out / 'report.md'}")
    return 0


def render_rollouts(rollouts, stem: Path, count: int, size: list[int]) -> list[Path]:
    """The first ``count`` rollouts one after another as ``stem``.mp4, and 4 frames of each as ``stem``.png."""
    from unimax.motion.check import qpos_trajectory
    from unimax.viz.render import render_qpos_frames, write_contact_sheet, write_video

    traj, width, height = rollouts.trajectory, int(size[0]), int(size[1])
    frames, sheet, times, goals = [], [], [], []
    for i in range(min(count, traj.num)):
        f = traj.fields
        qpos = qpos_trajectory(f["root_pos"][i].double().numpy(), f["root_rot"][i].double().numpy(), f["dof_pos"][i].double().numpy())
        rendered = render_qpos_frames(rollouts.character, qpos, width=width, height=height, markers=[step[i] for step in rollouts.markers])
        frames += rendered
        picks = list(range(0, len(rendered), max(1, len(rendered) // 4)))[:4]
        sheet += [rendered[k] for k in picks]
        times += [(k + 1) * traj.dt for k in picks]
        goals.append(", ".join(f"{v:.1f}" for v in rollouts.task_obs[i, 0].tolist()))
    title = f"{rollouts.config.task.name}: goal at start (heading frame) " + " | ".join(f"#{i}: ({g})" for i, g in enumerate(goals))
    return [write_video(frames, stem.with_suffix(".mp4")), write_contact_sheet(sheet, stem.with_suffix(".png"), columns=4, times=times, title=title)]


def report_markdown(metrics: dict) -> str:
    """A short human-readable summary of :func:`~unimax.tasks.evaluate.evaluate_task`'s metrics."""
    lines = [
        f"# Task evaluation: {metrics['task']}",
        "",
        f"Checkpoint `{metrics['checkpoint']}` ({metrics['trained_samples']:,} control steps of training); "
        f"{metrics['rollouts']} deterministic rollouts of {metrics['steps']} steps.",
        "",
        "| measure | value |",
        "| --- | --- |",
        f"| goals scored | {metrics['segments']} |",
        f"| success rate | {100 * metrics['success_rate']:.1f}% |",
        f"| time to success (mean / median) | {metrics['time_to_success_mean_s']:.2f} s / {metrics['time_to_success_median_s']:.2f} s |",
        f"| rollouts that fell | {100 * metrics['fall_rate']:.1f}% |",
    ]
    if "task_failure_rate" in metrics:
        lines.append(f"| rollouts with a task failure (strike: a forbidden body on the pillar) | {100 * metrics['task_failure_rate']:.1f}% |")
    if "steering" in metrics:
        st = metrics["steering"]
        lines.append(f"| heading error, mean over {st['segments']} command segments (mean velocity after {st['settle_s']:g} s) | {st['heading_error_mean_deg']:.1f}° |")
        lines.append(f"| speed error, the same segments | {st['speed_error_mean_mps']:.2f} m/s |")
    if "distance_closest_mean_m" in metrics:
        lines.append(f"| goal distance at the segment's start → closest before any failure (means) | {metrics['distance_start_mean_m']:.2f} m → {metrics['distance_closest_mean_m']:.2f} m |")
    for label, b in metrics.get("by_distance", {}).items():
        if b["segments"]:
            lines.append(f"| success, goal {label} away at the start | {100 * b['success_rate']:.1f}% of {b['segments']} |")
    style = metrics.get("style", {})
    if "skipped" in style:
        lines.append(f"| style adherence | skipped: {style['skipped']} |")
    else:
        if style.get("style_clip"):
            lines.append(f"| windows labelled {style['style_clip']} | {100 * style['style_share']:.1f}% of {style['windows']} |")
        usage = sorted(style.get("skill_usage", {}).items(), key=lambda kv: -kv[1])
        lines.append("| skills used (encoder labels) | " + ", ".join(f"{name} {100 * u:.0f}%" for name, u in usage if u > 0) + " |")
    return "\n".join(lines) + "\n"
