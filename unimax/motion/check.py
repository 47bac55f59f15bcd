"""Is a clip right for a character? Forward-kinematics error, joint ranges, height.

The FK error is measured against MuJoCo itself: the clip is converted to ``qpos``,
MuJoCo's ``mj_kinematics`` places the bodies, and their positions are compared with
the positions implied by the file's own skeleton tree. A wrong Euler order, axis or
quaternion convention shows up here as centimetres, not as a silently bad policy.
Joint ranges are reported twice: how far the hinge angles overshoot them, and how far the
pose is from the nearest one the ranges allow, as a rotation (``unimax.character.reach``);
the second is what a simulated character cannot imitate.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
import torch

from unimax.character.character import Character
from unimax.character.reach import unreachable_angles
from unimax import rotations as rot
from unimax.motion.clip import MotionClip
from unimax.motion.motion_lib import convert_clip


#: Angles to the nearest reachable rotation below this are acos's rounding near 1, not a pose out of reach.
REACH_TOLERANCE_DEG = 1e-3


@dataclass
class ClipReport:
    name: str
    frames: int
    fps: float
    duration: float
    fk_error_cm: float  # max over frames and bodies
    worst_limit_joint: str
    worst_limit_violation_deg: float
    worst_unreachable_joint: str
    worst_unreachable_deg: float  # angle to the nearest in-range rotation, max over frames
    lowest_body: str
    lowest_body_height: float  # m, min over frames

    def as_dict(self) -> dict:
        return asdict(self)


def qpos_trajectory(root_pos: np.ndarray, root_rot_xyzw: np.ndarray, dof_pos: np.ndarray) -> np.ndarray:
    """Stack MuJoCo ``qpos`` rows (root pos, root quat wxyz, hinge angles)."""
    quat_wxyz = rot.xyzw_to_wxyz(torch.as_tensor(root_rot_xyzw)).numpy()
    return np.concatenate([root_pos, quat_wxyz, dof_pos], axis=-1)


def mujoco_body_positions(character: Character, qpos: np.ndarray) -> np.ndarray:
    """World positions (T, B, 3) of the character's bodies by MuJoCo's own kinematics."""
    model = character.model
    data = mujoco.MjData(model)
    out = np.zeros((qpos.shape[0], len(character.body_names), 3))
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        out[t] = data.xpos[character.body_ids]
    return out


def check_clip(clip: MotionClip, character: Character) -> ClipReport:
    frames = convert_clip(clip, character)
    qpos = qpos_trajectory(frames.root_pos, frames.root_rot, frames.dof_pos)
    sim_pos = mujoco_body_positions(character, qpos)
    file_pos, _ = clip.global_transforms()
    order = [clip.node_names.index(b) for b in character.body_names]
    fk_err = float(np.linalg.norm(sim_pos - file_pos.numpy()[:, order], axis=-1).max()) * 100.0

    # joint limits on the angles wrapped back to (-pi, pi]
    dof = np.remainder(frames.dof_pos + math.pi, 2 * math.pi) - math.pi
    violation = np.maximum(character.dof_lower - dof, 0.0) + np.maximum(dof - character.dof_upper, 0.0)
    per_dof = violation.max(axis=0)
    worst = int(per_dof.argmax())

    local_rot = torch.as_tensor(clip.local_rotation[:, order], dtype=torch.float64)
    per_joint = np.degrees(unreachable_angles(character, local_rot).max(dim=0).values.numpy())
    per_joint[per_joint < REACH_TOLERANCE_DEG] = 0.0
    far = int(per_joint.argmax())

    heights = sim_pos[..., 2].min(axis=0)
    low = int(heights.argmin())
    return ClipReport(
        name=clip.name,
        frames=clip.num_frames,
        fps=clip.fps,
        duration=clip.duration,
        fk_error_cm=fk_err,
        worst_limit_joint=character.dof_names[worst] if per_dof[worst] > 0 else "-",
        worst_limit_violation_deg=float(np.degrees(per_dof[worst])),
        worst_unreachable_joint=character.joints[far].name if per_joint[far] > 0 else "-",
        worst_unreachable_deg=float(per_joint[far]),
        lowest_body=character.body_names[low],
        lowest_body_height=float(heights[low]),
    )
