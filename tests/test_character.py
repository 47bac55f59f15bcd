"""Character package: our MJCF matches ASE's kinematics/masses/gains, API sanity."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from unimax.character import BUILTIN_CHARACTERS, Character, JointSpec, load_character

ASE_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ase_mjcf"
ASE_FILES = {"humanoid": "amp_humanoid.xml", "warrior": "amp_humanoid_sword_shield.xml"}
NAMES = list(ASE_FILES)

needs_ase = pytest.mark.skipif(
    not ASE_DIR.is_dir(), reason=f"ASE reference MJCFs not found at {ASE_DIR} (shared data not laid out)"
)


def _ase_path(name: str) -> Path:
    return ASE_DIR / ASE_FILES[name]


def _load_ase(name: str) -> mujoco.MjModel:
    # ASE's floor references an undefined material "grid", so from_xml_path fails
    # on the file as shipped; drop that attribute (nothing else depends on it).
    text = _ase_path(name).read_text().replace('material="grid"', "")
    return mujoco.MjModel.from_xml_string(text)


def _names(m: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, obj, i) for i in range(n)]


@pytest.fixture(scope="module", params=NAMES)
def pair(request):
    """(our Character, ASE reference model) for one character."""
    if not ASE_DIR.is_dir():
        pytest.skip(f"ASE reference MJCFs not found at {ASE_DIR}")
    return load_character(request.param), _load_ase(request.param)


# --------------------------------------------------------------- vs ASE
@needs_ase
def test_body_tree_matches_ase(pair):
    char, ref = pair
    ours = char.model
    assert _names(ours, mujoco.mjtObj.mjOBJ_BODY, ours.nbody) == _names(ref, mujoco.mjtObj.mjOBJ_BODY, ref.nbody)
    np.testing.assert_array_equal(ours.body_parentid, ref.body_parentid)
    # Root placement is a spawn choice; every other offset must match exactly.
    np.testing.assert_allclose(ours.body_pos[2:], ref.body_pos[2:], atol=1e-12)
    np.testing.assert_allclose(ours.body_quat, ref.body_quat, atol=1e-12)
    assert char.body_names == _names(ref, mujoco.mjtObj.mjOBJ_BODY, ref.nbody)[1:]
    np.testing.assert_array_equal(char.parent_indices, ref.body_parentid[1:] - 1)


@needs_ase
def test_joints_match_ase(pair):
    char, ref = pair
    ours = char.model
    assert _names(ours, mujoco.mjtObj.mjOBJ_JOINT, ours.njnt) == _names(ref, mujoco.mjtObj.mjOBJ_JOINT, ref.njnt)
    assert ours.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and ours.joint(0).name == "root"
    np.testing.assert_array_equal(ours.jnt_type, ref.jnt_type)
    np.testing.assert_array_equal(ours.jnt_bodyid, ref.jnt_bodyid)
    np.testing.assert_array_equal(ours.jnt_qposadr, ref.jnt_qposadr)
    np.testing.assert_allclose(ours.jnt_axis, ref.jnt_axis, atol=1e-12)
    np.testing.assert_allclose(ours.jnt_pos, ref.jnt_pos, atol=1e-12)
    np.testing.assert_allclose(ours.jnt_range[1:], ref.jnt_range[1:], atol=1e-12)  # degrees -> radians
    np.testing.assert_allclose(ours.dof_armature, ref.dof_armature, atol=1e-12)
    assert np.all(ours.jnt_stiffness == 0), "no passive springs: PD lives in the actuators"
    assert char.num_dofs == ours.nq - 7 == {"humanoid": 28, "warrior": 31}[char.name]


@needs_ase
def test_geoms_and_masses_match_ase(pair):
    char, ref = pair
    ours = char.model
    # Same collision geoms per body (ASE's floor is geom 0 in both files).
    assert _names(ours, mujoco.mjtObj.mjOBJ_GEOM, ours.ngeom) == _names(ref, mujoco.mjtObj.mjOBJ_GEOM, ref.ngeom)
    np.testing.assert_array_equal(ours.geom_type[1:], ref.geom_type[1:])
    np.testing.assert_array_equal(ours.geom_bodyid, ref.geom_bodyid)
    np.testing.assert_allclose(ours.geom_size[1:], ref.geom_size[1:], atol=1e-12)
    np.testing.assert_allclose(ours.geom_pos[1:], ref.geom_pos[1:], atol=1e-12)
    np.testing.assert_allclose(ours.body_mass, ref.body_mass, rtol=1e-6)
    np.testing.assert_allclose(ours.body_inertia, ref.body_inertia, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(ours.body_ipos, ref.body_ipos, atol=1e-9)
    assert ours.body_subtreemass[1] == pytest.approx(ref.body_subtreemass[1], rel=1e-6)


@needs_ase
def test_forward_kinematics_match_ase(pair):
    char, ref = pair
    ours = char.model
    rng = np.random.default_rng(0)
    d_ours, d_ref = mujoco.MjData(ours), mujoco.MjData(ref)
    for _ in range(20):
        qpos = np.zeros(ours.nq)
        qpos[:3] = rng.normal(size=3)
        quat = rng.normal(size=4)
        qpos[3:7] = quat / np.linalg.norm(quat)
        qpos[7:] = rng.uniform(char.dof_lower, char.dof_upper)
        d_ours.qpos[:] = qpos
        d_ref.qpos[:] = qpos
        mujoco.mj_kinematics(ours, d_ours)
        mujoco.mj_kinematics(ref, d_ref)
        np.testing.assert_allclose(d_ours.xpos, d_ref.xpos, atol=1e-9)
        np.testing.assert_allclose(d_ours.xquat, d_ref.xquat, atol=1e-9)


@needs_ase
@pytest.mark.parametrize("name", NAMES)
def test_pd_gains_match_ase(name):
    char = load_character(name)
    root = ET.parse(_ase_path(name)).getroot()
    stiff, damp, gear = {}, {}, {}
    for j in root.find("worldbody").iter("joint"):
        if j.get("stiffness") is not None:
            stiff[j.get("name")] = float(j.get("stiffness"))
            damp[j.get("name")] = float(j.get("damping"))
    for mtr in root.find("actuator").iter("motor"):
        gear[mtr.get("joint")] = float(mtr.get("gear"))
    assert set(stiff) == set(char.dof_names) == set(gear)
    np.testing.assert_array_equal(char.kp, [stiff[n] for n in char.dof_names])
    np.testing.assert_array_equal(char.kd, [damp[n] for n in char.dof_names])
    np.testing.assert_array_equal(char.effort_limit, [gear[n] for n in char.dof_names])
    # Actuator i is named after, and drives, DoF i.
    m = char.model
    assert _names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu) == char.dof_names
    np.testing.assert_array_equal(m.actuator_trnid[:, 0], np.arange(1, m.njnt))
    assert not m.actuator_ctrllimited.any()


# --------------------------------------------------------------- API
@pytest.mark.parametrize("name", NAMES)
def test_joint_specs_cover_dofs(name):
    char = load_character(name)
    starts = [j.dof_start for j in char.joints]
    counts = [j.dof_count for j in char.joints]
    assert starts == list(np.cumsum([0] + counts[:-1]))
    assert sum(counts) == char.num_dofs
    for j in char.joints:
        assert isinstance(j, JointSpec) and j.dof_count in (1, 3)
        assert char.body_names[j.body_index] == j.body
        assert j.axes.shape == (j.dof_count, 3)
        if j.dof_count == 3:
            np.testing.assert_array_equal(j.axes, np.eye(3))
            assert [char.dof_names[i] for i in range(j.dof_start, j.dof_start + 3)] == [
                f"{j.name}_{a}" for a in "xyz"
            ]
        else:
            assert char.dof_names[j.dof_start] == j.name
    # ASE's _dof_body_ids / _dof_offsets (body ids there count the pelvis as 0).
    ase_body_ids = {
        "humanoid": [1, 2, 3, 4, 6, 7, 9, 10, 11, 12, 13, 14],
        "warrior": [1, 2, 3, 4, 5, 7, 8, 11, 12, 13, 14, 15, 16],
    }[name]
    assert [j.body_index for j in char.joints] == ase_body_ids


def test_key_and_contact_bodies():
    h, w = load_character("humanoid"), load_character("warrior")
    assert h.key_body_names == ["right_hand", "left_hand", "right_foot", "left_foot"]
    assert w.key_body_names == h.key_body_names + ["sword", "shield"]
    for c in (h, w):
        assert c.contact_body_names == ["right_foot", "left_foot"]
        assert [c.body_names[i] for i in c.key_body_indices] == c.key_body_names
        assert [c.body_names[i] for i in c.contact_body_indices] == c.contact_body_names
        np.testing.assert_array_equal(c.body_ids, np.arange(1, c.model.nbody))
        np.testing.assert_array_equal(c.local_offsets, c.model.body_pos[1:])
        assert c.num_bodies == {"humanoid": 15, "warrior": 17}[c.name]


def test_pd_target_offset_scale_hand_checked():
    char = load_character("humanoid")
    offset, scale = char.pd_target_offset_scale()
    # right_shoulder: x [-180, 45], y [-180, 60], z [-90, 90] deg -> min(1.2*pi, pi) = pi.
    sh = next(j for j in char.joints if j.name == "right_shoulder")
    np.testing.assert_allclose(offset[sh.dof_start : sh.dof_start + 3], 0.0)
    np.testing.assert_allclose(scale[sh.dof_start : sh.dof_start + 3], np.pi)
    # neck: max |limit| = 60 deg -> 1.2 * 60 = 72 deg for all three hinges.
    nk = next(j for j in char.joints if j.name == "neck")
    np.testing.assert_allclose(scale[nk.dof_start : nk.dof_start + 3], np.deg2rad(72.0))
    # right_knee: [0, 160] deg -> offset 80 deg, scale 0.7 * 160 = 112 deg.
    i = char.dof_names.index("right_knee")
    assert offset[i] == pytest.approx(np.deg2rad(80.0))
    assert scale[i] == pytest.approx(np.deg2rad(112.0))
    # right_elbow: [-160, 0] deg -> offset -80 deg.
    assert offset[char.dof_names.index("right_elbow")] == pytest.approx(np.deg2rad(-80.0))


@pytest.mark.parametrize("name", NAMES)
def test_standing_pose_feet_on_floor(name):
    char = load_character(name)
    # Foot chain: shin 0.421546 + foot 0.40987 + box bottom 0.05 below the ankle.
    assert char.standing_root_height == pytest.approx(0.421546 + 0.40987 + 0.05, abs=1e-9)
    d = mujoco.MjData(char.model)
    d.qpos[:] = char.standing_qpos()
    mujoco.mj_forward(char.model, d)
    m = char.model
    lowest = {}
    for foot in ("right_foot", "left_foot"):
        g = m.body(foot).geomadr[0]
        corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * m.geom_size[g]
        world = d.geom_xpos[g] + corners @ d.geom_xmat[g].reshape(3, 3).T
        lowest[foot] = world[:, 2].min()
    assert min(lowest.values()) == pytest.approx(0.0, abs=0.01)
    assert max(lowest.values()) == pytest.approx(0.0, abs=0.01)


@pytest.mark.parametrize("name", NAMES)
def test_contacts_are_body_vs_floor_only(name):
    m = load_character(name).model
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    body_geoms = [g for g in range(m.ngeom) if g != floor]

    def collide(a: int, b: int) -> bool:
        return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))

    assert all(collide(g, floor) for g in body_geoms)
    assert not any(collide(a, b) for a in body_geoms for b in body_geoms)
    assert all(m.geom_condim[g] == 3 for g in body_geoms), "condim 1 would be frictionless"


@pytest.mark.parametrize("name", NAMES)
def test_short_pd_rollout_is_stable(name):
    """Hold the zero pose with the PD servos for 0.5 s: no blow-up, no collapse."""
    char = load_character(name)
    m = char.model
    d = mujoco.MjData(m)
    d.qpos[:] = char.standing_qpos()
    d.ctrl[:] = 0.0
    for _ in range(60):
        mujoco.mj_step(m, d)
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    assert d.qpos[2] > 0.7
    assert np.all(np.abs(d.actuator_force) <= char.effort_limit + 1e-9)


def test_load_character_names_paths_and_cache():
    c = load_character("humanoid")
    assert load_character("humanoid") is c
    assert load_character(BUILTIN_CHARACTERS["humanoid"]) is c
    assert isinstance(c, Character) and c.name == "humanoid"
    with pytest.raises(ValueError, match="humanoid.*warrior"):
        load_character("robot")
    with pytest.raises(KeyError, match="humanoid.*tail"):
        c.body_index("tail")
    assert c.body_index("pelvis") == 0
    with pytest.raises(ValueError):
        c.kp[0] = 1.0  # shared through the cache: read-only


def test_rotated_body_frames_are_refused(tmp_path):
    """Forward kinematics, the observations and the motion files assume identity body frames."""
    text = BUILTIN_CHARACTERS["humanoid"].read_text()
    root = ET.fromstring(text)
    arm = next(b for b in root.iter("body") if b.get("name") == "left_upper_arm")
    arm.set("euler", "0 0 30")
    path = tmp_path / "turned.xml"
    path.write_text(ET.tostring(root, encoding="unicode"))
    with pytest.raises(ValueError, match=r"turned\.xml.*left_upper_arm.*identity body frames"):
        Character(path)
