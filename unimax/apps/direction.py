"""Direction control for ``unimax play``: the latent that makes the character go where it is steered.

Two sources, one interface ``latent(obs, root_rot, direction, speed) -> (z (d,), label)``:

- :class:`SteeringLatent`, the steering high-level policy ω(z̄ | s, g) of a ``unimax train-task
  --task steering`` checkpoint (paper Sec. 6.1): its observation is the controller's
  observation followed by the steering goal (direction in the heading frame, speed, facing
  = direction), and its action z̄ is held for the run's ``llc_steps`` control steps;
- :class:`ScriptedHeading`, the fallback while no steering policy is given: it picks, among the
  model's locomotion clips, the one whose average ground velocity (in the character's
  heading frame) points closest to the commanded direction, and conditions the controller on
  that clip's center u_c, without the progress clock by default (a locomotion clip is looped,
  not started; on ``models/ss12`` the encoder labels 15 s of standing as Idle_Battle this way,
  as RunRight with the clock restarted every loop). With the commanded speed 0 it picks the
  idle clip. It is a heuristic of this
  app, not the paper's method, and the page says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from unimax.motion.manifest import short_clip_name
from unimax.tasks.geometry import to_heading_frame
from unimax.tasks.rewards import normalize_latent

Tensor = torch.Tensor

#: A clip counts as locomotion when it moves at least this fast on average (m/s) and lasts this long (s).
LOCOMOTION_MIN_SPEED = 0.5
LOCOMOTION_MIN_DURATION = 2.5
#: A new clip replaces the current one only when it fits the command better by this much (radians).
HYSTERESIS = 0.25


@dataclass
class ClipMotion:
    """A clip's average root ground velocity in its own heading frame (x ahead, y left), m/s."""

    clip: int
    name: str
    forward: float
    left: float
    duration: float

    @property
    def speed(self) -> float:
        return math.hypot(self.forward, self.left)

    @property
    def angle(self) -> float:
        return math.atan2(self.left, self.forward)


def clip_motions(motion_lib) -> list[ClipMotion]:
    """:class:`ClipMotion` of every clip of a MotionLib (sampled at its control rate, 30 per second)."""
    out = []
    for i, name in enumerate(motion_lib.clip_names):
        dur = float(motion_lib.durations[i])
        n = max(2, int(dur * 30))
        s = motion_lib.state(torch.full((n,), i, dtype=torch.long), torch.linspace(0.0, dur, n, dtype=torch.float64))
        v = to_heading_frame(s.root_rot.float(), s.root_vel[:, :2].float()).mean(0)
        out.append(ClipMotion(i, name, float(v[0]), float(v[1]), dur))
    return out


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class ScriptedHeading:
    """The fallback direction controller (module docstring). ``centers`` (n, d) are the model's u_i."""

    kind = "scripted heading fallback"

    def __init__(self, centers: Tensor, motions: list[ClipMotion], progress_clock: bool = False) -> None:
        self.progress_clock = bool(progress_clock)  # the picked clip is looped with its progress clock (PlayWorld)
        self.centers = centers.to(torch.float32)
        self.motions = motions
        self.locomotion = [m for m in motions if m.speed >= LOCOMOTION_MIN_SPEED and m.duration >= LOCOMOTION_MIN_DURATION]
        idle = [m for m in motions if "idle" in m.name.lower()]
        self.idle = idle[0] if idle else min(motions, key=lambda m: m.speed)
        self.current: ClipMotion | None = None

    def describe(self) -> str:
        loco = ", ".join(f"{short_clip_name(m.name)} ({math.degrees(m.angle):+.0f}°, {m.speed:.1f} m/s)" for m in self.locomotion) or "none"
        return f"{self.kind}: idle clip {short_clip_name(self.idle.name)}; locomotion clips {loco}"

    def reset(self) -> None:
        self.current = None

    def choose(self, root_rot: Tensor, direction: tuple[float, float], speed: float) -> ClipMotion:
        """The clip for this command: the idle clip when standing (or without locomotion clips), else the best-fitting locomotion clip."""
        if speed <= 1e-3 or not self.locomotion:
            self.current = self.idle
            return self.idle
        x, y, z, w = (float(v) for v in root_rot.reshape(4))
        yaw = math.atan2(2 * (x * y + z * w), 1 - 2 * (y * y + z * z))  # heading of the root's x axis (rotations.heading_angle)
        want = _wrap(math.atan2(direction[1], direction[0]) - yaw)

        def cost(m: ClipMotion) -> float:
            return abs(_wrap(want - m.angle)) + 0.15 * abs(m.speed - speed)

        best = min(self.locomotion, key=cost)
        if self.current in self.locomotion and cost(self.current) <= cost(best) + HYSTERESIS:
            best = self.current
        self.current = best
        return best

    def latent(self, obs: Tensor, root_rot: Tensor, direction: tuple[float, float], speed: float) -> tuple[Tensor, str]:
        m = self.choose(root_rot, direction, speed)
        return self.centers[m.clip], m.name


class SteeringLatent:
    """The steering high-level policy of a ``train-task --task steering`` checkpoint (module docstring)."""

    kind = "steering policy"

    def __init__(self, state: dict, source: str = "") -> None:
        from unimax.tasks.evaluate import train_config_of
        from unimax.tasks.trainer import build_task_policy

        if state.get("task") != "steering":
            raise ValueError(f"{source}: a {state.get('task')!r} task checkpoint, not a steering one")
        train = train_config_of(state, source or "steering checkpoint")
        self.llc = state["llc"]
        self.llc_steps = int(train.llc_steps)
        self.latent_dim = int(self.llc["centers"].shape[1])
        self.source = source
        self.obs_size: int | None = None
        self._state, self._train = state, train
        self.policy = None
        self._z: Tensor | None = None
        self._held = 0
        self._build = lambda obs_size: build_task_policy(train.networks, obs_size, self.latent_dim)

    @staticmethod
    def from_file(spec: str) -> "SteeringLatent":
        from unimax.tasks.checkpoint import read_task_checkpoint

        return SteeringLatent(read_task_checkpoint(spec), str(spec))

    def check_controller(self, controller_state: dict, model: str) -> None:
        """The policy steers the controller it was trained over, and no other."""
        mine, theirs = self.llc, controller_state
        if mine.get("dataset_hash") != theirs.get("dataset_hash") or mine.get("samples") != theirs.get("samples"):
            raise ValueError(
                f"{self.source} was trained over a controller of {mine.get('samples')} samples (dataset {str(mine.get('dataset_hash'))[:12]}), "
                f"{model} has {theirs.get('samples')} (dataset {str(theirs.get('dataset_hash'))[:12]}): its z̄ would steer another controller"
            )

    def describe(self) -> str:
        return f"{self.kind} {self.source} (z̄ held for {self.llc_steps} control steps)"

    def reset(self) -> None:
        self._z, self._held = None, 0

    @torch.no_grad()
    def latent(self, obs: Tensor, root_rot: Tensor, direction: tuple[float, float], speed: float) -> tuple[Tensor, str]:
        if self._z is None or self._held >= self.llc_steps:
            rr = root_rot.reshape(1, 4).float()
            d = torch.tensor([direction], dtype=torch.float32)
            goal = to_heading_frame(rr, d)
            task_obs = torch.cat([goal, torch.tensor([[float(speed)]]), goal], dim=-1)  # direction, speed, facing = direction
            x = torch.cat([obs.reshape(1, -1).float(), task_obs], dim=-1)
            if self.policy is None:
                self.policy = self._build(x.shape[1])
                self.policy.load_state_dict(self._state["ppo"]["policy"])
                self.policy.eval()
            z_bar = self.policy.act(self.policy.preprocess(x), None, deterministic=True).actions
            self._z, self._held = normalize_latent(z_bar)[0], 0
        self._held += 1
        return self._z, "ω"
