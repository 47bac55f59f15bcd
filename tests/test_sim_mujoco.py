"""The mujoco.batch backend: reported states are MuJoCo's, current, and world-frame; failures are contained."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from unimax import rotations as rot
from unimax.sim import make_sim
from unimax.sim.backend import BatchedSim
from unimax.sim.model import build_sim_model
from unimax.sim.mujoco_backend import MujocoBatchSim


def random_state(character, n: int, seed: int, speed: float = 1.0):
    """Random but physical-looking states: upright-ish roots above the floor, moderate velocities."""
    g = torch.Generator().manual_seed(seed)
    root_pos = torch.tensor([0.0, 0.0, 1.0]).repeat(n, 1) + 0.1 * torch.randn(n, 3, generator=g)
    root_rot = rot.quat_normalize(torch.tensor([0.0, 0.0, 0.0, 1.0]) + 0.3 * torch.randn(n, 4, generator=g))
    lo = torch.as_tensor(character.dof_lower, dtype=torch.float32)
    hi = torch.as_tensor(character.dof_upper, dtype=torch.float32)
    dof_pos = lo + (hi - lo) * (0.25 + 0.5 * torch.rand(n, character.num_dofs, generator=g))
    return dict(
        root_pos=root_pos,
        root_rot=root_rot,
        root_vel=speed * torch.randn(n, 3, generator=g),
        root_ang_vel=speed * torch.randn(n, 3, generator=g),
        dof_pos=dof_pos,
        dof_vel=speed * 2.0 * torch.randn(n, character.num_dofs, generator=g),
    )


def single_data(sim: MujocoBatchSim, i: int) -> mujoco.MjData:
    d = mujoco.MjData(sim.model)
    d.qpos[:] = sim.qpos[i].numpy()
    d.qvel[:] = sim.qvel[i].numpy()
    mujoco.mj_forward(sim.model, d)
    return d


def test_protocol_and_factory(warrior):
    sim = make_sim("mujoco", warrior, 2, threads=1)
    assert isinstance(sim, BatchedSim)
    f = sim.state()
    assert f.body_pos.shape == (2, warrior.num_bodies, 3) and f.body_pos.dtype == torch.float32
    assert f.contact.dtype == torch.bool
    with pytest.raises(ValueError, match="unknown simulation backend"):
        make_sim("bullet", warrior, 1)


def test_sim_model_keeps_physics_and_adds_ground_sensors(warrior):
    m = build_sim_model(warrior, 240.0)
    assert m.opt.timestep == pytest.approx(1 / 240)
    assert m.nsensor == warrior.model.nsensor + warrior.num_bodies
    assert np.allclose(m.body_mass, warrior.model.body_mass) and np.allclose(m.actuator_gainprm, warrior.model.actuator_gainprm)
    assert m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)


def test_set_state_reads_back_with_world_angular_velocity(warrior):
    sim = MujocoBatchSim(warrior, 3, threads=1)
    s = random_state(warrior, 3, seed=0)
    sim.set_state(None, **s)
    f = sim.state()
    for name in ("root_pos", "root_vel", "root_ang_vel", "dof_pos", "dof_vel"):
        assert torch.allclose(getattr(f, name), s[name], atol=1e-5), name
    # rotations up to sign
    assert torch.allclose((f.root_rot * s["root_rot"]).sum(-1).abs(), torch.ones(3), atol=1e-6)
    # MuJoCo's free joint holds the angular velocity in the body frame
    local = rot.quat_rotate_inverse(s["root_rot"].double(), s["root_ang_vel"].double())
    assert torch.allclose(sim.qvel[:, 3:6], local, atol=1e-6)
    # a full set restarts the PD targets at the set joint positions
    assert torch.allclose(sim._ctrl.float(), s["dof_pos"], atol=1e-6)


def test_partial_set_state_keeps_other_fields(warrior):
    sim = MujocoBatchSim(warrior, 2, threads=1)
    s = random_state(warrior, 2, seed=1)
    sim.set_state(None, **s)
    sim.set_state(torch.tensor([1]), root_pos=torch.tensor([[0.5, 0.5, 1.5]]))
    f = sim.state()
    assert torch.allclose(f.root_pos[1], torch.tensor([0.5, 0.5, 1.5]))
    assert torch.allclose(f.root_pos[0], s["root_pos"][0], atol=1e-6)
    assert torch.allclose(f.dof_pos, s["dof_pos"], atol=1e-6)


def test_body_velocity_is_world_velocity_of_the_body_origin(warrior):
    """cvel is at the subtree CoM; the backend shifts it to xpos. Checked two independent ways."""
    sim = MujocoBatchSim(warrior, 2, threads=1)
    sim.set_state(None, **random_state(warrior, 2, seed=2, speed=2.0))
    f = sim.state()
    m = sim.model
    res = np.zeros(6)
    for i in range(2):
        d = single_data(sim, i)
        for k, b in enumerate(warrior.body_ids):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, int(b), res, 0)
            np.testing.assert_allclose(f.body_vel[i, k].numpy(), res[3:], atol=2e-5)
            np.testing.assert_allclose(f.body_ang_vel[i, k].numpy(), res[:3], atol=2e-5)
        # finite differences of the body origins
        h = 1e-6
        q = d.qpos.copy()
        mujoco.mj_integratePos(m, q, d.qvel, h)
        d2 = mujoco.MjData(m)
        d2.qpos[:] = q
        mujoco.mj_kinematics(m, d2)
        fd = (d2.xpos[warrior.body_ids] - d.xpos[warrior.body_ids]) / h
        np.testing.assert_allclose(f.body_vel[i].numpy(), fd, atol=1e-3)
    # mjOBJ_BODY would be the CoM velocity: different for a spinning limb (the trap this avoids)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, int(warrior.body_ids[-1]), res, 0)
    assert np.abs(res[3:] - f.body_vel[1, -1].numpy()).max() > 1e-3


def test_state_after_step_is_current_not_one_substep_behind(warrior):
    sim = MujocoBatchSim(warrior, 3, threads=1)
    sim.set_state(None, **random_state(warrior, 3, seed=3))
    g = torch.Generator().manual_seed(0)
    for _ in range(5):
        sim.set_pd_targets(torch.randn(3, warrior.num_dofs, generator=g) * 0.3)
        sim.step(4)
    f = sim.state()
    for i in range(3):
        d = single_data(sim, i)
        np.testing.assert_allclose(f.body_pos[i].numpy(), d.xpos[warrior.body_ids], atol=1e-6)
        np.testing.assert_allclose(f.root_rot[i].numpy(), np.r_[d.qpos[4:7], d.qpos[3]] / np.linalg.norm(d.qpos[3:7]), atol=1e-6)
        np.testing.assert_allclose(f.body_ang_vel[i].numpy(), d.cvel[warrior.body_ids, :3], atol=1e-5)


def test_ground_contact_matches_mujoco_contact_list(warrior):
    """Per-body ground contact from the contact sensors equals what d.contact says, bodies lying on the floor."""
    sim = MujocoBatchSim(warrior, 6, threads=1)
    s = random_state(warrior, 6, seed=4, speed=0.0)
    s["root_pos"][:, 2] = 0.25  # lying low: several bodies touch or penetrate the floor
    sim.set_state(None, **s)
    for _ in range(10):
        sim.step(4)
    f = sim.state()
    assert f.contact.any(), "test setup: something must touch the ground"
    m = sim.model
    for i in range(6):
        d = single_data(sim, i)
        touching = np.zeros(m.nbody, dtype=bool)
        for c in d.contact[: d.ncon]:
            g1, g2 = c.geom
            b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
            if b1 == 0 or b2 == 0:  # one side is the world (the floor)
                touching[b1 if b1 else b2] = True
        np.testing.assert_array_equal(f.contact[i].numpy(), touching[warrior.body_ids])


def test_stepping_is_plain_mujoco_batch_bit_for_bit(warrior):
    """States, sensor values and body positions after each step are bit-identical to plain
    ``mujoco.batch`` stepping of the same model with the final velocity stage, bodies on the floor included."""
    n = 4
    sim = MujocoBatchSim(warrior, n, threads=1)
    s = random_state(warrior, n, seed=5, speed=0.5)
    s["root_pos"][:, 2] = 0.4
    sim.set_state(None, **s)
    ref = mujoco.batch.Batch(sim.model, nsim=n, nthread=1)
    ref.bind("qpos")[:] = sim.qpos.numpy()
    ref.bind("qvel")[:] = sim.qvel.numpy()
    ref.bind("ctrl")[:] = sim.batch.bind("ctrl")
    ref_sensors, ref_xpos = ref.bind("sensordata"), ref.bind("xpos")  # bound before the first call: derived fields fill from then on
    ref.forward()
    g = torch.Generator().manual_seed(1)
    vel = int(mujoco.mjtStage.mjSTAGE_VEL)
    touched = 0
    for _ in range(15):
        targets = torch.randn(n, warrior.num_dofs, generator=g, dtype=torch.float64) * 0.3
        sim.set_pd_targets(targets)
        ref.bind("ctrl")[:] = targets.numpy()
        sim.step(4)
        ref.step(nstep=4, stage=vel)
        np.testing.assert_array_equal(sim.qpos.numpy(), ref.bind("qpos"))
        np.testing.assert_array_equal(sim.batch.bind("sensordata"), ref_sensors)
        np.testing.assert_array_equal(sim.batch.bind("xpos"), ref_xpos)
        touched += int(sim.state().contact.sum())
    assert touched > 0, "test setup: something must touch the ground"


def test_persistent_batch_equals_plain_batch_through_resets_and_failures(warrior):
    """A persistent batch (the default) starts a step from the stages of the previous call;
    after partial resets and a blow-up that must still be plain stepping, bit for bit."""
    n = 6
    sims = [MujocoBatchSim(warrior, n, threads=2, persistent=p) for p in (True, False)]
    s = random_state(warrior, n, seed=7, speed=0.5)
    restart = random_state(warrior, 2, seed=8)
    g = torch.Generator().manual_seed(2)
    targets = [torch.randn(n, warrior.num_dofs, generator=g) * 0.3 for _ in range(12)]
    for sim in sims:
        sim.set_state(None, **s)
        for k, t in enumerate(targets):
            if k == 4:
                sim.set_state(torch.tensor([1, 4]), **restart)
            if k == 7:
                sim.set_state(torch.tensor([2]), dof_vel=torch.full((1, warrior.num_dofs), 1e6))
            if k == 9:
                sim.set_state(torch.tensor([3]), root_vel=torch.tensor([[0.0, 0.0, 2.0]]))  # a partial write
            sim.set_pd_targets(t)
            sim.step(4)
    a, b = sims
    assert a.num_failures == b.num_failures == 1
    assert torch.equal(a.qpos, b.qpos) and torch.equal(a.qvel, b.qvel)
    assert torch.equal(a.state().body_pos, b.state().body_pos) and torch.equal(a.state().contact, b.state().contact)


def test_blown_up_simulation_is_reset_and_counted_others_unaffected(warrior):
    n = 4
    s = random_state(warrior, n, seed=5, speed=0.5)
    a, b = MujocoBatchSim(warrior, n, threads=2), MujocoBatchSim(warrior, n, threads=2)
    a.set_state(None, **s)
    b.set_state(None, **s)
    bad = {k: v.clone() for k, v in s.items()}
    bad["dof_vel"][1] = 1e6
    bad["root_ang_vel"][1] = 1e6
    b.set_state(torch.tensor([1]), **{k: v[1:2] for k, v in bad.items()})
    b.set_state(torch.tensor([2]), dof_pos=torch.full((1, warrior.num_dofs), float("nan")))
    targets = torch.zeros(n, warrior.num_dofs)
    for _ in range(3):
        a.set_pd_targets(targets)
        b.set_pd_targets(targets)
        a.step(4)
        failed = b.step(4)
        if b.num_failures:
            break
    assert failed.tolist() == [False, True, True, False]
    assert b.num_failures == 2
    fb = b.state()
    standing = torch.as_tensor(warrior.standing_qpos(), dtype=torch.float32)
    assert torch.allclose(fb.root_pos[1:3], standing[:3].expand(2, 3))
    assert torch.all(fb.dof_vel[1:3] == 0)
    # the healthy simulations ran on, bit-identical to a batch that never had a failure
    assert torch.equal(b.qpos[[0, 3]], a.qpos[[0, 3]])
    b.step(4)
    assert torch.isfinite(b.qpos).all() and not b.failed.any()


def test_results_do_not_depend_on_thread_count(warrior):
    s = random_state(warrior, 4, seed=6)
    out = []
    for threads in (1, 2):
        sim = MujocoBatchSim(warrior, 4, threads=threads)
        sim.set_state(None, **s)
        for _ in range(5):
            sim.set_pd_targets(torch.full((4, warrior.num_dofs), 0.2))
            sim.step(4)
        out.append(sim.qpos.clone())
    assert torch.equal(out[0], out[1])


def test_set_state_accepts_unsorted_ids_and_rejects_duplicates(warrior):
    sim = MujocoBatchSim(warrior, 4, threads=1)
    s = random_state(warrior, 2, seed=7)
    sim.set_state(torch.tensor([3, 1]), **s)
    f = sim.state()
    assert torch.allclose(f.root_pos[3], s["root_pos"][0], atol=1e-6) and torch.allclose(f.root_pos[1], s["root_pos"][1], atol=1e-6)
    with pytest.raises(ValueError, match="unique"):
        sim.set_state(torch.tensor([2, 2]), **s)
