"""Task evaluation: success rate, time to success, and style adherence of a trained ω.

Deterministic rollouts (ω's mean z̄, the controller's mean action) of ``steps`` control
steps, without early termination, goals changed every ``change_steps`` (0: one goal per
rollout). Each rollout is cut into goal segments; a segment succeeds when the task's success
test holds at some step of it before the rollout's first failure (a fall, or the task's own
failure, e.g. a strike by a body other than the sword arm: training would have ended the
episode there, so a pillar knocked over by a falling character is no success), and its time to
success is from the segment's start to that step. Segments shorter than ``min_segment_steps``
(cut by the rollout's end) are not scored. For goals at a distance (location, strike) the
success rate is also given by the goal's distance at the segment's start: the training range
(±10 m) holds targets that no gait reaches within a 10-s rollout.

Style adherence: the stage-1 encoder classifies the 2-s windows of every rollout before its
first fall (the machinery of :mod:`unimax.eval.controllability`); the share labelled as the
style clip is the adherence, and the share of every clip is the skill usage (with no style,
which skills ω composed the task from).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import torch

from unimax.character import load_character
from unimax.character.character import Character
from unimax.config import _build
from unimax.eval.controllability import window_starts
from unimax.eval.rollout import ALL_FIELDS, Trajectory
from unimax.learning.checkpoint import trainer_checkpoint_file
from unimax.sim.markers import Marker
from unimax.tasks.checkpoint import read_task_checkpoint
from unimax.tasks.config import TaskEvalConfig, TaskTrainConfig
from unimax.tasks.controller import FrozenController
from unimax.tasks.geometry import from_heading_frame
from unimax.tasks.hierarchy import HighLevelEnv
from unimax.tasks.registry import TASKS
from unimax.tasks.task_env import TaskEnv
from unimax.tasks.trainer import build_task_policy

Tensor = torch.Tensor


@dataclass
class TaskRollouts:
    """N deterministic rollouts of T control steps: states, goals and success per step."""

    trajectory: Trajectory  # simulated states after each step (ALL_FIELDS) and falls, as the evaluator records them
    success: Tensor  # (N, T) bool
    goal_index: Tensor  # (N, T) long: which goal of its rollout the step pursued
    task_obs: Tensor  # (N, T, G): the goal in the heading frame, before each step's goal change
    markers: list[list[list[Marker]]]  # [step][env < video_envs]: the goal as shapes for videos (Task.markers)
    config: TaskTrainConfig
    controller: FrozenController
    character: Character
    task_failed: Tensor  # (N, T) bool: the task's own failure at the step (strike: a forbidden body touched)
    failed_onwards: Tensor  # (N, T) bool: from the rollout's first fall or task failure on; success and distances stop counting there


def train_config_of(state: dict[str, Any], source: str = "checkpoint") -> TaskTrainConfig:
    """The run's resolved configuration, as a dataclass (today's defaults for keys added since)."""
    return _build(TaskTrainConfig, state["config"], "", source)


@torch.no_grad()
def task_rollouts(state: dict[str, Any], cfg: TaskEvalConfig, source: str = "checkpoint") -> TaskRollouts:
    """Roll out the task policy of a ``train-task`` checkpoint ``state`` under ``cfg``."""
    train = train_config_of(state, source)
    character = load_character(state["llc"]["character"])
    controller = FrozenController(state["llc"], character)
    env_cfg = dataclasses.replace(
        train.env, num_envs=cfg.num_envs, threads=cfg.threads, episode_length=cfg.steps + train.llc_steps + 1, early_termination=False, seed=cfg.seed,
    )
    task_cfg = dataclasses.replace(train.task, change_steps_min=max(1, cfg.change_steps), change_steps_max=cfg.change_steps)
    env = HighLevelEnv(TaskEnv(env_cfg, task_cfg, character), controller, train.llc_steps)
    policy = build_task_policy(train.networks, env.obs_size, env.action_size)
    policy.load_state_dict(state["ppo"]["policy"])
    policy.eval()
    record: dict[str, list[Tensor]] = {k: [] for k in ("success", "task_failed", "goal_index", "task_obs", "fallen", *ALL_FIELDS)}
    task_env = env.task_env
    markers: list[list[list[Marker]]] = []

    def on_control_step(info: dict[str, Any]) -> None:
        frame = task_env.env.sim.state()
        record["success"].append(info["success"].clone())
        record["task_failed"].append(info["task_failed"].clone())
        record["goal_index"].append(info["goal_index"])
        record["task_obs"].append(info["final_task_obs"])
        record["fallen"].append(task_env.env.fallen(frame).clone())
        if cfg.video_envs > 0:  # shapes only for the rollouts a video draws: thousands of objects a step otherwise
            markers.append(task_env.task.markers(frame, cfg.video_envs))
        for f in ALL_FIELDS:
            record[f].append(getattr(frame, f).clone())

    obs = env.observation()
    for _ in range(math.ceil(cfg.steps / train.llc_steps)):
        z_bar = policy.act(policy.preprocess(obs), None, deterministic=True).actions
        obs, *_ = env.step(z_bar, on_control_step)
    env.task_env.close()
    stacked = {k: torch.stack(v[: cfg.steps], dim=1) for k, v in record.items()}
    trajectory = Trajectory({f: stacked[f] for f in ALL_FIELDS}, torch.full((cfg.num_envs,), -1), task_env.dt, fallen=stacked["fallen"])
    failed_onwards = first_failure_onwards(stacked["fallen"] | stacked["task_failed"])
    return TaskRollouts(trajectory, stacked["success"] & ~failed_onwards, stacked["goal_index"], stacked["task_obs"], markers[: cfg.steps],
                        train, controller, character, stacked["task_failed"], failed_onwards)


DISTANCE_BINS_M = (0.0, 2.5, 5.0, 7.5, 10.0, math.inf)  # goal distance at a segment's start, for tasks with Task.goal_in_obs


def mean_or_nan(xs: list[float]) -> float:
    """The mean of ``xs``; NaN (not an error) when a rollout set has no segment of the kind measured."""
    return sum(xs) / len(xs) if xs else math.nan


def first_failure_onwards(failed: Tensor) -> Tensor:
    """(N, T) bool: True from each rollout's first failed step on (that step included)."""
    return failed.cumsum(dim=1) > 0


def goal_segments(goal_index: Tensor, min_segment_steps: int) -> list[tuple[int, int, int]]:
    """(rollout, first step, end step) of every goal segment of (N, T) ``goal_index``; segments shorter
    than ``min_segment_steps`` are left out unless the goal never changed."""
    out = []
    n, t = goal_index.shape
    for i in range(n):
        change = torch.nonzero(goal_index[i, 1:] != goal_index[i, :-1]).squeeze(1) + 1
        bounds = [0, *change.tolist(), t]
        out += [(i, a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b - a >= min_segment_steps or (a == 0 and b == t)]
    return out


def steering_errors(task_obs: Tensor, goal_index: Tensor, root_rot: Tensor, root_vel: Tensor, dt: float,
                    min_segment_steps: int, settle_s: float = 1.0) -> dict[str, float]:
    """Mean heading error (degrees) and speed error (m/s) of the steering task over its command segments.

    Per segment, after ``settle_s`` seconds for the character to turn and speed up, the mean ground
    velocity against the commanded direction and speed (the command, observed in the heading frame,
    is turned back into the world frame step by step). A mean over the segment, not per frame: a gait
    swings the velocity within every cycle."""
    direction = from_heading_frame(root_rot, task_obs[..., :2])
    settle = int(round(settle_s / dt))
    angles, speeds = [], []
    for i, a, b in goal_segments(goal_index, min_segment_steps):
        if b - a <= settle:
            continue
        v = root_vel[i, a + settle:b, :2].mean(dim=0)
        want = direction[i, a + settle:b].mean(dim=0)
        angle = torch.atan2(want[0] * v[1] - want[1] * v[0], (want * v).sum())
        angles.append(abs(math.degrees(float(angle))))
        speeds.append(abs(float(v.norm()) - float(task_obs[i, a, 2])))
    return {"segments": len(angles), "heading_error_mean_deg": mean_or_nan(angles), "speed_error_mean_mps": mean_or_nan(speeds), "settle_s": settle_s}


def success_metrics(
    success: Tensor, goal_index: Tensor, dt: float, min_segment_steps: int, goal_distance: Tensor | None = None, counted: Tensor | None = None
) -> dict[str, Any]:
    """Success rate and time to success over the goal segments of (N, T) rollouts.

    ``goal_distance`` (N, T), the goal's distance at each step, adds ``by_distance``: the
    success rate of the segments by that distance at their first step, in :data:`DISTANCE_BINS_M`;
    and the mean start and closest distance of the segments, which show how far a policy gets
    where it does not succeed. ``counted`` (N, T) marks the steps before each rollout's first
    failure: the closest approach is over those (a segment with none keeps its start distance).
    """
    times, outcomes, starts, closest = [], [], [], []
    for i, a, b in goal_segments(goal_index, min_segment_steps):
        hits = torch.nonzero(success[i, a:b]).squeeze(1)
        outcomes.append(bool(hits.numel()))
        starts.append(float(goal_distance[i, a]) if goal_distance is not None else math.nan)
        if goal_distance is not None:
            d = goal_distance[i, a:b] if counted is None else goal_distance[i, a:b][counted[i, a:b]]
            closest.append(float(d.min()) if d.numel() else starts[-1])
        if hits.numel():
            times.append((int(hits[0]) + 1) * dt)
    ts = torch.tensor(times, dtype=torch.float64)
    metrics: dict[str, Any] = {
        "segments": len(outcomes),
        "success_rate": mean_or_nan(outcomes),
        "time_to_success_mean_s": float(ts.mean()) if times else float("nan"),
        "time_to_success_median_s": float(ts.median()) if times else float("nan"),
    }
    if goal_distance is not None:
        metrics["distance_start_mean_m"] = mean_or_nan(starts)
        metrics["distance_closest_mean_m"] = mean_or_nan(closest)
        metrics["by_distance"] = {}
        for lo, hi in zip(DISTANCE_BINS_M[:-1], DISTANCE_BINS_M[1:]):
            inside = [ok for ok, d in zip(outcomes, starts) if lo <= d < hi]
            label = f"{lo:g}-{hi:g} m" if math.isfinite(hi) else f">= {lo:g} m"
            metrics["by_distance"][label] = {"segments": len(inside), "success_rate": mean_or_nan(inside)}
    return metrics


def style_metrics(rollouts: TaskRollouts, artifact, window_stride: int, style_id: int | None, clip_names: list[str]) -> dict[str, Any]:
    """Shares of the 2-s windows before each rollout's first fall that the encoder labels as each clip."""
    traj = rollouts.trajectory
    n, t, w = traj.num, traj.steps, artifact.window_frames
    starts = window_starts(t, w, 0, window_stride)
    idx = starts[:, None] + torch.arange(w)[None, :]  # (K, W)
    feats = artifact.frame_features(rollouts.character, traj.flat_state()).reshape(n, t, -1)
    upright = traj.fallen.cumsum(dim=1) == 0
    valid = upright[:, idx].all(dim=2).reshape(-1)
    windows = feats[:, idx].reshape(n * starts.numel(), w, -1)[valid]
    style = clip_names[style_id] if style_id is not None else None
    if windows.shape[0] == 0:
        return {"windows": 0, "style_clip": style, "style_share": float("nan") if style else None, "skill_usage": {}}
    pred = torch.cat([artifact.predict(x) for x in windows.split(2048)])
    usage = torch.bincount(pred, minlength=len(clip_names)).double() / pred.numel()
    return {
        "windows": int(pred.numel()),
        "style_clip": style,
        "style_share": float(usage[style_id]) if style_id is not None else None,
        "skill_usage": {name: float(u) for name, u in zip(clip_names, usage)},
    }


def style_encoder(state: dict[str, Any], cfg: TaskEvalConfig, character: Character) -> tuple[Any, str]:
    """The controller's stage-1 artifact checked against its dataset, or ``(None, why not)``."""
    from unimax.eval.config import EvalConfig
    from unimax.eval.loading import load_motions, load_skill_space

    llc = train_config_of(state).llc
    motions = cfg.motions or state["llc"].get("config", {}).get("motions", "")
    eval_cfg = EvalConfig(motions=motions, character=character.name, encoder=cfg.encoder)
    try:
        lib = load_motions(eval_cfg)
        space = load_skill_space(eval_cfg, lib, [llc] if llc and trainer_checkpoint_file(llc).exists() else [])
    except (FileNotFoundError, ValueError) as err:
        return None, f"no encoder for style adherence ({err})"
    if not space.has_encoder:
        return None, f"no encoder for style adherence (the controller {llc} names none that exists here; give --set encoder=...)"
    return space.artifact, ""


def evaluate_task(spec: str, cfg: TaskEvalConfig, log=print) -> tuple[dict[str, Any], TaskRollouts]:
    """Every task measurement of the ``train-task`` checkpoint ``spec`` (file or run folder)."""
    state = read_task_checkpoint(spec)
    rollouts = task_rollouts(state, cfg, str(spec))
    train, traj = rollouts.config, rollouts.trajectory
    goal_distance = rollouts.task_obs[..., :2].norm(dim=-1) if TASKS[train.task.name].goal_in_obs else None
    metrics: dict[str, Any] = {
        "checkpoint": str(spec),
        "task": train.task.name,
        "trained_samples": int(state["samples"]),
        "rollouts": traj.num,
        "steps": traj.steps,
        "change_steps": cfg.change_steps,
        **success_metrics(rollouts.success, rollouts.goal_index, traj.dt, cfg.min_segment_steps, goal_distance,
                          counted=~rollouts.failed_onwards),
        "fall_rate": float(traj.fallen.any(dim=1).double().mean()),
        "task_failure_rate": float(rollouts.task_failed.any(dim=1).double().mean()),
    }
    log(f"  {train.task.name}: success {100 * metrics['success_rate']:.1f}% of {metrics['segments']} goals, "
        f"time to success {metrics['time_to_success_mean_s']:.2f} s (mean), falls {100 * metrics['fall_rate']:.1f}% of rollouts")
    if train.task.name == "steering":
        st = metrics["steering"] = steering_errors(rollouts.task_obs, rollouts.goal_index, traj.fields["root_rot"], traj.fields["root_vel"], traj.dt, cfg.min_segment_steps)
        log(f"  steering: heading error {st['heading_error_mean_deg']:.1f} deg, speed error {st['speed_error_mean_mps']:.2f} m/s "
            f"(means over {st['segments']} segments, after {st['settle_s']:g} s)")
    artifact, why = style_encoder(state, cfg, rollouts.character)
    if artifact is None:
        metrics["style"] = {"skipped": why}
        log(f"  style: skipped: {why}")
    else:
        clip = train.reward.style_clip
        style_id = rollouts.controller.clip_id(clip) if clip else None
        metrics["style"] = style_metrics(rollouts, artifact, cfg.window_stride, style_id, rollouts.controller.clip_names)
        if style_id is not None:
            log(f"  style: {100 * metrics['style']['style_share']:.1f}% of {metrics['style']['windows']} windows labelled {clip}")
    return metrics, rollouts
