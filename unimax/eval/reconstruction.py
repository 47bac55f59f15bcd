"""The reconstruction score (paper Eq. 8, from NCP): how well generated motion reproduces each reference frame.

For a reference frame f* and a generated frame f (features: :mod:`unimax.eval.features`)

    r^jp(f*, f) = exp(-k_pose · (1/B) Σ_b ||p_b* - p_b||²)      (B bodies, heading frame)
    r^v(f*, f)  = exp(-k_vel  · ||v* - v||²)                    (root velocity, heading frame)
    s(f*)       = max_f [ w_pose · r^jp + w_vel · r^v ]          (w = 0.5, 0.5 in the paper)

Defaults (:class:`ScoreConstants`) and why: NCP (Zhu et al. 2023) defines the score
with a joint-position and a root-velocity term but its constants were not found in
any source we could read, so we take the two constants the field's tracking rewards
descend from, DeepMimic's (Peng et al. 2018): 40 on squared end-effector position
error (m²) and 10 on squared centre-of-mass velocity error ((m/s)²). Here 40 applies to
the *mean* squared error over all bodies, so the score does not depend on the number of
bodies (warrior 17, humanoid 15): an RMS body error of 10 cm gives r^jp = 0.67, 20 cm
0.20, 30 cm 0.03; a root-velocity error of 0.2 m/s gives r^v = 0.67, 0.5 m/s 0.08.
A frame counts as reconstructed when s > 0.5, i.e. r^jp + r^v > 1: close in both pose
and velocity, or nearly exact in one. :func:`sensitivity` reports how the coverage
figure moves when either constant is scaled.

Computation is exact (every pair is scored) and chunked: squared distances come from
one matrix product each, ``||a - b||² = ||a||² + ||b||² - 2 a·b``, with the norms and
the constants folded into two extra columns, so a chunk of ``exp(X) + exp(Y)`` costs two
small GEMMs and a few element-wise passes and the big matrix is never stored. Frames are
centred on the reference mean first, which keeps the expansion's cancellation error far
below the scores' resolution (~1e-6).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import torch

from unimax.eval.features import FrameFeatures
from unimax.torch_threads import torch_threads

Tensor = torch.Tensor

DEFAULT_QUERY_CHUNK = 128
DEFAULT_KEY_CHUNK = 2048


@dataclass
class ScoreConstants:
    """Constants of the reconstruction score (see the module docstring for the defaults' origin)."""

    k_pose: float = 40.0  # 1/m², on the mean over bodies of the squared position error
    k_vel: float = 10.0  # s²/m², on the squared root-velocity error
    w_pose: float = 0.5
    w_vel: float = 0.5
    threshold: float = 0.5  # a reference frame is "reconstructed" when its score exceeds this

    def __post_init__(self) -> None:
        for name in ("k_pose", "k_vel", "w_pose", "w_vel"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"score constant {name} must be a finite number >= 0, got {value}")
        if self.w_pose + self.w_vel <= 0:
            raise ValueError("at least one of w_pose, w_vel must be positive")

    @property
    def max_score(self) -> float:
        return self.w_pose + self.w_vel

    def scaled(self, k_pose: float = 1.0, k_vel: float = 1.0) -> "ScoreConstants":
        return replace(self, k_pose=self.k_pose * k_pose, k_vel=self.k_vel * k_vel)


@dataclass
class BestMatch:
    """For each query frame: the best score over all key frames, and (optionally) which key gave it."""

    score: Tensor  # (Q,) float32
    index: Tensor | None  # (Q,) long, into the keys


def pair_scores(a: FrameFeatures, b: FrameFeatures, constants: ScoreConstants) -> Tensor:
    """The full (len(a), len(b)) score matrix straight from the definition, in float64 (small inputs, tests)."""
    _check_compatible(a, b)
    nb = a.num_bodies
    dp = (a.pose.double()[:, None, :] - b.pose.double()[None, :, :]).square().sum(-1) / nb
    dv = (a.root_vel.double()[:, None, :] - b.root_vel.double()[None, :, :]).square().sum(-1)
    return constants.w_pose * torch.exp(-constants.k_pose * dp) + constants.w_vel * torch.exp(-constants.k_vel * dv)


def _check_compatible(a: FrameFeatures, b: FrameFeatures) -> None:
    if a.pose.shape[1] != b.pose.shape[1]:
        raise ValueError(f"frames of different characters: {a.num_bodies} vs {b.num_bodies} bodies")


# exp() of arguments below ~-87 (float32 underflow) takes a slow path, ~70x slower than the
# vectorized one even with denormals flushed; clamping the exponent there changes a term by
# at most exp(-80) ~ 2e-35, far below the score's float32 resolution.
EXP_FLOOR = -80.0


def _augment(q: Tensor, k: Tensor, scale: float, log_weight: float, key_chunk: int) -> tuple[Tensor, list[Tensor]]:
    """Query rows [q, |q|², 1] and key columns scale·[-2k, 1, |k|²] + [0, 0, log w], split into chunks.

    Their product is ``log w - scale · ||q - k||²``.
    """
    q64, k64 = q.double(), k.double()
    ones_q = torch.ones(q64.shape[0], 1, dtype=torch.float64)
    ones_k = torch.ones(k64.shape[0], 1, dtype=torch.float64)
    qa = torch.cat([q64, q64.square().sum(1, keepdim=True), ones_q], 1).to(torch.float32)
    ka = -scale * torch.cat([-2.0 * k64, ones_k, k64.square().sum(1, keepdim=True)], 1)
    ka[:, -1] += log_weight
    ka = ka.to(torch.float32).T.contiguous()  # (D + 2, K)
    return qa, [ka[:, j : j + key_chunk].contiguous() for j in range(0, ka.shape[1], key_chunk)]


def _scan(terms, best: Tensor, index: Tensor | None, rows: range, query_chunk: int, key_chunk: int) -> None:
    """Best score (and key index) for query rows ``rows``, written into ``best``/``index`` in place."""
    num_key_chunks = len(terms[0][1])
    bufs = [torch.empty(query_chunk, key_chunk, dtype=torch.float32) for _ in terms]
    for c in range(num_key_chunks):  # outer loop over keys: a key chunk stays in cache for all queries
        kc = terms[0][1][c].shape[1]
        j0 = c * key_chunk
        for i in range(rows.start, rows.stop, query_chunk):
            n = min(query_chunk, rows.stop - i)
            out = None
            for (qa, kchunks), buf in zip(terms, bufs):
                x = buf if (n, kc) == tuple(buf.shape) else torch.empty(n, kc)
                torch.mm(qa[i : i + n], kchunks[c], out=x)
                x.clamp_(min=EXP_FLOOR).exp_()
                if out is None:
                    out = x
                else:
                    out.add_(x)
            seg = best[i : i + n]
            if index is not None:
                val, arg = out.max(dim=1)
                better = val > seg
                seg[better] = val[better]
                index[i : i + n][better] = arg[better] + j0
            else:
                torch.maximum(seg, out.amax(dim=1), out=seg)


def best_match(
    queries: FrameFeatures,
    keys: FrameFeatures,
    constants: ScoreConstants,
    with_index: bool = False,
    query_chunk: int = DEFAULT_QUERY_CHUNK,
    key_chunk: int = DEFAULT_KEY_CHUNK,
    center: FrameFeatures | None = None,
    threads: int | None = None,
) -> BestMatch:
    """max over ``keys`` of the pair score, for every query frame (exact; the score is symmetric).

    ``center`` (one frame, default: the queries' mean) is subtracted from both sides
    before expanding the squared distances. Chunk sizes trade cache use against call
    overhead; 128 x 2048 float32 blocks (1 MiB) stay in a core's L2 cache. ``threads``
    worker threads (default: torch's thread count) split the query rows.
    """
    _check_compatible(queries, keys)
    nq, nk = len(queries), len(keys)
    best = torch.full((nq,), -1.0, dtype=torch.float32)
    index = torch.full((nq,), -1, dtype=torch.long) if with_index else None
    if nq and not nk:
        raise ValueError("no key frames to compare with")
    if nq == 0:
        return BestMatch(best, index)
    if center is None:
        center = _mean_frame(queries)

    terms = []  # (query rows, key column chunks) of every term with a positive weight
    nb = queries.num_bodies
    if constants.w_pose > 0:
        terms.append(_augment(queries.pose - center.pose, keys.pose - center.pose, constants.k_pose / nb, math.log(constants.w_pose), key_chunk))
    if constants.w_vel > 0:
        terms.append(_augment(queries.root_vel - center.root_vel, keys.root_vel - center.root_vel, constants.k_vel, math.log(constants.w_vel), key_chunk))

    workers = max(1, min(int(threads or torch.get_num_threads()), -(-nq // query_chunk)))
    per = -(-nq // workers)
    per = -(-per // query_chunk) * query_chunk  # whole chunks per worker
    ranges = [range(s, min(s + per, nq)) for s in range(0, nq, per)]
    # one intra-op thread per worker: each block operation is small (~50 µs), and on a shared,
    # oversubscribed machine a per-operation barrier across torch's threads costs a scheduler
    # time slice each time (measured here: 5-10x slower with 2 intra-op threads)
    with torch_threads(1), torch.no_grad():
        if len(ranges) == 1:
            _scan(terms, best, index, ranges[0], query_chunk, key_chunk)
        else:
            with ThreadPoolExecutor(max_workers=len(ranges)) as pool:
                for f in [pool.submit(_scan, terms, best, index, r, query_chunk, key_chunk) for r in ranges]:
                    f.result()
    best.clamp_(0.0, constants.max_score)  # rounding can put an exact match a hair above the maximum
    return BestMatch(best, index)


def reconstruction_scores(reference: FrameFeatures, generated: FrameFeatures, constants: ScoreConstants, **chunks) -> Tensor:
    """s(f*) of every reference frame against all generated frames (paper Eq. 8)."""
    return best_match(reference, generated, constants, **chunks).score


def closest_reference(generated: FrameFeatures, reference: FrameFeatures, constants: ScoreConstants, **chunks) -> BestMatch:
    """For each generated frame, the reference frame with the highest score (completeness marks these covered)."""
    return best_match(generated, reference, constants, with_index=True, center=_mean_frame(reference), **chunks)


def _mean_frame(f: FrameFeatures) -> FrameFeatures:
    return FrameFeatures(f.pose.double().mean(0, keepdim=True).float(), f.root_vel.double().mean(0, keepdim=True).float())


# --------------------------------------------------------------------------- summaries
def score_histogram(scores: Tensor, bins: int = 20, max_score: float = 1.0) -> dict:
    """Counts of reference frames per score bin on [0, max_score] (paper Fig. 4)."""
    edges = torch.linspace(0.0, max_score, bins + 1, dtype=torch.float64)
    idx = torch.clamp(torch.bucketize(scores.double(), edges, right=True) - 1, 0, bins - 1)
    counts = torch.bincount(idx, minlength=bins)
    return {"edges": [float(e) for e in edges], "counts": [int(c) for c in counts]}


def coverage_summary(scores: Tensor, clip_ids: Tensor, clip_names: list[str], threshold: float, bins: int = 20, max_score: float = 1.0) -> dict:
    """Fraction of reference frames with s > threshold, overall and per clip, plus the histogram."""
    if scores.shape != clip_ids.shape:
        raise ValueError(f"scores {tuple(scores.shape)} and clip_ids {tuple(clip_ids.shape)} differ")
    covered = scores > threshold
    n = len(clip_names)
    frames = torch.bincount(clip_ids, minlength=n)
    hits = torch.bincount(clip_ids, weights=covered.double(), minlength=n)
    mean = torch.bincount(clip_ids, weights=scores.double(), minlength=n) / frames.clamp_min(1)
    per_clip = {
        name: {"frames": int(frames[i]), "coverage": float(hits[i] / max(int(frames[i]), 1)), "mean_score": float(mean[i])}
        for i, name in enumerate(clip_names)
    }
    return {
        "threshold": threshold,
        "frames": int(scores.numel()),
        "coverage": float(covered.double().mean()) if scores.numel() else 0.0,
        "mean_score": float(scores.double().mean()) if scores.numel() else 0.0,
        "clip_coverage_mean": float(torch.tensor([v["coverage"] for v in per_clip.values()]).mean()) if n else 0.0,
        "per_clip": per_clip,
        "histogram": score_histogram(scores, bins, max_score),
        "coverage_at_thresholds": {f"{t:.1f}": float((scores > t).double().mean()) for t in (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)},
    }


def sensitivity(reference: FrameFeatures, generated: FrameFeatures, constants: ScoreConstants, factors: list[float], **chunks) -> list[dict]:
    """Coverage (s > threshold) when k_pose or k_vel alone is multiplied by each factor (1 = the defaults)."""
    rows = []
    seen: dict[tuple[float, float], float] = {}
    for which in ("k_pose", "k_vel"):
        for f in sorted(set([1.0, *factors])):
            key = (f, 1.0) if which == "k_pose" else (1.0, f)
            if key not in seen:
                c = constants.scaled(*key)
                seen[key] = float((reconstruction_scores(reference, generated, c, **chunks) > constants.threshold).double().mean())
            c = constants.scaled(*key)
            rows.append({"varied": which, "factor": f, "k_pose": c.k_pose, "k_vel": c.k_vel, "coverage": seen[key]})
    return rows
