"""Controllability: does conditioning on u_i make the character perform clip i?

Every clip's center u_i drives one character (with progress-synchronized states, as in
training wherever z = u); the rollout is cut into the Stage-1 encoder's 2-s windows
(after ``warmup_steps``, every ``window_stride`` frames) and the encoder classifies each
window. The primary accuracy counts the windows of the skill's *first performance*:
those ending by max(L, 2 s) into the clip, which is what the encoder was trained on.
Windows of later repetitions straddle the clip's end and start, a sequence no training
window had, and the encoder misreads many of them even for a perfect replay (the oracle
scores ~97% on first-performance windows but ~62% on those); they are reported
separately (``accuracy_repeats``) when the rollout is long enough to have any.

The confusion matrix (first-performance windows) shows which skills are mistaken for
which. Clips contribute windows in proportion to their length, so the window accuracy of a
policy that always resembles the longest clip exceeds 1/n; ``balanced_accuracy``, the mean
of the per-clip accuracies, is the one to compare with chance (1/n). Byte-identical clips
(``Idle_Alert`` and ``Idle_Alert(0)``, ...) cannot be told apart by any encoder; the
encoder package's breakdown reports accuracy with them set aside and with them merged.
The oracle's accuracy is the ceiling this encoder allows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from unimax.encoder import diagnostics as diag
from unimax.eval.config import ControllabilityConfig
from unimax.eval.rollout import ALL_FIELDS, COMPACT_FIELDS, StartSpec
from unimax.eval.subjects import SkillSpace, Subject

Tensor = torch.Tensor


@dataclass
class ControllabilityResult:
    metrics: dict
    confusion: Tensor | None = field(default=None)  # (n, n) counts: row = conditioned clip, column = predicted


def window_starts(steps: int, window_frames: int, warmup: int, stride: int) -> Tensor:
    if warmup + window_frames > steps:
        raise ValueError(f"a {steps}-step rollout holds no {window_frames}-frame window after {warmup} warm-up steps")
    return torch.arange(warmup, steps - window_frames + 1, stride)


def confusion_matrix(labels: Tensor, pred: Tensor, keep: Tensor, n: int) -> Tensor:
    """(n, n) counts of the windows in ``keep``: row = the clip asked for, column = the clip judged."""
    confusion = torch.zeros(n, n, dtype=torch.long)
    confusion.index_put_((labels[keep], pred[keep]), torch.ones(int(keep.sum()), dtype=torch.long), accumulate=True)
    return confusion


def per_clip_accuracy(confusion: Tensor) -> tuple[Tensor, Tensor, float]:
    """Each clip's window accuracy (n,), which clips had windows (n,), and the mean over those (NaN if none).

    Clips have unequal window counts (a 4-s clip has 7x a 2-s one), so a policy that always looks
    like the longest clip beats 1/n on the window accuracy; the mean of per-clip accuracies does not."""
    counts = confusion.sum(1)
    accuracy = confusion.diag().double() / counts.clamp_min(1).double()
    scored = counts > 0
    return accuracy, scored, float(accuracy[scored].mean()) if bool(scored.any()) else float("nan")


def first_performance(starts: Tensor, durations: Tensor, window_frames: int, fps: float, warmup: int) -> Tensor:
    """(n, K) bool: window k of clip i ends within the clip's first performance, max(L_i, 2 s) after the warm-up.

    Frame t of a rollout is the state at clip time (t + 1)/fps, so a window starting at
    frame s ends at clip time (s + W)/fps; the first window always counts.
    """
    last = torch.clamp(torch.floor(durations.to(torch.float64) * fps + 1e-6).long() - window_frames, min=0) + warmup  # (n,)
    return (starts[None, :] <= last[:, None]) | (starts[None, :] == starts[0])


def required_steps(durations: Tensor, window_frames: int, fps: float, warmup: int) -> int:
    """Steps that hold every clip's first performance: warm-up + max(longest clip, one window)."""
    return warmup + max(int(torch.ceil(durations.max() * fps - 1e-6)), window_frames)


def run_controllability(
    subject: Subject, motion_lib, space: SkillSpace, cfg: ControllabilityConfig, dt: float = 1.0 / 30.0, log=print, seed: int = 0
) -> ControllabilityResult:
    """For a CALM checkpoint (``space.latents``) the skill of clip i is z = E(a random window of clip i),
    and the judge is ``space.artifact``: a stage-1 artifact if one was given, else CALM's own encoder.
    For a C·ASE checkpoint it is clip i's label with a latent uniform on its sphere, judged by the
    stage-1 artifact given with ``--encoder`` (skipped without one)."""
    if not space.has_encoder:
        log("  controllability: skipped (no encoder)")
        return ControllabilityResult({"skipped": "needs a Stage-1 encoder network (--encoder)"})
    art = space.artifact
    if abs(art.fps * dt - 1.0) > 1e-6:
        raise ValueError(f"the encoder's windows are sampled at {art.fps} fps but rollout frames come every {dt} s; they must agree")
    n = motion_lib.num_clips
    if art.num_clips != n:
        raise ValueError(f"the encoder has {art.num_clips} classes but the dataset {n} clips")
    if cfg.rollouts_per_clip < 1:
        raise ValueError(f"controllability.rollouts_per_clip must be >= 1, got {cfg.rollouts_per_clip}")
    w = art.window_frames
    steps = cfg.steps or required_steps(motion_lib.durations, w, art.fps, cfg.warmup_steps)
    clips = torch.arange(n).repeat_interleave(cfg.rollouts_per_clip)  # one row per rollout
    rows = clips.numel()
    z = space.clip_embeddings(clips, torch.Generator().manual_seed(seed))
    start = StartSpec.reference(clips) if cfg.start == "clip_start" else StartSpec.default(rows, clips)
    record = COMPACT_FIELDS if art.feature_name == "amp" else ALL_FIELDS
    use_progress = torch.full((rows,), bool(cfg.progress))
    sampled = bool(cfg.sampled_actions and hasattr(subject, "sampling"))  # reference subjects have no actions to sample
    actor = subject.sampling() if sampled else subject
    traj = actor.generate(z, start, steps, use_progress=use_progress, record=record)
    failures = (traj.failures, int(traj.failed_rows().sum()))
    feats = art.frame_features(motion_lib.character, traj.flat_state()).reshape(rows, steps, -1)
    starts = window_starts(steps, w, cfg.warmup_steps, cfg.window_stride)
    idx = starts[:, None] + torch.arange(w)[None, :]  # (K, W)
    k = starts.numel()
    labels = clips.repeat_interleave(k)
    valid = traj.valid_mask()[:, idx].all(dim=2).reshape(-1)  # windows reaching past a simulation blow-up are dropped
    first = first_performance(starts, motion_lib.durations[clips], w, art.fps, cfg.warmup_steps).reshape(-1)
    flat = feats[:, idx].reshape(rows * k, w, -1)
    pred = torch.full((rows * k,), -1, dtype=torch.long)
    if bool(valid.any()):
        pred[valid] = torch.cat([art.predict(x) for x in flat[valid].split(2048)])
    primary = valid & first
    confusion = confusion_matrix(labels, pred, primary, n)
    breakdown = diag.accuracy_breakdown(pred[primary], labels[primary], n, art.duplicate_groups)
    repeats = valid & ~first
    clip_accuracy, _, balanced = per_clip_accuracy(confusion)
    per_clip = clip_accuracy.tolist()
    # Is a miss a wrong skill or a fall? Windows holding a fallen frame (the environment's fall
    # rule), split out: the judge labels a character on the floor as whatever clip it resembles.
    down = traj.fallen[:, idx].any(dim=2).reshape(-1) if traj.fallen is not None else torch.zeros_like(valid)
    upright = primary & ~down
    _, upright_scored, upright_balanced = per_clip_accuracy(confusion_matrix(labels, pred, upright, n))
    metrics = {
        "steps": steps,
        "windows_per_clip": k,
        "start": cfg.start,
        "progress": cfg.progress and space.method == "unimax",  # CALM policies have no progress input
        "skill_embeddings": space.describe_clip_embeddings(),
        "judge": str(getattr(art, "method", "stage-1 encoder")),
        "rollouts_per_clip": cfg.rollouts_per_clip,
        "sampled_actions": sampled,
        **breakdown,
        "balanced_accuracy": balanced,
        "chance": 1.0 / n,
        "accuracy_repeats": float((pred[repeats] == labels[repeats]).double().mean()) if bool(repeats.any()) else None,
        "windows_repeats": int(repeats.sum()),
        "per_clip": {name: acc for name, acc in zip(motion_lib.clip_names, per_clip)},
        "clips_never_recognized": int(sum(1 for a in per_clip if a == 0.0)),
        "windows_dropped_after_failures": int((~valid).sum()),
        "windows_fallen": int((primary & down).sum()),  # first-performance windows holding a fallen frame
        "accuracy_upright": float((pred[upright] == labels[upright]).double().mean()) if bool(upright.any()) else None,
        "balanced_accuracy_upright": upright_balanced if bool(upright_scored.any()) else None,
        "clips_without_upright_windows": int((~upright_scored).sum()),
        "sim_failures": failures[0],
        "rollouts_with_failures": failures[1],
    }
    log(
        f"  controllability: {100 * breakdown['accuracy']:.1f}% of {breakdown['windows']} first-performance windows, mean per clip "
        f"{100 * balanced:.1f}% (chance {100 / n:.1f}%, ceiling {100 * breakdown['ceiling']:.1f}%)"
    )
    return ControllabilityResult(metrics, confusion)
