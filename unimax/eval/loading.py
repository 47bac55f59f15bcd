"""Turn command-line names into what the protocols need: motions, skill space, subjects.

A subject is a reference policy by name (``oracle``, ``zero``, ``random``) or a UniMax
training checkpoint (``checkpoint.pt`` written by ``unimax train``, or its run folder).
A CALM checkpoint (``method: calm``) carries its own encoder, which defines its skill space
(:mod:`unimax.eval.calm_skills`); a C·ASE checkpoint (``method: case``) defines its own as skill
labels with latents (:mod:`unimax.eval.case_skills`): either is evaluated one per call, with
reference policies beside it.
A checkpoint carries its centers and names its encoder artifact; the policy is rebuilt
from the checkpoint's own network configuration and run deterministically (the action
mean), with the motion-progress encoding added exactly as in training: only where the
protocol conditions on a center u and while t < L.
"""

from __future__ import annotations

from pathlib import Path

import torch

from unimax.character import load_character
from unimax.envs.config import trained_env_settings
from unimax.eval.config import EvalConfig
from unimax.learning.checkpoint import read_trainer_checkpoint, trainer_checkpoint_file
from unimax.learning.exploration import CorrelatedNoise
from unimax.learning.unimax_config import METHOD_NAMES
from unimax.eval.rollout import SkillClock
from unimax.eval.subjects import REFERENCE_SUBJECTS, PolicySubject, SkillSpace, Subject, reference_subject

Tensor = torch.Tensor


def load_motions(cfg: EvalConfig):
    """The reference dataset (``motions``, by :func:`~unimax.data.sources.resolve_motion_source`) on the configured character."""
    from unimax.data.sources import resolve_motion_source
    from unimax.motion.motion_lib import MotionLib

    return MotionLib.from_path(resolve_motion_source(cfg.motions), load_character(cfg.character or "warrior"))


def checkpoints_character(specs: list[str]) -> str:
    """The character the checkpoints among ``specs`` were trained on ("" for reference policies alone)."""
    names = {spec: read_checkpoint(spec).get("character", "warrior") for spec in specs if spec not in REFERENCE_SUBJECTS}
    if len(set(names.values())) > 1:
        raise ValueError(f"the checkpoints were trained on different characters ({', '.join(f'{k}: {v}' for k, v in names.items())}); evaluate them separately")
    return next(iter(names.values()), "")


def read_checkpoint(spec: str) -> dict:
    """The trainer checkpoint named by ``spec``; the error also names the reference policies."""
    try:
        return read_trainer_checkpoint(spec)
    except FileNotFoundError as e:
        raise FileNotFoundError(f"{spec!r} is neither a reference policy ({', '.join(REFERENCE_SUBJECTS)}) nor a checkpoint file or run folder ({e})") from None


def _resolve_encoder(spec: str, encoder: str) -> str:
    """A checkpoint's encoder path as given, else relative to the checkpoint (model folders from
    ``unimax pack``), else "" (the run's encoder moved: its centers still come with the checkpoint)."""
    if not encoder:
        return ""
    for candidate in (Path(encoder), trainer_checkpoint_file(spec).parent / encoder):
        if candidate.exists():
            return str(candidate)
    return ""


def _stage1_judge(cfg: EvalConfig, motion_lib):
    """The stage-1 artifact ``cfg.encoder`` that classifies rollout windows of a CALM or C·ASE subject, or None."""
    from unimax.encoder.artifact import load_encoder_artifact

    if not cfg.encoder:
        return None
    judge = load_encoder_artifact(cfg.encoder, expected_dataset_hash=motion_lib.dataset_hash())
    judge.check_motion_lib(motion_lib)
    return judge


def own_skill_space(cfg: EvalConfig, motion_lib, spec: str, state: dict) -> SkillSpace:
    """The space of a checkpoint that brings its own (CALM: z = E(window) of its encoder; C·ASE: labels
    with sampled latents). Rollouts are judged by the stage-1 artifact ``cfg.encoder`` if given, else by
    CALM's encoder (nearest clip mean); C·ASE has no judge of its own (controllability is skipped)."""
    from unimax.eval.calm_skills import CalmJudge, CalmLatents
    from unimax.eval.case_skills import CaseLatents

    if state.get("dataset_hash") != motion_lib.dataset_hash():
        raise ValueError(f"{spec}: the checkpoint was trained on another dataset (or clip order) than the motions given")
    centers = state["centers"].to(torch.float32)
    judge = _stage1_judge(cfg, motion_lib)
    if state["config"]["method"] == "case":
        latents = CaseLatents(state)
    else:
        latents = CalmLatents(state, motion_lib)
        judge = judge or CalmJudge(latents, centers, motion_lib)
    return SkillSpace(latents.dim, centers, judge, latents)


def load_skill_space(cfg: EvalConfig, motion_lib, specs: list[str]) -> SkillSpace:
    """Centers and encoder from ``cfg.encoder``, else the first checkpoint's (its encoder, or just its centers); else none.

    A CALM or C·ASE checkpoint makes its own space (:func:`own_skill_space`)."""
    from unimax.encoder.artifact import load_encoder_artifact

    checkpoints = [s for s in specs if s not in REFERENCE_SUBJECTS]
    states = {}  # what this needs of each checkpoint (a run's full state is hundreds of MB: not all at once)
    for s in checkpoints:
        state = read_checkpoint(s)
        states[s] = {"method": state["config"]["method"], "centers": state["centers"], "config": {"encoder": state["config"].get("encoder", "")}}
        del state
    own = [s for s in checkpoints if states[s]["method"] != "unimax"]
    if own:
        if len(checkpoints) > 1:
            name = METHOD_NAMES[states[own[0]]["method"]]
            raise ValueError(
                f"{own[0]} is a {name} checkpoint: its skills live in a space of its own, so evaluate one {name} checkpoint "
                f"per `unimax eval` (reference policies may join it) and compare the reports with `unimax compare`; got {', '.join(checkpoints)}"
            )
        return own_skill_space(cfg, motion_lib, own[0], read_checkpoint(own[0]))

    encoder = cfg.encoder
    centers = None
    if not encoder:
        for spec in specs:
            if spec not in REFERENCE_SUBJECTS:
                state = states[spec]
                centers = state["centers"].to(torch.float32)
                encoder = _resolve_encoder(spec, state["config"].get("encoder", ""))
                break
    if not encoder:
        return SkillSpace(cfg.embedding_dim if centers is None else int(centers.shape[1]), centers)
    art = load_encoder_artifact(encoder, expected_dataset_hash=motion_lib.dataset_hash())
    art.check_motion_lib(motion_lib)  # the windows it classifies must be the features it was trained on
    for spec in specs:
        if spec not in REFERENCE_SUBJECTS:
            trained = states[spec]["centers"].to(torch.float32)
            if trained.shape != art.centers.shape or not torch.allclose(trained, art.centers.to(torch.float32), atol=1e-5):
                raise ValueError(
                    f"{spec} was trained on other skill centers than the encoder {encoder} holds: its u_i would be wrong; "
                    "pass the run's own encoder (its config key 'encoder') or leave --encoder out"
                )
    return SkillSpace.from_artifact(art)


class CheckpointPolicy:
    """The trained actor of a UniMax checkpoint as a :class:`~unimax.eval.rollout.Policy`."""

    def __init__(self, state: dict, character, deterministic: bool = True, seed: int = 0) -> None:
        from unimax.envs.observations import policy_observation_size
        from unimax.config import _build
        from unimax.learning.unimax_config import NetworkConfig, build_policy

        cfg = state["config"]
        net = cfg["networks"]
        self.latent_dim = int(state["centers"].shape[1])
        self.net = build_policy(_build(NetworkConfig, net, "networks", "checkpoint"), policy_observation_size(character), character.num_dofs, self.latent_dim)
        self.net.load_state_dict(state["ppo"]["policy"])
        self.net.eval()
        self.method = cfg.get("method", "unimax")
        self.progress_encoding = bool(cfg["skills"]["progress_encoding"]) and self.method == "unimax"  # CALM and C·ASE have none
        self.stage_length = float(cfg["skills"]["stage_length"])
        self.progress_normalized = cfg["skills"]["progress_space"] == "normalized"
        self.deterministic = deterministic
        self.generator = torch.Generator().manual_seed(int(seed))
        # sampled actions draw the noise the policy trained with (unimax/learning/exploration.py)
        self.noise_correlation = float(cfg.get("ppo", {}).get("noise_correlation", 0.0))
        self.num_actions = character.num_dofs
        self.noise: CorrelatedNoise | None = None

    def begin_rollout(self, n: int) -> None:
        """A new rollout of ``n`` characters: correlated noise starts afresh (i.i.d. noise keeps no state)."""
        if self.noise_correlation > 0:
            self.noise = CorrelatedNoise(n, self.num_actions, self.noise_correlation)

    @torch.no_grad()
    def __call__(self, obs: Tensor, z: Tensor, clock: SkillClock) -> Tensor:
        from unimax.learning.progress_encoding import progress_embedded_state

        def embed(s: Tensor) -> Tensor:
            if not self.progress_encoding:
                return s
            return progress_embedded_state(s, clock.time.clamp(min=0.0), clock.duration, clock.use_progress, self.stage_length)

        x = embed(self.net.preprocess(obs, update=False)) if self.progress_normalized else self.net.preprocess(embed(obs), update=False)
        noise = None
        if self.noise_correlation > 0 and not self.deterministic:
            if self.noise is None or self.noise.eps.shape[0] != obs.shape[0]:
                self.begin_rollout(obs.shape[0])
            noise = self.noise.next(self.generator)
        return self.net.act(x, z, deterministic=self.deterministic, generator=self.generator, noise=noise).actions.clamp(-1.0, 1.0)


def load_subject(spec: str, motion_lib, space: SkillSpace, cfg: EvalConfig) -> Subject:
    if spec in REFERENCE_SUBJECTS:
        return reference_subject(spec, motion_lib, cfg.sim_threads, cfg.seed)
    state = read_checkpoint(spec)
    if state.get("dataset_hash") != motion_lib.dataset_hash():
        raise ValueError(f"{spec}: the checkpoint was trained on another dataset (or clip order) than the motions given")
    if state.get("character") != motion_lib.character.name:
        raise ValueError(f"{spec}: checkpoint character {state.get('character')!r}, evaluation character {motion_lib.character.name!r}")
    if space.centers is not None and not torch.allclose(space.centers, state["centers"].to(torch.float32), atol=1e-6):
        raise ValueError(f"{spec}: the checkpoint's centers differ from the encoder artifact's; evaluate it with the encoder it was trained with")
    policy = CheckpointPolicy(state, motion_lib.character, seed=cfg.seed)
    method = METHOD_NAMES[policy.method]
    if policy.method != space.method:
        raise ValueError(f"{spec}: a {method} checkpoint cannot be evaluated in a {space.method} skill space (load the space from this checkpoint)")
    desc = f"{method} checkpoint {spec} ({state.get('samples', 0):,} samples, iteration {state.get('iteration', 0)})"
    subject = PolicySubject(checkpoint_name(spec), policy, motion_lib.character, motion_lib, desc, cfg.sim_threads, cfg.seed, trained_env_settings(state))
    subject.trained_samples = int(state.get("samples", 0))
    subject.checkpoint = str(spec)
    return subject


def checkpoint_name(spec: str) -> str:
    """A run folder or its checkpoint.pt: the run's name; a snapshot: ``<run>_<snapshot>`` (e.g. ``V4_iter_000200``)."""
    path = Path(spec)
    if path.is_dir():
        return path.name
    if path.name == "checkpoint.pt":
        return path.parent.name or path.stem
    owner = path.parent.parent if path.parent.name == "snapshots" else path.parent
    return f"{owner.name}_{path.stem}" if owner.name else path.stem
