"""Which skill an environment performs: its clip, its embedding z, and its progress encoding.

Embedding Expansion (paper Sec. 6.2): an environment assigned clip m is conditioned on
the cluster center u_m with probability p, otherwise on z ~ vMF(u_m, kappa). Interval
motion-progress encoding (Sec. 6.3) is added only where z = u_m. The same rules make
the discriminator's demonstration samples, so policy and dataset transitions are
conditioned alike.
"""

from __future__ import annotations

import torch

from unimax.character.character import Character
from unimax.envs.observations import discriminator_observation_from_state
from unimax.learning.progress_encoding import ProgressEncodingTable
from unimax.learning.vmf import sample_vmf
from unimax.motion.motion_lib import MotionLib

Tensor = torch.Tensor


def skill_classes(centers: Tensor, duplicate_groups: list[list[int]] | None = None) -> Tensor:
    """(n,) class id per clip: clips with the same center, or byte-identical clips (stage 1's
    ``duplicate_groups``), are one skill; no transition of one can be a mismatch for another."""
    n = centers.shape[0]
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    same = torch.isclose(centers[:, None, :], centers[None, :, :], atol=1e-6).all(-1)
    pairs = [(int(i), int(j)) for i, j in same.nonzero()] + [(g[0], k) for g in (duplicate_groups or []) for k in g[1:]]
    for i, j in pairs:
        parent[root(j)] = root(i)
    roots = [root(i) for i in range(n)]
    ids = {r: k for k, r in enumerate(dict.fromkeys(roots))}
    return torch.tensor([ids[r] for r in roots], dtype=torch.long)


class SkillSampler:
    def __init__(
        self,
        centers: Tensor,
        clip_durations: Tensor,
        center_prob: float,
        kappa: float,
        stage_length: float,
        progress_encoding: bool = True,
        duplicate_groups: list[list[int]] | None = None,
    ) -> None:
        self.centers = centers.to(torch.float32)
        self.durations = clip_durations.to(torch.float64)
        self.center_prob = center_prob
        self.kappa = kappa
        self.stage_length = stage_length
        self.progress_encoding = progress_encoding
        self.pe = ProgressEncodingTable(self.durations, stage_length)
        self.classes = skill_classes(self.centers, duplicate_groups)
        # for every clip, the clips of other classes (padded), to draw mismatches from in one gather
        others = [torch.nonzero(self.classes != self.classes[i]).squeeze(1) for i in range(self.num_clips)]
        self._other_count = torch.tensor([o.numel() for o in others], dtype=torch.long)
        self._other_table = torch.zeros(self.num_clips, max(1, int(self._other_count.max())), dtype=torch.long)
        for i, o in enumerate(others):
            self._other_table[i, : o.numel()] = o

    @property
    def num_clips(self) -> int:
        return int(self.centers.shape[0])

    def embeddings(self, clip_ids: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """z (N, E) and whether each is the center itself (N,) for the given clips, on the clip ids' device.

        Drawn on the CPU from ``generator`` wherever the ids live, so a GPU run draws the same
        stream as a CPU run and the centers stay in one place."""
        clips = clip_ids.cpu()
        u = self.centers[clips]
        use_center = torch.rand(clips.shape[0], generator=generator) < self.center_prob
        z = u.clone()
        rows = (~use_center).nonzero().squeeze(1)
        if rows.numel():
            z[rows] = sample_vmf(u[rows], self.kappa, generator=generator)
        return z.to(clip_ids.device), use_center.to(clip_ids.device)

    def other_clips(self, clip_ids: Tensor, generator: torch.Generator) -> Tensor:
        """For each given clip, a uniformly random clip of another skill class (for mismatched negatives).

        A byte-identical twin is the same class: its transition with its own z is a positive, so
        labelling it a mismatch would contradict the positive."""
        if int(self._other_count.min()) == 0:
            lonely = [i for i in range(self.num_clips) if int(self._other_count[i]) == 0]
            raise ValueError(f"mismatched negatives need clips of at least two distinct skills; clips {lonely} have no clip of another class")
        pick = (torch.rand(clip_ids.shape, generator=generator, dtype=torch.float64) * self._other_count[clip_ids]).long()
        return self._other_table[clip_ids, pick]

    def encode_state(self, states: Tensor, times: Tensor, clip_ids: Tensor, use_center: Tensor) -> Tensor:
        """s̃ = s + φ(t) where conditioned on the center and t < L, else s."""
        if not self.progress_encoding:
            return states
        return self.pe.encode(states, times, clip_ids, use_center)

    def encode_frames(self, frames: Tensor, frame_times: Tensor, clip_ids: Tensor, use_center: Tensor) -> Tensor:
        """Progress-encode a history (N, H, D) whose frame k was at ``frame_times[:, k]``."""
        if not self.progress_encoding:
            return frames
        return torch.stack(
            [self.encode_state(frames[:, k], frame_times[:, k], clip_ids, use_center) for k in range(frames.shape[1])], dim=1
        )


class DemoSampler:
    """Dataset transitions for the discriminator, newest frame first like the environment's history."""

    def __init__(self, motion_lib: MotionLib, character: Character, num_frames: int, dt: float) -> None:
        self.lib = motion_lib
        self.character = character
        self.num_frames = num_frames
        self.dt = dt

    def sample(self, n: int, generator: torch.Generator, clips: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """(frames (n, H, D), clip ids (n,), frame times (n, H)); clips drawn by the dataset's weights unless given."""
        lib = self.lib
        clips = lib.sample_clips(n, generator=generator) if clips is None else clips.long()
        span = (self.num_frames - 1) * self.dt
        u = torch.rand(n, dtype=torch.float64, generator=generator)
        t_end = span + u * (lib.durations[clips] - span).clamp(min=0.0)
        back = torch.arange(self.num_frames, dtype=torch.float64) * self.dt
        times = (t_end.unsqueeze(1) - back).clamp(min=0.0)  # (n, H), newest first
        flat_clips = clips.unsqueeze(1).expand(-1, self.num_frames).reshape(-1)
        state = lib.state(flat_clips, times.reshape(-1))
        frames = discriminator_observation_from_state(self.character, state).reshape(n, self.num_frames, -1)
        return frames.to(torch.float32), clips, times
