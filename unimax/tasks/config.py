"""Configuration of high-level task training and evaluation (dataclasses for ``load_config``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from unimax.config import ConfigError
from unimax.envs.config import CharacterEnvConfig
from unimax.learning.networks import Activation
from unimax.learning.ppo import PPOConfig

TaskName = Literal["location", "steering", "strike"]


@dataclass
class LocationConfig:
    """ASE's location task (``humanoid_location.py``): reach a target on the ground."""

    target_range: float = 10.0  # m; targets uniform in the square of ±this around the character (ASE tarDistMax)
    target_speed: float = 1.0  # m/s toward the target the velocity term asks for (ASE tarSpeed)
    success_radius: float = 0.5  # m; within this horizontal distance of the target counts as reached
    position_scale: float = 0.5  # position term exp(-scale · distance²)
    velocity_scale: float = 4.0  # velocity term exp(-scale · shortfall²), shortfall = max(target_speed - speed toward it, 0)
    near_distance_sq: float = 0.5  # m²; closer than this the velocity and facing terms are 1 (ASE dist_threshold)
    position_weight: float = 0.5  # weights of the three terms in r^G (ASE: 0.5, 0.4, 0.1)
    velocity_weight: float = 0.4
    facing_weight: float = 0.1


@dataclass
class SteeringConfig:
    """ASE's heading task (``humanoid_heading.py``): move in a commanded direction at a commanded speed."""

    speed_min: float = 1.0  # m/s; commanded speeds are uniform in [speed_min, speed_max]
    speed_max: float = 2.0
    # false: face where you go (the direction controller of interactive play); true: an independent
    # random facing direction as in ASE's heading task
    random_facing: bool = False
    velocity_scale: float = 0.25  # direction term exp(-scale · (speed error² + tangent_weight · sideways speed²))
    tangent_weight: float = 0.1
    direction_weight: float = 0.7  # weights of the two terms in r^G (ASE: 0.7, 0.3)
    facing_weight: float = 0.3
    # success: the character's velocity, smoothed over smoothing_s, points within angle_tolerance_deg of the
    # command and its speed is within speed_tolerance of the commanded one
    angle_tolerance_deg: float = 30.0
    speed_tolerance: float = 0.5  # m/s
    smoothing_s: float = 0.5


@dataclass
class StrikeConfig:
    """ASE's strike task (``humanoid_strike.py``): walk to a pillar and knock it over (mujoco backend only)."""

    distance_min: float = 0.5  # m; pillars stand at a uniform distance in [distance_min, max] from the root (ASE tarDistMin)
    distance_max: float = 10.0  # m (ASE tarDistMax)
    near_prob: float = 0.5  # probability that max is near_distance instead (ASE's init_near)
    near_distance: float = 1.5  # m
    target_speed: float = 1.0  # m/s toward the pillar the velocity term asks for
    velocity_scale: float = 4.0  # velocity term exp(-scale · shortfall²), 0 while moving away
    knocked_up_dot: float = 0.2  # knocked over (success; every term 1) once the pillar's z axis · up < this
    tilt_weight: float = 0.6  # weights of the two terms in r^G (ASE: 0.6, 0.4)
    velocity_weight: float = 0.4
    # bodies allowed to touch the pillar: with it touched, a contact of any other body except the feet
    # (the ground or the pillar) ends the episode; names the character lacks are skipped
    strike_bodies: list[str] = field(default_factory=lambda: ["sword", "right_hand", "right_lower_arm"])
    pillar_size: list[float] = field(default_factory=lambda: [0.4, 0.4, 1.8])  # m, full extents (ASE's strike_target.urdf)
    pillar_density: float = 30.0  # kg/m³

    def __post_init__(self) -> None:
        if not 0.0 <= self.distance_min <= min(self.distance_max, self.near_distance):
            raise ConfigError(f"task.strike.distance_min must be in [0, min(distance_max, near_distance)], got {self.distance_min}")
        if not 0.0 <= self.near_prob <= 1.0:
            raise ConfigError(f"task.strike.near_prob must be in [0, 1], got {self.near_prob}")
        if len(self.pillar_size) != 3 or min(self.pillar_size) <= 0 or self.pillar_density <= 0:
            raise ConfigError(f"task.strike.pillar_size must be 3 positive extents and pillar_density positive, got {self.pillar_size}, {self.pillar_density}")


@dataclass
class TaskConfig:
    name: TaskName = "location"  # strike places a pillar per environment (the mujoco backend only)
    # control steps between goal changes within an episode, uniform in [min, max] (ASE: 100-200); max 0: never.
    # strike ignores it: its pillar is placed once per episode (ASE)
    change_steps_min: int = 100
    change_steps_max: int = 200
    location: LocationConfig = field(default_factory=LocationConfig)
    steering: SteeringConfig = field(default_factory=SteeringConfig)
    strike: StrikeConfig = field(default_factory=StrikeConfig)

    def __post_init__(self) -> None:
        if self.change_steps_max < 0 or (self.change_steps_max > 0 and not 1 <= self.change_steps_min <= self.change_steps_max):
            raise ConfigError(f"task.change_steps_min/max must satisfy 1 <= min <= max (or max = 0: never), got {self.change_steps_min}, {self.change_steps_max}")


@dataclass
class TaskRewardConfig:
    """r = w_G · r^G + w_S · r^S with r^S = uᵀz (paper Eq. 6)."""

    task_weight: float = 1.0  # w_G
    style_weight: float = 0.0  # w_S (0: no style term is computed or logged)
    style_clip: str = ""  # the style's clip: a name (or unique part of one) of the controller's clips; "" = no style


@dataclass
class HighLevelNetworkConfig:
    """ω(z̄ | s, g): separate actor and critic MLPs on the normalized [policy obs | task obs]."""

    actor_hidden: list[int] = field(default_factory=lambda: [1024, 512])  # ASE's hrl_humanoid: 1024-512
    critic_hidden: list[int] = field(default_factory=lambda: [1024, 512])
    activation: Activation = "relu"
    log_std: float = -2.3  # ASE: fixed sigma exp(-2.3) on z̄
    learn_log_std: bool = False
    normalize_values: bool = True
    # Scale of the actor's last layer at init. The low-level default (0.01) would start z̄'s mean at
    # norm ~0.07 under noise of norm exp(-2.3)·√64 ≈ 0.8, so z = z̄/‖z̄‖ would begin as fresh noise every
    # k steps whatever the state; at 0.2 the mean's norm starts at ~1.6 (components ~0.2, inside the
    # bound loss's [-1, 1]), so the first z already depends on the observation (ASE: tanh of a
    # default-initialized layer, of similar size).
    actor_out_gain: float = 0.2


@dataclass
class TaskTrainConfig:
    llc: str = "models/ss12"  # the frozen low-level controller: a UniMax checkpoint, run or model folder
    out: str = "runs/task"  # run folder: checkpoint.pt, config.yaml, logs
    # control steps of the low-level controller, all environments together (one high-level step = llc_steps of them)
    total_samples: int = 50_000_000
    llc_steps: int = 5  # k: control steps per high-level action (ASE llc_steps 5: ω acts at 6 Hz)
    horizon: int = 32  # high-level steps per environment and iteration
    seed: int = 0
    torch_threads: int = 0  # 0: leave torch's default
    checkpoint_every: int = 20  # iterations
    time_limit_minutes: float = 0.0  # stop (with a checkpoint) after this much wall-clock time; 0: no limit
    log_every: int = 1  # iterations between scalars.csv rows
    task: TaskConfig = field(default_factory=TaskConfig)
    reward: TaskRewardConfig = field(default_factory=TaskRewardConfig)
    # the character must be the controller's; default-pose starts (ASE stateInit Default) need no motions
    env: CharacterEnvConfig = field(default_factory=lambda: CharacterEnvConfig(init_mode="default", disc_history=1))
    ppo: PPOConfig = field(default_factory=PPOConfig)
    networks: HighLevelNetworkConfig = field(default_factory=HighLevelNetworkConfig)

    def __post_init__(self) -> None:
        for key in ("llc_steps", "horizon", "total_samples", "checkpoint_every", "log_every"):
            if getattr(self, key) < 1:
                raise ConfigError(f"{key} must be >= 1, got {getattr(self, key)}")
        if self.time_limit_minutes < 0:
            raise ConfigError(f"time_limit_minutes must be >= 0 (0: no limit), got {self.time_limit_minutes}")
        if self.ppo.noise_correlation:
            raise ConfigError(
                f"ppo.noise_correlation is {self.ppo.noise_correlation}: correlated noise is the low-level trainer's (unimax train); "
                "the task trainer draws i.i.d. noise (set it to 0)"
            )


@dataclass
class TaskEvalConfig:
    """``unimax eval-task``: deterministic rollouts of a trained high-level policy."""

    num_envs: int = 32  # rollouts, run together
    steps: int = 300  # control steps per rollout (30 per second)
    # control steps between goal changes in evaluation (location: 0 = one target per rollout; steering: e.g. 150)
    change_steps: int = 0
    min_segment_steps: int = 60  # goal segments shorter than this (cut by the rollout's end) are not scored
    motions: str = ""  # the controller's dataset, for style adherence ("" = the one its config names)
    encoder: str = ""  # stage-1 artifact ("" = the controller's own)
    window_stride: int = 15  # frames between the 2-s windows the encoder classifies
    video_envs: int = 2  # rollouts rendered into the .mp4 and contact sheet (0: none)
    video_size: list[int] = field(default_factory=lambda: [320, 240])
    threads: int = 0  # physics threads (0: all CPUs)
    seed: int = 1
