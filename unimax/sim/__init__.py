"""Batched physics behind one protocol (:class:`~unimax.sim.backend.BatchedSim`).

Backends: ``mujoco`` (CPU, ``mujoco.batch`` on threads) and ``mjx`` (JAX; GPU for
real work, optional dependency ``unimax[gpu]``).
"""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np

from unimax.character.character import Character
from unimax.sim.backend import DEFAULT_SIM_HZ, BatchedSim, SimFrame
from unimax.sim.model import JointLimits
from unimax.sim.pillar import Pillar

Backend = Literal["mujoco", "mjx"]
BACKENDS: tuple[str, ...] = get_args(Backend)


def make_sim(
    backend: Backend,
    character: Character,
    num_envs: int,
    threads: int = 0,
    sim_hz: float = DEFAULT_SIM_HZ,
    fallback_qpos: np.ndarray | None = None,
    state_limit: float = 1e4,
    mjx_impl: str = "jax",
    mjx_match_mujoco: bool = True,
    persistent: bool = True,
    pillar: Pillar | None = None,
    joint_limits: JointLimits = "soft",
) -> BatchedSim:
    """Create ``num_envs`` simulations of ``character`` on ``backend`` (``persistent``: mujoco only), each with
    ``pillar`` beside it when given (mujoco only: the mjx backend refuses it, saying what it lacks)."""
    if backend == "mujoco":
        from unimax.sim.mujoco_backend import MujocoBatchSim

        return MujocoBatchSim(
            character, num_envs, threads=threads, sim_hz=sim_hz, fallback_qpos=fallback_qpos, state_limit=state_limit, persistent=persistent, pillar=pillar,
            joint_limits=joint_limits,
        )
    if backend == "mjx":
        from unimax.sim.mjx_backend import MjxSim

        return MjxSim(
            character, num_envs, sim_hz=sim_hz, impl=mjx_impl, fallback_qpos=fallback_qpos, state_limit=state_limit, match_mujoco=mjx_match_mujoco, pillar=pillar,
            joint_limits=joint_limits,
        )
    raise ValueError(f"unknown simulation backend {backend!r}; expected one of {list(BACKENDS)}")


__all__ = ["BACKENDS", "Backend", "BatchedSim", "Pillar", "SimFrame", "make_sim"]
