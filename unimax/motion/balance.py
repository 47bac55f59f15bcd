"""Static balance of a motion: is the centre of mass over the feet that stand on the floor?

For a slow motion (the built-in clips are eased from key to key) the zero-moment point is
close to the centre of mass's floor projection, and a physically simulated character can
only follow such a motion if that projection stays inside the support polygon: the convex
hull of the sole corners that touch the floor. The margin is the projection's distance
outside the polygon (0 inside). Fast motions (running, jumps) leave the polygon by design:
the check is for quasi-static clips, where a margin of several centimetres means the
character must fall, or move differently from the clip, to follow it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from unimax.character.character import Character

#: A sole corner within this height of the lowest foot point counts as touching the floor (m).
CONTACT_TOLERANCE = 0.005


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """z of (a − o) × (b − o): positive when o → a → b turns counter-clockwise."""
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull (H, 2) of 2-D points (Andrew's monotone chain)."""
    pts = np.unique(points, axis=0)
    if len(pts) <= 2:
        return pts

    def half(seq: np.ndarray) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def distance_outside(point: np.ndarray, hull: np.ndarray) -> float:
    """Distance of a 2-D point outside a convex polygon (0 inside or on it)."""
    if len(hull) == 1:
        return float(np.linalg.norm(point - hull[0]))
    edges = np.roll(hull, -1, axis=0) - hull
    rel = point - hull
    if len(hull) >= 3 and np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0):
        return 0.0
    t = np.clip(np.einsum("ij,ij->i", rel, edges) / np.maximum(np.einsum("ij,ij->i", edges, edges), 1e-12), 0.0, 1.0)
    return float(np.min(np.linalg.norm(rel - t[:, None] * edges, axis=1)))


def sole_corners(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """World positions (4, 3) of the bottom face corners of a box geom (the feet are boxes)."""
    if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_BOX:
        raise ValueError(f"geom {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)!r}: support polygons need box feet")
    sx, sy, sz = model.geom_size[geom]
    local = np.array([[x, y, -sz] for x in (-sx, sx) for y in (-sy, sy)])
    return data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T


def support_margins(character: Character, qpos: np.ndarray) -> np.ndarray:
    """Per frame (T,): how far (m) the centre of mass projects outside the support polygon."""
    model = character.model
    data = mujoco.MjData(model)
    feet = [int(g) for b in character.contact_body_indices for g in np.flatnonzero(model.geom_bodyid == int(character.body_ids[b]))]
    root_body = int(character.body_ids[0])
    out = np.zeros(qpos.shape[0])
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        corners = np.concatenate([sole_corners(model, data, g) for g in feet])
        touching = corners[corners[:, 2] <= corners[:, 2].min() + CONTACT_TOLERANCE, :2]
        out[t] = distance_outside(data.subtree_com[root_body, :2], _convex_hull(touching))
    return out
