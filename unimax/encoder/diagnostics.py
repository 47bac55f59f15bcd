"""How collapsed and how uniform an encoder's features are.

- :func:`nc1` — within-class vs between-class variability, ``tr(Σ_W Σ_B⁺)/n``
  (Papyan, Han & Donoho 2020); it goes to 0 as every window of a clip maps to one point.
- :func:`cosine_stats` — pairwise cosines of the cluster centers beside the simplex-ETF
  value ``-1/(n-1)`` and the smallest angle between two centers.
- :func:`uniformity` — the paper's measure (Section 7.3): draw ``1000·n`` points
  uniformly on the sphere (normalized Gaussians), give each to its nearest center by
  cosine, and look at the spread of the per-center counts. Even a perfectly fair
  partition shows multinomial noise: with ``N = s·n`` points the counts have expected
  (population) variance ``s(1 - 1/n)`` — the *noise floor* (std ≈ 31.4 for s = 1000,
  n = 87). Variance above the floor measures unequal Voronoi cells:
  ``excess_cv = sqrt(var - floor) / s`` estimates the coefficient of variation of the
  cells' areas.
"""

from __future__ import annotations

import math

import torch

Tensor = torch.Tensor


def class_means(features: Tensor, labels: Tensor, num_classes: int) -> Tensor:
    """Mean feature of each class ``(n, E)`` (raise if a class has no sample)."""
    counts = torch.bincount(labels, minlength=num_classes)
    if (counts == 0).any():
        empty = torch.nonzero(counts == 0).flatten().tolist()
        raise ValueError(f"classes {empty} have no samples")
    sums = torch.zeros(num_classes, features.shape[1], dtype=features.dtype, device=features.device).index_add_(0, labels, features)
    return sums / counts[:, None].to(features.dtype)


def class_centers(features: Tensor, labels: Tensor, num_classes: int) -> Tensor:
    """Cluster centers ``u_i``: each class's mean feature, renormalized onto the sphere."""
    return torch.nn.functional.normalize(class_means(features, labels, num_classes), dim=-1, eps=1e-12)


def nc1(features: Tensor, labels: Tensor, num_classes: int) -> float:
    """``tr(Σ_W Σ_B⁺) / n``: Σ_W over all samples about their class mean, Σ_B of class means about the global mean."""
    h = features.to(torch.float64)
    means = class_means(h, labels, num_classes)
    within = h - means[labels]
    sigma_w = within.T @ within / h.shape[0]
    centered = means - means.mean(0, keepdim=True)
    sigma_b = centered.T @ centered / num_classes
    return float(torch.trace(sigma_w @ torch.linalg.pinv(sigma_b, hermitian=True)) / num_classes)


def pair_mask(n: int, exclude_groups: list[list[int]] | None = None) -> Tensor:
    """Upper-triangle pairs (i < j), minus pairs inside any of ``exclude_groups``."""
    mask = torch.triu(torch.ones(n, n, dtype=torch.bool), diagonal=1)
    for group in exclude_groups or []:
        for a in group:
            for b in group:
                mask[a, b] = False
    return mask


def cosine_stats(centers: Tensor, exclude_groups: list[list[int]] | None = None) -> dict[str, float]:
    """Pairwise cosines of unit centers; ``exclude_groups`` leaves out pairs inside each group."""
    c = centers.to(torch.float64)
    n = c.shape[0]
    cos = (c @ c.T)[pair_mask(n, exclude_groups)]
    if cos.numel() == 0:
        raise ValueError("cosine_stats needs at least two centers outside the excluded groups")
    max_cos = float(cos.max())
    return {
        "n": n,
        "pairs": int(cos.numel()),
        "mean": float(cos.mean()),
        "std": float(cos.std(unbiased=False)),
        "min": float(cos.min()),
        "max": max_cos,
        "etf": -1.0 / (n - 1),
        "min_angle_deg": math.degrees(math.acos(max(-1.0, min(1.0, max_cos)))),
    }


def sphere_points(num: int, dim: int, generator: torch.Generator) -> Tensor:
    """Uniform points on S^{dim-1}: normalized standard Gaussians."""
    return torch.nn.functional.normalize(torch.randn(num, dim, generator=generator, dtype=torch.float64), dim=-1)


def random_centers(n: int, dim: int, seed: int) -> Tensor:
    """``n`` independent uniform points on the sphere (the paper's non-uniform ablation)."""
    g = torch.Generator().manual_seed(int(seed))
    return sphere_points(n, dim, g).to(torch.float32)


def assign_counts(centers: Tensor, points: Tensor, chunk: int = 32768) -> Tensor:
    """How many of ``points`` (unit rows) have each center as their nearest by cosine.

    Exactly equal centers tie; the tie goes to the lowest index (``argmax`` rule), so a
    duplicated center gets nothing — which is the truth about how such centers share space.
    """
    c = torch.nn.functional.normalize(centers.to(torch.float64), dim=-1)
    counts = torch.zeros(c.shape[0], dtype=torch.long)
    for start in range(0, points.shape[0], chunk):
        z = points[start : start + chunk].to(torch.float64)
        counts += torch.bincount(torch.argmax(z @ c.T, dim=1), minlength=c.shape[0])
    return counts


def nearest_center_counts(centers: Tensor, samples_per_center: int, generator: torch.Generator, chunk: int = 32768) -> Tensor:
    """Counts of ``samples_per_center · n`` fresh uniform sphere points per nearest center."""
    n, dim = centers.shape
    total = samples_per_center * n
    counts = torch.zeros(n, dtype=torch.long)
    for start in range(0, total, chunk):
        counts += assign_counts(centers, sphere_points(min(chunk, total - start), dim, generator))
    return counts


def noise_floor(n: int, samples_per_center: int = 1000) -> dict[str, float]:
    """Count statistics of a perfectly fair partition: multinomial(N = s·n, p = 1/n)."""
    var = samples_per_center * (1.0 - 1.0 / n)
    return {"var": var, "std": math.sqrt(var)}


def duplicate_floor(n: int, distinct: int, samples_per_center: int = 1000) -> dict[str, float]:
    """Expected all-center count statistics when only ``distinct`` of ``n`` centers differ and their cells are fair.

    Each group of coincident centers has one cell: its first center gets ``s·n/distinct``
    points on average and the others none, so even a perfect encoder shows this spread.
    """
    s, k = samples_per_center, distinct
    share = s * n / k
    var = (k * ((share - s) ** 2 + share * (1.0 - 1.0 / k)) + (n - k) * s**2) / n
    return {"var": var, "std": math.sqrt(var)}


def count_stats(counts: Tensor) -> dict[str, float]:
    c = counts.to(torch.float64)
    return {
        "mean": float(c.mean()),
        "var": float(c.var(unbiased=False)),
        "std": float(c.std(unbiased=False)),
        "min": float(c.min()),
        "max": float(c.max()),
        "empty": int((counts == 0).sum()),
    }


def uniformity(centers: Tensor, samples_per_center: int = 1000, repeats: int = 1, seed: int = 1234) -> dict:
    """The paper's uniformity measure, averaged over ``repeats`` independent draws, with its noise floor."""
    if repeats < 1:
        raise ValueError(f"uniformity repeats must be >= 1, got {repeats}")
    g = torch.Generator().manual_seed(int(seed))
    n = centers.shape[0]
    draws = []
    for _ in range(repeats):
        counts = nearest_center_counts(centers, samples_per_center, g)
        draws.append(count_stats(counts))
    floor = noise_floor(n, samples_per_center)
    var = sum(d["var"] for d in draws) / repeats
    std = sum(d["std"] for d in draws) / repeats
    return {
        "n": n,
        "samples_per_center": samples_per_center,
        "repeats": repeats,
        "var": var,
        "std": std,
        "min": min(d["min"] for d in draws),
        "max": max(d["max"] for d in draws),
        "empty": max(d["empty"] for d in draws),
        "floor_var": floor["var"],
        "floor_std": floor["std"],
        "var_over_floor": var / floor["var"],
        "excess_cv": math.sqrt(max(var - floor["var"], 0.0)) / samples_per_center,
        "counts": counts.tolist(),  # the last draw, for the per-center bar chart (paper Fig. 8)
    }


def random_reference(n: int, dim: int, samples_per_center: int = 1000, seeds: int = 20) -> dict[str, float]:
    """Count std of ``n`` random centers on S^{dim-1} over ``seeds`` draws: the bar an encoder must beat."""
    stds = torch.tensor([uniformity(random_centers(n, dim, seed), samples_per_center, 1, 10_000 + seed)["std"] for seed in range(seeds)])
    return {"seeds": seeds, "std_mean": float(stds.mean()), "std_sd": float(stds.std()), "std_min": float(stds.min()), "std_max": float(stds.max())}


def distinct_classes(num_classes: int, groups: list[list[int]]) -> list[int]:
    """Class ids with every duplicate group reduced to its first member."""
    drop = {i for g in groups for i in sorted(g)[1:]}
    return [i for i in range(num_classes) if i not in drop]


def canonical_labels(labels: Tensor, groups: list[list[int]]) -> Tensor:
    """Clip ids with every member of a duplicate group replaced by the group's first clip."""
    size = max([int(labels.max()) + 1 if labels.numel() else 0, *(max(g) + 1 for g in groups)])
    canonical = torch.arange(size)
    for g in groups:
        canonical[list(g)] = min(g)
    return canonical[labels]


def accuracy_breakdown(pred: Tensor, labels: Tensor, num_classes: int, groups: list[list[int]]) -> dict[str, float]:
    """Window accuracy, its ceiling under byte-identical clips, and accuracy with the duplicates set aside.

    Windows of identical clips are identical inputs, so one prediction serves every class
    of a group: at most one class of a group of size k can be right, and the best possible
    accuracy is ``1 - Σ_groups (windows of the other k-1 clips) / W``.
    """
    counts = torch.bincount(labels, minlength=num_classes)
    correct = pred == labels
    in_dup = torch.zeros(num_classes, dtype=torch.bool)
    lost = 0
    for g in groups:
        in_dup[list(g)] = True
        lost += int(counts[list(g)].sum() - counts[list(g)].max())
    keep = ~in_dup[labels]
    merged = canonical_labels(pred, groups) == canonical_labels(labels, groups)
    total = labels.numel()
    return {
        "accuracy": float(correct.double().mean()),
        "ceiling": 1.0 - lost / total,
        "accuracy_excl_duplicates": float(correct[keep].double().mean()) if keep.any() else float("nan"),
        "accuracy_duplicates_merged": float(merged.double().mean()),
        "windows": total,
        "windows_excl_duplicates": int(keep.sum()),
    }


def nearest_neighbours(centers: Tensor, names: list[str], query: int, k: int = 5) -> list[tuple[str, float]]:
    """The ``k`` centers closest to center ``query`` by cosine (itself excluded)."""
    c = torch.nn.functional.normalize(centers.to(torch.float64), dim=-1)
    cos = c @ c[query]
    cos[query] = -math.inf
    top = torch.topk(cos, min(k, c.shape[0] - 1))
    return [(names[i], float(v)) for v, i in zip(top.values.tolist(), top.indices.tolist())]


def simplex_etf(n: int, dim: int | None = None) -> Tensor:
    """``n`` unit vectors with all pairwise cosines ``-1/(n-1)`` (needs ``dim >= n-1``)."""
    dim = n if dim is None else dim
    if dim < n - 1:
        raise ValueError(f"a simplex ETF of {n} points needs dimension >= {n - 1}, got {dim}")
    m = torch.eye(n, dtype=torch.float64) - 1.0 / n  # rank n-1, rows centered
    q, _ = torch.linalg.qr(m.T)  # orthonormal basis of R^n
    basis = q[:, : n - 1]  # spans the centered subspace
    pts = torch.nn.functional.normalize(m @ basis, dim=-1)
    out = torch.zeros(n, dim, dtype=torch.float64)
    out[:, : n - 1] = pts
    return out


def orthoplex(dim: int) -> Tensor:
    """The ``2·dim`` points ``±e_i``: equal Voronoi cells by symmetry."""
    eye = torch.eye(dim, dtype=torch.float64)
    return torch.cat([eye, -eye])
