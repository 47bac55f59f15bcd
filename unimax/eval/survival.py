"""Survival: conditioned on u_i from clip i's first frame, does the character stay up?

A controller that performs a skill for a second and then falls is no use for play or for a
high-level policy, and controllability (which scores the first performance) does not see
it. Each rollout is driven for ``steps`` control steps (10 s by default, one training
episode) with the fall rule of training (ASE's: a non-foot body touches the ground while a
non-foot body is below the termination height) checked after every step but never ending
the rollout. A rollout survives when the rule never held. Rollouts whose simulation blew up
count as falls (the backend put the character back on its feet, which is no achievement).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from unimax.eval.config import EvalConfig, SurvivalConfig
from unimax.eval.loading import load_skill_space, load_subject
from unimax.eval.rollout import StartSpec
from unimax.eval.subjects import SkillSpace, Subject


@dataclass
class SurvivalResult:
    metrics: dict


def run_survival(subject: Subject, motion_lib, space: SkillSpace, cfg: SurvivalConfig, dt: float = 1.0 / 30.0, log=print, seed: int = 0) -> SurvivalResult:
    if space.centers is None:
        log("  survival: skipped (no centers)")
        return SurvivalResult({"skipped": "needs the Stage-1 centers (--encoder or a checkpoint that carries them)"})
    n = motion_lib.num_clips
    clips = torch.arange(n).repeat_interleave(cfg.rollouts_per_clip)
    rows = clips.numel()
    start = StartSpec.reference(clips) if cfg.start == "clip_start" else StartSpec.default(rows, clips)
    sampled = bool(cfg.sampled_actions and hasattr(subject, "sampling"))
    actor = subject.sampling() if sampled else subject
    z = space.clip_embeddings(clips, torch.Generator().manual_seed(seed))  # u_i; for CALM E(a window of clip i)
    traj = actor.generate(z, start, cfg.steps, use_progress=torch.full((rows,), bool(cfg.progress)), record=("body_pos", "root_rot", "root_vel"))
    if traj.fallen is None:
        log("  survival: skipped (not a simulated subject)")
        return SurvivalResult({"skipped": "a kinematic subject cannot fall"})
    down = traj.fallen | (traj.failed if traj.failed is not None else torch.zeros_like(traj.fallen))
    fell = down.any(dim=1)
    first = torch.where(fell, down.float().argmax(dim=1).double() + 1.0, torch.full((rows,), float(cfg.steps), dtype=torch.float64)) * dt
    per_clip = {name: float((~fell[clips == i]).double().mean()) for i, name in enumerate(motion_lib.clip_names)}
    metrics = {
        "steps": cfg.steps,
        "seconds": cfg.steps * dt,
        "start": cfg.start,
        "rollouts_per_clip": cfg.rollouts_per_clip,
        "sampled_actions": sampled,
        "skill_embeddings": space.describe_clip_embeddings(),
        "survival_rate": float((~fell).double().mean()),
        "mean_seconds_up": float(first.mean()),
        "per_clip": per_clip,
        "per_clip_seconds_up": {name: float(first[clips == i].mean()) for i, name in enumerate(motion_lib.clip_names)},
        "sim_failures": traj.failures,
    }
    log(f"  survival: {100 * metrics['survival_rate']:.1f}% of {rows} rollouts stay up for {cfg.steps * dt:.0f} s (mean {metrics['mean_seconds_up']:.1f} s up)")
    return SurvivalResult(metrics)


def model_survival(model: str, motion_lib, cfg: SurvivalConfig, sim_threads: int = 0, log=print) -> dict:
    """:func:`run_survival` of a checkpoint or model folder with the skill centers it carries (the demo's
    shipped-controller step and the shipped-model tests ask exactly this); returns the metrics."""
    eval_cfg = EvalConfig(sim_threads=sim_threads)
    space = load_skill_space(eval_cfg, motion_lib, [model])
    return run_survival(load_subject(model, motion_lib, space, eval_cfg), motion_lib, space, cfg, log=log).metrics
