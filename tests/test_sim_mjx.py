"""The MJX backend against the mujoco backend (skipped without JAX/MJX).

MJX on a CPU compiles for a minute or more, so everything here shares one two-env
simulator and is marked slow. Run with ``-s`` for the parity numbers.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

pytest.importorskip("jax")
pytest.importorskip("mujoco.mjx")

from unimax.sim.backend import BatchedSim  # noqa: E402
from unimax.sim.mjx_backend import MjxSim  # noqa: E402
from unimax.sim.mujoco_backend import MujocoBatchSim  # noqa: E402

from mjx_compare import PARITY_SIM_HZ, STARTS, ground_errors, reference, run_both  # noqa: E402

pytestmark = pytest.mark.slow

N = 2
# MJX on a CPU in float32, with unimax.sim.mjx_parity (measured on MuJoCo/MJX 4.1): the three
# starts whose contacts begin well apart stay within 0.4 mm over 30 control steps; Atk_Kick
# has a foot corner at ~0 distance that touches one physics step earlier in MuJoCo than in
# float32 MJX, and the trajectories part from there (float64 MJX follows MuJoCo there too).
FLOAT32_MATCHING = ["RunForward@0.5", "Atk_SlashDown@0.3", "Idle_Battle_Motion@1.0"]


@pytest.fixture(scope="module")
def mjx_sim(warrior):
    return MjxSim(warrior, N, sim_hz=PARITY_SIM_HZ)


def test_protocol_and_state_exchange(mjx_sim, warrior):
    assert isinstance(mjx_sim, BatchedSim)
    f = mjx_sim.state()
    assert f.body_pos.shape == (N, warrior.num_bodies, 3) and f.body_pos.dtype == torch.float32
    assert f.contact.shape == (N, warrior.num_bodies) and f.contact.dtype == torch.bool
    mjx_sim.set_state(torch.tensor([1]), root_pos=torch.tensor([[0.3, -0.2, 1.4]]))
    assert torch.allclose(mjx_sim.state().root_pos[1], torch.tensor([0.3, -0.2, 1.4]))


def test_matches_mujoco_backend_in_the_air(mjx_sim, warrior, sword_shield_lib):
    """Without contacts or saturated servos, MJX (float32) = MuJoCo (float64) to float32 precision."""
    cpu = MujocoBatchSim(warrior, N, threads=1, sim_hz=PARITY_SIM_HZ)
    clips, t0 = reference(sword_shield_lib, STARTS[:2])
    err = run_both(cpu, mjx_sim, sword_shield_lib, clips, t0, lift=6.0, track=False, at_rest=True)
    print(f"\nin the air from rest, holding the start pose, 30 control steps: max body position error {err.max() * 1000:.4f} mm")
    assert err.max() < 1e-4


def _print(errors: dict[str, list[float]], label: str) -> None:
    for name, e in errors.items():
        print(f"{label} mjx vs mujoco from {name}: worst body position error after 1 / 10 / 30 control steps {e[0]:.3f} / {e[9]:.3f} / {e[29]:.3f} mm")


def test_matches_mujoco_backend_on_the_ground_for_30_control_steps(mjx_sim, warrior, sword_shield_lib):
    """Tracking the clip (targets one step ahead) from several reference states, float32 MJX."""
    errors = ground_errors(sword_shield_lib, warrior, mjx_sim)
    print()
    _print(errors, "float32")
    for name in FLOAT32_MATCHING:
        assert max(errors[name]) < 2.0, f"{name}: {max(errors[name]):.2f} mm"
    assert all(e[0] < 0.01 for e in errors.values())  # one control step: identical to float32 precision
    assert all(torch.isfinite(torch.tensor(e)).all() for e in errors.values())


def test_float64_mjx_matches_mujoco_from_every_start(sword_shield_dir):
    """In float64 (its own process: x64 must be on before JAX makes arrays) every start follows MuJoCo."""
    script = Path(__file__).with_name("mjx_compare.py")
    env = {**os.environ, "PYTHONPATH": str(script.parent.parent)}
    run = subprocess.run([sys.executable, str(script), str(sword_shield_dir)], capture_output=True, text=True, timeout=1200, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    errors = json.loads(run.stdout.strip().splitlines()[-1])
    print()
    _print(errors, "float64")
    for name, e in errors.items():
        assert max(e) < 1.0, f"{name}: {max(e):.3f} mm"


def test_ground_contacts_agree_with_mujoco_backend(mjx_sim, warrior):
    cpu = MujocoBatchSim(warrior, N, threads=1, sim_hz=PARITY_SIM_HZ)
    q = torch.as_tensor(warrior.standing_qpos(), dtype=torch.float32)
    z = torch.zeros(N, 3)
    lying = torch.tensor([[0.0, 0.7071068, 0.0, 0.7071068]]).expand(N, 4)  # on its front, torso on the floor
    contacts = []
    for sim in (cpu, mjx_sim):
        sim.set_state(None, q[:3].expand(N, 3), q[3:7][[1, 2, 3, 0]].expand(N, 4), z, z, q[7:].expand(N, -1), torch.zeros(N, warrior.num_dofs))
        sim.set_pd_targets(q[7:].expand(N, -1).clone())
        sim.step(4)  # standing: the feet settle onto the floor
        sim.set_state(torch.tensor([1]), root_pos=torch.tensor([[0.0, 0.0, 0.105]]), root_rot=lying[:1])
        contacts.append(sim.state().contact.cpu().clone())
    a, b = contacts
    assert a[0].sum() >= 2 and a[1, 0:3].any()  # standing: feet; lying: the trunk
    assert torch.equal(a, b)


def test_blow_up_is_reset_and_counted(mjx_sim, warrior):
    before = mjx_sim.num_failures
    mjx_sim.set_state(torch.tensor([1]), dof_vel=torch.full((1, warrior.num_dofs), 1e7))
    failed = mjx_sim.step(4)
    assert failed.tolist() == [False, True]
    assert mjx_sim.num_failures == before + 1
    f = mjx_sim.state()
    assert torch.isfinite(f.body_pos).all() and torch.all(f.dof_vel[1] == 0)


def test_character_env_runs_on_the_mjx_backend(mjx_sim, warrior, sword_shield_lib):
    from unimax.envs.character_env import CharacterEnv
    from unimax.envs.config import CharacterEnvConfig

    cfg = CharacterEnvConfig(num_envs=N, backend="mjx", init_mode="hybrid", disc_history=3, sim_hz=PARITY_SIM_HZ)  # the shared sim's rate
    env = CharacterEnv(cfg, motion_lib=sword_shield_lib, character=warrior, sim=mjx_sim)
    for _ in range(3):
        obs, rew, term, trunc, info = env.step(torch.zeros(N, env.num_actions, device=env.device))
    assert obs.shape == (N, 253) and torch.isfinite(obs).all()
    assert info["disc_obs"].shape == (N, 3, 140) and torch.isfinite(info["disc_obs"]).all()


def _run_env(env, actions) -> list[torch.Tensor]:
    out = []
    for a in actions:
        obs, _, term, trunc, info = env.step(a)
        out += [obs.clone(), info["disc_obs"].clone(), env.sim.state().body_pos.clone(), term.clone(), trunc.clone(), env.clip_ids.clone()]
    return out


def test_env_checkpoint_resumes_exactly_on_the_mjx_backend(mjx_sim, warrior, sword_shield_lib, tmp_path):
    """state_dict -> checkpoint file -> load_state_dict continues the same episodes, through episode resets.

    Terminations, truncations and clips must match exactly. The float tensors matched bit for bit on
    the machines of earlier sessions; on this session's (2026-12-21, same jax 0.10.2 / MuJoCo 4.2.0)
    the first frames after a reset differed by up to 4e-4 between two runs of the same steps, from
    run to run, while every later step matched exactly: float32 MJX on a CPU is not bit-reproducible
    across processes' thread schedules, so floats are compared within 1e-3 (the MuJoCo backend's
    resume stays bit for bit: tests/test_unimax_trainer.py, the trainer resume tests)."""
    from unimax.envs.character_env import CharacterEnv
    from unimax.envs.config import CharacterEnvConfig
    from unimax.learning.checkpoint import load_checkpoint, save_checkpoint

    cfg = CharacterEnvConfig(num_envs=N, backend="mjx", init_mode="hybrid", disc_history=3, episode_length=4, seed=3, sim_hz=PARITY_SIM_HZ)
    env = CharacterEnv(cfg, motion_lib=sword_shield_lib, character=warrior, sim=mjx_sim)
    g = torch.Generator().manual_seed(0)
    actions = [torch.rand(N, env.num_actions, generator=g) * 2 - 1 for _ in range(9)]
    _run_env(env, actions[:3])
    path = save_checkpoint(tmp_path / "env.pt", {"env": env.state_dict()})
    first = _run_env(env, actions[3:])
    env.load_state_dict(load_checkpoint(path)["env"])
    again = _run_env(env, actions[3:])
    assert any(t.any() for t in first[4::6]), "the resumed stretch should include episode resets"
    for i, (a, b) in enumerate(zip(first, again)):
        if a.is_floating_point():
            torch.testing.assert_close(a, b, rtol=0.0, atol=1e-3, msg=lambda m: f"item {i % 6} of step {i // 6} differs after resume: {m}")
        else:
            assert torch.equal(a, b), f"item {i % 6} of step {i // 6} differs after resume"


def test_physics_state_moves_between_backends(mjx_sim, warrior, sword_shield_lib):
    """The state contract is the same on both backends: MJX's state continues on mujoco.batch."""
    cpu = MujocoBatchSim(warrior, N, threads=1, sim_hz=PARITY_SIM_HZ)
    clips, t0 = reference(sword_shield_lib, STARTS[:2])
    ref = sword_shield_lib.state(clips, t0)
    mjx_sim.set_state(None, ref.root_pos, ref.root_rot, ref.root_vel, ref.root_ang_vel, ref.dof_pos, ref.dof_vel)
    cpu.load_state_dict(mjx_sim.state_dict())
    assert torch.allclose(cpu.state().body_pos, mjx_sim.state().body_pos.cpu(), atol=1e-5)
    assert cpu.num_failures == mjx_sim.num_failures
    with pytest.raises(ValueError, match="'qpos' has shape"):
        MujocoBatchSim(warrior, N + 1, threads=1, sim_hz=PARITY_SIM_HZ).load_state_dict(mjx_sim.state_dict())


def test_paper_preset_trains_checkpoints_and_resumes_on_mjx_at_tiny_size(tmp_path, sword_shield_dir):
    """The `paper` preset (MJX backend, CALM's settings) shrunk to 2 environments: two iterations,
    a checkpoint, and a resume that continues the counters, on the CPU."""
    from unimax.cli import main
    from unimax.learning.checkpoint import load_checkpoint

    motions = tmp_path / "two.yaml"
    assert main(["data", "subset", str(sword_shield_dir), "--clips", "RunForward", "Atk_SlashDown", "--out", str(motions)]) == 0
    assert main(["encoder", "train", "--motions", str(motions), "--out", str(tmp_path / "enc"), "--epochs", "20", "--quiet"]) == 0
    tiny = [
        f"motions={motions}", f"encoder={tmp_path / 'enc'}", f"out={tmp_path / 'run'}", "env.num_envs=2", "horizon=4",
        "networks.actor_hidden=[16]", "networks.critic_hidden=[16]", "networks.disc_hidden=[16]",
        "disc.batch_size=8", "disc.mini_batches=1", "disc.replay_capacity=64", "ppo.num_mini_batches=2", "checkpoint_every=1",
    ]
    tiny = [arg for override in tiny for arg in ("--set", override)]
    assert main(["train", "--preset", "paper", "--max-iterations", "2", "--quiet", *tiny]) == 0
    assert load_checkpoint(tmp_path / "run" / "checkpoint.pt")["config"]["env"]["backend"] == "mjx"
    assert main(["train", "--preset", "paper", "--resume", "--max-iterations", "1", "--quiet", *tiny]) == 0
    state = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert state["iteration"] == 3 and state["samples"] == 3 * 2 * 4
    rows = (tmp_path / "run" / "scalars.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["8", "16", "24"]
