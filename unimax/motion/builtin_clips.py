"""Built-in motion clips, authored in code: the default data needs no download.

Each clip is a handful of keyframes of the warrior's hinge angles (degrees, on
top of a sword-and-shield guard stance) plus optional periodic "waves", eased
with a cosine between keys so every key is a smooth stop. The root is not
authored: it is placed so that the feet stand on the floor. MuJoCo's own
kinematics gives the lowest point of each foot box per frame; the root height
puts the lower foot's sole at z = 0, and the root's horizontal motion cancels
the (softly) supporting foot's motion, so a planted foot does not slide.

The files in ``unimax/motion/builtin/`` are this module's output
(``python -m unimax.motion.builtin_clips``); generation is deterministic and the
tests regenerate and compare. Clips use the warrior's skeleton (17 bodies) and
play on the humanoid too, which maps bodies by name.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import torch

from unimax.character import load_character
from unimax.character.character import Character, geom_lowest_z
from unimax.character.kinematics import local_rotations_from_dofs
from unimax import rotations as rot
from unimax.motion.check import qpos_trajectory
from unimax.motion.clip import MotionClip
from unimax.motion.motion_lib import angular_velocity, continuous_quats, linear_velocity
from unimax.motion.npz_io import save_npz_motion

FPS = 30.0
BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"
MANIFEST_PATH = BUILTIN_DIR / "manifest.yaml"
SKELETON_CHARACTER = "warrior"

#: Root orientation channels (degrees): roll about x, pitch about y (positive
#: leans forward), yaw about z. Every other channel is a hinge name.
ROOT_CHANNELS = ("root_roll", "root_pitch", "root_yaw")

#: How much higher (m) a foot may be than the lower one and still count as supporting.
SUPPORT_SOFTNESS = 0.001

Pose = dict[str, float]

# Sword-and-shield guard: knees soft, sword raised in front (the blade runs along
# the hand's x axis), shield forearm across the chest facing forward.
GUARD: Pose = {
    "abdomen_y": 5.0,
    "neck_y": -5.0,
    "right_shoulder_x": -10.0,
    "right_shoulder_y": -20.0,
    "right_elbow": -60.0,
    "right_hand_y": 30.0,
    "left_shoulder_x": 10.0,
    "left_shoulder_y": -45.0,
    "left_shoulder_z": -70.0,
    "left_elbow": -95.0,
    "right_hip_x": -4.0,
    "right_hip_y": -12.0,
    "right_knee": 22.0,
    "right_ankle_x": 4.0,
    "right_ankle_y": -10.0,
    "left_hip_x": 4.0,
    "left_hip_y": -12.0,
    "left_knee": 22.0,
    "left_ankle_x": -4.0,
    "left_ankle_y": -10.0,
}


@dataclass(frozen=True)
class Key:
    """A keyframe: the guard pose with ``pose`` overriding some channels (degrees)."""

    time: float
    pose: Pose = field(default_factory=dict)


@dataclass(frozen=True)
class Wave:
    """An additive sinusoid on one channel: ``amplitude * sin(2 pi (t / period + phase))`` degrees."""

    channel: str
    amplitude: float
    period: float
    phase: float = 0.0


@dataclass(frozen=True)
class ClipSpec:
    name: str
    description: str
    duration: float
    keys: tuple[Key, ...]
    waves: tuple[Wave, ...] = ()


def _legs(side: str, hip_y: float, knee: float, ankle_y: float, hip_x: float | None = None, ankle_x: float | None = None) -> Pose:
    p = {f"{side}_hip_y": hip_y, f"{side}_knee": knee, f"{side}_ankle_y": ankle_y}
    if hip_x is not None:
        p[f"{side}_hip_x"] = hip_x
    if ankle_x is not None:
        p[f"{side}_ankle_x"] = ankle_x
    return p


def _weight_over(side: str, roll: float) -> Pose:
    """The pelvis shifted sideways over the ``side`` foot by ``roll`` degrees of hip roll.

    Rolling both hips by the same angle moves the pelvis sideways; the ankles roll back so the
    soles stay flat. A foot can leave the floor only once the centre of mass is over the
    other one (``unimax.motion.balance``): the shift comes first, then the lift.
    """
    shift = -roll if side == "left" else roll
    other = "left" if side == "right" else "right"
    pose = {
        "right_hip_x": GUARD["right_hip_x"] + shift,
        "left_hip_x": GUARD["left_hip_x"] + shift,
        "right_ankle_x": GUARD["right_ankle_x"] - shift,
        "left_ankle_x": GUARD["left_ankle_x"] - shift,
    }
    # the roll lengthens the stance leg's vertical extent; bend its knee and straighten the
    # other's (hips and ankles take half each, so the soles stay flat) until both soles are level
    bend = LEVEL_KNEE_PER_ROLL * roll
    for leg, knee in ((side, bend), (other, -bend)):
        pose[f"{leg}_knee"] = GUARD[f"{leg}_knee"] + knee
        pose[f"{leg}_hip_y"] = GUARD[f"{leg}_hip_y"] - knee / 2
        pose[f"{leg}_ankle_y"] = GUARD[f"{leg}_ankle_y"] - knee / 2
    return pose


#: Hip roll (degrees) that puts the centre of mass over one foot of the guard stance.
STANCE_SHIFT = 10.0
#: Knee bend per degree of weight-shift roll that keeps both soles level (found numerically on
#: the warrior: 5.75 at 8 deg, 7.25 at 10, 8.75 at 12; tests/test_builtin_clips.py checks it).
LEVEL_KNEE_PER_ROLL = 0.725


def _lifted(leg: str) -> Pose:
    """Weight over the other foot, ``leg`` lifted high (knee up), the opposite arm forward."""
    stance = "left" if leg == "right" else "right"
    pose = {**_weight_over(stance, STANCE_SHIFT), **_legs(leg, -50.0, 75.0, 0.0)}  # the lifted leg's pitch replaces the levelling
    arm_swing = 10.0 if leg == "right" else -10.0  # the arm opposite the lifted leg swings forward
    pose["right_shoulder_y"] = GUARD["right_shoulder_y"] + arm_swing
    pose["left_shoulder_y"] = GUARD["left_shoulder_y"] - arm_swing
    pose["abdomen_z"] = -0.5 * arm_swing
    return pose


def _march_keys(start: float, leg: str) -> tuple[Key, ...]:
    """One step on the spot in 1.2 s: shift the weight, lift, hold, put down (weight still over)."""
    stance = "left" if leg == "right" else "right"
    return (
        Key(start + 0.4, _weight_over(stance, STANCE_SHIFT)),
        Key(start + 0.75, _lifted(leg)),
        Key(start + 0.9, _lifted(leg)),
        Key(start + 1.2, _weight_over(stance, STANCE_SHIFT)),
    )


# The strike's stance: knees bent a little deeper than the guard, feet planted throughout.
_STRIKE_LEGS = {**_legs("right", -20.0, 35.0, -15.0), **_legs("left", -20.0, 35.0, -15.0)}

_ARM = ("right_shoulder_x", "right_shoulder_y", "right_shoulder_z", "right_elbow", "right_hand_x", "right_hand_y", "right_hand_z")


def _arm(*degrees: float) -> Pose:
    return dict(zip(_ARM, degrees))


# Right-arm poses of the slash, found once by inverse kinematics on hand position and blade
# direction (pelvis frame) and then frozen here as authored angles:
_RAISE = _arm(-2.8, -39.9, -3.1, -118.6, -0.3, 45.4, -1.8)  # hand by the right ear, blade up
_WINDUP = _arm(-17.7, -85.0, -12.4, -103.2, -2.2, 43.2, -20.1)  # blade back over the shoulder
_SWING = _arm(41.9, -78.4, 45.0, -41.8, -1.2, 53.9, -4.7)  # hand in front at shoulder height
_FOLLOW = _arm(14.7, -56.2, -35.5, -3.0, -0.3, 59.0, -1.0)  # arm straight, blade down across to the left

# Thighs 70 deg forward of vertical, shins 30 deg: feet flat (pitch sum 15 - 85 + 100 - 30 = 0).
_SQUAT_BOTTOM = {
    "root_pitch": 15.0,
    "abdomen_y": 15.0,
    "neck_y": -25.0,
    "right_shoulder_y": -70.0,
    "right_elbow": -40.0,
    "right_hand_y": 20.0,
    "left_shoulder_y": -70.0,
    **_legs("right", -85.0, 100.0, -30.0),
    **_legs("left", -85.0, 100.0, -30.0),
}

# Arm straight forward, the wrist levels the blade (pitch -75 - 5 + 75 = -5 deg), knees dip.
_THRUST = {
    "abdomen_y": 12.0,
    "abdomen_z": 20.0,
    "neck_z": -15.0,
    "right_shoulder_x": -5.0,
    "right_shoulder_y": -75.0,
    "right_elbow": -5.0,
    "right_hand_y": 75.0,
    "left_shoulder_y": -30.0,
    **_legs("right", -25.0, 40.0, -15.0),
    **_legs("left", -25.0, 40.0, -15.0),
}

CLIPS: tuple[ClipSpec, ...] = (
    ClipSpec(
        name="idle",
        description="guard stance with breathing, a slow weight sway and a glance around",
        duration=3.0,
        keys=(Key(0.0), Key(3.0)),
        waves=(
            Wave("abdomen_y", 2.5, 3.0),
            Wave("neck_y", -2.5, 3.0),
            Wave("right_shoulder_x", -2.0, 3.0),
            Wave("left_shoulder_x", 2.0, 3.0),
            # knees dip while hips and ankles keep the thighs' pitch sum zero: feet stay flat
            Wave("right_hip_y", -2.0, 1.5, 0.25),
            Wave("right_knee", 4.0, 1.5, 0.25),
            Wave("right_ankle_y", -2.0, 1.5, 0.25),
            Wave("left_hip_y", -2.0, 1.5, 0.25),
            Wave("left_knee", 4.0, 1.5, 0.25),
            Wave("left_ankle_y", -2.0, 1.5, 0.25),
            # sideways sway: both hips roll together, the ankles roll back
            Wave("right_hip_x", 2.5, 3.0, 0.25),
            Wave("left_hip_x", 2.5, 3.0, 0.25),
            Wave("right_ankle_x", -2.5, 3.0, 0.25),
            Wave("left_ankle_x", -2.5, 3.0, 0.25),
            # the splayed legs lengthen unequally as they roll: the longer one bends 1.5 deg more
            Wave("right_knee", 1.5, 3.0, 0.25),
            Wave("right_hip_y", -0.75, 3.0, 0.25),
            Wave("right_ankle_y", -0.75, 3.0, 0.25),
            Wave("left_knee", -1.5, 3.0, 0.25),
            Wave("left_hip_y", 0.75, 3.0, 0.25),
            Wave("left_ankle_y", 0.75, 3.0, 0.25),
            Wave("neck_z", 12.0, 3.0),
        ),
    ),
    ClipSpec(
        name="squat",
        description="deep squat with the arms reaching forward, hold, and back up",
        duration=3.0,
        keys=(
            Key(0.0),
            Key(1.2, _SQUAT_BOTTOM),
            Key(1.8, _SQUAT_BOTTOM),
            Key(3.0),
        ),
    ),
    ClipSpec(
        name="arm_strike",
        description="wind up and slash the sword down across the body, feet planted, and back to guard",
        duration=2.5,
        keys=(
            Key(0.0),
            Key(0.4, {**_RAISE, "abdomen_z": -20.0, "neck_z": 15.0}),
            Key(0.75, {**_STRIKE_LEGS, **_WINDUP, "abdomen_z": -30.0, "abdomen_y": -5.0, "neck_z": 20.0}),
            Key(0.95, {**_STRIKE_LEGS, **_SWING, "abdomen_z": 0.0, "abdomen_y": 10.0, "neck_y": -10.0}),
            Key(
                1.15,
                {
                    **_STRIKE_LEGS,
                    **_FOLLOW,
                    "abdomen_x": 5.0,
                    "abdomen_y": 25.0,
                    "abdomen_z": 30.0,
                    "neck_y": -25.0,
                    "neck_z": -20.0,
                    "left_shoulder_y": -25.0,
                    "left_elbow": -110.0,
                },
            ),
            Key(1.5, {**_STRIKE_LEGS, "abdomen_z": 15.0, "abdomen_y": 15.0, "neck_y": -15.0, "neck_z": -10.0}),
            Key(1.95, {"abdomen_z": 5.0}),
            Key(2.5),
        ),
    ),
    ClipSpec(
        name="step_in_place",
        description="marching on the spot: shift the weight over one foot, lift the other knee high, put it down; then the other side",
        duration=3.0,
        keys=(Key(0.0), *_march_keys(0.0, "right"), *_march_keys(1.2, "left"), Key(3.0)),
    ),
    ClipSpec(
        name="thrust",
        description="quick forward sword thrust from the guard and back (1.4 s, shorter than a 2-s window)",
        duration=1.4,
        keys=(
            Key(0.0),
            Key(0.55, _THRUST),
            Key(0.8, {**_THRUST, "right_shoulder_y": -70.0, "right_elbow": -10.0, "right_hand_y": 70.0}),
            Key(1.4),
        ),
    ),
)


# ---------------------------------------------------------------- authoring
def _num_frames(duration: float, fps: float) -> int:
    return int(round(duration * fps)) + 1


def _cosine_keys(times: np.ndarray, key_times: np.ndarray, key_values: np.ndarray) -> np.ndarray:
    """Cosine ease between consecutive keys (zero velocity at every key, never overshoots)."""
    idx = np.clip(np.searchsorted(key_times, times, side="right") - 1, 0, len(key_times) - 2)
    t0, t1 = key_times[idx], key_times[idx + 1]
    u = np.clip((times - t0) / (t1 - t0), 0.0, 1.0)
    s = 0.5 - 0.5 * np.cos(math.pi * u)
    return key_values[idx] + s[:, None] * (key_values[idx + 1] - key_values[idx])


def channel_curves(spec: ClipSpec, character: Character, fps: float = FPS) -> tuple[np.ndarray, np.ndarray]:
    """Hinge angles (T, D) and root roll/pitch/yaw (T, 3), both radians, at ``fps``."""
    channels = list(ROOT_CHANNELS) + list(character.dof_names)
    col = {c: i for i, c in enumerate(channels)}
    for where, names in [("GUARD", GUARD)] + [(f"{spec.name} key {k.time}", k.pose) for k in spec.keys] + [
        (f"{spec.name} waves", {w.channel: 0.0 for w in spec.waves})
    ]:
        unknown = sorted(set(names) - set(col))
        if unknown:
            raise ValueError(f"{where}: unknown channel(s) {unknown}; channels are {channels}")
    key_times = np.array([k.time for k in spec.keys], dtype=np.float64)
    if key_times[0] != 0.0 or not math.isclose(key_times[-1], spec.duration) or np.any(np.diff(key_times) <= 0):
        raise ValueError(f"{spec.name}: key times must rise from 0 to the duration {spec.duration}, got {key_times.tolist()}")
    base = np.zeros(len(channels))
    for name, value in GUARD.items():
        base[col[name]] = value
    key_values = np.repeat(base[None], len(spec.keys), axis=0)
    for i, key in enumerate(spec.keys):
        for name, value in key.pose.items():
            key_values[i, col[name]] = value
    times = np.arange(_num_frames(spec.duration, fps), dtype=np.float64) / fps
    curves = _cosine_keys(times, key_times, key_values)
    for w in spec.waves:
        curves[:, col[w.channel]] += w.amplitude * np.sin(2.0 * math.pi * (times / w.period + w.phase))
    curves = np.radians(curves)
    return curves[:, 3:], curves[:, :3]


def _check_angles(spec: ClipSpec, character: Character, dof_pos: np.ndarray) -> None:
    """Authored angles must lie inside the joint ranges and round-trip through the Euler decomposition."""
    lo, hi = character.dof_lower, character.dof_upper
    bad = np.flatnonzero((dof_pos < lo - 1e-9).any(0) | (dof_pos > hi + 1e-9).any(0))
    if bad.size:
        msgs = [f"{character.dof_names[i]} in [{np.degrees(dof_pos[:, i].min()):.1f}, {np.degrees(dof_pos[:, i].max()):.1f}] deg, range "
                f"[{np.degrees(lo[i]):.1f}, {np.degrees(hi[i]):.1f}]" for i in bad]
        raise ValueError(f"{spec.name}: angles outside the joint ranges: " + "; ".join(msgs))
    for joint in character.joints:
        if joint.dof_count == 3:
            middle = dof_pos[:, joint.dof_start + 1]
            if np.abs(middle).max() >= math.radians(89.0):
                # beyond +-90 deg the x-y-z decomposition picks the other Euler solution
                raise ValueError(f"{spec.name}: {character.dof_names[joint.dof_start + 1]} reaches {np.degrees(np.abs(middle).max()):.1f} deg; keep |y| < 89")


def root_rotations(root_euler: np.ndarray) -> np.ndarray:
    """World root rotations (T, 4) xyzw: yaw about world z, then pitch and roll in the heading frame."""
    e = torch.as_tensor(root_euler, dtype=torch.float64)
    zero = torch.zeros_like(e[:, 0])
    yaw = rot.quat_from_euler_xyz(torch.stack([zero, zero, e[:, 2]], -1))
    tilt = rot.quat_from_euler_xyz(torch.stack([e[:, 0], e[:, 1], zero], -1))
    return rot.quat_mul(yaw, tilt).numpy()


def foot_geoms(character: Character) -> list[np.ndarray]:
    """MuJoCo geom ids of each contact body (the feet), one array per foot."""
    model = character.model
    out = []
    for b in character.contact_body_indices:
        body_id = int(character.body_ids[b])
        out.append(np.flatnonzero(model.geom_bodyid == body_id))
    if not out or any(g.size == 0 for g in out):
        raise ValueError(f"character {character.name!r}: contact bodies {character.contact_body_names} need geoms")
    return out


def foot_points(character: Character, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame and foot: lowest world z of its geoms (T, F) and its geoms' mean position (T, F, 3)."""
    model = character.model
    data = mujoco.MjData(model)
    geoms = foot_geoms(character)
    lows = np.zeros((qpos.shape[0], len(geoms)))
    centers = np.zeros((qpos.shape[0], len(geoms), 3))
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        for f, g in enumerate(geoms):
            lows[t, f] = min(geom_lowest_z(model, data, int(i)) for i in g)
            centers[t, f] = data.geom_xpos[g].mean(axis=0)
    return lows, centers


def ground_root_positions(character: Character, root_rot: np.ndarray, dof_pos: np.ndarray) -> np.ndarray:
    """Root positions (T, 3) that stand the pose on the floor without sliding the supporting foot.

    Height: the lower foot's lowest point at z = 0 on every frame. Horizontal: the
    root moves against the support-weighted foot motion (weights fall off with a
    foot's height above the other over ``SUPPORT_SOFTNESS``); changing weights
    never moves the root, only moving feet do, so double support is seamless.
    The first frame centres the feet on the origin.
    """
    lows, centers = foot_points(character, qpos_trajectory(np.zeros((dof_pos.shape[0], 3)), root_rot, dof_pos))
    height = lows - lows.min(axis=1, keepdims=True)
    w = np.exp(-height / SUPPORT_SOFTNESS)
    w /= w.sum(axis=1, keepdims=True)
    root = np.zeros((dof_pos.shape[0], 3))
    root[:, 2] = -lows.min(axis=1)
    root[0, :2] = -centers[0, :, :2].mean(axis=0)
    for t in range(1, dof_pos.shape[0]):
        wm = 0.5 * (w[t] + w[t - 1])
        root[t, :2] = root[t - 1, :2] - wm @ (centers[t, :, :2] - centers[t - 1, :, :2])
    return root


def author_clip(spec: ClipSpec, character: Character | None = None, fps: float = FPS) -> MotionClip:
    """The clip of ``spec`` on the character's skeleton, feet on the floor, with ASE-style velocities."""
    character = character or load_character(SKELETON_CHARACTER)
    dof_pos, root_euler = channel_curves(spec, character, fps)
    _check_angles(spec, character, dof_pos)
    root_rot = root_rotations(root_euler)
    root_pos = ground_root_positions(character, root_rot, dof_pos)
    local = local_rotations_from_dofs(character, torch.as_tensor(dof_pos)).numpy()
    local[:, 0] = root_rot
    local = continuous_quats(local)
    clip = MotionClip(
        name=spec.name,
        fps=fps,
        node_names=list(character.body_names),
        parent_indices=np.array(character.parent_indices, dtype=np.int64),
        local_translation=np.array(character.local_offsets, dtype=np.float64),
        root_translation=root_pos,
        local_rotation=local,
        source=f"builtin:{spec.name}",
        meta={"description": spec.description},
    )
    pos, quat = clip.global_transforms()
    clip.global_velocity = linear_velocity(pos.numpy(), fps)
    clip.global_angular_velocity = angular_velocity(continuous_quats(quat.numpy()), fps)
    clip.validate()
    return clip


def author_all(character: Character | None = None) -> list[MotionClip]:
    return [author_clip(spec, character) for spec in CLIPS]


def manifest_text(clips: list[MotionClip]) -> str:
    lines = [
        "# Built-in clips of unimax, authored in code on the warrior skeleton.",
        "# Generated by `python -m unimax.motion.builtin_clips`; do not edit by hand.",
        "motions:",
    ]
    for clip in clips:
        lines += [f"  - file: {clip.name}.npz", "    weight: 1.0"]
    return "\n".join(lines) + "\n"


def write_builtin(out_dir: str | Path = BUILTIN_DIR) -> list[Path]:
    """(Re)generate every built-in clip and the manifest into ``out_dir``."""
    out_dir = Path(out_dir)
    clips = author_all()
    paths = [save_npz_motion(clip, out_dir / f"{clip.name}.npz") for clip in clips]
    manifest = out_dir / "manifest.yaml"
    manifest.write_text(manifest_text(clips))
    return paths + [manifest]


def builtin_manifest() -> Path:
    """Path of the shipped manifest of built-in clips."""
    if not MANIFEST_PATH.is_file():
        raise FileNotFoundError(f"{MANIFEST_PATH} is missing; run `python -m unimax.motion.builtin_clips`")
    return MANIFEST_PATH


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Regenerate the built-in motion clips.")
    parser.add_argument("--out", default=str(BUILTIN_DIR), help="output folder (default: the package's builtin/)")
    args = parser.parse_args(argv)
    for path in write_builtin(args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
