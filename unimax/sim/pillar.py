"""A pillar beside the character: the one free body a task (strike) adds to the physics.

``mujoco.batch`` simulates copies of one model, so every environment's pillar is part of
the simulator's model: a free-jointed box body appended to the character's MJCF (after the
character's bodies, so their ids and the character's ``qpos``/``qvel`` prefix are unchanged;
the pillar's seven coordinates follow them). Its geom collides with the floor and with every
character geom (``contype = conaffinity = 1``: character geoms are 1/0, the floor 0/1), while
character geoms still never collide with each other. ASE's ``strike_target.urdf``: a
0.4 × 0.4 × 1.8 m box of density 30 (8.64 kg).

Until a task places it, the pillar stands parked far from the character (:attr:`Pillar.park_x`),
upright on the floor, so that a fresh model's ``qpos0`` (and a failed simulation's fallback)
never overlaps the character.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

PILLAR_BODY = "unimax_pillar"
PILLAR_RGBA = (0.55, 0.4, 0.25, 1.0)  # wood brown, in the simulation and in videos

#: what the pillar adds to the character's model: one body with one free joint and one geom
PILLAR_COUNTS = {"nq": 7, "nv": 6, "nu": 0, "nbody": 1, "ngeom": 1, "njnt": 1}


@dataclass(frozen=True)
class Pillar:
    """The pillar's shape and mass; the defaults are ASE's strike target."""

    size: tuple[float, float, float] = (0.4, 0.4, 1.8)  # m, full extents x, y, z
    density: float = 30.0  # kg/m³
    friction: float = 1.0  # sliding friction (the floor's and the character's is 1)
    park_x: float = 100.0  # m; where it stands (x, 0) before it is placed

    @property
    def half_height(self) -> float:
        """Height of its center when it stands upright on the floor."""
        return 0.5 * float(self.size[2])


def add_pillar(spec: mujoco.MjSpec, pillar: Pillar) -> None:
    """Append the free-jointed pillar body to ``spec``'s world body, parked upright."""
    body = spec.worldbody.add_body(name=PILLAR_BODY, pos=[pillar.park_x, 0.0, pillar.half_height])
    body.add_freejoint(name=PILLAR_BODY)
    body.add_geom(
        name=PILLAR_BODY,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.5 * float(s) for s in pillar.size],
        density=float(pillar.density),
        contype=1,
        conaffinity=1,
        condim=3,
        friction=[float(pillar.friction), 0.005, 0.0001],
        rgba=list(PILLAR_RGBA),
    )
