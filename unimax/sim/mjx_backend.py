"""GPU backend: MJX (MuJoCo in JAX), N simulations as one vmapped, jitted program.

States stay on the accelerator: torch tensors go in and come out through DLPack
(zero-copy; no host round trip on a GPU). One control step is a single compiled call
(``substeps`` x ``mjx.step``, a blow-up check with in-place fallback resets, then the
position/velocity stages and collision at the new state), so what :meth:`state`
reports belongs to one instant, as with the mujoco backend.

Optional dependency: ``pip install unimax[gpu]`` (``jax`` + ``mujoco-mjx``);
``impl="warp"`` additionally needs ``warp-lang``. MJX implements fewer collision pairs
than MuJoCo; the built-in characters collide with the floor plane only, which MJX
supports. On a CPU, MJX is slow (minutes to compile, ~ms per step for one
simulation); it is meant for GPUs.

By default (``match_mujoco``) two fixes from :mod:`unimax.sim.mjx_parity` make MJX compute
MuJoCo's box-plane contacts and saturated-servo damping; without them the two backends
part by 0.1-0.5 m within 30 control steps on the ground.

Ground contact per body is read from MJX's contact list at the new state (a contact
with penetration between one of the body's geoms and a world geom), the same event
the mujoco backend's contact sensors count.
"""

from __future__ import annotations

import numpy as np
import torch

from unimax.character.character import Character
from unimax import rotations as rot
from unimax.sim.backend import DEFAULT_SIM_HZ, SIM_STATE_FIELDS, SimFrame, Tensor, check_env_ids, check_sim_state
from unimax.sim.model import JointLimits, build_sim_model
from unimax.sim.pillar import Pillar


def _import_mjx():
    try:
        import jax
        import jax.numpy as jnp
        from mujoco import mjx
    except ImportError as err:  # pragma: no cover - exercised only without the extra
        raise ImportError("the mjx backend needs JAX and MJX: pip install 'unimax[gpu]' (jax, mujoco-mjx)") from err
    return jax, jnp, mjx


class MjxSim:
    """:class:`~unimax.sim.backend.BatchedSim` on MJX.

    Args:
        character: the character to simulate.
        num_envs: number of simulations.
        sim_hz: physics frequency.
        impl: MJX implementation, "jax" or "warp".
        fallback_qpos: state (zero velocity) a failed simulation is reset to;
            default: ``character.standing_qpos()``.
        state_limit: |qpos| or |qvel| beyond this counts as a blow-up.
        match_mujoco: with ``impl="jax"``, install :mod:`unimax.sim.mjx_parity` (process-wide)
            so MJX computes MuJoCo's contacts and servo damping; False: stock MJX.
        pillar: refused with :attr:`PILLAR_MISSING` (what a pillar would need here).
    """

    #: why a pillar (the strike task's) is refused: what this backend would need for one
    PILLAR_MISSING = (
        "the mjx backend has no pillar (the strike task's) yet. It needs: (1) MJX collisions of the pillar's box with every "
        "character geom, and MJX implements no box-cylinder pair (the warrior's shield is a cylinder: mjx.put_model raises "
        "NotImplementedError), so the shield would need another shape or to be kept off the pillar; (2) in this backend, the "
        "pillar's coordinates after the character's in set_state/extract, a set_target placing it, and the SimFrame target_* "
        "fields with a per-body pillar contact mask read from MJX's contact list. Use env.backend=mujoco for strike"
    )

    def __init__(
        self,
        character: Character,
        num_envs: int,
        sim_hz: float = DEFAULT_SIM_HZ,
        impl: str = "jax",
        fallback_qpos: np.ndarray | None = None,
        state_limit: float = 1e4,
        match_mujoco: bool = True,
        pillar: Pillar | None = None,
        joint_limits: JointLimits = "soft",
    ) -> None:
        if pillar is not None:
            raise NotImplementedError(self.PILLAR_MISSING)
        jax, jnp, mjx = _import_mjx()
        if impl not in ("jax", "warp"):
            raise ValueError(f"impl must be 'jax' or 'warp', got {impl!r}")
        if impl == "warp":
            try:
                import warp  # noqa: F401
            except ImportError as err:
                raise ImportError("impl='warp' needs warp-lang (pip install warp-lang)") from err
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        from unimax.sim import mjx_parity

        if impl == "jax" and match_mujoco:
            mjx_parity.install()  # before anything below traces mjx.step
        elif mjx_parity.installed():
            raise RuntimeError("stock MJX was asked for (match_mujoco=False), but this process already installed unimax.sim.mjx_parity")
        self._jax, self._jnp = jax, jnp
        self.character = character
        self.num_envs = int(num_envs)
        self.physics_dt = 1.0 / float(sim_hz)
        self.impl = impl
        self.model = build_sim_model(character, sim_hz, ground_sensors=False, joint_limits=joint_limits)
        self._mx = mjx.put_model(self.model, impl=impl)
        jdev = jax.devices()[0]
        self.device = torch.device("cuda", jdev.id) if jdev.platform == "gpu" else torch.device("cpu")

        fallback = character.standing_qpos() if fallback_qpos is None else np.asarray(fallback_qpos, dtype=np.float64)
        if fallback.shape != (self.model.nq,):
            raise ValueError(f"fallback_qpos must have shape ({self.model.nq},), got {fallback.shape}")
        d0 = mjx.make_data(self._mx)
        template = d0.replace(qpos=jnp.asarray(fallback, dtype=d0.qpos.dtype), ctrl=jnp.asarray(fallback[7:], dtype=d0.ctrl.dtype))
        n = self.num_envs
        self._jax_device = jdev
        # Strong types, a real batch axis and committed to the device: later calls (DLPack
        # imports and jit outputs are committed arrays) then hit the first call's compilation.
        data = jax.tree_util.tree_map(lambda x: jnp.array(jnp.broadcast_to(x, (n,) + x.shape), dtype=x.dtype), template)
        data = jax.device_put(data, jdev)

        body_ids = jnp.asarray(character.body_ids)
        tree_root = int(self.model.body_rootid[character.body_ids[0]])
        geom_body = jnp.asarray(self.model.geom_bodyid)
        limit = float(state_limit)
        mx = self._mx

        def rows(mask, x):
            return mask.reshape((-1,) + (1,) * (x.ndim - 1))

        def derive(d):
            d = mjx.kinematics(mx, d)
            d = mjx.com_pos(mx, d)
            d = mjx.com_vel(mx, d)
            return mjx.collision(mx, d)

        def ground_contact(d):
            con = d._impl.contact
            gb = geom_body[con.geom]  # (N, ncon, 2)
            active = con.dist < 0.0
            hit0 = (gb[..., 0:1] == body_ids) & (gb[..., 1:2] == 0)
            hit1 = (gb[..., 1:2] == body_ids) & (gb[..., 0:1] == 0)
            return ((hit0 | hit1) & active[..., None]).any(axis=1)

        def extract(d):
            f32 = jnp.float32
            xpos, xquat, cvel = d.xpos[:, body_ids], d.xquat[:, body_ids], d.cvel[:, body_ids]
            com = d.subtree_com[:, tree_root]
            lin = cvel[..., 3:6] + jnp.cross(cvel[..., 0:3], xpos - com[:, None])
            body_rot = jnp.concatenate([xquat[..., 1:4], xquat[..., 0:1]], axis=-1)
            return (
                xpos.astype(f32),
                body_rot.astype(f32),
                lin.astype(f32),
                cvel[..., 0:3].astype(f32),
                d.qvel[:, 0:3].astype(f32),
                d.qpos[:, 7:].astype(f32),
                d.qvel[:, 6:].astype(f32),
                ground_contact(d).astype(jnp.uint8),
            )

        def restart(d, mask):
            return jax.tree_util.tree_map(lambda x, t: jnp.where(rows(mask, x), t, x), d, template)

        vstep = jax.vmap(lambda d: mjx.step(mx, d))
        vderive = jax.vmap(derive)

        def control_step(d, ctrl, substeps):
            d = d.replace(ctrl=ctrl.astype(d.ctrl.dtype))
            d = jax.lax.fori_loop(0, substeps, lambda i, x: vstep(x), d)
            ok = jnp.all(jnp.abs(d.qpos) <= limit, axis=1) & jnp.all(jnp.abs(d.qvel) <= limit, axis=1)
            d = restart(d, ~ok)
            d = vderive(d)
            return d, extract(d), (~ok).astype(jnp.uint8)

        def set_rows(d, mask, full, qpos, qvel, ctrl):
            d = restart(d, mask & full)
            d = d.replace(
                qpos=jnp.where(mask[:, None], qpos.astype(d.qpos.dtype), d.qpos),
                qvel=jnp.where(mask[:, None], qvel.astype(d.qvel.dtype), d.qvel),
                ctrl=jnp.where((mask & full)[:, None], ctrl.astype(d.ctrl.dtype), d.ctrl),
            )
            d = vderive(d)
            return d, extract(d)

        def load_state(d, qpos, qvel, ctrl, warmstart, time):
            d = d.replace(
                qpos=qpos.astype(d.qpos.dtype), qvel=qvel.astype(d.qvel.dtype), ctrl=ctrl.astype(d.ctrl.dtype),
                qacc_warmstart=warmstart.astype(d.qacc_warmstart.dtype), time=time.astype(d.time.dtype),
            )
            d = vderive(d)
            return d, extract(d)

        self._control_step = jax.jit(control_step, static_argnums=2)
        self._set_rows = jax.jit(set_rows)
        self._load_state = jax.jit(load_state)
        self._data, frame = self._set_rows(
            data, self._put(jnp.ones(n, dtype=bool)), self._put(jnp.asarray(True)), data.qpos, data.qvel, data.ctrl
        )
        self._ctrl = data.ctrl
        self._failures = torch.zeros((), dtype=torch.long, device=self.device)  # on the device: no sync per step
        self._failed = torch.zeros(n, dtype=torch.bool, device=self.device)
        self._frame = self._wrap(frame)

    # ------------------------------------------------------------------ exchange
    def _put(self, x):
        return self._jax.device_put(x, self._jax_device)

    def _to_jax(self, t: Tensor):
        return self._jax.dlpack.from_dlpack(t.to(self.device).contiguous())

    @staticmethod
    def _to_torch(x) -> Tensor:
        return torch.from_dlpack(x)

    def _wrap(self, arrays) -> SimFrame:
        body_pos, body_rot, body_vel, body_ang_vel, root_vel, dof_pos, dof_vel, contact = (self._to_torch(a) for a in arrays)
        return SimFrame(
            root_pos=body_pos[:, 0],
            root_rot=body_rot[:, 0],
            root_vel=root_vel,
            root_ang_vel=body_ang_vel[:, 0],
            dof_pos=dof_pos,
            dof_vel=dof_vel,
            body_pos=body_pos,
            body_rot=body_rot,
            body_vel=body_vel,
            body_ang_vel=body_ang_vel,
            contact=contact.bool(),
        )

    # ------------------------------------------------------------------ protocol
    @property
    def num_failures(self) -> int:
        return int(self._failures)

    @property
    def qpos(self) -> Tensor:
        """Every simulation's qpos (a zero-copy view of the JAX array; read-only)."""
        return self._to_torch(self._data.qpos)

    @property
    def qvel(self) -> Tensor:
        return self._to_torch(self._data.qvel)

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
        full = all(x is not None for x in (root_pos, root_rot, root_vel, root_ang_vel, dof_pos, dof_vel))
        qpos = self.qpos.clone()
        qvel = self.qvel.clone()
        dt = qpos.dtype
        cast = lambda x: torch.as_tensor(x).to(device=self.device, dtype=dt)  # noqa: E731
        q, v = qpos[ids], qvel[ids]
        if root_pos is not None:
            q[:, 0:3] = cast(root_pos)
        if root_rot is not None:
            q[:, 3:7] = rot.xyzw_to_wxyz(rot.quat_normalize(cast(root_rot)))
        if root_vel is not None:
            v[:, 0:3] = cast(root_vel)
        if root_ang_vel is not None:
            v[:, 3:6] = rot.quat_rotate_inverse(rot.wxyz_to_xyzw(q[:, 3:7]), cast(root_ang_vel))  # body frame
        if dof_pos is not None:
            q[:, 7:] = cast(dof_pos)
        if dof_vel is not None:
            v[:, 6:] = cast(dof_vel)
        qpos[ids], qvel[ids] = q, v
        mask = torch.zeros(self.num_envs, dtype=torch.uint8, device=self.device)
        mask[ids] = 1
        jnp = self._jnp
        self._data, frame = self._set_rows(
            self._data,
            self._to_jax(mask).astype(bool),
            self._put(jnp.asarray(full)),
            self._to_jax(qpos),
            self._to_jax(qvel),
            self._to_jax(qpos[:, 7:].contiguous()),
        )
        self._frame = self._wrap(frame)

    def set_pd_targets(self, targets: Tensor) -> None:
        if tuple(targets.shape) != (self.num_envs, self.character.num_dofs):
            raise ValueError(f"PD targets must have shape ({self.num_envs}, {self.character.num_dofs}), got {tuple(targets.shape)}")
        # a private copy: DLPack aliases memory, and the caller may reuse its tensor before the step
        self._ctrl = self._to_jax(targets.to(device=self.device, dtype=torch.float32, copy=True))

    def step(self, substeps: int) -> Tensor:
        self._data, frame, failed = self._control_step(self._data, self._ctrl, int(substeps))
        self._frame = self._wrap(frame)
        failed_t = self._to_torch(failed).bool()
        self._failures += failed_t.sum()
        self._failed = failed_t
        return failed_t

    @property
    def failed(self) -> Tensor:
        """(N,) bool: simulations reset to the fallback state in the last step."""
        return self._failed

    def state(self) -> SimFrame:
        return self._frame

    def state_dict(self) -> dict[str, Tensor | int]:
        """The physics state as CPU tensors; ``ctrl`` is the PD target the next step applies."""
        d = self._data
        arrays = {"qpos": d.qpos, "qvel": d.qvel, "ctrl": self._ctrl, "qacc_warmstart": d.qacc_warmstart, "time": d.time}
        state: dict[str, Tensor | int] = {f: self._to_torch(arrays[f]).to("cpu", copy=True) for f in SIM_STATE_FIELDS}
        state["num_failures"] = self.num_failures
        return state

    def load_state_dict(self, state: dict[str, Tensor | int]) -> None:
        d = self._data
        check_sim_state(state, {"qpos": tuple(d.qpos.shape), "qvel": tuple(d.qvel.shape), "ctrl": tuple(d.ctrl.shape), "qacc_warmstart": tuple(d.qacc_warmstart.shape), "time": tuple(d.time.shape)})
        jax_of = lambda f: self._to_jax(torch.as_tensor(state[f]).to(self.device).contiguous())  # noqa: E731
        self._data, frame = self._load_state(d, *(jax_of(f) for f in SIM_STATE_FIELDS))
        self._ctrl = jax_of("ctrl").astype(self._jnp.float32)
        self._frame = self._wrap(frame)
        self._failures = torch.tensor(int(state["num_failures"]), dtype=torch.long, device=self.device)

    def close(self) -> None:
        self._data = None
