"""The JSON sidecar of an export: what an engine needs besides the ONNX graphs.

The graphs compute; the sidecar tells the engine how to feed them and what their
numbers mean: the physics rates, the character (its MJCF, copied beside the sidecar,
bodies, DoFs, the default pose), the observation layout, the skill centers and clip
durations that z and the progress clock come from, the action → PD-target rule, and
each network's inputs and outputs. The constants baked into the controller graph
(normalizer statistics, PE parameters, PD offset and scale) are repeated here, as the
float32 values the graph holds, so a port can check itself against them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import onnx
import torch

from unimax.export.numpy_observation import policy_observation_layout
from unimax.export.runtime import SIDECAR_FILE, SIDECAR_FORMAT
from unimax.learning.progress_encoding import TIME_TOLERANCE
from unimax.sim.model import HARD_LIMIT_SOLIMP

_ONNX_DTYPES = {onnx.TensorProto.FLOAT: "float32", onnx.TensorProto.DOUBLE: "float64", onnx.TensorProto.INT64: "int64", onnx.TensorProto.BOOL: "bool"}


def _f32(x) -> list:
    """float32 values as JSON numbers (a float32 is exact as a double, and round-trips)."""
    return np.asarray(x.numpy() if isinstance(x, torch.Tensor) else x, dtype=np.float32).tolist()


def value_infos(values, meanings: dict[str, str]) -> list[dict[str, Any]]:
    """Name, dtype, shape (symbolic batch as ``"batch"``) and meaning of graph inputs or outputs."""
    out = []
    for v in values:
        t = v.type.tensor_type
        shape = [d.dim_param or d.dim_value for d in t.shape.dim]
        out.append({"name": v.name, "dtype": _ONNX_DTYPES[t.elem_type], "shape": shape, "meaning": meanings.get(v.name, "")})
    return out


def character_section(character, mjcf_file: str) -> dict[str, Any]:
    """The character as the engine must simulate it; ``initial_qpos`` is the default pose as the environment sets it."""
    standing = np.asarray(character.standing_qpos(), dtype=np.float32).astype(np.float64)
    standing[3:7] /= np.linalg.norm(standing[3:7])
    return {
        "name": character.name,
        "mjcf": mjcf_file,
        "body_names": list(character.body_names),
        "dof_names": list(character.dof_names),
        "initial_qpos": standing.tolist(),
        "qpos_layout": "free joint [position (3), quaternion wxyz (4)], then one hinge per DoF in dof_names order",
        "actuators": "position servos, ctrl[i] drives DoF i; kp, kv and force ranges are in the MJCF",
    }


def physics_section(env_cfg: dict[str, Any]) -> dict[str, Any]:
    sim_hz, control_hz = float(env_cfg["sim_hz"]), float(env_cfg["control_hz"])
    joint_limits = str(env_cfg.get("joint_limits", "soft"))
    return {
        "sim_hz": sim_hz,
        "control_hz": control_hz,
        "substeps": int(round(sim_hz / control_hz)),
        "joint_limits": joint_limits,
        "rule": "set the timestep to 1/sim_hz and MuJoCo's auto-reset off; where limit_solref is given (joint_limits 'hard'), set every "
                "limited joint's solref and solimp[:3] to limit_solref and limit_solimp; per control step set ctrl = pd_target and step `substeps` times",
        **({"limit_solref": [2.0 / sim_hz, 1.0], "limit_solimp": list(HARD_LIMIT_SOLIMP)} if joint_limits == "hard" else {}),
    }


def observation_section(character, policy) -> dict[str, Any]:
    norm = policy.net.obs_normalizer
    return {
        "size": int(policy.net.obs_dim),
        "layout": policy_observation_layout(list(character.body_names)),
        "conventions": (
            "bodies in body_names order; quaternions xyzw; velocities of body origins in world axes before the heading rotation; "
            "heading frame: rotation about z by minus the yaw of the root's rotated x axis (unimax/export/numpy_observation.py)"
        ),
        "normalizer": None if norm is None else {
            "mean": _f32(norm.mean.to(torch.float32)),
            "std": _f32(norm.std.to(torch.float32)),
            "clip": norm.clip,
            "rule": "clip((obs - mean) / std, -clip, clip), inside the controller graph",
        },
    }


def skills_section(state: dict, policy, durations: torch.Tensor | None, table_rows: int | None) -> dict[str, Any]:
    net = policy.net
    return {
        "clip_names": list(state["clip_names"]),
        "centers": _f32(state["centers"].to(torch.float32)),
        "clip_durations": None if durations is None else durations.to(torch.float64).tolist(),
        "latent_dim": int(net.latent_dim),
        "latent_scale": float(np.float32(net.latent_scale)),
        "z_rule": "z is a unit vector: a center u_i (perform clip i) or any point of the sphere; the graph multiplies it by latent_scale",
        "progress_encoding": {
            "enabled": bool(policy.progress_encoding),
            "space": "normalized" if policy.progress_normalized else "raw",
            "stage_length": float(policy.stage_length),
            "time_tolerance": TIME_TOLERANCE,
            "base": 10000.0,
            "dim": int(net.obs_dim),
            "table_rows": table_rows,
            "rule": (
                "phi = PE(floor((max(t, 0) + tol) / stage_length)) where use_progress and max(t, 0) + tol < L, else 0; "
                "PE(p, 2i) = sin(p / base^(2i/dim)), PE(p, 2i+1) = cos(p / base^(2i/dim)); added to normalize(obs) ('normalized') "
                "or to obs before normalizing ('raw'); t = seconds since the clip's start, L = clip_durations[i]; "
                "use_progress only when z = u_i; computed inside the controller graph"
            ),
        },
    }


def action_section(policy, pd_offset: np.ndarray, pd_scale: np.ndarray) -> dict[str, Any]:
    return {
        "size": int(policy.net.action_dim),
        "log_std": _f32(policy.net.log_std.detach()),
        "pd_target_offset": _f32(pd_offset),
        "pd_target_scale": _f32(pd_scale),
        "rule": "pd_target = offset + scale * clip(action, -1, 1) (ASE); the graph's pd_target output; sampled actions: action_mean + exp(log_std) * noise",
    }
