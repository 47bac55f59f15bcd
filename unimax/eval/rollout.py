"""Rollouts for evaluation: any low-level policy, conditioned on embeddings, from chosen start states.

The contract is small on purpose, so every model (UniMax, a baseline, a reference
policy) plugs in the same way:

- a :class:`Policy` is a callable ``(obs, z, clock) -> action``: ``obs`` is the
  environment's policy observation (N, obs_size), ``z`` the embeddings (N, d), and
  ``clock`` a :class:`SkillClock` telling how far each character is into the clip it is
  asked to perform (what progress-synchronized policies add to their state; others
  ignore it). Actions are in [-1, 1] (the environment maps them to PD targets).
- :func:`rollout` drives a :class:`~unimax.envs.character_env.CharacterEnv` for
  ``steps`` control steps from a :class:`StartSpec` and records the simulated states
  after every step into a :class:`Trajectory` (the start state itself is not recorded:
  only frames the policy produced are scored).

The environment must not end episodes on its own during a rollout: build it with
:func:`make_eval_env` (no early termination, episodes longer than the rollout). A
character that falls stays on the floor, and its frames are scored as they are.
"""

from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch

from unimax.eval.features import FrameFeatures, frame_features

Tensor = torch.Tensor

ACTIONS = "actions"  # a ``record`` name that is not a state field: the policy's actions in [-1, 1]
#: State fields recorded by default (enough for every protocol with the "amp" encoder feature,
#: which reads the joint rotations off ``body_rot``).
COMPACT_FIELDS: tuple[str, ...] = ("root_pos", "root_rot", "root_vel", "root_ang_vel", "dof_pos", "dof_vel", "body_pos", "body_rot")
ALL_FIELDS: tuple[str, ...] = COMPACT_FIELDS + ("body_vel", "body_ang_vel")


@dataclass
class SkillClock:
    """Per character: seconds since the start of its clip, the clip's duration, and whether progress sync is on."""

    time: Tensor  # (N,) float64
    duration: Tensor  # (N,) float64 (0 where no clip is intended)
    use_progress: Tensor  # (N,) bool


@runtime_checkable
class Policy(Protocol):
    """A low-level controller: ``(obs (N, O), z (N, d), clock) -> actions (N, A)`` in [-1, 1].

    One that keeps state across steps (correlated exploration noise) may also define
    ``begin_rollout(n)``, which :func:`rollout` calls before each rollout's first step."""

    def __call__(self, obs: Tensor, z: Tensor, clock: SkillClock) -> Tensor: ...


@dataclass
class StartSpec:
    """Where rollouts start: the default pose, or reference states at ``times`` of ``clip_ids``.

    ``clip_ids`` also labels default-pose starts with the skill they are asked for (-1: none).
    """

    clip_ids: Tensor  # (N,) long
    times: Tensor  # (N,) float64 seconds into the clip (0 for default starts)
    default_pose: bool = True

    @staticmethod
    def default(n: int, clip_ids: Tensor | None = None) -> "StartSpec":
        ids = torch.full((n,), -1, dtype=torch.long) if clip_ids is None else clip_ids.long()
        return StartSpec(ids, torch.zeros(n, dtype=torch.float64), True)

    @staticmethod
    def reference(clip_ids: Tensor, times: Tensor | None = None) -> "StartSpec":
        t = torch.zeros(clip_ids.shape[0], dtype=torch.float64) if times is None else times.to(torch.float64)
        return StartSpec(clip_ids.long(), t, False)

    def __len__(self) -> int:
        return int(self.clip_ids.shape[0])


@dataclass
class Trajectory:
    """States of N characters over T control steps: each recorded field is (N, T, ...)."""

    fields: dict[str, Tensor]
    clip_ids: Tensor  # (N,) the skill each character was asked for (-1: none)
    dt: float  # seconds between frames
    failed: Tensor | None = None  # (N, T) bool: the simulation blew up in that step and was reset
    fallen: Tensor | None = None  # (N, T) bool: the environment's fall rule held after that step (simulated subjects only)

    def __post_init__(self) -> None:
        shapes = {k: tuple(v.shape[:2]) for k, v in self.fields.items()}
        if len(set(shapes.values())) > 1:
            raise ValueError(f"trajectory fields disagree on (N, T): {shapes}")
        for need in ("body_pos", "root_rot", "root_vel"):
            if need not in self.fields:
                raise ValueError(f"a trajectory needs '{need}' (to be scored); it has {sorted(self.fields)}")

    @property
    def failures(self) -> int:
        """Steps in which a simulation blew up and the backend reset it."""
        return 0 if self.failed is None else int(self.failed.sum())

    def valid_mask(self) -> Tensor:
        """(N, T) bool: frames before the character's first simulation blow-up.

        A blown-up simulation is put back into the fallback (default standing) pose, so
        frames from then on are the backend's, not the policy's; scoring them would
        credit a policy for standing still every time it exploded.
        """
        if self.failed is None:
            return torch.ones(self.num, self.steps, dtype=torch.bool)
        return self.failed.cumsum(dim=1) == 0

    def failed_rows(self) -> Tensor:
        """(N,) bool: characters whose simulation was reset at least once (their paths jump)."""
        if self.failed is None:
            return torch.zeros(self.num, dtype=torch.bool)
        return self.failed.any(dim=1)

    @property
    def num(self) -> int:
        return int(self.fields["body_pos"].shape[0])

    @property
    def steps(self) -> int:
        return int(self.fields["body_pos"].shape[1])

    def __getattr__(self, name: str) -> Tensor:
        fields_ = self.__dict__.get("fields", {})
        if name in fields_:
            return fields_[name]
        raise AttributeError(f"Trajectory has no field {name!r} (recorded: {sorted(fields_)})")

    def features(self) -> FrameFeatures:
        """Reconstruction-score features of every frame, rollout-major (frame n·T + t)."""
        return frame_features(self.fields["body_pos"], self.fields["root_rot"], self.fields["root_vel"])

    def valid_features(self) -> FrameFeatures:
        """:meth:`features` of the frames in :meth:`valid_mask` only."""
        return self.features().index(self.valid_mask().reshape(-1))

    def flat_state(self, rows: Tensor | slice | None = None) -> types.SimpleNamespace:
        """The recorded fields of ``rows`` (default all) flattened to (n·T, ...), attribute-accessible like a MotionState."""
        sel = slice(None) if rows is None else rows
        return types.SimpleNamespace(**{k: v[sel].reshape((-1,) + tuple(v.shape[2:])) for k, v in self.fields.items()})


def make_eval_env(character, motion_lib, num_envs: int, steps: int, threads: int = 0, seed: int = 0, backend: str = "mujoco", **trained):
    """A CharacterEnv that never ends an episode before ``steps`` control steps (no early termination).

    ``trained``: the settings a controller was trained under (``trained_env_settings``), e.g. its physics rate."""
    from unimax.envs.character_env import CharacterEnv
    from unimax.envs.config import CharacterEnvConfig

    cfg = CharacterEnvConfig(
        character=character.name,
        backend=backend,
        num_envs=int(num_envs),
        threads=int(threads),
        episode_length=int(steps) + 1,
        init_mode="default",
        early_termination=False,
        seed=int(seed),
        **trained,
    )
    return CharacterEnv(cfg, motion_lib=motion_lib, character=character)


def skill_clock(start: StartSpec, durations: Tensor | None, elapsed: float, use_progress: Tensor) -> SkillClock:
    """The clock after ``elapsed`` seconds: clip time = start time + elapsed."""
    n = len(start)
    dur = torch.zeros(n, dtype=torch.float64)
    if durations is not None:
        known = start.clip_ids >= 0
        dur[known] = durations.to(torch.float64).cpu()[start.clip_ids[known]]
    return SkillClock(start.times.to(torch.float64) + elapsed, dur, use_progress.bool())


@torch.no_grad()
def rollout(
    env,
    policy: Policy,
    z: Tensor,
    steps: int,
    start: StartSpec,
    use_progress: Tensor | None = None,
    record: tuple[str, ...] = COMPACT_FIELDS,
) -> Trajectory:
    """Run ``policy`` conditioned on ``z`` in every environment of ``env`` for ``steps`` control steps.

    ``use_progress`` (N,) bool marks characters whose policy gets a progress-synchronized
    clock (completeness); default: none. ``record`` names fields of the simulator state, and
    :data:`ACTIONS` for the policy's actions of each step (N, T, A).
    """
    n = env.num_envs
    if z.dim() != 2 or z.shape[0] != n:
        raise ValueError(f"z must be ({n}, d) for {n} environments, got {tuple(z.shape)}")
    if len(start) != n:
        raise ValueError(f"start spec has {len(start)} rows for {n} environments")
    if env.cfg.early_termination or env.cfg.episode_length <= steps:
        raise ValueError(
            f"the environment would end episodes during a {steps}-step rollout (early_termination={env.cfg.early_termination}, "
            f"episode_length={env.cfg.episode_length}); build it with unimax.eval.rollout.make_eval_env"
        )
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    progress = torch.zeros(n, dtype=torch.bool) if use_progress is None else use_progress.bool().cpu()
    lib = env.motion_lib
    if start.default_pose or lib is None:
        if not start.default_pose:
            raise ValueError("reference-state starts need an environment with a motion_lib")
        env.reset_envs(None, default_pose=True)
    else:
        env.reset_envs(None, clip_ids=start.clip_ids, times=start.times, default_pose=False)
    durations = None if lib is None else lib.durations
    frame = env.sim.state()
    state_fields = [f for f in record if f != ACTIONS]
    missing = [f for f in state_fields if not hasattr(frame, f)]
    if missing:
        raise ValueError(f"cannot record {missing}: the simulator state has no such fields")
    buffers = {f: torch.empty((n, steps) + tuple(getattr(frame, f).shape[1:]), dtype=torch.float32) for f in state_fields}
    actions = torch.empty(n, steps, env.num_actions) if ACTIONS in record else None
    obs = env.obs
    failed = torch.zeros(n, steps, dtype=torch.bool)
    fallen = torch.zeros(n, steps, dtype=torch.bool)
    zz = z.to(torch.float32)
    begin = getattr(policy, "begin_rollout", None)
    if begin is not None:
        begin(n)
    for t in range(steps):
        clock = skill_clock(start, durations, t * env.dt, progress)
        action = policy(obs, zz, clock)
        obs, _, _, truncated, info = env.step(action)
        failed[:, t] = info["sim_failed"].cpu()
        if bool(truncated.any()):
            raise RuntimeError("the environment truncated an episode inside the rollout")
        frame = env.sim.state()
        fallen[:, t] = env.fallen(frame).cpu()
        for f, buf in buffers.items():
            buf[:, t] = getattr(frame, f)
        if actions is not None:
            actions[:, t] = action
    if actions is not None:
        buffers[ACTIONS] = actions
    return Trajectory(buffers, start.clip_ids.clone(), float(env.dt), failed, fallen)
