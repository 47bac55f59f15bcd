"""Shapes drawn into rendered frames that are not bodies of the character's model: a task's goal.

A rollout video of a task shows what the policy was asked for: the location task's target
on the floor, the steering command as an arrow from the character, the strike pillar where
the physics had it (its pose is the simulator's, recorded each step; the render model is the
character's alone). Markers are plain data so that rollouts can carry them; only
:func:`add_to_scene` touches MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

Shape = Literal["box", "cylinder", "arrow"]


@dataclass(frozen=True)
class Marker:
    """One shape in world coordinates.

    box: ``size`` is its half extents, ``quat_xyzw`` its rotation; cylinder: ``size`` is
    (radius, radius, half height), upright; arrow: from ``pos`` to ``end``, ``size[0]`` wide.
    """

    shape: Shape
    pos: tuple[float, float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.85, 0.2, 0.2, 1.0)
    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    end: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.shape == "arrow" and self.end is None:
            raise ValueError("an arrow marker needs its end point")


def add_to_scene(scene, markers: Sequence[Marker]) -> None:
    """Append ``markers`` to a MuJoCo ``MjvScene`` after ``update_scene`` (as far as it has room)."""
    import mujoco

    types = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "arrow": mujoco.mjtGeom.mjGEOM_ARROW}
    for m in markers:
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        rgba = np.asarray(m.rgba, dtype=np.float32)
        if m.shape == "arrow":
            mujoco.mjv_initGeom(geom, types["arrow"], np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
            mujoco.mjv_connector(geom, types["arrow"], float(m.size[0]), np.asarray(m.pos, dtype=np.float64), np.asarray(m.end, dtype=np.float64))
        else:
            x, y, z, w = m.quat_xyzw
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, np.array([w, x, y, z], dtype=np.float64))
            mujoco.mjv_initGeom(geom, types[m.shape], np.asarray(m.size, dtype=np.float64), np.asarray(m.pos, dtype=np.float64), mat, rgba)
        scene.ngeom += 1
