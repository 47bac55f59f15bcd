"""Does the export compute what torch computes? Measured on observations the policy really meets.

Two torch rollouts of the checkpoint's deterministic policy, one character per clip
asked for its center u_i with the progress clock on (when the run used progress
encoding and the motions are known): from each clip's first frame, and from the default
pose. Every (observation, z, clock) the policy was called with is recorded with the
action torch returned, and the ONNX controller is run on the same inputs; the encoder is
run on windows of the dataset (when given) and of the rollouts' own frames.

The default-pose rollout is also written as ``reference_rollout.npz`` (body positions
after every control step): what a torch-free runtime reproduces when it drives MuJoCo
with the ONNX controller (``examples/onnx_controller.py``). Closed-loop character control
amplifies float32 rounding: beside it is ``floor``, how far the same torch rollout drifts
when its actions are perturbed by ±1e-7 (about float32's epsilon), which is how closely
any runtime that does not round exactly as torch does can follow it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from unimax.atomic import atomic_path
from unimax.envs.config import trained_env_settings
from unimax.eval.rollout import ALL_FIELDS, SkillClock, StartSpec, make_eval_env, rollout
from unimax.export.onnx_export import ExportSource
from unimax.export.runtime import OnnxNetwork, load_sidecar, mark_label, time_marks

REFERENCE_FILE = "reference_rollout.npz"
INPUTS_FILE = "parity_inputs.npz"
PARITY_FILE = "parity.json"
MAX_WINDOWS = 512
FLOOR_NOISE = 1e-7


class PerturbedPolicy:
    """A policy whose actions get uniform noise of ±``eps``: float32 rounding made explicit."""

    def __init__(self, policy, eps: float, seed: int = 0) -> None:
        self.policy, self.eps = policy, float(eps)
        self.generator = torch.Generator().manual_seed(seed)

    def __call__(self, obs: torch.Tensor, z: torch.Tensor, clock: SkillClock) -> torch.Tensor:
        action = self.policy(obs, z, clock)
        return action + self.eps * (2 * torch.rand(action.shape, generator=self.generator) - 1)


class RecordingPolicy:
    """A policy that remembers every call: inputs and the actions it returned."""

    def __init__(self, policy) -> None:
        self.policy = policy
        self.calls: list[dict[str, torch.Tensor]] = []

    def __call__(self, obs: torch.Tensor, z: torch.Tensor, clock: SkillClock) -> torch.Tensor:
        action = self.policy(obs, z, clock)
        self.calls.append({"obs": obs.clone(), "z": z.clone(), "clip_time": clock.time.clone(), "clip_duration": clock.duration.clone(),
                           "use_progress": clock.use_progress.clone(), "action": action.clone()})
        return action

    def stacked(self) -> dict[str, np.ndarray]:
        return {k: torch.cat([c[k] for c in self.calls]).numpy() for k in self.calls[0]}


def _rollout(src: ExportSource, policy, start: StartSpec, steps: int, threads: int, progress: torch.Tensor):
    """One torch rollout, one character per clip, each asked for its center."""
    centers = src.state["centers"].to(torch.float32)
    env = make_eval_env(src.character, src.motion_lib, centers.shape[0], steps, threads=threads, **trained_env_settings(src.state))
    try:
        return rollout(env, policy, centers, steps, start, use_progress=progress, record=ALL_FIELDS)
    finally:
        env.close()


def _rollouts(src: ExportSource, steps: int, threads: int):
    """(recorded controller calls, [default-pose, first-frame] trajectories, use_progress, floor (N, T) m)."""
    n = int(src.state["centers"].shape[0])
    clips = torch.arange(n)
    progress = torch.full((n,), bool(src.policy.progress_encoding and src.motion_lib is not None))
    recorder = RecordingPolicy(src.policy)
    starts = [StartSpec.default(n, clips)] + ([StartSpec.reference(clips)] if src.motion_lib is not None else [])
    trajectories = [_rollout(src, recorder, start, steps, threads, progress) for start in starts]
    perturbed = _rollout(src, PerturbedPolicy(src.policy, FLOOR_NOISE), starts[0], steps, threads, progress)
    floor = (perturbed.body_pos - trajectories[0].body_pos).abs().amax(dim=(2, 3))
    return recorder.stacked(), trajectories, progress, floor.numpy()


def _encoder_windows(src: ExportSource, trajectories) -> torch.Tensor:
    """Windows of the dataset (when given) and of the rollouts' frames, at most MAX_WINDOWS, evenly picked."""
    from unimax.encoder.features import build_window_dataset, sliding_windows

    art = src.encoder
    parts = []
    if src.motion_lib is not None:
        parts.append(build_window_dataset(src.motion_lib, art.feature_name, art.window_frames, art.fps, art.stride_frames).windows())
    for traj in trajectories:
        if traj.steps >= art.window_frames:
            for row in range(traj.num):
                parts.append(sliding_windows(art.frame_features(src.character, traj.flat_state(slice(row, row + 1))), art.window_frames, 1))
    windows = torch.cat(parts)
    pick = torch.linspace(0, windows.shape[0] - 1, min(MAX_WINDOWS, windows.shape[0])).round().long()
    return windows[pick].to(torch.float32)


def _max_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).max())


def check_parity(src: ExportSource, folder: str | Path, steps: int = 120, threads: int = 0) -> dict[str, Any]:
    """Max |ONNX − torch| per network output on recorded inputs; writes parity.json, the inputs and the reference rollout."""
    folder = Path(folder)
    sidecar = load_sidecar(folder)
    calls, trajectories, progress, floor = _rollouts(src, steps, threads)
    controller = OnnxNetwork(folder, sidecar, "controller")
    got = controller(**{k: calls[k] for k in controller.inputs})
    offset, scale = (torch.as_tensor(v, dtype=torch.float32) for v in src.pd_offset_scale)
    torch_target = torch.addcmul(offset, scale, torch.from_numpy(calls["action"])).numpy()  # CharacterEnv's rule
    report: dict[str, Any] = {
        "controller": {
            "inputs": f"{calls['obs'].shape[0]} recorded policy calls ({len(trajectories)} torch rollouts x {steps} steps x {src.state['centers'].shape[0]} clips)",
            "action": _max_diff(got["action"], calls["action"]),
            "pd_target": _max_diff(got["pd_target"], torch_target),
        },
        "closed_loop_floor": {
            "inputs": f"default-pose torch rollout vs the same with actions perturbed by +-{FLOOR_NOISE:g}, body positions (m)",
            **{mark_label(m, trajectories[0].dt): float(floor[:, m].max()) for m in time_marks(steps, trajectories[0].dt)},
        },
    }
    arrays = {**calls, "pd_target": torch_target}
    if "encoder" in sidecar["networks"]:
        windows = _encoder_windows(src, trajectories)
        encoder = OnnxNetwork(folder, sidecar, "encoder")
        out = encoder(windows=windows.numpy())
        embedding = src.encoder.encode(windows)
        report["encoder"] = {"inputs": f"{windows.shape[0]} windows (dataset and rollout frames)", "embedding": _max_diff(out["embedding"], embedding.numpy())}
        if "logits" in out:
            report["encoder"]["logits"] = _max_diff(out["logits"], src.encoder.model.logits(embedding).detach().numpy())
        arrays.update(windows=windows[:16].numpy(), embedding=embedding[:16].numpy())
    _save_npz(folder / INPUTS_FILE, arrays)
    ref = trajectories[0]
    _save_npz(folder / REFERENCE_FILE, {"body_pos": ref.body_pos.numpy(), "root_pos": ref.root_pos.numpy(), "use_progress": progress.numpy(), "floor": floor,
                                        "clip_names": np.array(src.state["clip_names"]), "dt": np.array(ref.dt), "steps": np.array(steps)})
    with atomic_path(folder / PARITY_FILE) as tmp:
        Path(tmp).write_text(json.dumps(report, indent=1) + "\n")
    return report


def _save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
