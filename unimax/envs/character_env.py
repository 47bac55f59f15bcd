"""The vectorized character environment: PD control, observations, resets, terminations.

All state is batched torch tensors; no Python loop runs over environments. One
``step`` maps actions in [-1, 1] to PD targets (ASE's offset/scale rule), advances the
physics ``sim_hz / control_hz`` substeps, computes the policy observation and the
discriminator frame from the simulated state with the same functions that compute
them from MotionLib reference states, decides terminations, and resets the finished
environments in the same call (their pre-reset observation is returned as
``info["final_obs"]``).

Episode starts (``init_mode``):

- ``random``: reference state initialization (RSI) at a uniform time of a clip drawn
  with the dataset weights; ``start``: at the clip's first frame;
- ``default``: ``Character.standing_qpos()`` at rest;
- ``hybrid``: RSI with probability ``hybrid_prob``, otherwise the default pose (ASE).

Every environment carries a clip id and a start time (``clip_ids``, ``motion_times`` =
start + elapsed). Default-pose starts also draw a clip (so every episode has a motion to
be conditioned on) and start at time 0; ``from_reference`` tells them apart.

The discriminator history of a reset environment is filled as ASE does: for RSI with
the reference frames at ``t - k dt`` (k = 1..H-1, clamped at the clip start) behind the
simulated current frame; for default starts with copies of the current frame.
"""

from __future__ import annotations

import functools
from typing import Any

import torch

from unimax.character import load_character
from unimax.character.character import Character
from unimax.data.sources import resolve_motion_source
from unimax.envs.config import CharacterEnvConfig
from unimax.envs.history import FrameHistory
from unimax.envs.observations import (
    discriminator_observation,
    discriminator_observation_size,
    policy_observation,
    policy_observation_size,
)
from unimax import rotations as rot
from unimax.motion.motion_lib import MotionLib, MotionState
from unimax.sim import BatchedSim, Pillar, SimFrame, make_sim
from unimax.sim.backend import check_env_ids
from unimax.torch_threads import torch_threads

Tensor = torch.Tensor


def make_env_sim(cfg: CharacterEnvConfig, character: Character, pillar: Pillar | None = None) -> BatchedSim:
    """The simulator ``cfg`` describes for ``character`` (a task with a pillar, strike, adds ``pillar``)."""
    return make_sim(
        cfg.backend, character, cfg.num_envs, threads=cfg.threads, sim_hz=cfg.sim_hz, state_limit=cfg.state_limit, mjx_impl=cfg.mjx_impl,
        mjx_match_mujoco=cfg.mjx_match_mujoco, persistent=cfg.persistent_physics, pillar=pillar, joint_limits=cfg.joint_limits,
    )


class CharacterEnv:
    """N environments of one character on a :class:`~unimax.sim.backend.BatchedSim`.

    Args:
        cfg: the configuration.
        motion_lib: reference motions; default: ``cfg.motion_file`` by :func:`~unimax.data.sources.resolve_motion_source`
            ("" = the built-in clips), none for an ``init_mode == "default"`` environment given none.
        character: default: ``load_character(cfg.character)``.
        sim: an existing backend (its ``num_envs`` wins); default: ``make_sim(cfg.backend, ...)``.
    """

    def __init__(
        self,
        cfg: CharacterEnvConfig,
        motion_lib: MotionLib | None = None,
        character: Character | None = None,
        sim: BatchedSim | None = None,
    ) -> None:
        self.cfg = cfg
        self.character = character if character is not None else load_character(cfg.character)
        if motion_lib is None and (cfg.motion_file or cfg.init_mode != "default"):  # default-pose starts need none
            motion_lib = MotionLib.from_path(resolve_motion_source(cfg.motion_file), self.character)
        if motion_lib is not None and motion_lib.character is not self.character and motion_lib.character.name != self.character.name:
            raise ValueError(f"motion_lib is for character {motion_lib.character.name!r}, the environment simulates {self.character.name!r}")
        self.motion_lib = motion_lib
        self.sim = sim if sim is not None else make_env_sim(cfg, self.character)
        if abs(self.sim.physics_dt - 1.0 / cfg.sim_hz) > 1e-12:
            raise ValueError(f"sim physics_dt {self.sim.physics_dt} does not match cfg.sim_hz {cfg.sim_hz}")
        self.num_envs = self.sim.num_envs
        self.device = self.sim.device
        self.substeps = cfg.substeps
        self.dt = 1.0 / cfg.control_hz

        ch, dev = self.character, self.device
        offset, scale = ch.pd_target_offset_scale()
        self._pd_offset = torch.as_tensor(offset, dtype=torch.float32, device=dev)
        self._pd_scale = torch.as_tensor(scale, dtype=torch.float32, device=dev)
        self.num_actions = ch.num_dofs
        self._policy_obs = policy_observation
        self._disc_obs = functools.partial(discriminator_observation, ch)
        self._reference_state = motion_lib.state if motion_lib is not None else None  # the states behind RSI starts
        if cfg.compile_observations:
            self._policy_obs = torch.compile(policy_observation, dynamic=True)
            self._disc_obs = torch.compile(self._disc_obs, dynamic=True)
            if motion_lib is not None:  # interpolation and forward kinematics in one compiled function
                self._reference_state = torch.compile(motion_lib.state, dynamic=True)
        self.obs_size = policy_observation_size(ch)
        self.disc_obs_size = discriminator_observation_size(ch)
        self._key_bodies = torch.as_tensor(ch.key_body_indices, dtype=torch.long, device=dev)
        nonfoot = torch.ones(ch.num_bodies, dtype=torch.bool, device=dev)
        self._feet = torch.as_tensor(ch.contact_body_indices, dtype=torch.long, device=dev)
        nonfoot[self._feet] = False
        self._nonfoot = nonfoot
        standing = torch.as_tensor(ch.standing_qpos(), dtype=torch.float32, device=dev)
        self._default_root_pos = standing[0:3]
        self._default_root_rot = rot.wxyz_to_xyzw(standing[3:7])
        self._default_dof_pos = standing[7:]

        n = self.num_envs
        self.generator = torch.Generator(device="cpu")
        self.generator.manual_seed(cfg.seed)
        self.progress = torch.zeros(n, dtype=torch.long, device=dev)  # control steps since the episode start
        self.clip_ids = torch.full((n,), -1, dtype=torch.long, device=dev)
        self.start_times = torch.zeros(n, dtype=torch.float64, device=dev)
        self.from_reference = torch.zeros(n, dtype=torch.bool, device=dev)
        self.history = FrameHistory(n, cfg.disc_history, self.disc_obs_size, device=dev)
        self._pending_fill: tuple[Tensor, Tensor] | None = None
        self.obs = torch.zeros(n, self.obs_size, dtype=torch.float32, device=dev)
        self.reset()

    # ------------------------------------------------------------------ API
    @property
    def motion_times(self) -> Tensor:
        """(N,) float64: start time in the clip + elapsed time of the episode."""
        return self.start_times + self.progress.to(torch.float64) * self.dt

    @property
    def disc_obs(self) -> Tensor:
        """(N, H, D) discriminator history of the current states, newest frame first (a view)."""
        self._flush_history()
        return self.history.view()

    def seed(self, seed: int) -> None:
        self.generator.manual_seed(int(seed))

    def state_dict(self) -> dict[str, Any]:
        """Everything the environments continue from: physics (any backend), episode labels,
        observations, discriminator histories and the start sampler's generator (CPU tensors)."""
        self._flush_history()
        return {
            "sim": self.sim.state_dict(),
            "env": {f: getattr(self, f).to("cpu", copy=True) for f in _EPISODE_FIELDS},
            "history": self.history.state_dict(),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue exactly where :meth:`state_dict` was taken (same character and number of environments)."""
        state = _upgrade_env_state(state)
        self.sim.load_state_dict(state["sim"])
        for f in _EPISODE_FIELDS:
            value, mine = state["env"][f], getattr(self, f)
            if tuple(value.shape) != tuple(mine.shape):
                raise ValueError(f"environment state field '{f}' has shape {tuple(value.shape)}, this environment has {tuple(mine.shape)}")
            mine.copy_(value)
        self.history.load_state_dict(state["history"])
        self._pending_fill = None
        self.generator.set_state(state["generator"])

    def reset(self) -> Tensor:
        """Start a new episode in every environment; return the observations (N, obs_size)."""
        self.reset_envs(None)
        return self.obs

    def reset_envs(
        self,
        env_ids: Tensor | None,
        clip_ids: Tensor | None = None,
        times: Tensor | None = None,
        default_pose: bool = False,
    ) -> None:
        """Start new episodes in ``env_ids`` (None: all).

        With ``clip_ids`` (and optionally ``times``, else uniform in the clip) the
        episodes start from those reference states, whatever ``init_mode`` says;
        ``default_pose=True`` starts them in the default pose (``clip_ids`` then only
        labels them). Otherwise ``init_mode`` decides. ``self.obs`` is updated.
        """
        with torch_threads(self.cfg.torch_threads):
            self._reset_envs(env_ids, clip_ids, times, default_pose)

    def _reset_envs(self, env_ids: Tensor | None, clip_ids: Tensor | None, times: Tensor | None, default_pose: bool) -> None:
        ids = check_env_ids(env_ids, self.num_envs, self.device)
        n = ids.numel()
        if n == 0:
            return
        ml = self.motion_lib
        if clip_ids is not None:
            if ml is None:
                raise ValueError("reset_envs with clip_ids needs a motion_lib")
            clips = torch.as_tensor(clip_ids, dtype=torch.long).reshape(-1).cpu()
            if clips.numel() != n:
                raise ValueError(f"got {clips.numel()} clip ids for {n} environments")
            if int(clips.min()) < 0 or int(clips.max()) >= ml.num_clips:
                raise IndexError(f"clip ids must lie in [0, {ml.num_clips})")
            if times is None:
                t = ml.sample_times(clips.to(ml.device), generator=self.generator).cpu()
            else:
                t = torch.as_tensor(times, dtype=torch.float64).reshape(-1).cpu()
                if t.numel() != n:
                    raise ValueError(f"got {t.numel()} times for {n} environments")
            ref = torch.full((n,), not default_pose, dtype=torch.bool)
            if default_pose:
                t = torch.zeros_like(t)
        else:
            clips, t, ref = self._sample_starts(n, default_pose)
        self._flush_history()
        ref_rows, past = self._start_episodes(ids, clips, t, ref)
        obs, disc = self._observe([self.sim.state().index(ids)], [past] if past is not None else [])
        self.obs[ids] = obs
        self._queue_history(ids, disc[:n], ref_rows, disc[n:])

    def step(self, actions: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Any]]:
        """Advance one control step (see :meth:`_step`)."""
        with torch_threads(self.cfg.torch_threads):
            return self._step(actions)

    def _step(self, actions: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Any]]:
        """Advance one control step; finished environments are reset before returning.

        Returns ``(obs, reward, terminated, truncated, info)``: ``obs`` (N, obs_size)
        after the resets; ``terminated`` = early termination (a fall) or a simulation
        that failed (and was reset); ``truncated`` = the episode reached
        ``episode_length`` steps. A failure terminates rather than truncates: the backend
        has already put that simulation back into its standing fallback pose, so a
        learner bootstrapping from the terminal observation would value a blow-up like a
        fresh standing start, and be paid for blowing up the simulation instead of falling.
        ``info`` holds the pre-reset values of this step:

        - ``final_obs`` (N, obs_size): observations before the resets;
        - ``disc_obs`` (N, H, D): discriminator histories, newest frame first, ending in
          the states this step reached (a view, valid until the next call that resets
          or steps; copy it to keep it);
        - ``clip_ids``, ``motion_times``, ``from_reference`` (N,): episode labels of this step;
        - ``root_height`` (N,): the root's height in the states this step reached;
        - ``foot_slip`` (N,): of the same states, the mean over the contact bodies (feet) of ground
          contact · squared horizontal speed ((m/s)²): how fast the feet slide on the ground;
        - ``sim_failed`` (N,) bool.
        """
        self._flush_history()
        a = torch.as_tensor(actions, device=self.device, dtype=torch.float32)
        if a.shape != (self.num_envs, self.num_actions):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.num_actions}), got {tuple(a.shape)}")
        self.sim.set_pd_targets(torch.addcmul(self._pd_offset, self._pd_scale, a.clamp(-1.0, 1.0)))
        failed = self.sim.step(self.substeps)
        self.progress += 1
        frame = self.sim.state()
        terminated = self._compute_terminated(frame) | failed
        truncated = (self.progress >= self.cfg.episode_length) & ~terminated
        reward = self.compute_reward(frame, a)
        info: dict[str, Any] = {
            "clip_ids": self.clip_ids.clone(),
            "motion_times": self.motion_times,
            "from_reference": self.from_reference.clone(),
            "root_height": frame.root_pos[:, 2].clone(),
            "foot_slip": foot_slip(frame, self._feet),
            "sim_failed": failed,
        }
        done_ids = (terminated | truncated).nonzero().squeeze(1)
        n_done = done_ids.numel()
        if n_done == 0:
            obs, disc = self._observe([frame])
            self.history.push(disc)
            self.obs = obs
            info["final_obs"] = obs
        else:
            # Keep the terminal rows, restart those episodes, then observe everything in one batch:
            # [all envs after the resets | terminal rows | reference frames behind the RSI starts].
            terminal = frame.index(done_ids)
            ref_rows, past = self._start_episodes(done_ids, *self._sample_starts(n_done))
            frame = self.sim.state()
            obs_all, disc_all = self._observe([frame, terminal], [past] if past is not None else [])
            n = self.num_envs
            obs = obs_all[:n]
            final_obs = obs.clone()
            final_obs[done_ids] = obs_all[n : n + n_done]
            self.history.push(disc_all[:n])
            self.history.set_newest(done_ids, disc_all[n : n + n_done])  # the terminal frames
            self._queue_history(done_ids, disc_all[:n][done_ids], ref_rows, disc_all[n + n_done :])
            self.obs = obs
            info["final_obs"] = final_obs
        info["disc_obs"] = self.history.view()
        return self.obs, reward, terminated, truncated, info

    def compute_reward(self, frame: SimFrame, actions: Tensor) -> Tensor:
        """Task reward (N,); the bare character environment has none (tasks override this)."""
        return torch.zeros(self.num_envs, dtype=torch.float32, device=self.device)

    def close(self) -> None:
        self.sim.close()

    # ------------------------------------------------------------------ internals
    def _observe(self, frames: list, disc_only: list | None = None) -> tuple[Tensor, Tensor]:
        """Policy observations of ``frames`` and discriminator frames of ``frames + disc_only``, rows concatenated.

        One call of each observation function, however many groups of states: their
        cost is mostly per operation, not per row.
        """
        if len(frames) == 1:
            f = frames[0]
            body_pos, body_rot, body_vel, body_ang_vel = f.body_pos, f.body_rot, f.body_vel, f.body_ang_vel
        else:
            body_pos = torch.cat([f.body_pos for f in frames])
            body_rot = torch.cat([f.body_rot for f in frames])
            body_vel = torch.cat([f.body_vel for f in frames])
            body_ang_vel = torch.cat([f.body_ang_vel for f in frames])
        obs = self._policy_obs(body_pos, body_rot, body_vel, body_ang_vel)
        groups = frames + list(disc_only or [])
        if len(groups) == 1:
            f = groups[0]
            disc = self._disc_obs(f.root_pos, f.root_rot, f.root_vel, f.root_ang_vel, f.body_rot, f.dof_vel, f.body_pos[:, self._key_bodies])
        else:
            cat = lambda name: torch.cat([getattr(g, name).to(device=self.device, dtype=torch.float32) for g in groups])  # noqa: E731
            key_pos = torch.cat([g.body_pos[:, self._key_bodies].to(device=self.device, dtype=torch.float32) for g in groups])
            disc = self._disc_obs(cat("root_pos"), cat("root_rot"), cat("root_vel"), cat("root_ang_vel"), cat("body_rot"), cat("dof_vel"), key_pos)
        return obs, disc

    def fallen(self, frame: SimFrame) -> Tensor:
        """(N,) bool: ASE's fall rule (``compute_humanoid_reset``) holds for ``frame``, whether or not
        falls end episodes here (evaluation counts them without ending the rollout)."""
        contact_fall = (frame.contact & self._nonfoot).any(dim=1)
        height_fall = ((frame.body_pos[..., 2] < self.cfg.termination_height) & self._nonfoot).any(dim=1)
        return contact_fall & height_fall if self.cfg.termination_rule == "and" else contact_fall | height_fall

    def _compute_terminated(self, frame: SimFrame) -> Tensor:
        """Early termination: a fall, counted from the second step of an episode on."""
        if not self.cfg.early_termination:
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return self.fallen(frame) & (self.progress > 1)

    def _sample_starts(self, n: int, default_pose: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        """Clip ids, start times and reference-start flags of ``n`` new episodes, by ``init_mode``."""
        mode = "default" if default_pose else self.cfg.init_mode
        if mode == "hybrid":
            ref = torch.rand(n, generator=self.generator) < self.cfg.hybrid_prob
        else:
            ref = torch.full((n,), mode in ("start", "random"), dtype=torch.bool)
        ml = self.motion_lib
        if ml is None:
            return torch.full((n,), -1, dtype=torch.long), torch.zeros(n, dtype=torch.float64), ref
        clips = ml.sample_clips(n, generator=self.generator).cpu()
        if mode in ("random", "hybrid"):
            times = ml.sample_times(clips.to(ml.device), generator=self.generator).cpu()
            times = torch.where(ref, times, torch.zeros_like(times))
        else:
            times = torch.zeros(n, dtype=torch.float64)
        return clips, times, ref

    def _start_episodes(self, ids: Tensor, clips: Tensor, times: Tensor, ref: Tensor) -> tuple[Tensor, MotionState | None]:
        """Set the initial states and episode labels of ``ids``.

        Returns the rows of ``ids`` that start from a reference state and the
        reference frames behind them (times ``t - k dt``, k = 1..H-1, row-major per
        environment; None when there are none or H = 1).
        """
        n, ch = ids.numel(), self.character
        clips, times, ref = clips.to(self.device), times.to(self.device), ref.to(self.device)
        root_pos = self._default_root_pos.expand(n, 3).clone()
        root_rot = self._default_root_rot.expand(n, 4).clone()
        dof_pos = self._default_dof_pos.expand(n, ch.num_dofs).clone()
        root_vel = torch.zeros(n, 3, device=self.device)
        root_ang_vel = torch.zeros(n, 3, device=self.device)
        dof_vel = torch.zeros(n, ch.num_dofs, device=self.device)
        ref_rows = ref.nonzero().squeeze(1)
        past = None
        if ref_rows.numel():
            ml, h = self.motion_lib, self.history.length
            back = torch.arange(h, dtype=torch.float64, device=ml.device) * self.dt
            t = (times[ref_rows].to(ml.device).unsqueeze(1) - back).reshape(-1)
            c = clips[ref_rows].to(ml.device).unsqueeze(1).expand(-1, h).reshape(-1)
            s = self._reference_state(c, t)  # (n_ref * H): the start state, then the frames behind it
            start = torch.arange(ref_rows.numel(), device=ml.device) * h
            for dst, src in (
                (root_pos, s.root_pos),
                (root_rot, s.root_rot),
                (root_vel, s.root_vel),
                (root_ang_vel, s.root_ang_vel),
                (dof_pos, s.dof_pos),
                (dof_vel, s.dof_vel),
            ):
                dst[ref_rows] = src[start].to(device=self.device, dtype=torch.float32)
            if h > 1:
                keep = torch.ones(ref_rows.numel(), h, dtype=torch.bool, device=ml.device)
                keep[:, 0] = False
                past = s.index(keep.reshape(-1).nonzero().squeeze(1))
        self.sim.set_state(ids, root_pos, root_rot, root_vel, root_ang_vel, dof_pos, dof_vel)
        self.progress[ids] = 0
        self.clip_ids[ids] = clips
        self.start_times[ids] = times
        self.from_reference[ids] = ref
        return ref_rows, past

    def _queue_history(self, ids: Tensor, current: Tensor, ref_rows: Tensor, past: Tensor) -> None:
        """Schedule the history of restarted ``ids``: their current frame, then the reference frames or copies."""
        h = self.history.length
        frames = current.unsqueeze(1).repeat(1, h, 1)
        if ref_rows.numel() and h > 1:
            frames[ref_rows, 1:] = past.reshape(ref_rows.numel(), h - 1, -1)
        self._flush_history()
        self._pending_fill = (ids, frames)

    def _flush_history(self) -> None:
        """Write pending reset histories (deferred so a step's ``info['disc_obs']`` view keeps its terminal rows)."""
        if self._pending_fill is not None:
            ids, frames = self._pending_fill
            self._pending_fill = None
            self.history.fill(ids, frames)


_EPISODE_FIELDS = ("progress", "clip_ids", "start_times", "from_reference", "obs")


def foot_slip(frame: SimFrame, feet: Tensor) -> Tensor:
    """(N,) mean over ``feet`` of ground contact · squared horizontal speed of the body origin ((m/s)²)."""
    speed2 = frame.body_vel[:, feet, :2].square().sum(dim=-1)
    return (frame.contact[:, feet].to(speed2.dtype) * speed2).mean(dim=1)


def _upgrade_env_state(state: dict[str, Any]) -> dict[str, Any]:
    """The layout of checkpoints written before the state contract (mujoco backend only): failures
    counted beside the physics, and the history as its raw ring buffer and pointer."""
    if "sim_failures" not in state:
        return state
    buf, p = state["history"]["buf"], int(state["history"]["p"])
    length = buf.shape[1] // 2
    return {
        **state,
        "sim": {**state["sim"], "num_failures": int(state["sim_failures"])},
        "history": {"frames": buf[:, p : p + length]},
    }
