"""The one small protocol every batched physics backend implements.

An environment talks to physics only through :class:`BatchedSim`: set full (or
partial) states of some simulations, set PD targets, advance substeps, read the
current state of all simulations as batched torch tensors. Backends differ in
where the numbers live (``mujoco.batch`` rows on the CPU, MJX arrays on a GPU), not
in what they mean:

- rotations are quaternions **xyzw** (poselib order, like :mod:`unimax.motion`);
- every velocity is in the **world frame**; a body's linear velocity is that of its
  frame origin (``xpos``), the point whose positions are reported, so it equals the
  time derivative of ``body_pos`` (what MotionLib's finite differences give);
- ``contact[i, b]`` is True when body ``b`` of simulation ``i`` touches the ground
  (a geom of the world body) in the state that is reported.

A simulator built with a :class:`~unimax.sim.pillar.Pillar` (``make_sim(..., pillar=)``, the
strike task's; mujoco backend) also reports the pillar's state in the ``target_*`` fields
(None otherwise), ``target_contact[i, b]`` True when body ``b`` touches it, and places it with
``set_target(env_ids, pos, rotation, vel=None, ang_vel=None)``; ``set_state`` writes the character's
coordinates only, and ``state_dict`` holds the pillar's (they are part of ``qpos``/``qvel``).

:class:`SimFrame` has the field names of
:class:`~unimax.motion.motion_lib.MotionState`, so the same observation code reads a
simulated frame and a reference frame.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Protocol, runtime_checkable

import torch

from unimax.character.character import Character

Tensor = torch.Tensor

# Physics steps per second. ASE/CALM simulate at 120 Hz with PhysX's implicit PD drives; our PD
# servos are integrated explicitly, blow up under random targets at 120 Hz and not at 150 Hz, and
# a controller learns much faster at 150 (docs/EXPERIMENTS.md, "150 Hz physics").
DEFAULT_SIM_HZ = 150.0


@dataclass
class SimFrame:
    """Current state of every simulation (float32; backend-owned buffers, valid until the next call)."""

    root_pos: Tensor  # (N, 3)
    root_rot: Tensor  # (N, 4) xyzw
    root_vel: Tensor  # (N, 3) world
    root_ang_vel: Tensor  # (N, 3) world
    dof_pos: Tensor  # (N, D)
    dof_vel: Tensor  # (N, D)
    body_pos: Tensor  # (N, B, 3)
    body_rot: Tensor  # (N, B, 4) xyzw
    body_vel: Tensor  # (N, B, 3) world, at the body origin
    body_ang_vel: Tensor  # (N, B, 3) world
    contact: Tensor  # (N, B) bool: body touches the ground
    # the pillar's state, for a simulator with one (None otherwise)
    target_pos: Tensor | None = None  # (N, 3) its center
    target_rot: Tensor | None = None  # (N, 4) xyzw
    target_vel: Tensor | None = None  # (N, 3) world, at its center
    target_ang_vel: Tensor | None = None  # (N, 3) world
    target_contact: Tensor | None = None  # (N, B) bool: body touches the pillar

    def index(self, idx: Tensor | slice) -> "SimFrame":
        """Rows ``idx`` of every field (a copy for index tensors)."""
        return SimFrame(**{f.name: _rows(getattr(self, f.name), idx) for f in fields(self)})

    def clone(self) -> "SimFrame":
        return SimFrame(**{f.name: _rows(getattr(self, f.name), slice(None), copy=True) for f in fields(self)})


def _rows(x: Tensor | None, idx: Tensor | slice, copy: bool = False) -> Tensor | None:
    """Rows ``idx`` of a frame field; an absent (None) field stays absent."""
    if x is None:
        return None
    return x[idx].clone() if copy else x[idx]


@runtime_checkable
class BatchedSim(Protocol):
    """N simulations of one character, stepped together.

    Failures never raise: a simulation whose step raises or whose state becomes
    non-finite (or absurdly large) is put back to the fallback state; ``step`` returns
    which ones, and ``num_failures`` counts them.
    """

    character: Character
    num_envs: int
    physics_dt: float
    device: torch.device
    num_failures: int

    def set_state(
        self,
        env_ids: Tensor | None,
        root_pos: Tensor | None = None,
        root_rot: Tensor | None = None,
        root_vel: Tensor | None = None,
        root_ang_vel: Tensor | None = None,
        dof_pos: Tensor | None = None,
        dof_vel: Tensor | None = None,
    ) -> None:
        """Write states of simulations ``env_ids`` (None: all); world-frame velocities, xyzw rotation.

        With all six fields, the simulations restart (solver warm start, time and
        applied forces cleared) and their PD targets are set to ``dof_pos``. A field
        left None keeps its current value (for pinning a root, say).
        """
        ...

    def set_pd_targets(self, targets: Tensor) -> None:
        """PD targets (N, D) for the actuated DoFs, held until changed."""
        ...

    def step(self, substeps: int) -> Tensor:
        """Advance every simulation ``substeps`` physics steps; return the (N,) bool mask of failed ones."""
        ...

    def state(self) -> SimFrame:
        """The current state of all simulations."""
        ...

    def state_dict(self) -> dict[str, Tensor | int]:
        """Everything the next step depends on, as CPU tensors (:data:`SIM_STATE_FIELDS`) plus ``num_failures``,
        so that a checkpoint restores the physics exactly, on the same or another backend."""
        ...

    def load_state_dict(self, state: dict[str, Tensor | int]) -> None:
        """Restore :meth:`state_dict`; the derived quantities (body poses, contacts) are recomputed."""
        ...

    def close(self) -> None:
        ...


#: The physics state a simulation continues from: positions, velocities, PD targets, the
#: solver's warm start (it changes the next step's result) and time.
SIM_STATE_FIELDS: tuple[str, ...] = ("qpos", "qvel", "ctrl", "qacc_warmstart", "time")


def check_sim_state(state: dict, expected: dict[str, tuple[int, ...]]) -> None:
    """Refuse a simulator state of another shape (another character or number of environments), naming the field."""
    missing = [f for f in (*SIM_STATE_FIELDS, "num_failures") if f not in state]
    if missing:
        raise ValueError(f"simulator state lacks {missing}")
    for f, shape in expected.items():
        got = tuple(torch.as_tensor(state[f]).shape)
        if got != shape:
            raise ValueError(f"simulator state field '{f}' has shape {got}, this simulator has {shape}")


def check_env_ids(env_ids: Tensor | None, num_envs: int, device: torch.device) -> Tensor:
    """Normalize ``env_ids`` to a long tensor on ``device`` and check its range."""
    if env_ids is None:
        return torch.arange(num_envs, device=device)
    ids = torch.as_tensor(env_ids, device=device).long().reshape(-1)
    if ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= num_envs):
        raise IndexError(f"env_ids must lie in [0, {num_envs}), got min {int(ids.min())}, max {int(ids.max())}")
    return ids
