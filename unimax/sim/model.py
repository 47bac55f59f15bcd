"""The simulator's copy of a character model: the same physics plus what batched reading needs.

Two changes, neither of which alters the dynamics of the character:

- one MuJoCo *contact sensor* per character body (``data="found"``: the number of
  contacts between that body's geoms and the world body's geoms, i.e. the ground).
  ``mujoco.batch`` copies ``sensordata`` out after every call, whereas ``cfrc_ext``
  is only computed when an acceleration sensor needs it (it reads zeros otherwise)
  and the ``contact`` array is not a bindable field. The sensor is a position-stage
  quantity, so it describes the very state whose positions are reported.
- MuJoCo's *automatic reset* on numerical blow-up is disabled. Left on, a diverging
  simulation would silently teleport to ``qpos0`` and its episode continue; off, the
  state turns non-finite and the backend resets it to the caller's fallback state and
  counts it.

The physics timestep is set to ``1 / sim_hz``. ``joint_limits="hard"`` makes the hinges' range
limits as stiff as the timestep allows (:func:`apply_joint_limits`); the default ``"soft"`` keeps
the MJCF's (MuJoCo's default softness), under which the warrior's PD servos push a hip up to ~7°
through its range statically and a policy up to ~40° (docs/EXPERIMENTS.md, "What tells the policy
from the data"); Isaac Gym, where ASE trains, enforces hard limits. With a :class:`~unimax.sim.pillar.Pillar`, the
model also holds the pillar (appended after the character, :mod:`unimax.sim.pillar`) and a second
contact sensor per character body, counting its contacts with the pillar: the per-body "touches
the pillar" mask, from the same contact list as the ground mask.
"""

from __future__ import annotations

from typing import Literal, get_args

import mujoco
import numpy as np

from unimax.character.character import Character
from unimax.sim.pillar import PILLAR_BODY, PILLAR_COUNTS, Pillar, add_pillar

JointLimits = Literal["soft", "hard"]
JOINT_LIMITS: tuple[str, ...] = get_args(JointLimits)
# hard limits: MuJoCo's stiffest stable constraint, time constant 2 timesteps (its own safety floor),
# critically damped, impedance 0.99-0.999 (soft default 0.9-0.95) reached within 1 mm/mrad
HARD_LIMIT_SOLIMP = (0.99, 0.999, 0.001)

GROUND_SENSOR_PREFIX = "unimax_ground/"
PILLAR_SENSOR_PREFIX = "unimax_pillar/"


def ground_sensor_name(body: str) -> str:
    return GROUND_SENSOR_PREFIX + body


def _check_same_physics(character: Character, model: mujoco.MjModel, with_pillar: bool) -> None:
    """The spec recompiled from the MJCF must be the character's model (a custom ``model=`` may differ);
    a pillar adds :data:`~unimax.sim.pillar.PILLAR_COUNTS` after the character's bodies, geoms and joints."""
    ref = character.model
    for attr in ("nq", "nv", "nu", "nbody", "ngeom", "njnt"):
        got = getattr(model, attr) - (PILLAR_COUNTS[attr] if with_pillar else 0)
        if getattr(ref, attr) != got:
            raise ValueError(
                f"{character.mjcf_path}: recompiled model differs from character {character.name!r} in {attr} "
                f"({got} vs {getattr(ref, attr)}); the simulator rebuilds the model from the MJCF file"
            )
    prefix = {"body_mass": ref.nbody, "geom_size": ref.ngeom, "actuator_gainprm": ref.nu, "jnt_range": ref.njnt}
    for attr, n in prefix.items():
        if not np.allclose(getattr(ref, attr), getattr(model, attr)[:n]):
            raise ValueError(f"{character.mjcf_path}: recompiled model differs from character {character.name!r} in {attr}")


def _add_contact_sensors(spec: mujoco.MjSpec, bodies: list[str], other: str, prefix: str) -> None:
    """One sensor per body counting its contacts with body ``other`` (``data="found"``), named ``prefix + body``."""
    for body in bodies:
        sensor = spec.add_sensor()
        sensor.name = prefix + body
        sensor.type = mujoco.mjtSensor.mjSENS_CONTACT
        sensor.objtype = mujoco.mjtObj.mjOBJ_BODY
        sensor.objname = body
        sensor.reftype = mujoco.mjtObj.mjOBJ_BODY
        sensor.refname = other
        sensor.intprm[0] = 1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)  # data="found"
        sensor.intprm[1] = 0  # reduce: none
        sensor.intprm[2] = 1  # num: one slot (found still counts all contacts)


def apply_joint_limits(model: mujoco.MjModel, joint_limits: JointLimits, njnt: int | None = None) -> None:
    """Set the range-limit softness of the first ``njnt`` joints (default all) that have a range, in place; after the timestep is set."""
    if joint_limits not in JOINT_LIMITS:
        raise ValueError(f"joint_limits must be one of {list(JOINT_LIMITS)}, got {joint_limits!r}")
    if joint_limits == "soft":
        return
    n = model.njnt if njnt is None else njnt
    limited = np.nonzero(model.jnt_limited[:n])[0]
    model.jnt_solref[limited] = (2.0 * model.opt.timestep, 1.0)
    model.jnt_solimp[limited, :3] = HARD_LIMIT_SOLIMP


def build_sim_model(character: Character, sim_hz: float, ground_sensors: bool = True, pillar: Pillar | None = None,
                    joint_limits: JointLimits = "soft") -> mujoco.MjModel:
    """Compile the character's MJCF (and ``pillar``) for simulation at ``sim_hz`` with ``joint_limits`` (see module docstring)."""
    if sim_hz <= 0:
        raise ValueError(f"sim_hz must be positive, got {sim_hz}")
    spec = mujoco.MjSpec.from_file(str(character.mjcf_path))
    if pillar is not None:
        add_pillar(spec, pillar)
    if ground_sensors:
        _add_contact_sensors(spec, character.body_names, "world", GROUND_SENSOR_PREFIX)
        if pillar is not None:
            _add_contact_sensors(spec, character.body_names, PILLAR_BODY, PILLAR_SENSOR_PREFIX)
    model = spec.compile()
    _check_same_physics(character, model, with_pillar=pillar is not None)
    model.opt.timestep = 1.0 / sim_hz
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    apply_joint_limits(model, joint_limits, njnt=character.model.njnt)
    return model


def contact_sensor_columns(character: Character, model: mujoco.MjModel, prefix: str = GROUND_SENSOR_PREFIX) -> np.ndarray:
    """Column of each character body's contact sensor ``prefix + body`` in ``sensordata`` (body order)."""
    cols = []
    for body in character.body_names:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, prefix + body)
        if sid < 0:
            raise ValueError(f"model has no contact sensor {prefix + body!r}; build it with build_sim_model")
        cols.append(int(model.sensor_adr[sid]))
    return np.asarray(cols, dtype=np.int64)


def ground_sensor_columns(character: Character, model: mujoco.MjModel) -> np.ndarray:
    """Column of each character body's ground sensor in ``sensordata`` (body order)."""
    return contact_sensor_columns(character, model, GROUND_SENSOR_PREFIX)
