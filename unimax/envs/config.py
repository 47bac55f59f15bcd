"""Configuration of the vectorized character environment (a dataclass for ``load_config``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from unimax.config import ConfigError
from unimax.sim import DEFAULT_SIM_HZ, Backend, JointLimits
from unimax.sim.model import JOINT_LIMITS

InitMode = Literal["default", "start", "random", "hybrid"]


@dataclass
class CharacterEnvConfig:
    """Everything that defines a :class:`~unimax.envs.character_env.CharacterEnv`.

    Defaults follow ASE/CALM (30 Hz policy, 300-step (10 s) episodes, hybrid initialization
    with probability 0.5 of a reference state, termination height 0.15 m, 10 discriminator
    frames), except the physics rate: 150 Hz, not their 120 Hz, because our explicitly
    integrated PD servos blow up at 120 Hz under random targets and learn markedly slower there
    (docs/EXPERIMENTS.md, "150 Hz physics").
    """

    character: str = "warrior"  # built-in name or MJCF path
    # reference motions (unimax.data.sources: a path, "builtin", a dataset name; "" = the built-in
    # clips); an environment of default-pose starts only loads none unless named
    motion_file: str = ""
    backend: Backend = "mujoco"  # mujoco: mujoco.batch threads on the CPU; mjx: JAX (a GPU for real work)
    mjx_impl: Literal["jax", "warp"] = "jax"  # mjx backend implementation: jax (XLA) or warp (NVIDIA Warp kernels)
    mjx_match_mujoco: bool = True  # mjx "jax": MuJoCo's box-plane contacts and saturated-servo damping (unimax.sim.mjx_parity)
    num_envs: int = 1024  # environments simulated in one batch
    threads: int = 0  # mujoco backend worker threads (0: all CPUs)
    # mujoco backend: one MjData per simulation, so a step reuses the stages computed at the end
    # of the previous one (about 5% less physics time; ~240 MB per 1024 warriors instead of ~8 MB)
    persistent_physics: bool = True
    sim_hz: float = DEFAULT_SIM_HZ  # physics steps per second (ASE/CALM: 120; see the class docstring)
    control_hz: float = 30.0  # policy actions per second (sim_hz must be a multiple)
    # the hinges' range limits: "soft" as in the MJCF (MuJoCo's default softness; a saturated PD
    # servo pushes a hip ~7° through), "hard" as stiff as the timestep allows, like Isaac Gym's
    # (unimax.sim.model.apply_joint_limits; docs/EXPERIMENTS.md, "What tells the policy from the data")
    joint_limits: JointLimits = "soft"
    episode_length: int = 300  # control steps; an episode is truncated after this many
    init_mode: InitMode = "hybrid"  # default pose, clip start, random clip time, or a mix
    hybrid_prob: float = 0.5  # hybrid: probability of a reference-state start
    early_termination: bool = True  # end an episode when the character falls (termination_rule)
    termination_height: float = 0.15  # m, for bodies other than the contact bodies (feet)
    # ASE ends an episode when a non-foot body touches the ground AND some non-foot body
    # is below the height ("and"); "or" ends it on either.
    termination_rule: Literal["and", "or"] = "and"
    disc_history: int = 10  # discriminator frames per observation (current one included)
    state_limit: float = 1e4  # |qpos|, |qvel| beyond this count as a blown-up simulation
    # torch intra-op threads inside step/reset (restored afterwards; 0: leave torch's setting).
    # The observation math is many small ops; extra OpenMP threads only add barriers, which
    # cost milliseconds each when the cores are busy (e.g. with the physics threads).
    torch_threads: int = 1
    # torch.compile the observation functions (dynamic shapes): ~2x faster observations for a
    # one-time compile (tens of seconds with a warm inductor cache, minutes cold).
    compile_observations: bool = False
    seed: int = 0  # seed of the start sampler (clips, times, hybrid draws)

    def __post_init__(self) -> None:
        if self.num_envs < 1:
            raise ConfigError(f"num_envs must be >= 1, got {self.num_envs}")
        ratio = self.sim_hz / self.control_hz
        if self.control_hz <= 0 or self.sim_hz <= 0 or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(f"sim_hz ({self.sim_hz}) must be a positive integer multiple of control_hz ({self.control_hz})")
        if self.episode_length < 1:
            raise ConfigError(f"episode_length must be >= 1, got {self.episode_length}")
        if not 0.0 <= self.hybrid_prob <= 1.0:
            raise ConfigError(f"hybrid_prob must be in [0, 1], got {self.hybrid_prob}")
        if self.joint_limits not in JOINT_LIMITS:
            raise ConfigError(f"env.joint_limits must be one of {list(JOINT_LIMITS)}, got {self.joint_limits!r}")
        if self.disc_history < 1:
            raise ConfigError(f"disc_history must be >= 1, got {self.disc_history}")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.sim_hz / self.control_hz))


# What a controller was trained under that anything simulating it later must keep: its physics
# (rate, blow-up limit) and the fall rule its survival is judged by. A checkpoint's config["env"].
TRAINED_ENV_KEYS = ("sim_hz", "control_hz", "joint_limits", "termination_height", "termination_rule", "state_limit")


def trained_env_settings(state: dict[str, Any], keys: tuple[str, ...] = TRAINED_ENV_KEYS) -> dict[str, Any]:
    """The ``keys`` (default :data:`TRAINED_ENV_KEYS`) a checkpoint ``state`` was trained under (keys it lacks keep today's defaults)."""
    trained = state.get("config", {}).get("env", {})
    return {k: trained[k] for k in keys if k in trained}
