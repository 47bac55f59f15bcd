"""The world of ``unimax play``: one simulated character, its controller, and a kinematic reference.

:class:`PlayWorld` advances one control step at a time (30 per second of simulated time) and
knows nothing of the browser:

- with a model (a ``unimax pack`` folder, run folder or ``checkpoint.pt``), the character is
  simulated in a one-environment :class:`~unimax.envs.character_env.CharacterEnv` (no early
  termination; after lying on the floor for :data:`FALL_RESET_S` it is put back in the default
  pose) and driven by the model's deterministic policy, conditioned as the
  :class:`~unimax.apps.session.PlaySession` says: z = u_i with the progress clock while a skill
  runs, else the direction controller's latent (:mod:`unimax.apps.direction`);
- the reference is the clip of the running skill (or of the scripted heading's current
  locomotion clip) played kinematically beside the simulated character, for comparison;
- without a model it is a clip player: the reference alone, looping the clip last asked for;
- with the model's stage-1 encoder, every window of ``window_frames`` simulated frames that
  starts with a skill is classified (:attr:`PlayWorld.labels`), and so is the latest window
  (the page shows what the encoder thinks the character is doing).
"""

from __future__ import annotations

import math
import time
import types
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from unimax import rotations as rot
from unimax.apps.session import SKILL, Conditioning, PlaySession
from unimax.eval.rollout import ALL_FIELDS, COMPACT_FIELDS, SkillClock

Tensor = torch.Tensor

#: Seconds a fallen character lies before it is reset to the default pose (0: never).
FALL_RESET_S = 1.5
#: The reference character stands this far to the simulated character's left (m).
REFERENCE_OFFSET = 1.5
#: Control steps between two classifications of the latest window.
LIVE_LABEL_EVERY = 15


def _yaw_quat(angle: float) -> Tensor:
    return torch.tensor([0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)], dtype=torch.float32)


def _qpos(root_pos: Tensor, root_rot_xyzw: Tensor, dof_pos: Tensor) -> np.ndarray:
    r = root_rot_xyzw.double().reshape(4)
    return np.concatenate([root_pos.double().reshape(3).numpy(), [float(r[3]), float(r[0]), float(r[1]), float(r[2])], dof_pos.double().reshape(-1).numpy()])


class ReferencePlayer:
    """A clip played kinematically, its start placed at an anchor (ground position and heading)."""

    def __init__(self, motion_lib) -> None:
        self.lib = motion_lib
        self.clip = -1
        self.time = 0.0
        self._shift = torch.zeros(3)
        self._turn = _yaw_quat(0.0)
        self._start_xy = torch.zeros(2)

    def play(self, clip: int, time_s: float = 0.0, anchor_xy: tuple[float, float] = (0.0, 0.0), anchor_yaw: float | None = None) -> None:
        """Start ``clip`` at ``time_s``, its first frame's root over ``anchor_xy``, facing ``anchor_yaw`` (None: as recorded)."""
        self.clip, self.time = int(clip), float(time_s)
        first = self.lib.state(torch.tensor([self.clip]), torch.zeros(1, dtype=torch.float64))
        yaw0 = float(rot.heading_angle(first.root_rot.float())[0])
        turn = 0.0 if anchor_yaw is None else anchor_yaw - yaw0
        self._turn = _yaw_quat(turn)
        self._start_xy = first.root_pos[0, :2].float()
        self._shift = torch.tensor([anchor_xy[0], anchor_xy[1], 0.0])

    def stop(self) -> None:
        self.clip = -1

    @property
    def duration(self) -> float:
        return float(self.lib.durations[self.clip]) if self.clip >= 0 else 0.0

    def qpos(self) -> np.ndarray | None:
        if self.clip < 0:
            return None
        t = min(self.time, self.duration)
        s = self.lib.state(torch.tensor([self.clip]), torch.tensor([t], dtype=torch.float64))
        rel = s.root_pos[0].float().clone()
        rel[:2] -= self._start_xy
        pos = rot.quat_rotate(self._turn.reshape(1, 4), rel.reshape(1, 3))[0] + self._shift
        root_rot = rot.quat_mul(self._turn.reshape(1, 4), s.root_rot.float().reshape(1, 4))[0]
        return _qpos(pos, root_rot, s.dof_pos[0])


class PlayPolicy:
    """The deterministic actor of a UniMax checkpoint for one character, computed as
    :class:`~unimax.eval.loading.CheckpointPolicy` computes it (normalizer, φ(t) where z = u and
    t < L, the action mean) without the parts a live loop does not need: no value head, and
    φ(t) looked up per motion-progress stage instead of recomputed every step."""

    def __init__(self, checkpoint_policy) -> None:
        self.inner = checkpoint_policy
        self.net = checkpoint_policy.net
        self.latent_dim = checkpoint_policy.latent_dim
        self._pe: dict[tuple[int, int], Tensor] = {}

    def _phi(self, dim: int, clock: SkillClock) -> Tensor | None:
        from unimax.learning.progress_encoding import TIME_TOLERANCE, progress_encoding, stage_index

        inner = self.inner
        if not inner.progress_encoding or not bool(clock.use_progress[0]):
            return None
        t = clock.time.clamp(min=0.0)
        if float(t[0]) + TIME_TOLERANCE >= float(clock.duration[0]):
            return None
        key = (dim, int(stage_index(t, inner.stage_length)[0]))
        if key not in self._pe:
            self._pe[key] = progress_encoding(t, clock.duration, clock.use_progress, dim, inner.stage_length)
        return self._pe[key]

    @torch.no_grad()
    def __call__(self, obs: Tensor, z: Tensor, clock: SkillClock) -> Tensor:
        phi = self._phi(obs.shape[-1], clock)
        net = self.net
        if phi is None:
            x = net.preprocess(obs, update=False)
        elif self.inner.progress_normalized:
            x = net.preprocess(obs, update=False) + phi
        else:
            x = net.preprocess(obs + phi, update=False)
        return net.action_mean(x, z).clamp(-1.0, 1.0)


@dataclass
class PlayModel:
    """A controller loaded for play: its checkpoint, deterministic policy, centers and (optional) encoder."""

    name: str
    state: dict
    policy: Any  # PlayPolicy (or any (obs, z, clock) -> actions)
    centers: Tensor  # (n, d)
    artifact: Any = None  # EncoderArtifact with a network, or None


def load_play_model(spec: str, motion_lib, encoder: str = "") -> PlayModel:
    """The model ``spec`` (model folder, run folder, checkpoint file) for the motions it was trained on."""
    from unimax.eval.config import EvalConfig
    from unimax.eval.loading import CheckpointPolicy, load_skill_space, read_checkpoint

    state = read_checkpoint(spec)
    if state.get("config", {}).get("method", "unimax") != "unimax":
        raise ValueError(f"{spec}: a {state['config']['method']!r} checkpoint; `unimax play` drives UniMax controllers (z = u_i with the progress clock)")
    if state.get("dataset_hash") != motion_lib.dataset_hash():
        raise ValueError(f"{spec}: the model was trained on other motions (or another clip order) than the ones given; pass its dataset with --motions")
    if state.get("character") != motion_lib.character.name:
        raise ValueError(f"{spec}: the model's character is {state.get('character')!r}, the motions are on {motion_lib.character.name!r}")
    space = load_skill_space(EvalConfig(encoder=encoder), motion_lib, [spec])
    policy = PlayPolicy(CheckpointPolicy(state, motion_lib.character, deterministic=True))
    artifact = space.artifact if getattr(space, "has_encoder", False) else None
    return PlayModel(str(spec), state, policy, state["centers"].to(torch.float32), artifact)


class SkillJudge:
    """Stage-1 encoder labels of simulated windows (the controllability protocol's judge, one window at a time)."""

    def __init__(self, artifact, character, keep: int = 600) -> None:
        self.artifact = artifact
        self.character = character
        self.window = int(artifact.window_frames)
        self.fields = COMPACT_FIELDS if artifact.feature_name == "amp" else ALL_FIELDS
        self.frames: deque[tuple[int, dict[str, Tensor]]] = deque(maxlen=max(keep, self.window + 1))

    def record(self, step: int, frame) -> None:
        self.frames.append((step, {f: getattr(frame, f)[0].detach().clone() for f in self.fields}))

    def clear(self) -> None:
        self.frames.clear()

    def available(self, first_step: int) -> bool:
        return bool(self.frames) and self.frames[0][0] <= first_step and self.frames[-1][0] >= first_step + self.window - 1

    @torch.no_grad()
    def label(self, first_step: int) -> tuple[int, float]:
        """The clip the encoder assigns to frames ``first_step .. first_step + window - 1`` and its softmax share (or cosine)."""
        rows = [f for s, f in self.frames if first_step <= s < first_step + self.window]
        if len(rows) != self.window:
            raise ValueError(f"frames {first_step}..{first_step + self.window - 1} are not all recorded")
        state = types.SimpleNamespace(**{k: torch.stack([r[k] for r in rows]) for k in self.fields})
        feats = self.artifact.frame_features(self.character, state).reshape(1, self.window, -1)
        z = self.artifact.encode(feats)
        model = self.artifact.model
        if model is not None and model.head is not None:
            p = torch.softmax(model.logits(z), dim=1)[0]
        else:
            p = (z @ self.artifact.centers.to(z.dtype).T)[0]
        i = int(p.argmax())
        return i, float(p[i])

    def latest_start(self) -> int | None:
        if len(self.frames) < self.window:
            return None
        return self.frames[-1][0] - self.window + 1


class PlayWorld:
    """See the module docstring. ``direction`` is a direction controller (``latent(...)``) or None."""

    def __init__(self, motion_lib, model: PlayModel | None = None, direction=None, threads: int = 1, seed: int = 0) -> None:
        self.lib = motion_lib
        self.character = motion_lib.character
        self.model = model
        self.direction = direction
        self.dt = 1.0 / 30.0
        self.env = None
        if model is not None:
            self.env = self._make_env(model.state, threads, seed)
            self.dt = float(self.env.dt)
        self.session = PlaySession(motion_lib.clip_names, [float(d) for d in motion_lib.durations], self.dt)
        self.reference = ReferencePlayer(motion_lib)
        self.show_reference = True
        self.judge = SkillJudge(model.artifact, self.character) if model is not None and model.artifact is not None else None
        self.labels: list[dict[str, Any]] = []  # one per skill start: the encoder's label of the window that starts with it
        self.live_label: tuple[str, float] | None = None
        self.direction_clip = ""  # what the direction controller chose last (a clip name, or "ω")
        self._pending_labels: list[dict[str, Any]] = []
        self._fallen_steps = 0
        self._last_ref_clip = -1
        self._dir_clip, self._dir_time = "", 0.0
        self.step_seconds: deque[float] = deque(maxlen=300)  # wall time of each step's computation
        self.reset()

    # ------------------------------------------------------------------ setup
    def _make_env(self, state: dict, threads: int, seed: int):
        from unimax.envs.character_env import CharacterEnv
        from unimax.envs.config import CharacterEnvConfig, trained_env_settings

        keep = trained_env_settings(state)
        cfg = CharacterEnvConfig(
            character=self.character.name, backend="mujoco", num_envs=1, threads=int(threads), episode_length=10**9, init_mode="default",
            early_termination=False, disc_history=1, compile_observations=False, seed=int(seed), **keep,
        )
        env = CharacterEnv(cfg, motion_lib=self.lib, character=self.character)
        # The discriminator's observation is for training; a live loop does not read it.
        size = env.disc_obs_size
        env._disc_obs = lambda root_pos, *rest: torch.zeros(root_pos.shape[0], size, dtype=torch.float32)
        return env

    @property
    def simulated(self) -> bool:
        return self.env is not None

    def describe(self) -> str:
        if self.model is None:
            return f"clip player (no model): {self.lib.num_clips} clips, kinematic"
        d = self.direction.describe() if self.direction is not None else "no direction control"
        enc = "stage-1 encoder judging windows" if self.judge is not None else "no encoder (windows not judged)"
        return f"model {self.model.name}; direction: {d}; {enc}"

    def headline(self) -> str:
        """One line for the page's title."""
        if self.model is None:
            return f"clip player (no model), {self.lib.num_clips} clips"
        name = self.model.name.rstrip("/").split("/")[-1]
        return f"model {name}, {self.lib.num_clips} skills" + (", encoder judging" if self.judge is not None else "")

    def reset(self) -> None:
        """The character back in the default pose at the origin; no skill, no queued command."""
        self.session.reset()
        if self.env is not None:
            self.env.reset_envs(None, default_pose=True)
        if self.direction is not None:
            self.direction.reset()
        if self.judge is not None:
            self.judge.clear()
        self._pending_labels.clear()
        self._fallen_steps = 0
        self.reference.stop()
        self._last_ref_clip = -1
        if self.env is None:  # clip player: start with the first clip
            self.session.command_skill(0, source="start")

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None

    # ------------------------------------------------------------------ one control step
    def sim_frame(self):
        return None if self.env is None else self.env.sim.state()

    def root(self) -> tuple[np.ndarray, float]:
        """Ground position (3,) and heading (rad) of the character the camera follows."""
        if self.env is not None:
            f = self.env.sim.state()
            return f.root_pos[0].double().numpy(), float(rot.heading_angle(f.root_rot[0:1].float())[0])
        q = self.reference.qpos()
        if q is None:
            return np.zeros(3), 0.0
        quat = torch.tensor([q[4], q[5], q[6], q[3]], dtype=torch.float32).reshape(1, 4)
        return q[:3].copy(), float(rot.heading_angle(quat)[0])

    @torch.no_grad()
    def step(self) -> Conditioning:
        """One control step of simulated time (1/30 s); returns what it was conditioned on."""
        t0 = time.perf_counter()
        session = self.session
        step = session.step
        cond = session.begin_step()
        started = session.skill is not None and session.skill.started_step == step and session.skill.time == 0.0
        if self.env is not None:
            self._simulate(cond)
        self._update_reference(cond, started)
        ended = session.end_step()
        if self.env is None and ended is not None:  # clip player: loop the clip
            session.command_skill(ended.clip, source="loop")
        if self.judge is not None:
            self._judge(step, started, cond)
        self.step_seconds.append(time.perf_counter() - t0)
        return cond

    def _simulate(self, cond: Conditioning) -> None:
        env, model = self.env, self.model
        frame = env.sim.state()
        if cond.mode == SKILL:
            z = model.centers[cond.clip]
            clock = SkillClock(torch.tensor([cond.time], dtype=torch.float64), torch.tensor([cond.duration], dtype=torch.float64), torch.ones(1, dtype=torch.bool))
        else:
            if self.direction is None:
                z, self.direction_clip = model.centers[0], self.lib.clip_names[0]
            else:
                z, self.direction_clip = self.direction.latent(env.obs[0], frame.root_rot[0], cond.direction, cond.speed)
            clock = self._direction_clock()
        action = model.policy(env.obs, z.reshape(1, -1).to(torch.float32), clock)
        env.step(action)
        frame = env.sim.state()
        fallen = bool(env.fallen(frame)[0])
        self._fallen_steps = self._fallen_steps + 1 if fallen else 0
        if FALL_RESET_S > 0 and self._fallen_steps * self.dt >= FALL_RESET_S:
            session = self.session
            session.events.append({"event": "fall_reset", "step": session.step, "wall": time.perf_counter(), "skill": session.skill.name if session.skill else None})
            env.reset_envs(None, default_pose=True)
            self._fallen_steps = 0

    def _direction_clock(self) -> SkillClock:
        """No progress clock for a high-level latent; for a clip the direction controller picked, the clip
        looped with its progress clock (restarted when the pick changes or the clip ends), if it asks for that."""
        name = self.direction_clip
        looped = getattr(self.direction, "progress_clock", False) and name in self.lib.clip_names
        if not looped:
            self._dir_clip, self._dir_time = "", 0.0
            return SkillClock(torch.zeros(1, dtype=torch.float64), torch.zeros(1, dtype=torch.float64), torch.zeros(1, dtype=torch.bool))
        duration = float(self.lib.durations[self.lib.clip_names.index(name)])
        if name != self._dir_clip or self._dir_time >= duration - 1e-9:
            self._dir_clip, self._dir_time = name, 0.0
        clock = SkillClock(torch.tensor([self._dir_time], dtype=torch.float64), torch.tensor([duration], dtype=torch.float64), torch.ones(1, dtype=torch.bool))
        self._dir_time += self.dt
        return clock

    def _update_reference(self, cond: Conditioning, started: bool) -> None:
        ref = self.reference
        if cond.mode == SKILL:
            if started or ref.clip != cond.clip:
                self._anchor(cond.clip)
            ref.time = cond.time + self.dt  # the frame this step reaches
            return
        if self.env is None:
            return
        name = self.direction_clip
        clip = self.lib.clip_names.index(name) if name in self.lib.clip_names else -1
        if clip < 0:
            ref.stop()
        elif clip != ref.clip or ref.time >= ref.duration:
            self._anchor(clip)
            ref.time = self.dt
        else:
            ref.time += self.dt

    def _anchor(self, clip: int) -> None:
        if self.env is None:
            self.reference.play(clip)
            return
        pos, yaw = self.root()
        left = (-math.sin(yaw) * REFERENCE_OFFSET, math.cos(yaw) * REFERENCE_OFFSET)
        self.reference.play(clip, 0.0, (float(pos[0]) + left[0], float(pos[1]) + left[1]), yaw)

    def _judge(self, step: int, started: bool, cond: Conditioning) -> None:
        judge = self.judge
        judge.record(step, self.env.sim.state())
        if started:
            s = self.session.skill
            self._pending_labels.append({"clip": s.clip, "name": s.name, "first_step": step, "command_wall": s.command_wall})
        for item in list(self._pending_labels):
            if judge.available(item["first_step"]):
                label, share = judge.label(item["first_step"])
                self.labels.append({**item, "label": label, "label_name": self.lib.clip_names[label], "share": share, "correct": label == item["clip"]})
                self._pending_labels.remove(item)
        if step % LIVE_LABEL_EVERY == 0:
            first = judge.latest_start()
            if first is not None:
                label, share = judge.label(first)
                self.live_label = (self.lib.clip_names[label], share)

    # ------------------------------------------------------------------ what to draw
    def sim_qpos(self) -> np.ndarray | None:
        if self.env is None:
            return None
        f = self.env.sim.state()
        return _qpos(f.root_pos[0], f.root_rot[0], f.dof_pos[0])

    def reference_qpos(self) -> np.ndarray | None:
        if self.env is not None and not self.show_reference:
            return None
        return self.reference.qpos()
