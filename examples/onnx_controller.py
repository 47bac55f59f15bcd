"""Drive the exported UniMax controller in MuJoCo with onnxruntime and numpy only (no torch).

    unimax export models/ss12 --format onnx --motions runs/ss12/manifest.yaml --out export_ss12
    python examples/onnx_controller.py export_ss12 --clip Idle_Battle --seconds 4

The character starts in its default pose and is asked for the clip's center u_i with the
progress clock running, as in the export's reference rollout; when that file
(``reference_rollout.npz``, written by the export's parity check with torch) is in the
folder, the largest body-position difference to it is printed. The loop is what an engine
does each control step: observe (``unimax.export.numpy_observation``), run the graph, write
the PD targets to ``ctrl``, step the physics.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import numpy as np

from unimax.export.numpy_observation import mujoco_body_states, policy_observation
from unimax.export.runtime import OnnxNetwork, body_ids, load_sidecar, mark_label, mujoco_model, time_marks

REFERENCE_FILE = "reference_rollout.npz"


def clip_index(names: list[str], clip: str) -> int:
    """The clip named ``clip``, or the one name that contains it (``Idle_Battle`` for ``RL_Avatar_Idle_Battle_Motion``)."""
    matches = [i for i, n in enumerate(names) if n == clip] or [i for i, n in enumerate(names) if clip in n]
    if len(matches) != 1:
        raise SystemExit(f"{'ambiguous' if matches else 'unknown'} clip {clip!r}; the model knows {', '.join(names)}")
    return matches[0]


def run(folder: Path, clip: str, seconds: float, progress: bool = True) -> np.ndarray:
    """Body positions (T, B, 3) after each control step of a rollout from the default pose."""
    sidecar = load_sidecar(folder)
    skills, physics = sidecar["skills"], sidecar["physics"]
    i = clip_index(skills["clip_names"], clip)
    z = np.asarray(skills["centers"][i], np.float32)[None]
    duration = (skills["clip_durations"] or [0.0] * len(skills["clip_names"]))[i]
    controller = OnnxNetwork(folder, sidecar, "controller")
    model = mujoco_model(folder, sidecar)
    data = mujoco.MjData(model)
    ids = body_ids(model, sidecar)
    data.qpos[:] = sidecar["character"]["initial_qpos"]
    data.ctrl[:] = data.qpos[7:]  # the servos hold the start pose until the first action
    mujoco.mj_forward(model, data)
    dt = 1.0 / physics["control_hz"]
    steps = int(round(seconds * physics["control_hz"]))
    positions = np.empty((steps, len(ids), 3), np.float32)
    for t in range(steps):
        obs = policy_observation(*(x[None] for x in mujoco_body_states(model, data, ids)))
        clock = {"clip_time": np.array([t * dt]), "clip_duration": np.array([duration]), "use_progress": np.array([progress])}
        out = controller(obs=obs, z=z, **{k: v for k, v in clock.items() if k in controller.inputs})
        data.ctrl[:] = out["pd_target"][0]
        for _ in range(physics["substeps"]):
            mujoco.mj_step(model, data)
        mujoco.mj_fwdPosition(model, data)  # mj_step leaves the derived fields one substep behind the state
        mujoco.mj_fwdVelocity(model, data)
        positions[t] = data.xpos[ids]
    return positions


def compare(folder: Path, clip: str, positions: np.ndarray) -> None:
    path = folder / REFERENCE_FILE
    if not path.is_file():
        print(f"no {REFERENCE_FILE} in {folder}: nothing to compare with")
        return
    ref = np.load(path)
    row = clip_index(list(ref["clip_names"]), clip)
    steps = min(len(positions), int(ref["steps"]))
    diff = np.abs(positions[:steps] - ref["body_pos"][row, :steps]).max(axis=(1, 2))
    dt, floor = float(ref["dt"]), ref["floor"][row]
    print(f"max |body position - torch rollout| (m), {clip}, from the default pose:")
    print(f"  {'after':>8} {'onnxruntime':>12} {'torch, actions +-1e-7':>22}")
    for m in time_marks(steps, dt):
        print(f"  {mark_label(m, dt):>8} {diff[m]:12.2e} {floor[m]:22.2e}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", type=Path, help="an export folder written by `unimax export`")
    parser.add_argument("--clip", default=None, help="the clip to perform (default: the first)")
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--no-progress", action="store_true", help="run without the progress clock (use_progress false)")
    parser.add_argument("--out", type=Path, default=None, help="save the body positions (T, B, 3) as .npy")
    args = parser.parse_args(argv)
    clip = args.clip or load_sidecar(args.folder)["skills"]["clip_names"][0]
    positions = run(args.folder, clip, args.seconds, progress=not args.no_progress)
    root = positions[:, 0]
    print(f"{clip}: {len(positions)} control steps, root from {np.round(root[0], 3).tolist()} to {np.round(root[-1], 3).tolist()}, "
          f"lowest root height {root[:, 2].min():.3f} m")
    if args.out is not None:
        np.save(args.out, positions)
    if not args.no_progress:
        compare(args.folder, clip, positions)
    return 0


if __name__ == "__main__":
    sys.exit(main())
