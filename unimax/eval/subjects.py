"""The model under test ("subject") and the skill space its embeddings live in.

A subject answers one request: *given embeddings z, start states and the skill each
character is asked for, produce a trajectory of* ``steps`` *frames*. Physics policies
answer through :func:`~unimax.eval.rollout.rollout`; the kinematic oracle answers by
replaying the dataset. Protocols therefore never care which kind they test.

:class:`SkillSpace` holds what protocols need to choose embeddings: the Stage-1
centers ``u_i`` (and the encoder, for clip-feature embeddings and for classifying
rollouts). Without an encoder artifact the reference policies can still be evaluated:
they ignore z, and protocols that need the encoder say they were skipped.
"""

from __future__ import annotations

import copy

from dataclasses import dataclass
from typing import Protocol

import torch

from unimax.eval.reference import KinematicOracle, RandomPolicy, ZeroPolicy, oracle_trajectory, still_trajectory
from unimax.eval.rollout import COMPACT_FIELDS, Policy, StartSpec, Trajectory, make_eval_env, rollout
from unimax.learning.vmf import sample_uniform_sphere

Tensor = torch.Tensor

REFERENCE_SUBJECTS: dict[str, str] = {
    "oracle": "kinematic replay of the dataset (no physics): must score ~100%",
    "zero": "zero actions (PD targets at their offsets): the character collapses; must score low",
    "random": "uniform random actions in [-1, 1]: must score low",
    "still": "holds the default standing pose without moving (kinematic): what standing alone scores",
}


class Subject(Protocol):
    name: str
    description: str

    def generate(self, z: Tensor, start: StartSpec, steps: int, use_progress: Tensor | None = None, record: tuple[str, ...] = COMPACT_FIELDS) -> Trajectory: ...


class OracleSubject:
    """The kinematic oracle: each character replays the clip it is asked for (round-robin where none)."""

    def __init__(self, motion_lib) -> None:
        self.name = "oracle"
        self.description = REFERENCE_SUBJECTS["oracle"]
        self.oracle = KinematicOracle(motion_lib)

    def generate(self, z: Tensor, start: StartSpec, steps: int, use_progress: Tensor | None = None, record: tuple[str, ...] = COMPACT_FIELDS) -> Trajectory:
        return oracle_trajectory(self.oracle, start, steps, record)


class StillSubject:
    """Every character stands still in the default pose, whatever it is asked."""

    def __init__(self, character) -> None:
        self.name = "still"
        self.description = REFERENCE_SUBJECTS["still"]
        self.character = character

    def generate(self, z: Tensor, start: StartSpec, steps: int, use_progress: Tensor | None = None, record: tuple[str, ...] = COMPACT_FIELDS) -> Trajectory:
        traj = still_trajectory(self.character, len(start), steps, record=record)
        traj.clip_ids = start.clip_ids.clone()
        return traj


class PolicySubject:
    """A low-level policy simulated in a fresh evaluation environment per request."""

    def __init__(
        self, name: str, policy: Policy, character, motion_lib, description: str = "", sim_threads: int = 0, seed: int = 0, env_settings: dict | None = None
    ) -> None:
        self.name = name
        self.env_settings = dict(env_settings or {})  # what the policy was trained under (trained_env_settings): physics rate, fall rule
        self.about = description  # what the policy is; `description` adds how it acts
        self.policy = policy
        self.character = character
        self.motion_lib = motion_lib
        self.sim_threads = int(sim_threads)
        self.seed = int(seed)

    @property
    def description(self) -> str:
        """What the policy is and how it acts (protocols that sample act through :meth:`sampling`)."""
        sampled = not getattr(self.policy, "deterministic", True)
        mode = "sampled actions" if sampled else "deterministic actions unless a protocol below says sampled"
        return f"{self.about}; {mode}" if self.about else mode

    def sampling(self) -> "PolicySubject":
        """The same policy acting with actions drawn from its Gaussian (its own std), as in training."""
        policy = copy.copy(self.policy)
        policy.deterministic = False
        return PolicySubject(self.name, policy, self.character, self.motion_lib, self.about, self.sim_threads, self.seed, self.env_settings)

    def generate(self, z: Tensor, start: StartSpec, steps: int, use_progress: Tensor | None = None, record: tuple[str, ...] = COMPACT_FIELDS) -> Trajectory:
        env = make_eval_env(self.character, self.motion_lib, z.shape[0], steps, threads=self.sim_threads, seed=self.seed, **self.env_settings)
        try:
            return rollout(env, self.policy, z, steps, start, use_progress=use_progress, record=record)
        finally:
            env.close()


def reference_subject(name: str, motion_lib, sim_threads: int = 0, seed: int = 0) -> Subject:
    """One of :data:`REFERENCE_SUBJECTS` by name."""
    character = motion_lib.character
    if name == "oracle":
        return OracleSubject(motion_lib)
    if name == "still":
        return StillSubject(character)
    if name == "zero":
        return PolicySubject("zero", ZeroPolicy(character.num_dofs), character, motion_lib, REFERENCE_SUBJECTS["zero"], sim_threads, seed)
    if name == "random":
        return PolicySubject("random", RandomPolicy(character.num_dofs, seed), character, motion_lib, REFERENCE_SUBJECTS["random"], sim_threads, seed)
    raise ValueError(f"unknown reference policy {name!r}; known: {sorted(REFERENCE_SUBJECTS)}")


@dataclass
class SkillSpace:
    """Embeddings of the subject: Stage-1 centers (n, d) if known, and the encoder artifact if any.

    A CALM or C·ASE checkpoint brings its own skill space instead (``latents``:
    :mod:`unimax.eval.calm_skills`, :mod:`unimax.eval.case_skills`): z for clip i is then E(a window
    of clip i) or clip i's label with a sampled latent, ``centers`` are the checkpoint's stand-ins
    (clip-mean encodings, labels with a fixed latent), and ``artifact`` only judges (classifies
    rollout windows)."""

    dim: int
    centers: Tensor | None = None
    artifact: object | None = None  # unimax.encoder.artifact.EncoderArtifact (or a CalmJudge)
    latents: object | None = None  # CalmLatents or CaseLatents of a CALM or C·ASE checkpoint

    @property
    def method(self) -> str:
        """How the subject is conditioned: "calm" (z = E(window)), "case" (label + latent) or "unimax" (z = u_i)."""
        return "unimax" if self.latents is None else self.latents.method

    def clip_embeddings(self, clip_ids: Tensor, generator: torch.Generator) -> Tensor:
        """One z per requested clip: u_i (or its stand-in without centers), or the checkpoint's own (CALM, C·ASE)."""
        if self.latents is not None:
            return self.latents.of_clips(clip_ids, generator)
        if self.centers is not None:
            return self.centers[clip_ids]
        return torch.stack([self.center(int(c), generator) for c in clip_ids.tolist()])

    def describe_clip_embeddings(self) -> str:
        return self.latents.describe if self.latents is not None else "the center u_i of clip i"

    def random_embeddings(self, n: int, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """Coverage's ``sphere`` source: z (n, dim) and the clip each points at. Uniform on the hypersphere
        (labelled by the nearest center); for C·ASE random labels with random latents (the paper's protocol)."""
        if self.method == "case":
            return self.latents.random(n, generator)
        z = sphere_embeddings(n, self.dim, generator)
        return z, self.nearest_clip(z)

    @property
    def encodes_windows(self) -> bool:
        """Whether clip windows can be encoded into z (coverage's ``clip_features`` source)."""
        return bool(self.latents.encodes_windows) if self.latents is not None else self.has_encoder

    @staticmethod
    def from_artifact(artifact) -> "SkillSpace":
        return SkillSpace(int(artifact.centers.shape[1]), artifact.centers.to(torch.float32), artifact)

    @property
    def has_encoder(self) -> bool:
        return self.artifact is not None and getattr(self.artifact, "model", None) is not None

    def center(self, clip_id: int, generator: torch.Generator) -> Tensor:
        """u_i, or (no encoder) a fixed random unit vector standing in for it."""
        if self.centers is not None:
            return self.centers[clip_id]
        return torch.nn.functional.normalize(torch.randn(self.dim, generator=generator), dim=0)

    def nearest_clip(self, z: Tensor) -> Tensor:
        """The clip whose center is closest (cosine) to each z; -1 without centers."""
        if self.centers is None:
            return torch.full((z.shape[0],), -1, dtype=torch.long)
        return (torch.nn.functional.normalize(z, dim=-1) @ self.centers.T).argmax(1)


def sphere_embeddings(n: int, dim: int, generator: torch.Generator) -> Tensor:
    """Uniform points on S^{dim-1}: normalized standard Gaussians."""
    return sample_uniform_sphere(n, dim, generator)


def clip_feature_embeddings(space: SkillSpace, motion_lib, n: int, generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
    """The encoder's features of ``n`` random 2-s windows (clips by dataset weight): z, clip ids, window start times.

    For a CALM checkpoint, its own encoder's (windows clamped at a clip's start, as CALM samples them)."""
    if not space.encodes_windows:
        raise ValueError("clip-feature embeddings need an encoder of clip windows: a Stage-1 network (--encoder) or a CALM checkpoint's")
    if space.latents is not None:
        z, clips, ends = space.latents.sample(n, generator)
        return z, clips, (ends - space.latents.sampler.span).clamp(min=0.0)
    if not space.has_encoder:
        raise ValueError("clip-feature embeddings need a Stage-1 encoder network (pass --encoder)")
    art = space.artifact
    clips = motion_lib.sample_clips(n, generator=generator)
    span = (art.window_frames - 1) / art.fps
    starts = motion_lib.sample_times(clips, generator=generator, truncate=span)
    offsets = torch.arange(art.window_frames, dtype=torch.float64) / art.fps
    times = starts[:, None] + offsets[None, :]
    durations = motion_lib.durations[clips][:, None]
    period = durations + 1.0 / art.fps
    times = torch.where(durations + 1e-9 >= span, times, torch.remainder(times, period).clamp(max=durations))  # loop short clips
    flat_clips = clips[:, None].expand_as(times).reshape(-1)
    state = motion_lib.state(flat_clips, times.reshape(-1))
    feats = art.frame_features(motion_lib.character, state).reshape(n, art.window_frames, -1)
    return art.encode(feats), clips, starts
