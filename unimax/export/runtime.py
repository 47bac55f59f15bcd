"""Running an export without torch: the sidecar, the ONNX sessions and the character's MuJoCo model.

Only json, numpy, onnxruntime and mujoco: this is what an engine-side program (or
``examples/onnx_controller.py``) needs to load an export folder written by
``unimax export``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

SIDECAR_FILE = "unimax_export.json"
SIDECAR_FORMAT = "unimax.export/1"


def load_sidecar(folder: str | Path) -> dict[str, Any]:
    path = Path(folder) / SIDECAR_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{folder}: no {SIDECAR_FILE} (write one with `unimax export MODEL --format onnx --out {folder}`)")
    payload = json.loads(path.read_text())
    if payload.get("format") != SIDECAR_FORMAT:
        raise ValueError(f"{path}: format {payload.get('format')!r}, expected {SIDECAR_FORMAT!r}")
    return payload


class OnnxNetwork:
    """One exported network of a folder as an onnxruntime session fed by name."""

    def __init__(self, folder: str | Path, sidecar: dict[str, Any], role: str) -> None:
        import onnxruntime as ort

        if role not in sidecar["networks"]:
            raise KeyError(f"{folder}: the export has no '{role}' network (has: {sorted(sidecar['networks'])})")
        entry = sidecar["networks"][role]
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1  # small graphs: threads cost more than they save
        self.session = ort.InferenceSession(str(Path(folder) / entry["file"]), options, providers=["CPUExecutionProvider"])
        self.inputs = {i["name"]: np.dtype(i["dtype"]) for i in entry["inputs"]}
        self.outputs = [o["name"] for o in entry["outputs"]]

    def __call__(self, **feeds: np.ndarray) -> dict[str, np.ndarray]:
        missing = sorted(set(self.inputs) - set(feeds))
        if missing:
            raise ValueError(f"missing inputs {missing}; this network takes {sorted(self.inputs)}")
        values = self.session.run(self.outputs, {k: np.asarray(feeds[k], dtype=t) for k, t in self.inputs.items()})
        return dict(zip(self.outputs, values))


def mujoco_model(folder: str | Path, sidecar: dict[str, Any]):
    """The character's MjModel as unimax simulates it: timestep 1/sim_hz, auto-reset off, its joint limits."""
    import mujoco

    physics = sidecar["physics"]
    model = mujoco.MjModel.from_xml_path(str(Path(folder) / sidecar["character"]["mjcf"]))
    model.opt.timestep = 1.0 / physics["sim_hz"]
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    if "limit_solref" in physics:  # joint_limits "hard": the same stiffness on every limited joint
        limited = np.nonzero(model.jnt_limited)[0]
        model.jnt_solref[limited] = physics["limit_solref"]
        model.jnt_solimp[limited, :3] = physics["limit_solimp"]
    return model


def body_ids(model, sidecar: dict[str, Any]) -> np.ndarray:
    """Model ids of the character's bodies in the observation's order."""
    import mujoco

    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) for name in sidecar["character"]["body_names"]]
    if min(ids) < 0:
        raise ValueError(f"the MJCF lacks bodies {[n for n, i in zip(sidecar['character']['body_names'], ids) if i < 0]}")
    return np.asarray(ids)


def time_marks(steps: int, dt: float) -> list[int]:
    """Step indices to report a trajectory difference at: the first step, a third of a second, then every second."""
    per_second = int(round(1.0 / dt))
    marks = [0, per_second // 3 - 1] + list(range(per_second - 1, steps, per_second))
    return sorted({m for m in marks if 0 <= m < steps})


def mark_label(step: int, dt: float) -> str:
    return f"{(step + 1) * dt:.3g} s"
