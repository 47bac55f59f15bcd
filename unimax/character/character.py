"""Simulated characters: a compiled MuJoCo model plus the skeleton facts RL needs.

Everything here is derived from the compiled ``mujoco.MjModel`` (body tree,
hinge layout, limits, PD gains), so the MJCF file is the single source of truth.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

ASSET_DIR = Path(__file__).resolve().parent / "assets"

#: Built-in characters by name.
BUILTIN_CHARACTERS: dict[str, Path] = {
    "humanoid": ASSET_DIR / "humanoid.xml",
    "warrior": ASSET_DIR / "warrior.xml",
}

# ASE's key bodies (used by its observations / discriminator) and the bodies
# that may touch the ground without ending an episode.  A custom MJCF gets
# whichever of these it has.
_KEY_BODY_CANDIDATES = ["right_hand", "left_hand", "right_foot", "left_foot", "sword", "shield"]
_CONTACT_BODY_CANDIDATES = ["right_foot", "left_foot"]

ROOT_JOINT_NAME = "root"


@dataclass(frozen=True, eq=False)
class JointSpec:
    """One anatomical joint: the consecutive hinges that rotate one body.

    3-DoF joints are stacked x, y, z hinges (ASE treats them as a ball joint);
    1-DoF joints (elbows, knees) keep their hinge name.
    """

    name: str  # hinge-name prefix ("right_shoulder"), or the hinge name for 1-DoF
    body: str  # body this joint rotates
    body_index: int  # index into Character.body_names
    dof_start: int  # first index into the actuated-DoF vector (qpos[7:] / qvel[6:])
    dof_count: int  # 3 or 1
    axes: np.ndarray  # (dof_count, 3) hinge axes in the body frame

    @property
    def dof_slice(self) -> slice:
        """Slice of this joint's DoFs in the actuated-DoF vector."""
        return slice(self.dof_start, self.dof_start + self.dof_count)


def _readonly(a: np.ndarray) -> np.ndarray:
    """Copy ``a`` and freeze it: Character objects are shared through the cache."""
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _joint_group_name(hinge_names: list[str], body: str) -> str:
    """Name a joint after its hinges: "right_shoulder" for right_shoulder_{x,y,z}."""
    if len(hinge_names) == 1:
        return hinge_names[0]
    stems = {n[:-2] for n in hinge_names if n[-2:] in ("_x", "_y", "_z")}
    if len(stems) == 1 and all(n[-2:] in ("_x", "_y", "_z") for n in hinge_names):
        return stems.pop()
    return body


def geom_lowest_z(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> float:
    """Exact lowest world z of primitive geom ``g`` (bounding sphere otherwise)."""
    z = data.geom_xpos[g, 2]
    rz = data.geom_xmat[g].reshape(3, 3)[2]  # z-components of the geom's local axes
    size = model.geom_size[g]
    t = model.geom_type[g]
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return z - size[0]
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return z - abs(rz[2]) * size[1] - size[0]
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return z - abs(rz[2]) * size[1] - size[0] * np.sqrt(max(0.0, 1.0 - rz[2] ** 2))
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return z - float(np.abs(rz) @ size)
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return z - float(np.linalg.norm(rz * size))
    return z - model.geom_rbound[g]


class Character:
    """A character model and the skeleton facts derived from it.

    Attributes are read-only numpy arrays / lists; the instance (and its
    ``model``) may be shared by every caller of :func:`load_character`, so do not
    mutate ``model`` in place: ``copy.deepcopy(char.model)`` first.

    ``standing_root_height`` is the root (pelvis) height at which the lowest
    geom touches z=0 in the zero-joint pose: 0.8814 m for both built-in
    characters (ASE spawns them at 0.89 m).
    """

    def __init__(
        self,
        mjcf_path: str | Path,
        name: str | None = None,
        model: mujoco.MjModel | None = None,
        key_body_names: list[str] | None = None,
        contact_body_names: list[str] | None = None,
    ) -> None:
        self.mjcf_path = Path(mjcf_path).resolve()
        self.name = name or self.mjcf_path.stem
        self.model = model if model is not None else mujoco.MjModel.from_xml_path(str(self.mjcf_path))
        m = self.model

        self._build_bodies(m)
        self._build_joints(m)
        self._build_actuators(m)

        if key_body_names is None:
            key_body_names = [b for b in _KEY_BODY_CANDIDATES if b in self._body_index]
        if contact_body_names is None:
            contact_body_names = [b for b in _CONTACT_BODY_CANDIDATES if b in self._body_index]
        self.key_body_names = list(key_body_names)
        self.key_body_indices = _readonly(np.array([self.body_index(b) for b in self.key_body_names], dtype=np.int64))
        self.contact_body_names = list(contact_body_names)
        self.contact_body_indices = _readonly(
            np.array([self.body_index(b) for b in self.contact_body_names], dtype=np.int64)
        )
        self.standing_root_height = self._compute_standing_root_height()

    # ------------------------------------------------------------------ build
    def _build_bodies(self, m: mujoco.MjModel) -> None:
        """Bodies of the subtree under the free joint ``root``, in MuJoCo (DFS) order."""
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, ROOT_JOINT_NAME)
        if jid < 0 or m.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"{self.mjcf_path}: expected a free joint named {ROOT_JOINT_NAME!r} on the root body")
        if m.jnt_qposadr[jid] != 0:
            raise ValueError(f"{self.mjcf_path}: the root free joint must come first (qpos[0:7])")
        root = int(m.jnt_bodyid[jid])
        ids = [root]
        for b in range(root + 1, m.nbody):  # MuJoCo numbers bodies depth-first
            if m.body_parentid[b] in ids:
                ids.append(b)
        self.body_ids = _readonly(np.array(ids, dtype=np.int64))
        self.body_names = [m.body(b).name for b in ids]
        self._body_index = {n: i for i, n in enumerate(self.body_names)}
        pos_of = {b: i for i, b in enumerate(ids)}
        self.parent_indices = _readonly(np.array([-1] + [pos_of[int(m.body_parentid[b])] for b in ids[1:]], dtype=np.int64))
        self.local_offsets = _readonly(m.body_pos[ids])
        self.num_bodies = len(ids)
        # Forward kinematics composes joint rotations only: a body frame turned against its parent would be lost.
        turned = [self.body_names[i] for i, b in enumerate(ids[1:], start=1) if not np.allclose(m.body_quat[b], [1.0, 0.0, 0.0, 0.0])]
        if turned:
            raise ValueError(f"{self.mjcf_path}: bodies {turned} are rotated against their parents (body quat/euler); unimax needs identity body frames")

    def _build_joints(self, m: mujoco.MjModel) -> None:
        """Group the character's hinges by body into JointSpecs."""
        body_set = set(int(b) for b in self.body_ids)
        hinges = [j for j in range(m.njnt) if int(m.jnt_bodyid[j]) in body_set and m.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
        for j in hinges:
            if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"{self.mjcf_path}: joint {m.joint(j).name!r} is not a hinge; only hinges are supported")
        self.dof_names = [m.joint(j).name for j in hinges]
        self.num_dofs = len(hinges)
        qadr = m.jnt_qposadr[hinges] - 7
        if not np.array_equal(qadr, np.arange(self.num_dofs)):
            raise ValueError(f"{self.mjcf_path}: hinges must occupy qpos[7:] contiguously")
        self._hinge_ids = np.array(hinges, dtype=np.int64)
        self.dof_lower = _readonly(m.jnt_range[hinges, 0])
        self.dof_upper = _readonly(m.jnt_range[hinges, 1])

        joints: list[JointSpec] = []
        k = 0
        while k < len(hinges):
            body = int(m.jnt_bodyid[hinges[k]])
            end = k
            while end < len(hinges) and int(m.jnt_bodyid[hinges[end]]) == body:
                end += 1
            names = self.dof_names[k:end]
            bname = m.body(body).name
            joints.append(
                JointSpec(
                    name=_joint_group_name(names, bname),
                    body=bname,
                    body_index=self._body_index[bname],
                    dof_start=k,
                    dof_count=end - k,
                    axes=_readonly(m.jnt_axis[hinges[k:end]]),
                )
            )
            k = end
        self.joints = joints

    def _build_actuators(self, m: mujoco.MjModel) -> None:
        """Read per-DoF PD gains and effort limits from the position actuators."""
        kp = np.full(self.num_dofs, np.nan)
        kd = np.full(self.num_dofs, np.nan)
        eff = np.full(self.num_dofs, np.inf)
        dof_of_joint = {int(j): i for i, j in enumerate(self._hinge_ids)}
        act_of_dof = np.full(self.num_dofs, -1, dtype=np.int64)
        for a in range(m.nu):
            if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                continue
            i = dof_of_joint.get(int(m.actuator_trnid[a, 0]))
            if i is None:
                continue
            name = m.actuator(a).name
            is_position = (
                m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
                and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
                and m.actuator_biasprm[a, 0] == 0.0
                and m.actuator_biasprm[a, 1] == -m.actuator_gainprm[a, 0]
                and m.actuator_gear[a, 0] == 1.0
            )
            if not is_position:
                raise ValueError(f"{self.mjcf_path}: actuator {name!r} must be a <position> servo with gear 1")
            if act_of_dof[i] >= 0:
                raise ValueError(f"{self.mjcf_path}: joint {self.dof_names[i]!r} has two actuators")
            act_of_dof[i] = a
            kp[i] = m.actuator_gainprm[a, 0]
            kd[i] = -m.actuator_biasprm[a, 2]
            if m.actuator_forcelimited[a]:
                eff[i] = m.actuator_forcerange[a, 1]
        missing = [self.dof_names[i] for i in np.flatnonzero(act_of_dof < 0)]
        if missing:
            raise ValueError(f"{self.mjcf_path}: hinges without a position actuator: {missing}")
        if not np.array_equal(act_of_dof, np.arange(self.num_dofs)):
            raise ValueError(f"{self.mjcf_path}: actuators must be in hinge (qpos) order so ctrl[i] drives DoF i")
        self.kp = _readonly(kp)
        self.kd = _readonly(kd)
        self.effort_limit = _readonly(eff)

    def _compute_standing_root_height(self) -> float:
        """Root height that puts the lowest geom of the zero pose exactly on z=0."""
        data = mujoco.MjData(self.model)
        data.qpos[:] = 0.0
        data.qpos[3] = 1.0  # identity root orientation, root at the origin
        mujoco.mj_kinematics(self.model, data)
        body_set = set(int(b) for b in self.body_ids)
        lows = [geom_lowest_z(self.model, data, g) for g in range(self.model.ngeom) if int(self.model.geom_bodyid[g]) in body_set]
        return float(-min(lows))

    # ------------------------------------------------------------------ API
    def body_index(self, name: str) -> int:
        """Index of body ``name`` in ``body_names``."""
        try:
            return self._body_index[name]
        except KeyError:
            raise KeyError(
                f"character {self.name!r} has no body {name!r}; its bodies are {self.body_names}"
            ) from None

    def pd_target_offset_scale(self) -> tuple[np.ndarray, np.ndarray]:
        """ASE's action -> PD-target map: ``target = offset + scale * action``, action in [-1, 1].

        3-DoF joints: offset 0, scale = min(1.2 * max |limit| over the joint's three
        hinges, pi) for all three (a symmetric exp-map-like box).  Other joints,
        per hinge: offset = middle of the range, scale = 0.7 * range, i.e. the
        targets reach 20% past each limit so the servo keeps pushing near it.
        (ASE humanoid.py ``_build_pd_action_offset_scale``.)
        """
        offset = np.zeros(self.num_dofs)
        scale = np.zeros(self.num_dofs)
        lo, hi = self.dof_lower, self.dof_upper
        for j in self.joints:
            s = j.dof_slice
            if j.dof_count == 3:
                scale[s] = min(1.2 * max(np.abs(lo[s]).max(), np.abs(hi[s]).max()), np.pi)
            else:
                offset[s] = 0.5 * (lo[s] + hi[s])
                scale[s] = 0.7 * (hi[s] - lo[s])
        return offset, scale

    def standing_qpos(self) -> np.ndarray:
        """qpos of the zero-joint pose with the feet on the floor (root upright at the origin)."""
        qpos = np.zeros(self.model.nq)
        qpos[2] = self.standing_root_height
        qpos[3] = 1.0
        return qpos

    def __repr__(self) -> str:
        return f"Character({self.name!r}, bodies={self.num_bodies}, dofs={self.num_dofs}, path={str(self.mjcf_path)!r})"


@functools.lru_cache(maxsize=None)
def _load_cached(path: str, name: str) -> Character:
    return Character(path, name=name)


def load_character(name_or_path: str | Path) -> Character:
    """Load a built-in character by name ("humanoid", "warrior") or any MJCF by path.

    Results are cached per file: repeated calls return the same (shared) object.
    """
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_CHARACTERS:
        path = BUILTIN_CHARACTERS[name_or_path]
        return _load_cached(str(path), name_or_path)
    path = Path(name_or_path).expanduser()
    if not path.is_file():
        raise ValueError(
            f"unknown character {str(name_or_path)!r}: expected one of {sorted(BUILTIN_CHARACTERS)} or a path to an MJCF file"
        )
    path = path.resolve()
    name = next((n for n, p in BUILTIN_CHARACTERS.items() if p == path), path.stem)
    return _load_cached(str(path), name)
