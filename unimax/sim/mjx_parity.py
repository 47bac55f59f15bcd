"""Two fixes that make MJX's JAX implementation compute MuJoCo's physics for our characters.

Measured on MuJoCo 4.1 / MJX 4.1 (one physics step from identical float64 states, then
30 control steps): stock MJX drifts 0.1-0.5 m away from MuJoCo on the ground, though the
two agree to 0.003 mm in the air. Two differences cause it, both in MJX internals:

1. **Box-plane contacts.** MJX's plane-convex collider keeps only the box corners within
   1 mm of the deepest one, so a tilted foot (our feet are boxes) gets 1-2 contacts where
   MuJoCo's ``mjc_PlaneBox`` keeps every corner below the plane (up to 4). The replacement
   returns the 4 lowest corners, each at its own distance (those above the plane are
   inactive, as in MuJoCo).
2. **Saturated position servos.** MuJoCo's ``mjd_actuator_vel`` leaves a force-limited
   actuator out of the implicit velocity derivative (qDeriv) while its force sits at a
   bound of ``forcerange``; MJX always adds its ``-kv``. The replacement removes those
   terms again.

With both installed, float64 MJX follows MuJoCo within 0.41 mm over 30 control steps
from every tested reference state (three of four to 1e-4 mm); in float32 the remaining
differences come from contacts that start one physics step apart at near-zero distance.

Both replace functions in ``mujoco.mjx._src`` (private API), process-wide, and must be
installed before the first ``mjx.step`` is traced. :func:`install` checks that the
functions it replaces exist and raises otherwise, naming the MJX version.
"""

from __future__ import annotations

_installed = False


def _plane_box_all_corners():
    import jax.numpy as jnp
    from mujoco.mjx._src import math
    from mujoco.mjx._src.collision_convex import collider

    @collider(ncon=4)
    def plane_box(plane, box):
        verts = box.vert
        plane_in_box = box.mat.T @ (plane.pos - box.pos)
        normal_in_box = box.mat.T @ plane.mat[:, 2]
        depth = (plane_in_box - verts) @ normal_in_box  # > 0: the corner is below the plane
        lowest = jnp.argsort(-depth)[:4]
        normal = plane.mat[:, 2]
        dist = -depth[lowest]
        # MuJoCo puts a contact midway between the corner and the plane
        pos = box.pos + verts[lowest] @ box.mat.T - 0.5 * dist[:, None] * normal
        frame = jnp.stack([math.make_frame(normal)] * 4, axis=0)
        return dist, pos, frame

    return plane_box


def _without_saturated_damping(original):
    import jax.numpy as jnp
    from mujoco.mjx._src.types import BiasType, DisableBit, DynType, GainType

    def deriv_smooth_vel(m, d):
        qderiv = original(m, d)
        if m.opt.disableflags & DisableBit.ACTUATION:
            return qderiv
        bias_vel = m.actuator_biasprm[:, 2] * (m.actuator_biastype == BiasType.AFFINE)
        gain_vel = m.actuator_gainprm[:, 2] * (m.actuator_gaintype == GainType.AFFINE)
        ctrl = d.ctrl.at[m.actuator_dyntype != DynType.NONE].set(d.act)
        force, low, high = d.actuator_force, m.actuator_forcerange[:, 0], m.actuator_forcerange[:, 1]
        saturated = m.actuator_forcelimited & ((force <= low) | (force >= high))
        vel = jnp.where(saturated, bias_vel + gain_vel * ctrl, 0.0)
        moment = d._impl.actuator_moment
        return qderiv - moment.T @ (moment * vel[:, None])  # take back what MJX added for them

    return deriv_smooth_vel


def install() -> None:
    """Install both fixes (idempotent). Call before building any jitted ``mjx.step``."""
    global _installed
    if _installed:
        return
    import mujoco
    from mujoco.mjx._src import collision_driver, derivative
    from mujoco.mjx._src.types import GeomType

    key = (GeomType.PLANE, GeomType.BOX)
    table = getattr(collision_driver, "_COLLISION_FUNC", None)
    if table is None or key not in table or not hasattr(derivative, "deriv_smooth_vel"):
        raise RuntimeError(
            f"mjx_parity: MJX {mujoco.__version__} no longer has the plane-box collider table or deriv_smooth_vel "
            "these fixes replace; run with match_mujoco=False (stock MJX) and report it"
        )
    table[key] = _plane_box_all_corners()
    derivative.deriv_smooth_vel = _without_saturated_damping(derivative.deriv_smooth_vel)
    _installed = True


def installed() -> bool:
    return _installed
