"""Interval motion-progress encoding (paper Sec. 6.3).

An environment conditioned on a clip's cluster center u (not on a vMF sample around it)
adds a positional encoding of the clip's current *stage* to its state,
s̃_t = s_t + PE(⌊t / l⌋), so that the policy and the discriminator know how far into the
clip they are and the whole clip gets performed. t is the time since the clip's start —
including the offset of reference-state initialization — and l the stage length in
seconds. Once t ≥ L (the clip's duration), and in every environment whose z ≠ u, the
encoding is zero and s̃_t = s_t.

PE is Vaswani et al.'s sinusoid with the state's dimension d:
PE(p, 2i) = sin(p / 10000^{2i/d}), PE(p, 2i+1) = cos(p / 10000^{2i/d}).
Stage 0 is therefore (0, 1, 0, 1, …), distinct from the "no encoding" zero vector.
"""

from __future__ import annotations

import torch

# Times are sums of control steps (k · 1/30 s) in floating point; without a tolerance a
# time of exactly k·l can land at k·l − 1e-16 and fall into stage k − 1 (or before L).
TIME_TOLERANCE = 1e-6


def sinusoidal_encoding(positions: torch.Tensor, dim: int, base: float = 10000.0) -> torch.Tensor:
    """PE(p) for each entry of ``positions`` (N,) → (N, dim), in float64."""
    if dim <= 0:
        raise ValueError(f"encoding dimension must be positive, got {dim}")
    pos = positions.to(torch.float64).reshape(-1, 1)
    two_i = torch.arange(0, dim, 2, dtype=torch.float64)  # 2i for each sin/cos pair
    angles = pos / base ** (two_i / dim)  # (N, ceil(dim/2))
    pe = torch.zeros((pos.shape[0], dim), dtype=torch.float64)
    pe[:, 0::2] = torch.sin(angles)
    pe[:, 1::2] = torch.cos(angles[:, : dim // 2])
    return pe


def stage_index(times: torch.Tensor, stage_length: float) -> torch.Tensor:
    """⌊t / l⌋ per entry (long), with a 1e-6 s tolerance so t = k·l is stage k."""
    if stage_length <= 0:
        raise ValueError(f"stage_length must be positive seconds, got {stage_length}")
    t = times.to(torch.float64)
    if bool((t < -TIME_TOLERANCE).any()):
        raise ValueError("times since the clip's start must be >= 0")
    return torch.floor((t.clamp(min=0.0) + TIME_TOLERANCE) / stage_length).to(torch.long)


def progress_encoding(
    times: torch.Tensor,
    clip_durations: torch.Tensor,
    use_progress_mask: torch.Tensor,
    dim: int,
    stage_length: float,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """φ(t) per environment (N, dim): PE(⌊t/l⌋) where the env is conditioned on u and t < L, else 0.

    ``times`` (N,) seconds since the clip's start; ``clip_durations`` (N,) L of each env's
    clip in seconds; ``use_progress_mask`` (N,) bool, True where z = u.
    """
    if not (times.shape == clip_durations.shape == use_progress_mask.shape) or times.dim() != 1:
        raise ValueError(
            "times, clip_durations and use_progress_mask must all be (N,), got "
            f"{tuple(times.shape)}, {tuple(clip_durations.shape)}, {tuple(use_progress_mask.shape)}"
        )
    stages = stage_index(times, stage_length)
    t = times.to(torch.float64) + TIME_TOLERANCE  # the same tolerance: t = L counts as t >= L
    active = use_progress_mask.bool() & (t < clip_durations.to(torch.float64))
    pe = sinusoidal_encoding(stages, dim)
    pe = torch.where(active.unsqueeze(-1), pe, torch.zeros_like(pe))
    return pe.to(dtype=dtype, device=times.device)


def progress_embedded_state(
    states: torch.Tensor,
    times: torch.Tensor,
    clip_durations: torch.Tensor,
    use_progress_mask: torch.Tensor,
    stage_length: float,
) -> torch.Tensor:
    """s̃ = s + φ(t) for states (N, d); the encoding takes the states' dimension and dtype."""
    return states + progress_encoding(
        times, clip_durations, use_progress_mask, states.shape[-1], stage_length, dtype=states.dtype
    ).to(states.device)


class ProgressEncodingTable:
    """:func:`progress_encoding` by table lookup, for the training loop's hot path.

    PE only takes the values PE(0) … PE(K) for K = ⌊max L / l⌋, so they are computed once
    per state dimension; an encoding is then one gather and one mask.
    """

    def __init__(self, clip_durations: torch.Tensor, stage_length: float) -> None:
        if stage_length <= 0:
            raise ValueError(f"stage_length must be positive seconds, got {stage_length}")
        self.durations = clip_durations.to(torch.float64)
        self.stage_length = float(stage_length)
        self.max_stage = int(stage_index(self.durations.max().reshape(1), stage_length)[0])
        self._tables: dict[tuple[int, torch.device], torch.Tensor] = {}
        self._durations: dict[torch.device, torch.Tensor] = {self.durations.device: self.durations}

    def table(self, dim: int, device: torch.device | str = "cpu") -> torch.Tensor:
        """PE(0) … PE(K) (K + 1, dim) in float32, kept on ``device`` once asked for there."""
        key = (dim, torch.device(device))
        if key not in self._tables:
            self._tables[key] = sinusoidal_encoding(torch.arange(self.max_stage + 1), dim).to(device=key[1], dtype=torch.float32)
        return self._tables[key]

    def durations_on(self, device: torch.device) -> torch.Tensor:
        """The clips' durations on ``device`` (a GPU run's environment times and clip ids live there)."""
        if device not in self._durations:
            self._durations[device] = self.durations.to(device)
        return self._durations[device]

    def encode(self, states: torch.Tensor, times: torch.Tensor, clip_ids: torch.Tensor, use_progress_mask: torch.Tensor) -> torch.Tensor:
        """s̃ = s + φ(t) for states (N, d) of clips ``clip_ids`` at ``times`` (s since the clip's start)."""
        t = times.to(torch.float64).clamp(min=0.0) + TIME_TOLERANCE
        stages = torch.floor(t / self.stage_length).to(torch.long).clamp(max=self.max_stage)
        active = use_progress_mask.bool() & (t < self.durations_on(t.device)[clip_ids])
        pe = self.table(states.shape[-1], states.device)[stages] * active.unsqueeze(-1).to(states.dtype)
        return states + pe.to(states.dtype)
