"""Locomotion: does u_i move the character over the ground the way clip i does?

Not one of the paper's protocols. Controllability asks the stage-1 encoder which clip a 2-s
window looks like, and the encoder reads poses and velocities in the heading frame: a character
that runs on the spot at a third of the clip's speed, or drifts while it should stand, can still
be labelled with the right clip. A high-level policy that has to reach a target (location,
strike) needs to know where each skill takes the character, so this protocol measures it.

For each clip i, rollouts conditioned on u_i start from the clip's first frame (progress-
synchronized, as in training) and run for the clip's duration, at most ``max_seconds``; the clip
itself is measured over the same time. Four numbers per trajectory, all from the root:

- ground speed: mean horizontal speed along the path (m/s);
- travel speed: net horizontal displacement over the window / its duration (m/s);
- travel direction: of that displacement, in degrees from the start heading (0 ahead, +90 left;
  Sword&Shield's fighter stands turned, so its RunForward travels at about +49°);
- turn: the heading change over the window (degrees, wrapped to ±180).

And one from the feet, the kinematic *foot skating* measure of motion synthesis: the mean horizontal
speed of the character's contact bodies (feet) over the steps where the foot stays low, i.e. within
``skate_margin`` of the lowest height that foot reaches in the clip (the same absolute threshold for
the clip and its rollouts, so the clip's own number says what the rule counts in a real gait). A
planted foot moves at ~0; a character that shuffles on the spot, dragging its feet instead of
lifting them, scores high while its root barely travels.

And, for a simulated controller, how smooth its actions are (:mod:`unimax.eval.smoothness`): the
mean squared change of the action per step and the share of the actions' variance above 5 Hz,
against the same of the actions that would hold the clip's poses.

A rollout that falls (or whose simulation blows up) inside its window is counted as fallen and
not measured: a falling body travels too, and that is no skill. Direction errors are only scored for clips that travel at
least ``moving_speed``; speed ratios (rollout travel speed / clip travel speed) likewise.

What the whole skill space can reach (``sphere_rollouts`` > 0): unit z uniform on the sphere, held
from the default pose without progress encoding (what a high-level policy's z̄/‖z̄‖ is), measured
from the end of the first second (the start from standing) to ``max_seconds``: the distribution of
travel speeds says how far any constant skill carries the character. And each center alone
(``held_centers``): u_i held the same way, from standing and without progress, over the same
window, against clip i's travel speed and direction. This is what a high-level policy that holds
a skill to get somewhere is given (location, strike); a controller can perform clip i from the
clip's first frame and still not set off in it from standing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from unimax import rotations as rot
from unimax.eval.config import LocomotionConfig
from unimax.eval.rollout import ACTIONS, StartSpec
from unimax.eval.smoothness import clip_actions, high_frequency_share, mean_action_rate
from unimax.eval.subjects import PolicySubject, SkillSpace, Subject, sphere_embeddings

Tensor = torch.Tensor


@dataclass
class LocomotionResult:
    metrics: dict


def wrap_degrees(angle: Tensor) -> Tensor:
    """Angles in degrees wrapped to [-180, 180)."""
    return torch.remainder(angle + 180.0, 360.0) - 180.0


def _counted_steps(n: int, t1: int, lengths: Tensor | None) -> Tensor:
    """(N,) steps of a path of T+1 frames that count: ``lengths`` (default all T), clamped to [1, T]."""
    return torch.full((n,), t1 - 1, dtype=torch.long) if lengths is None else lengths.long().clamp(1, t1 - 1)


def travel_summary(root_pos: Tensor, root_rot: Tensor, dt: float, lengths: Tensor | None = None) -> dict[str, Tensor]:
    """Ground speed, travel speed, travel direction and turn of N root paths (N, T+1, ·), start included.

    ``lengths`` (N,) long: frames after the start that count (the rest, e.g. after a fall, are
    ignored); default all T. Returns (N,) tensors; direction and turn in degrees.
    """
    n, t1 = root_pos.shape[:2]
    steps = _counted_steps(n, t1, lengths)
    ground = root_pos.to(torch.float64) * torch.tensor([1.0, 1.0, 0.0], dtype=torch.float64)  # the path on the ground plane
    q = root_rot.to(torch.float64)
    step_len = (ground[:, 1:] - ground[:, :-1]).norm(dim=-1)  # (N, T)
    counted = torch.arange(t1 - 1)[None, :] < steps[:, None]
    seconds = steps.to(torch.float64) * dt
    rows = torch.arange(n)
    displacement = ground[rows, steps] - ground[:, 0]
    cos, sin = rot.heading_cos_sin(q[:, 0])
    local = rot.rotate_about_z(displacement, cos, -sin)  # in the start heading frame: x ahead, y left
    return {
        "ground_speed": (step_len * counted).sum(dim=1) / seconds,
        "travel_speed": displacement.norm(dim=-1) / seconds,
        "direction_deg": torch.rad2deg(torch.atan2(local[:, 1], local[:, 0])),
        "turn_deg": wrap_degrees(torch.rad2deg(rot.heading_angle(q[rows, steps]) - rot.heading_angle(q[:, 0]))),
    }


def foot_skating(foot_pos: Tensor, low: Tensor, dt: float, lengths: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Skating speed and low share of N paths of F feet, ``foot_pos`` (N, T+1, F, 3), start included.

    ``low`` (N, F): per path and foot, the height under which the foot counts as low. A step counts
    for a foot when the foot is below it at both ends; ``lengths`` (N,) as in :func:`travel_summary`.
    Returns (N,) mean horizontal foot speed over the counted steps (m/s; nan where none counted) and
    (N,) share of foot-steps counted.
    """
    n, t1 = foot_pos.shape[:2]
    steps = _counted_steps(n, t1, lengths)
    p = foot_pos.to(torch.float64)
    speed = (p[:, 1:, :, :2] - p[:, :-1, :, :2]).norm(dim=-1) / dt  # (N, T, F)
    below = p[..., 2] < low.to(torch.float64)[:, None, :]  # (N, T+1, F)
    counted = below[:, 1:] & below[:, :-1] & (torch.arange(t1 - 1)[None, :, None] < steps[:, None, None])
    count = counted.sum(dim=(1, 2))
    skate = (speed * counted).sum(dim=(1, 2)) / count.clamp(min=1)
    skate = torch.where(count > 0, skate, torch.full_like(skate, float("nan")))
    return skate, count.to(torch.float64) / (steps.to(torch.float64) * foot_pos.shape[2])


def _smoothness(actions: Tensor, dt: float) -> dict[str, float]:
    """Mean action rate and high-frequency share of action paths (N, T, A) (:mod:`unimax.eval.smoothness`)."""
    return {"action_rate": float(mean_action_rate(actions).mean()), "action_hf_share": float(high_frequency_share(actions, dt).mean())}


def _down(traj) -> Tensor:
    """(N, T) bool: the character had fallen, or its simulation blew up, at that step."""
    down = torch.zeros(traj.num, traj.steps, dtype=torch.bool)
    for mask in (traj.fallen, traj.failed):
        if mask is not None:
            down |= mask
    return down


def _mean_direction(direction_deg: Tensor) -> float:
    """Circular mean of directions in degrees."""
    a = torch.deg2rad(direction_deg)
    return math.degrees(math.atan2(float(a.sin().mean()), float(a.cos().mean())))


def run_locomotion(subject: Subject, motion_lib, space: SkillSpace, cfg: LocomotionConfig, dt: float = 1.0 / 30.0, log=print, seed: int = 0) -> LocomotionResult:
    if space.centers is None:
        log("  locomotion: skipped (no centers)")
        return LocomotionResult({"skipped": "needs the Stage-1 centers (--encoder or a checkpoint that carries them)"})
    n_clips = motion_lib.num_clips
    durations = torch.as_tensor(motion_lib.durations, dtype=torch.float64)
    clip_steps = torch.clamp(torch.floor(durations.clamp(max=cfg.max_seconds) / dt).long(), min=1)
    steps = int(clip_steps.max())
    clips = torch.arange(n_clips).repeat_interleave(cfg.rollouts_per_clip)
    rows = clips.numel()
    sampled = bool(cfg.sampled_actions and hasattr(subject, "sampling"))
    actor = subject.sampling() if sampled else subject
    z = space.clip_embeddings(clips, torch.Generator().manual_seed(seed))
    start = StartSpec.reference(clips)
    acts = isinstance(actor, PolicySubject)  # a kinematic subject has no actions
    record = ("body_pos", "root_pos", "root_rot", "root_vel") + ((ACTIONS,) if acts else ())
    traj = actor.generate(z, start, steps, use_progress=torch.full((rows,), bool(cfg.progress)), record=record)

    times = torch.minimum(torch.arange(steps + 1, dtype=torch.float64)[None, :] * dt, durations[:, None])  # (clips, steps + 1)
    ref = motion_lib.state(torch.arange(n_clips).repeat_interleave(steps + 1), times.reshape(-1))
    ref_pos = ref.root_pos.reshape(n_clips, steps + 1, 3)
    ref_rot = ref.root_rot.reshape(n_clips, steps + 1, 4)
    ref_sum = travel_summary(ref_pos, ref_rot, dt, clip_steps)
    feet = torch.tensor(list(motion_lib.character.contact_body_indices), dtype=torch.long)
    ref_feet = ref.body_pos.reshape(n_clips, steps + 1, -1, 3)[:, :, feet]
    clip_frames = torch.arange(steps + 1)[None, :] <= clip_steps[:, None]
    low = torch.where(clip_frames[..., None], ref_feet[..., 2].to(torch.float64), torch.inf).amin(dim=1) + cfg.skate_margin  # (clips, F)
    ref_skate, ref_low_share = foot_skating(ref_feet, low, dt, clip_steps)
    offset, scale = (torch.as_tensor(x) for x in motion_lib.character.pd_target_offset_scale())
    ref_actions = clip_actions(ref.dof_pos.reshape(n_clips, steps + 1, -1)[:, 1:], offset, scale)  # the targets that hold the clip's next poses

    # the rollout's path begins at its start state, the clip's first frame (not recorded by the rollout)
    pos = torch.cat([ref_pos[clips, :1].to(traj.fields["root_pos"]), traj.fields["root_pos"]], dim=1)
    rot_ = torch.cat([ref_rot[clips, :1].to(traj.fields["root_rot"]), traj.fields["root_rot"]], dim=1)
    down = _down(traj)
    first_down = torch.where(down.any(dim=1), down.float().argmax(dim=1), torch.full((rows,), steps))
    lengths = clip_steps[clips]
    measured = first_down >= lengths
    pol_sum = travel_summary(pos, rot_, dt, lengths)
    pol_feet = torch.cat([ref_feet[clips, :1].to(traj.fields["body_pos"]), traj.fields["body_pos"][:, :, feet]], dim=1)
    pol_skate, pol_low_share = foot_skating(pol_feet, low[clips], dt, lengths)

    per_clip: dict[str, dict] = {}
    speed_err, ratios, dir_err, turn_err, skate_ref, skate_pol = [], [], [], [], [], []
    smooth_pol: list[tuple[float, float]] = []  # (action rate, high-frequency share) of clips with measured rollouts
    smooth_ref: list[tuple[float, float]] = []
    for i, name in enumerate(motion_lib.clip_names):
        sel = (clips == i) & measured
        entry = {
            "seconds": float(clip_steps[i]) * dt,
            "reference": {**{k: float(v[i]) for k, v in ref_sum.items()}, "foot_skate": float(ref_skate[i]), "feet_low_share": float(ref_low_share[i])},
            "rollouts_measured": int(sel.sum()),
            "rollouts_fallen": int(((clips == i) & ~measured).sum()),
        }
        window = int(clip_steps[i])
        if window >= 2:
            entry["reference"].update(_smoothness(ref_actions[i : i + 1, :window], dt))
        if bool(sel.any()):
            pol = {k: float(v[sel].mean()) for k, v in pol_sum.items() if k != "direction_deg"}
            if acts and window >= 2:
                pol.update(_smoothness(traj.fields[ACTIONS][sel, :window], dt))
                smooth_pol.append((pol["action_rate"], pol["action_hf_share"]))
                smooth_ref.append((entry["reference"]["action_rate"], entry["reference"]["action_hf_share"]))
            pol["direction_deg"] = _mean_direction(pol_sum["direction_deg"][sel])
            pol["foot_skate"] = float(pol_skate[sel].nanmean())
            pol["feet_low_share"] = float(pol_low_share[sel].mean())
            if math.isfinite(pol["foot_skate"]) and math.isfinite(entry["reference"]["foot_skate"]):
                skate_pol.append(pol["foot_skate"])
                skate_ref.append(entry["reference"]["foot_skate"])
            entry["rollout"] = pol
            ground_err = abs(pol["ground_speed"] - entry["reference"]["ground_speed"])
            entry["ground_speed_error"] = ground_err
            speed_err.append(ground_err)
            t_err = float(wrap_degrees(pol_sum["turn_deg"][sel] - ref_sum["turn_deg"][i]).abs().mean())
            entry["turn_error_deg"] = t_err
            turn_err.append(t_err)
            if entry["reference"]["travel_speed"] >= cfg.moving_speed:
                entry["travel_speed_ratio"] = pol["travel_speed"] / entry["reference"]["travel_speed"]
                d_err = float(wrap_degrees(pol_sum["direction_deg"][sel] - ref_sum["direction_deg"][i]).abs().mean())
                entry["direction_error_deg"] = d_err
                ratios.append(entry["travel_speed_ratio"])
                dir_err.append(d_err)
        per_clip[name] = entry

    if cfg.sphere_rollouts > 0:
        sphere = _sphere_travel(actor, space, cfg, dt, seed)
    else:
        sphere = {"skipped": "locomotion.sphere_rollouts = 0"}
    held = _held_centers(actor, space, motion_lib.clip_names, per_clip, cfg, dt, seed) if cfg.held_centers else {"skipped": "locomotion.held_centers = false"}

    def mean(values: list[float]) -> float:
        return sum(values) / len(values) if values else float("nan")

    metrics = {
        "max_seconds": cfg.max_seconds,
        "rollouts_per_clip": cfg.rollouts_per_clip,
        "sampled_actions": sampled,
        "progress": cfg.progress,
        "moving_speed": cfg.moving_speed,
        "skill_embeddings": space.describe_clip_embeddings(),
        "moving_clips": len(ratios),
        "travel_speed_ratio_mean": mean(ratios),
        "direction_error_mean_deg": mean(dir_err),
        "ground_speed_error_mean": mean(speed_err),
        "turn_error_mean_deg": mean(turn_err),
        "skate_margin": cfg.skate_margin,
        "foot_skate_mean": mean(skate_pol),
        "foot_skate_clips_mean": mean(skate_ref),
        "action_rate_mean": mean([r for r, _ in smooth_pol]),
        "action_rate_clips_mean": mean([r for r, _ in smooth_ref]),
        "action_hf_share_mean": mean([h for _, h in smooth_pol]),
        "action_hf_share_clips_mean": mean([h for _, h in smooth_ref]),
        "rollouts_fallen": int((~measured).sum()),
        "per_clip": per_clip,
        "sphere": sphere,
        "held_centers": held,
    }
    log(f"  locomotion: travel speed {100 * metrics['travel_speed_ratio_mean']:.0f}% of the clips' on {len(ratios)} moving clips, "
        f"direction error {metrics['direction_error_mean_deg']:.0f}°, ground-speed error {metrics['ground_speed_error_mean']:.2f} m/s, "
        f"turn error {metrics['turn_error_mean_deg']:.0f}°, foot skating {metrics['foot_skate_mean']:.2f} m/s (the clips' {metrics['foot_skate_clips_mean']:.2f}), "
        f"action rate {metrics['action_rate_mean']:.4f} (the clips' {metrics['action_rate_clips_mean']:.4f}); "
        f"{metrics['rollouts_fallen']} of {rows} rollouts fell")
    sph = metrics["sphere"]
    if "travel_speed_mean" in sph:
        log(f"  locomotion: {sph['rollouts']} sphere z from the default pose travel {sph['travel_speed_mean']:.2f} m/s on average "
            f"(90th percentile {sph['travel_speed_p90']:.2f}, fastest {sph['travel_speed_max']:.2f})")
    if "travel_speed_ratio_mean" in held:
        log(f"  locomotion: each center held from the default pose travels {100 * held['travel_speed_ratio_mean']:.0f}% of its clip's speed "
            f"on {held['moving_clips']} moving clips, direction error {held['direction_error_mean_deg']:.0f}°; {held['fallen']} of {held['rollouts']} fell")
    return LocomotionResult(metrics)


def _held_travel(actor: Subject, z: Tensor, cfg: LocomotionConfig, dt: float) -> tuple[dict[str, Tensor] | None, Tensor | None, list[float]]:
    """Each z held from the default pose without progress: :func:`travel_summary` of the rollouts that stay up,
    from the end of the first second (the start from standing) to ``max_seconds``; the mask of those rollouts;
    the window in seconds. (None, None, window) for a kinematic subject, which does not follow z."""
    n, steps = z.shape[0], max(int(round(cfg.max_seconds / dt)), 2)
    skip = min(int(round(1.0 / dt)), steps - 1)
    window = [skip * dt, steps * dt]
    traj = actor.generate(z, StartSpec.default(n), steps, use_progress=torch.zeros(n, dtype=torch.bool), record=("body_pos", "root_pos", "root_rot", "root_vel"))
    if traj.fallen is None:
        return None, None, window
    up = ~_down(traj).any(dim=1)
    if not bool(up.any()):
        return None, up, window
    return travel_summary(traj.fields["root_pos"][up, skip - 1:], traj.fields["root_rot"][up, skip - 1:], dt), up, window


def _held_centers(actor: Subject, space: SkillSpace, clip_names: list[str], per_clip: dict[str, dict], cfg: LocomotionConfig, dt: float, seed: int) -> dict:
    """Each clip's z (its center) held from standing, against the clip's travel from its first frame (``per_clip``'s reference)."""
    n = len(clip_names)
    s, up, window = _held_travel(actor, space.clip_embeddings(torch.arange(n), torch.Generator().manual_seed(seed)), cfg, dt)
    if up is None:
        return {"skipped": "a kinematic subject does not follow z"}
    out: dict = {"rollouts": n, "fallen": int((~up).sum()), "seconds": window, "per_clip": {}}
    ratios, dir_err = [], []
    measured = iter(range(int(up.sum())))
    for i, name in enumerate(clip_names):
        if not bool(up[i]):
            out["per_clip"][name] = {"fallen": True}
            continue
        k, ref = next(measured), per_clip[name]["reference"]
        entry = {key: float(v[k]) for key, v in s.items()}
        if ref["travel_speed"] >= cfg.moving_speed:
            entry["travel_speed_ratio"] = entry["travel_speed"] / ref["travel_speed"]
            entry["direction_error_deg"] = abs(float(wrap_degrees(torch.tensor(entry["direction_deg"] - ref["direction_deg"]))))
            ratios.append(entry["travel_speed_ratio"])
            dir_err.append(entry["direction_error_deg"])
        out["per_clip"][name] = entry
    out["moving_clips"] = len(ratios)
    if ratios:
        out["travel_speed_ratio_mean"] = sum(ratios) / len(ratios)
        out["direction_error_mean_deg"] = sum(dir_err) / len(dir_err)
    return out


def _sphere_travel(actor: Subject, space: SkillSpace, cfg: LocomotionConfig, dt: float, seed: int) -> dict:
    """Travel of unit z uniform on the sphere, held from the default pose without progress, after the first second."""
    n = cfg.sphere_rollouts
    s, up, window = _held_travel(actor, sphere_embeddings(n, space.dim, torch.Generator().manual_seed(seed + 1)), cfg, dt)
    if up is None:
        return {"skipped": "a kinematic subject does not follow z"}
    if s is None:
        return {"rollouts": n, "fallen": n, "seconds": window}
    v = s["travel_speed"]
    return {
        "rollouts": n,
        "fallen": int((~up).sum()),
        "seconds": window,
        "travel_speed_mean": float(v.mean()),
        "travel_speed_p90": float(v.quantile(0.9)),
        "travel_speed_max": float(v.max()),
        "ground_speed_mean": float(s["ground_speed"].mean()),
        "turn_abs_mean_deg": float(s["turn_deg"].abs().mean()),
    }
