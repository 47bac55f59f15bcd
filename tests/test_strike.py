"""The strike task: reward terms by hand, the pillar in MuJoCo (placement, contacts, falling), the termination rule."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
import torch

from test_tasks import lib, tiny_llc  # noqa: F401  (fixtures: a tiny controller on the built-in clips)
from unimax.sim import Pillar, make_sim
from unimax.sim.model import PILLAR_SENSOR_PREFIX, build_sim_model, contact_sensor_columns, ground_sensor_columns
from unimax.sim.pillar import PILLAR_BODY
from unimax.tasks.config import StrikeConfig, TaskConfig
from unimax.tasks.rewards import compose_rewards
from unimax.tasks.strike import StrikeTask, knocked_over, other_body_mask, pillar_up, strike_failed, strike_observation, strike_terms

IDENTITY = torch.tensor([[0.0, 0.0, 0.0, 1.0]])  # xyzw: facing +x
FACING_Y = torch.tensor([[0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]])  # 90° about z
TARGET_FIELDS = ("target_pos", "target_rot", "target_vel", "target_ang_vel", "target_contact")


def about_x(deg: float) -> torch.Tensor:
    """(1, 4) xyzw rotation by ``deg`` about x (tilts the pillar's z axis by that angle)."""
    h = math.radians(deg) / 2
    return torch.tensor([[math.sin(h), 0.0, 0.0, math.cos(h)]])


def pillar_sim(character, n: int):
    return make_sim("mujoco", character, n, threads=1, pillar=Pillar())


def test_strike_terms_match_hand_computed_values():
    cfg = StrikeConfig()
    weights = {"tilt": 0.6, "velocity": 0.4}
    root, prev = torch.zeros(1, 3), torch.tensor([[-0.02, 0.0, 0.0]])  # 0.6 m/s along +x in 1/30 s
    pillar = torch.tensor([[2.0, 0.0, 0.9]])
    # upright: tilt 0; velocity exp(-4·(1 - 0.6)²) = exp(-0.64) = 0.527292
    up = strike_terms(root, prev, pillar, IDENTITY, 1 / 30, cfg)
    assert up["tilt"].item() == pytest.approx(0.0, abs=1e-7) and up["velocity"].item() == pytest.approx(0.527292, abs=1e-6)
    assert compose_rewards(up, weights).item() == pytest.approx(0.4 * 0.527292, abs=1e-6)
    # tilted 60°: up·z = cos 60° = 0.5, tilt 0.5 → 0.6·0.5 + 0.4·0.527292 = 0.510917
    tilted = strike_terms(root, prev, pillar, about_x(60.0), 1 / 30, cfg)
    assert tilted["tilt"].item() == pytest.approx(0.5, abs=1e-6)
    assert compose_rewards(tilted, weights).item() == pytest.approx(0.510917, abs=1e-6)
    # moving away: no velocity term
    away = strike_terms(root, prev, torch.tensor([[-2.0, 0.0, 0.9]]), IDENTITY, 1 / 30, cfg)
    assert away["velocity"].item() == 0.0
    # tilted 80°: up·z = 0.1736 < 0.2, knocked over: every term 1, r^G = 1 wherever the character goes
    down = strike_terms(root, torch.zeros(1, 3), torch.tensor([[-2.0, 0.0, 0.2]]), about_x(80.0), 1 / 30, cfg)
    assert down == {"tilt": torch.ones(1), "velocity": torch.ones(1)} and compose_rewards(down, weights).item() == pytest.approx(1.0)
    assert pillar_up(about_x(80.0)).item() == pytest.approx(math.cos(math.radians(80.0)), abs=1e-6)
    assert knocked_over(torch.cat([about_x(75.0), about_x(80.0), IDENTITY]), cfg).tolist() == [False, True, False]


def test_the_pillar_is_observed_in_the_heading_frame():
    # root at (1, 1) facing +y; pillar 2 m to +y, turned like the root (local rotation identity), moving +y, spinning about +x
    obs = strike_observation(
        torch.tensor([[1.0, 1.0, 0.9]]), FACING_Y, torch.tensor([[1.0, 3.0, 0.9]]), FACING_Y, torch.tensor([[0.0, 1.0, 0.0]]), torch.tensor([[1.0, 0.0, 0.0]])
    )
    expected = [2.0, 0.0, 0.9, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0]  # pos | tan-norm | vel | ang vel
    assert obs.shape == (1, StrikeTask.obs_size) and torch.allclose(obs, torch.tensor([expected]), atol=1e-6)


def test_character_only_model_is_unchanged_and_the_pillar_adds_one_free_body(warrior):
    ref = warrior.model
    counts = lambda m: (m.nq, m.nv, m.nu, m.nbody, m.ngeom, m.njnt)  # noqa: E731
    plain = build_sim_model(warrior, 120.0)
    assert counts(plain) == counts(ref) and plain.nsensor == ref.nsensor + warrior.num_bodies
    sim = make_sim("mujoco", warrior, 2, threads=1)
    assert all(getattr(sim.state(), f) is None for f in TARGET_FIELDS) and tuple(sim.qpos.shape) == (2, ref.nq)
    with pytest.raises(ValueError, match="no pillar"):
        sim.set_target(None, torch.zeros(2, 3), IDENTITY.expand(2, 4))

    with_pillar = build_sim_model(warrior, 120.0, pillar=Pillar())
    assert counts(with_pillar) == (ref.nq + 7, ref.nv + 6, ref.nu, ref.nbody + 1, ref.ngeom + 1, ref.njnt + 1)
    assert with_pillar.nsensor == ref.nsensor + 2 * warrior.num_bodies
    assert np.array_equal(with_pillar.body_mass[: ref.nbody], ref.body_mass) and np.array_equal(ground_sensor_columns(warrior, with_pillar), ground_sensor_columns(warrior, plain))
    pid = mujoco.mj_name2id(with_pillar, mujoco.mjtObj.mjOBJ_BODY, PILLAR_BODY)
    assert pid == ref.nbody and with_pillar.body_mass[pid] == pytest.approx(0.4 * 0.4 * 1.8 * 30.0)
    assert np.allclose(with_pillar.qpos0[ref.nq :], [100.0, 0.0, 0.9, 1.0, 0.0, 0.0, 0.0])  # parked upright, far away


def test_a_parked_pillar_leaves_the_character_alone(warrior):
    from test_sim_mujoco import random_state

    plain, with_pillar = make_sim("mujoco", warrior, 3, threads=1), pillar_sim(warrior, 3)
    start = random_state(warrior, 3, seed=1)
    plain.set_state(None, **start)
    with_pillar.set_state(None, **start)
    g = torch.Generator().manual_seed(0)
    for _ in range(20):
        targets = 0.3 * torch.randn(3, warrior.num_dofs, generator=g, dtype=torch.float64)
        plain.set_pd_targets(targets)
        with_pillar.set_pd_targets(targets)
        plain.step(4)
        with_pillar.step(4)
    nq, nv = warrior.model.nq, warrior.model.nv
    assert torch.allclose(plain.qpos, with_pillar.qpos[:, :nq], atol=1e-8) and torch.allclose(plain.qvel, with_pillar.qvel[:, :nv], atol=1e-7)
    assert torch.equal(plain.state().contact, with_pillar.state().contact) and not with_pillar.state().target_contact.any()


def test_pillar_placement_lands_where_asked_and_survives_character_resets(warrior):
    sim = pillar_sim(warrior, 3)
    nq, nv = warrior.model.nq, warrior.model.nv
    pos = torch.tensor([[3.0, -1.0, 0.9], [0.0, 4.0, 1.2]])
    turn = torch.tensor([[0.0, 0.0, math.sin(0.4), math.cos(0.4)], [0.0, 0.0, 0.0, 1.0]])
    sim.set_target(torch.tensor([2, 0]), pos, turn, vel=torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.0, 1.0]]), ang_vel=torch.tensor([[0.0, 0.0, 2.0], [1.0, 0.0, 0.0]]))
    q, v = sim.qpos[:, nq:], sim.qvel[:, nv:]
    assert torch.allclose(q[[2, 0], 0:3], pos.double()) and torch.allclose(q[[2, 0], 3:7], turn[:, [3, 0, 1, 2]].double(), atol=1e-7)  # MuJoCo's wxyz
    assert torch.allclose(q[1], torch.tensor([100.0, 0.0, 0.9, 1.0, 0.0, 0.0, 0.0], dtype=torch.float64))  # env 1: still parked
    assert torch.allclose(v[2, 3:6], torch.tensor([0.0, 0.0, 2.0], dtype=torch.float64), atol=1e-7)  # body-frame spin of a z turn: the same
    f = sim.state()
    assert torch.allclose(f.target_pos[[2, 0]], pos) and torch.allclose(f.target_rot[[2, 0]], turn, atol=1e-6)
    assert torch.allclose(f.target_vel[[2, 0]], torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.0, 1.0]])) and torch.allclose(f.target_ang_vel[0], torch.tensor([1.0, 0.0, 0.0]), atol=1e-6)
    before = sim.qpos[:, nq:].clone()
    standing = torch.as_tensor(warrior.standing_qpos(), dtype=torch.float64)
    sim.set_state(torch.tensor([0, 2]), root_pos=standing[0:3].expand(2, 3) + 1.0)  # a character write leaves the pillar
    assert torch.equal(sim.qpos[:, nq:], before)
    copy = pillar_sim(warrior, 3)
    copy.load_state_dict(sim.state_dict())  # the pillar is part of the checkpointed physics
    assert torch.allclose(copy.state().target_pos, sim.state().target_pos)


def test_the_task_places_pillars_around_the_character_on_reset(warrior):
    n = 64
    sim = pillar_sim(warrior, n)
    task = StrikeTask(TaskConfig(name="strike"), n, 1 / 30, seed=5)
    with pytest.raises(RuntimeError, match="attach"):
        task.start_episodes(torch.arange(n), torch.zeros(n, dtype=torch.long), torch.zeros(n, 3), IDENTITY.expand(n, 4))
    task.attach(sim)
    root = torch.tensor([[5.0, -3.0, 0.9]]).expand(n, 3)
    task.start_episodes(torch.arange(n), torch.zeros(n, dtype=torch.long), root, IDENTITY.expand(n, 4))
    q = sim.qpos[:, warrior.model.nq :].float()
    distance = (q[:, 0:2] - root[:, :2]).norm(dim=-1)
    assert float(distance.min()) >= 0.5 - 1e-5 and float(distance.max()) <= 10.0 + 1e-5
    assert 0 < int((distance <= 1.5).sum()) < n and float(distance.max()) > 1.5  # near (0.5-1.5 m) and far draws both happen
    assert torch.allclose(q[:, 2], torch.full((n,), 0.9)) and torch.allclose(q[:, 4:6], torch.zeros(n, 2))  # upright, turned about z only
    assert torch.allclose(sim.state().target_pos, q[:, 0:3], atol=1e-6)
    assert task.update(torch.full((n,), 10_000, dtype=torch.long), root, IDENTITY.expand(n, 4)).numel() == 0  # placed once per episode
    obs = task.observe(root, IDENTITY.expand(n, 4))
    assert obs.shape == (n, 15) and torch.allclose(obs[:, 0:2].norm(dim=-1), distance, atol=1e-5)


def test_pillar_contacts_match_mujoco_contact_list(warrior):
    """The per-body pillar mask equals what d.contact says: the pillar against the sword tip, the torso's back, nothing."""
    sim = pillar_sim(warrior, 3)
    f = sim.state()
    body = warrior.body_names.index
    sword = f.body_pos[0, body("sword")]
    # default pose: the sword points along +x from the hand (its tip 0.716 m ahead, its hilt 0.18 m behind, at hand height);
    # the torso is a sphere of radius 0.11 at 1.24 m: a pillar held up behind it (bottom at 1 m, above the hilt) touches its back
    pos = torch.stack([torch.tensor([float(sword[0]) + 0.19, float(sword[1]), 0.9]), torch.tensor([-0.3, 0.0, 1.9])])
    sim.set_target(torch.tensor([0, 1]), pos, IDENTITY.expand(2, 4))
    f, m = sim.state(), sim.model
    for i in range(3):
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = sim.qpos[i].numpy(), sim.qvel[i].numpy()
        mujoco.mj_forward(m, d)
        touching = np.zeros(m.nbody, dtype=bool)
        for c in d.contact[: d.ncon]:
            b1, b2 = m.geom_bodyid[c.geom[0]], m.geom_bodyid[c.geom[1]]
            if PILLAR_BODY in (m.body(b1).name, m.body(b2).name):
                touching[b2 if m.body(b1).name == PILLAR_BODY else b1] = True
        np.testing.assert_array_equal(f.target_contact[i].numpy(), touching[warrior.body_ids])
    assert f.target_contact[0, body("sword")] and f.target_contact[1, body("torso")] and not f.target_contact[2].any()
    assert int(f.target_contact[0].sum()) == 1 and int(f.target_contact[1].sum()) == 1
    # the strike rule on these contacts: the sword may hit it, the torso may not; the feet stand on the floor meanwhile
    assert f.contact[:, body("right_foot")].all()
    assert strike_failed(f.target_contact, f.contact, other_body_mask(warrior, StrikeConfig().strike_bodies)).tolist() == [False, True, False]
    cols = contact_sensor_columns(warrior, m, PILLAR_SENSOR_PREFIX)
    assert cols.min() > ground_sensor_columns(warrior, m).max()  # the pillar sensors follow the ground sensors


def test_the_termination_rule_by_hand(warrior):
    other = other_body_mask(warrior, StrikeConfig().strike_bodies)
    body = warrior.body_names.index
    assert not other[[body(b) for b in ("sword", "right_hand", "right_lower_arm", "right_foot", "left_foot")]].any()
    assert other[[body(b) for b in ("torso", "pelvis", "shield", "left_hand", "right_upper_arm")]].all()
    nb = warrior.num_bodies
    pillar, ground = torch.zeros(5, nb, dtype=torch.bool), torch.zeros(5, nb, dtype=torch.bool)
    pillar[0, body("sword")] = True  # struck with the sword: fine
    pillar[1, body("sword")] = ground[1, body("right_foot")] = True  # ... standing on the feet: fine
    pillar[2, body("sword")] = ground[2, body("left_hand")] = True  # ... while a hand is on the floor: fails
    pillar[3, body("shield")] = True  # pushed with the shield: fails
    ground[4, body("torso")] = True  # lying on the ground, pillar untouched: the environment's fall rule, not the task's
    assert strike_failed(pillar, ground, other).tolist() == [False, False, True, True, False]
    with pytest.raises(ValueError, match="names no body"):
        other_body_mask(warrior, ["club"])


def test_a_tilted_pillar_falls_and_counts_as_knocked_over(warrior):
    sim = pillar_sim(warrior, 2)
    task = StrikeTask(TaskConfig(name="strike"), 2, 1 / 30)
    task.attach(sim)
    # env 0 tilted 30° (beyond its 12.5° tipping angle), resting on an edge; env 1 upright: it stays
    lowest = 0.2 * math.sin(math.radians(30.0)) + 0.9 * math.cos(math.radians(30.0))
    sim.set_target(None, torch.tensor([[3.0, 0.0, lowest + 1e-3], [-3.0, 0.0, 0.9]]), torch.cat([about_x(30.0), IDENTITY]))
    first = task.step(sim.state(), sim.state().root_pos.clone())
    assert not first.success.any() and first.terms["tilt"][0].item() == pytest.approx(1 - math.cos(math.radians(30.0)), abs=1e-4)
    for _ in range(60):  # 2 s
        sim.step(4)
    f = sim.state()
    result = task.step(f, f.root_pos.clone())
    assert result.success.tolist() == [True, False] and float(f.target_pos[0, 2]) < 0.4  # lying on the floor
    assert result.terms["tilt"][0] == 1.0 and result.terms["velocity"][0] == 1.0 and pillar_up(f.target_rot)[1] > 0.999


def test_a_pillar_toppled_by_a_forbidden_body_is_a_failure_not_a_success(warrior, monkeypatch):
    from unimax.tasks import strike

    sim = pillar_sim(warrior, 2)
    task = StrikeTask(TaskConfig(name="strike"), 2, 1 / 30)
    task.attach(sim)
    sim.set_target(None, torch.tensor([[3.0, 0.0, 0.2], [-3.0, 0.0, 0.2]]), torch.cat([about_x(90.0), about_x(90.0)]))  # both lying
    task.step(sim.state(), sim.state().root_pos.clone())  # the first step of an episode never fails
    monkeypatch.setattr(strike, "strike_failed", lambda *masks: torch.tensor([True, False]))  # env 0: the shield did it
    result = task.step(sim.state(), sim.state().root_pos.clone())
    assert result.terminated.tolist() == [True, False] and result.success.tolist() == [False, True]


def test_task_terminations_wait_a_step_and_obey_early_termination(warrior, monkeypatch):
    from unimax.envs.config import CharacterEnvConfig
    from unimax.tasks import strike
    from unimax.tasks.task_env import TaskEnv

    monkeypatch.setattr(strike, "strike_failed", lambda *masks: torch.tensor([True, False]))  # env 0 breaks the rule at every step
    for early, ends_at in ((True, [False, True, False, True]), (False, [False, False, False, False])):
        cfg = CharacterEnvConfig(num_envs=2, threads=1, init_mode="default", disc_history=1, early_termination=early)
        env = TaskEnv(cfg, TaskConfig(name="strike"), warrior)
        assert env.obs_size == env.env.obs_size + 15 and env.env.sim.state().target_pos is not None
        steps = [env.step(torch.zeros(2, warrior.num_dofs)) for _ in range(4)]
        assert [bool(s[2][0]) for s in steps] == ends_at  # never at the first step of an episode (ASE; like falls); never without early termination
        assert steps[1][4]["task_failed"].tolist() == [True, False]  # reported with or without early termination
        assert env.task.episode_steps.tolist() == ([0, 4] if early else [4, 4])
        env.close()


def test_strike_is_registered_and_the_mjx_backend_says_what_it_lacks(warrior):
    from unimax.tasks.registry import TASKS, make_task

    assert TASKS["strike"] is StrikeTask and isinstance(make_task(TaskConfig(name="strike"), 2, 1 / 30), StrikeTask)
    with pytest.raises(NotImplementedError, match="box-cylinder"):
        make_sim("mjx", warrior, 1, pillar=Pillar())


def test_train_task_strike_two_iterations_and_evaluate(tmp_path, tiny_llc):  # noqa: F811
    from unimax.cli import main
    from unimax.learning.run_log import read_scalars

    out = tmp_path / "run"
    tiny = [
        "--set", "env.num_envs=4", "--set", "env.threads=1", "--set", "horizon=4", "--set", "llc_steps=2", "--set", "torch_threads=1",
        "--set", "networks.actor_hidden=[16]", "--set", "networks.critic_hidden=[16]", "--set", "ppo.num_mini_batches=2", "--set", "ppo.num_epochs=1",
        "--set", f"out={out}",
    ]
    assert main(["train-task", "--task", "strike", "--llc", str(tiny_llc), "--quiet", "--max-iterations", "2", *tiny]) == 0
    cols = read_scalars(out / "scalars.csv")
    for key in ("reward/task", "reward/strike/tilt", "reward/strike/velocity"):
        assert key in cols and len(cols[key]) == 2, key
    report = tmp_path / "eval"
    sets = ["--set", "num_envs=2", "--set", "steps=8", "--set", "min_segment_steps=4", "--set", "video_envs=0", "--set", "threads=1"]
    assert main(["eval-task", str(out), "--out", str(report), *sets]) == 0
    metrics = json.loads((report / "metrics.json").read_text())
    assert metrics["task"] == "strike" and metrics["segments"] == 2 and 0.0 <= metrics["success_rate"] <= 1.0


def test_the_video_marker_of_the_pillar_is_where_mujoco_draws_the_pillar(warrior):
    """StrikeTask.markers on a placed, tilted pillar: the same box MuJoCo's own scene holds for the pillar geom."""
    from unimax.sim.markers import add_to_scene

    sim = pillar_sim(warrior, 2)
    tilt = torch.tensor([[math.sin(0.3), 0.0, math.sin(0.2), math.cos(0.3)], [0.0, 0.0, 0.0, 1.0]])
    tilt = tilt / tilt.norm(dim=1, keepdim=True)
    sim.set_target(None, torch.tensor([[1.5, -0.5, 1.0], [0.0, 2.0, 0.9]]), tilt)
    task = StrikeTask(TaskConfig(name="strike"), 2, 1 / 30)
    marks = task.markers(sim.state())
    assert [len(m) for m in marks] == [1, 1] and marks[0][0].shape == "box"

    model = build_sim_model(warrior, 120.0, pillar=Pillar())
    data = mujoco.MjData(model)
    data.qpos[:] = sim.qpos[0].numpy()
    mujoco.mj_kinematics(model, data)
    scene, option, camera = mujoco.MjvScene(model, maxgeom=200), mujoco.MjvOption(), mujoco.MjvCamera()
    mujoco.mjv_updateScene(model, data, option, None, camera, int(mujoco.mjtCatBit.mjCAT_ALL), scene)
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, PILLAR_BODY)
    theirs = next(scene.geoms[i] for i in range(scene.ngeom) if scene.geoms[i].objid == gid and scene.geoms[i].objtype == int(mujoco.mjtObj.mjOBJ_GEOM))
    plain = mujoco.MjvScene(warrior.model, maxgeom=10)
    add_to_scene(plain, marks[0])
    ours = plain.geoms[0]
    assert plain.ngeom == 1 and ours.type == theirs.type == int(mujoco.mjtGeom.mjGEOM_BOX)
    np.testing.assert_allclose(ours.pos, theirs.pos, atol=1e-5)
    np.testing.assert_allclose(ours.mat, theirs.mat, atol=1e-5)
    np.testing.assert_allclose(ours.size, theirs.size, atol=1e-6)
