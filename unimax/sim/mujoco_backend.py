"""CPU backend: ``mujoco.batch.Batch`` (MuJoCo >= 4.0) stepping N simulations on a thread pool.

Numbers never go through Python loops over simulations: the batch's fields are bound
once and wrapped as torch tensors without copying (``torch.from_numpy`` of the live
arrays); every read or write is one batched operation (torch over all rows after a
step, numpy for the few rows of a reset, where per-call overhead dominates).

Two facts of ``mujoco.batch`` shape this module:

- derived fields (``xpos``, ``cvel``, ``sensordata``...) are computed during a step
  for the state *before* its last substep. ``step(..., stage=mjSTAGE_VEL)`` computes
  the position and velocity stages at the new state, so what :meth:`state` reports
  all belongs to one instant. A ``persistent`` batch (one ``MjData`` per simulation,
  ~240 KB each for the warrior) starts its next step from those stages instead of
  recomputing them, so the final stage costs nothing: about 5% less physics time per
  control step at 1024 environments on 2 threads (``benchmarks/sim_throughput.py
  --persistent 0/1``), which is why it is the default. Writing a simulation's state
  rows between calls is still safe: its next step equals plain stepping bit for bit
  (tested through resets, partial writes and blow-ups).
- ``cvel`` is a spatial velocity [angular; linear] expressed at the subtree centre of
  mass of the body's kinematic tree (``subtree_com[body_rootid]``) with world axes.
  The linear velocity of a body's origin is ``v + w x (xpos - subtree_com[root])``.
  (``mj_objectVelocity(mjOBJ_BODY)`` reports it at the body's CoM ``xipos``;
  ``mjOBJ_XBODY`` at the origin, which is what this backend returns.)

With a :class:`~unimax.sim.pillar.Pillar`, the character's coordinates are the prefix
``qpos[:nq_char]`` / ``qvel[:nv_char]`` and the pillar's free joint the rest; its reported state
is read from those coordinates (position, xyzw rotation, world velocities at its center), and
``target_contact`` from the per-body pillar contact sensors (:mod:`unimax.sim.model`).
"""

from __future__ import annotations

import warnings

import mujoco
import mujoco.batch
import numpy as np
import torch

from unimax.character.character import Character
from unimax import rotations as rot
from unimax.sim.backend import DEFAULT_SIM_HZ, SIM_STATE_FIELDS, SimFrame, Tensor, check_env_ids, check_sim_state
from unimax.sim.model import PILLAR_SENSOR_PREFIX, JointLimits, build_sim_model, contact_sensor_columns, ground_sensor_columns
from unimax.sim.pillar import Pillar

_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
_STAGE_NONE = int(mujoco.mjtStage.mjSTAGE_NONE)


def _f64(x) -> np.ndarray:
    """A float64 numpy array of a tensor or array (no copy when it already is one)."""
    if isinstance(x, torch.Tensor):
        x = x.detach().to("cpu").numpy()
    return np.asarray(x, dtype=np.float64)


def _sorted_rows(ids: Tensor, rows: list[Tensor | None]) -> tuple[Tensor, list[Tensor | None]]:
    """``ids`` sorted and checked unique (``mujoco.batch`` takes sorted, unique ids), the given rows permuted alike."""
    if ids.numel() < 2 or bool((ids[1:] > ids[:-1]).all()):
        return ids, rows
    ids, order = ids.sort()
    if bool((ids[1:] == ids[:-1]).any()):
        raise ValueError("env_ids must be unique")
    return ids, [None if x is None else torch.as_tensor(x)[order.to(torch.as_tensor(x).device)] for x in rows]


def _torch_view(array: np.ndarray) -> Tensor:
    """Zero-copy torch view of a bound batch field (output fields are read-only numpy arrays)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "non-writable array": we only read output fields
        return torch.from_numpy(array)


class MujocoBatchSim:
    """:class:`~unimax.sim.backend.BatchedSim` on ``mujoco.batch``.

    Args:
        character: the character to simulate.
        num_envs: number of simulations.
        threads: worker threads of the batch (0: all CPUs).
        sim_hz: physics frequency (the model's timestep is set to ``1/sim_hz``).
        fallback_qpos: the state (zero velocity) a failed simulation is reset to;
            default: ``character.standing_qpos()``.
        state_limit: a simulation whose |qpos| or |qvel| exceeds this is counted as
            blown up (MuJoCo's own check uses 1e10).
        persistent: one ``MjData`` per simulation, so that a step reuses the stages the
            previous call computed (faster; ~240 KB per warrior simulation), instead of
            one per thread (~8 KB per simulation).
        pillar: a free-jointed pillar per simulation (the strike task's), parked until
            :meth:`set_target` places it; a failed simulation's pillar is parked again.
    """

    def __init__(
        self,
        character: Character,
        num_envs: int,
        threads: int = 0,
        sim_hz: float = DEFAULT_SIM_HZ,
        fallback_qpos: np.ndarray | None = None,
        state_limit: float = 1e4,
        persistent: bool = True,
        pillar: Pillar | None = None,
        joint_limits: JointLimits = "soft",
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.character = character
        self.num_envs = int(num_envs)
        self.device = torch.device("cpu")
        self.physics_dt = 1.0 / float(sim_hz)
        self.state_limit = float(state_limit)
        self.num_failures = 0
        self.pillar = pillar
        self.model = build_sim_model(character, sim_hz, pillar=pillar, joint_limits=joint_limits)
        self._nq, self._nv = int(character.model.nq), int(character.model.nv)  # the character's coordinates come first
        self.batch = mujoco.batch.Batch(self.model, nsim=self.num_envs, nthread=int(threads), persistent=bool(persistent))
        self.threads = self.batch.nthread

        fallback = character.standing_qpos() if fallback_qpos is None else np.asarray(fallback_qpos, dtype=np.float64)
        if fallback.shape != (self._nq,):
            raise ValueError(f"fallback_qpos must have shape ({self._nq},), got {fallback.shape}")
        self._fallback_qpos = torch.as_tensor(fallback, dtype=torch.float64)

        b = self.batch
        # State fields: writable views of the state rows. Output fields: refreshed after every call.
        self._qpos_np, self._qvel_np = b.bind("qpos"), b.bind("qvel")
        self._ctrl_np, self._xpos_np, self._xquat_np = b.bind("ctrl"), b.bind("xpos"), b.bind("xquat")
        self._cvel_np, self._subtree_com_np, self._sensordata_np = b.bind("cvel"), b.bind("subtree_com"), b.bind("sensordata")
        self._qpos, self._qvel, self._ctrl = _torch_view(self._qpos_np), _torch_view(self._qvel_np), _torch_view(self._ctrl_np)
        self._xpos, self._xquat = _torch_view(self._xpos_np), _torch_view(self._xquat_np)
        self._cvel, self._subtree_com = _torch_view(self._cvel_np), _torch_view(self._subtree_com_np)
        self._sensordata = _torch_view(self._sensordata_np)
        m = self.model
        self._needs_full_reset = bool(m.na or m.nmocap or m.neq or m.nuserdata or m.nplugin or getattr(m, "nhistory", 0))
        self._restart_fields = [b.bind(f) for f in ("time", "qacc_warmstart", "qfrc_applied", "xfrc_applied")]
        self._warmstart_np = b.bind("qacc_warmstart")

        ids = character.body_ids
        if not np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
            raise ValueError(f"{character.name}: character bodies must be contiguous model bodies, got {ids.tolist()}")
        self._bodies = slice(int(ids[0]), int(ids[0]) + len(ids))
        self._tree_root = int(self.model.body_rootid[ids[0]])
        if np.any(self.model.body_rootid[ids] != self._tree_root):
            raise ValueError(f"{character.name}: character bodies must form one kinematic tree")
        cols = ground_sensor_columns(character, self.model)
        self._sensor_cols_np = cols
        self._sensor_cols = slice(int(cols[0]), int(cols[0]) + len(cols)) if np.array_equal(cols, np.arange(cols[0], cols[0] + len(cols))) else torch.as_tensor(cols)

        n, nb, nd = self.num_envs, len(ids), character.num_dofs
        f32 = dict(dtype=torch.float32)
        target: dict[str, Tensor] = {}
        if pillar is not None:
            self._pillar_cols = torch.as_tensor(contact_sensor_columns(character, self.model, PILLAR_SENSOR_PREFIX))
            self._park = torch.tensor([[pillar.park_x, 0.0, pillar.half_height]], dtype=torch.float64), torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=torch.float64)
            target = dict(
                target_pos=torch.zeros(n, 3, **f32), target_rot=torch.zeros(n, 4, **f32), target_vel=torch.zeros(n, 3, **f32),
                target_ang_vel=torch.zeros(n, 3, **f32), target_contact=torch.zeros(n, nb, dtype=torch.bool),
            )
        body_pos, body_rot = torch.zeros(n, nb, 3, **f32), torch.zeros(n, nb, 4, **f32)
        body_ang_vel = torch.zeros(n, nb, 3, **f32)
        self._frame = SimFrame(
            root_pos=body_pos[:, 0],
            root_rot=body_rot[:, 0],
            root_vel=torch.zeros(n, 3, **f32),
            root_ang_vel=body_ang_vel[:, 0],
            dof_pos=torch.zeros(n, nd, **f32),
            dof_vel=torch.zeros(n, nd, **f32),
            body_pos=body_pos,
            body_rot=body_rot,
            body_vel=torch.zeros(n, nb, 3, **f32),
            body_ang_vel=body_ang_vel,
            contact=torch.zeros(n, nb, dtype=torch.bool),
            **target,
        )
        self._frame_np = {name: getattr(self._frame, name).numpy() for name in ("body_pos", "body_rot", "body_vel", "body_ang_vel", "root_vel", "dof_pos", "dof_vel", "contact")}
        self._failed = torch.zeros(n, dtype=torch.bool)
        self._reset_to_fallback(torch.arange(n))

    # ------------------------------------------------------------------ writes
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
        ids = check_env_ids(env_ids, self.num_envs, self.device)
        if ids.numel() == 0:
            return
        ids, (root_pos, root_rot, root_vel, root_ang_vel, dof_pos, dof_vel) = _sorted_rows(ids, [root_pos, root_rot, root_vel, root_ang_vel, dof_pos, dof_vel])
        full = all(x is not None for x in (root_pos, root_rot, root_vel, root_ang_vel, dof_pos, dof_vel))
        ids_np = ids.numpy()
        if full:
            self._restart(ids, ids_np)
        # numpy for the row writes: few rows, where per-operation overhead is what costs
        q = self._qpos_np[ids_np]
        v = self._qvel_np[ids_np]
        if root_pos is not None:
            q[:, 0:3] = _f64(root_pos)
        if root_rot is not None:
            r = _f64(root_rot)
            r = r / np.linalg.norm(r, axis=1, keepdims=True)
            q[:, 3], q[:, 4:7] = r[:, 3], r[:, 0:3]  # xyzw -> MuJoCo's wxyz
        if root_vel is not None:
            v[:, 0:3] = _f64(root_vel)
        if root_ang_vel is not None:
            # MuJoCo's free joint takes the angular velocity in the body frame.
            root_rot_now = torch.from_numpy(np.concatenate([q[:, 4:7], q[:, 3:4]], axis=1))
            v[:, 3:6] = rot.quat_rotate_inverse(root_rot_now, torch.from_numpy(_f64(root_ang_vel))).numpy()
        if dof_pos is not None:
            q[:, 7 : self._nq] = _f64(dof_pos)
        if dof_vel is not None:
            v[:, 6 : self._nv] = _f64(dof_vel)
        self._qpos_np[ids_np] = q
        self._qvel_np[ids_np] = v
        if full:
            self._ctrl_np[ids_np] = q[:, 7 : self._nq]
        self.batch.forward(ids_np, stage=_STAGE_VEL)
        self._refresh_rows(ids_np)

    def set_target(self, env_ids: Tensor | None, pos: Tensor, rotation: Tensor, vel: Tensor | None = None, ang_vel: Tensor | None = None) -> None:
        """Place the pillar of simulations ``env_ids`` (None: all) at ``pos`` (N, 3) with ``rotation`` (N, 4 xyzw),
        moving at world velocities ``vel``/``ang_vel`` (default: at rest); the character is not touched."""
        if self.pillar is None:
            raise ValueError("this simulator has no pillar: build it with make_sim(..., pillar=Pillar())")
        ids = check_env_ids(env_ids, self.num_envs, self.device)
        if ids.numel() == 0:
            return
        ids, (pos, rotation, vel, ang_vel) = _sorted_rows(ids, [pos, rotation, vel, ang_vel])
        ids_np, a, b = ids.numpy(), self._nq, self._nv
        r = _f64(rotation)
        r = r / np.linalg.norm(r, axis=1, keepdims=True)
        q, v = self._qpos_np[ids_np], self._qvel_np[ids_np]
        q[:, a : a + 3] = _f64(pos)
        q[:, a + 3], q[:, a + 4 : a + 7] = r[:, 3], r[:, 0:3]  # xyzw -> MuJoCo's wxyz
        v[:, b : b + 3] = 0.0 if vel is None else _f64(vel)
        # the free joint takes its angular velocity in the body frame
        v[:, b + 3 : b + 6] = 0.0 if ang_vel is None else rot.quat_rotate_inverse(torch.from_numpy(r), torch.from_numpy(_f64(ang_vel))).numpy()
        self._qpos_np[ids_np], self._qvel_np[ids_np] = q, v
        self._warmstart_np[ids_np, b:] = 0.0  # the pillar's old motion must not seed the solver
        self.batch.forward(ids_np, stage=_STAGE_VEL)
        self._refresh_rows(ids_np)

    def _restart(self, ids: Tensor, ids_np: np.ndarray) -> None:
        """Clear what a new episode must not inherit: solver warm start, time, applied forces.

        Direct writes to the bound state rows; ``Batch.reset`` does the same for every
        state component but costs a thread-pool dispatch, so it is used only for models
        with activations, mocap bodies, equalities, plugins or user data.
        """
        if self._needs_full_reset:
            self.batch.reset(ids_np, stage=_STAGE_NONE)
            return
        for field in self._restart_fields:
            field[ids_np] = 0.0

    def set_pd_targets(self, targets: Tensor) -> None:
        if targets.shape != self._ctrl.shape:
            raise ValueError(f"PD targets must have shape {tuple(self._ctrl.shape)}, got {tuple(targets.shape)}")
        self._ctrl.copy_(targets)

    # ------------------------------------------------------------------ step
    def step(self, substeps: int) -> Tensor:
        failed_ids: np.ndarray | None = None
        try:
            self.batch.step(nstep=int(substeps), stage=_STAGE_VEL)
        except mujoco.batch.SimulationError as err:  # those simulations kept their previous state
            failed_ids = np.asarray(err.ids, dtype=np.int64)
        # max() propagates NaN, and "not <=" is True for NaN: one pass catches non-finite and huge.
        ok = (np.abs(self._qpos_np).max(axis=1) <= self.state_limit) & (np.abs(self._qvel_np).max(axis=1) <= self.state_limit)
        if failed_ids is not None:
            ok[failed_ids] = False
        self._failed = torch.from_numpy(~ok)
        self._refresh()
        if not ok.all():
            bad = torch.from_numpy(np.flatnonzero(~ok))
            self.num_failures += int(bad.numel())
            self._reset_to_fallback(bad)
        return self._failed

    def _reset_to_fallback(self, ids: Tensor) -> None:
        q = self._fallback_qpos.expand(ids.numel(), -1)
        zeros_root = torch.zeros(ids.numel(), 3, dtype=torch.float64)
        self.set_state(
            ids,
            root_pos=q[:, 0:3],
            root_rot=rot.wxyz_to_xyzw(q[:, 3:7]),
            root_vel=zeros_root,
            root_ang_vel=zeros_root,
            dof_pos=q[:, 7:],
            dof_vel=torch.zeros(ids.numel(), self.character.num_dofs, dtype=torch.float64),
        )
        if self.pillar is not None:
            pos, upright = self._park
            self.set_target(ids, pos.expand(ids.numel(), 3), upright.expand(ids.numel(), 4))

    # ------------------------------------------------------------------ reads
    def _refresh(self) -> None:
        """Convert the bound float64 fields to the float32 frame (all rows)."""
        f, bs = self._frame, self._bodies
        f.body_pos.copy_(self._xpos[:, bs])
        f.body_rot[..., 0:3].copy_(self._xquat[:, bs, 1:4])
        f.body_rot[..., 3].copy_(self._xquat[:, bs, 0])
        f.body_ang_vel.copy_(self._cvel[:, bs, 0:3])
        f.body_vel.copy_(self._cvel[:, bs, 3:6])
        com = self._subtree_com[:, self._tree_root].to(torch.float32)
        f.body_vel.add_(torch.linalg.cross(f.body_ang_vel, f.body_pos - com.unsqueeze(1), dim=-1))
        f.root_vel.copy_(self._qvel[:, 0:3])
        f.dof_pos.copy_(self._qpos[:, 7 : self._nq])
        f.dof_vel.copy_(self._qvel[:, 6 : self._nv])
        torch.gt(self._sensordata[:, self._sensor_cols], 0.0, out=f.contact)
        if self.pillar is not None:
            self._refresh_target(slice(None))

    def _refresh_rows(self, ids: np.ndarray) -> None:
        """:meth:`_refresh` for a few rows, in numpy."""
        fn, bs = self._frame_np, self._bodies
        xpos = self._xpos_np[ids, bs]
        xquat = self._xquat_np[ids, bs]
        cvel = self._cvel_np[ids, bs]
        com = self._subtree_com_np[ids, self._tree_root]
        fn["body_pos"][ids] = xpos
        fn["body_rot"][ids] = np.concatenate([xquat[..., 1:4], xquat[..., 0:1]], axis=-1)
        fn["body_ang_vel"][ids] = cvel[..., 0:3]
        fn["body_vel"][ids] = cvel[..., 3:6] + np.cross(cvel[..., 0:3], xpos - com[:, None])
        fn["root_vel"][ids] = self._qvel_np[ids, 0:3]
        fn["dof_pos"][ids] = self._qpos_np[ids, 7 : self._nq]
        fn["dof_vel"][ids] = self._qvel_np[ids, 6 : self._nv]
        fn["contact"][ids] = self._sensordata_np[ids][:, self._sensor_cols_np] > 0.0
        if self.pillar is not None:
            self._refresh_target(torch.from_numpy(ids))

    def _refresh_target(self, rows: Tensor | slice) -> None:
        """The pillar's frame fields of ``rows``, from its free joint's coordinates and its contact sensors."""
        f, a, b = self._frame, self._nq, self._nv
        q, v = self._qpos[rows, a : a + 7], self._qvel[rows, b : b + 6]
        r = torch.cat([q[:, 4:7], q[:, 3:4]], dim=-1)  # wxyz -> xyzw
        f.target_pos[rows] = q[:, 0:3].to(torch.float32)
        f.target_rot[rows] = r.to(torch.float32)
        f.target_vel[rows] = v[:, 0:3].to(torch.float32)
        f.target_ang_vel[rows] = rot.quat_rotate(r, v[:, 3:6]).to(torch.float32)
        f.target_contact[rows] = self._sensordata[rows][:, self._pillar_cols] > 0.0

    def state(self) -> SimFrame:
        return self._frame

    @property
    def failed(self) -> Tensor:
        """(N,) bool: simulations reset to the fallback state in the last step."""
        return self._failed

    @property
    def qpos(self) -> Tensor:
        """Live float64 view of every simulation's qpos (read-only by convention)."""
        return self._qpos

    @property
    def qvel(self) -> Tensor:
        return self._qvel

    def state_dict(self) -> dict[str, Tensor | int]:
        state: dict[str, Tensor | int] = {f: torch.from_numpy(self.batch.bind(f).copy()) for f in SIM_STATE_FIELDS}
        state["num_failures"] = int(self.num_failures)
        return state

    def load_state_dict(self, state: dict[str, Tensor | int]) -> None:
        check_sim_state(state, {f: tuple(self.batch.bind(f).shape) for f in SIM_STATE_FIELDS})
        for f in SIM_STATE_FIELDS:
            self.batch.bind(f)[...] = torch.as_tensor(state[f]).numpy()
        self.batch.forward(np.arange(self.num_envs), stage=_STAGE_VEL)
        self._refresh()
        self.num_failures = int(state["num_failures"])

    def close(self) -> None:
        """Nothing to release explicitly; the batch frees its memory when garbage-collected."""
