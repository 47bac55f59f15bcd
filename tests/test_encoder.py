"""Stage 1: uniformity / collapse measures against known answers, training, artifact, CLI."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
import torch

from unimax.config import load_config
from unimax.encoder import diagnostics as diag
from unimax.encoder.artifact import EncoderDatasetMismatch, artifact_from_training, load_encoder_artifact, save_encoder_artifact
from unimax.encoder.config import EncoderConfig
from unimax.encoder.features import WindowDataset, build_window_dataset, window_statistics
from unimax.encoder.train import contrastive_loss, metric_loss, train_encoder

BUILTIN = Path(__file__).resolve().parents[1] / "unimax" / "motion" / "builtin" / "manifest.yaml"
SMALL_NET = ["network.frame_dim=8", "network.hidden=[64]", "network.embedding_dim=16", "uniformity.repeats=1", "train.log_every=10", "train.threads=1"]


# ------------------------------------------------------------------ uniformity measure
def test_noise_floor_matches_monte_carlo():
    n, s = 87, 1000
    g = torch.Generator().manual_seed(0)
    draws = torch.stack([torch.bincount(torch.randint(0, n, (s * n,), generator=g), minlength=n) for _ in range(100)]).double()
    mc_var = draws.var(dim=1, unbiased=False).mean().item()
    floor = diag.noise_floor(n, s)
    assert floor["var"] == pytest.approx(1000 * (1 - 1 / 87))
    assert floor["std"] == pytest.approx(31.44, abs=0.01)
    assert mc_var == pytest.approx(floor["var"], rel=0.06)  # 100 draws: relative sd of the mean ≈ 0.015


@pytest.mark.parametrize("centers", [diag.simplex_etf(12, 16), diag.orthoplex(8)], ids=["simplex-etf", "orthoplex"])
def test_symmetric_centers_sit_at_the_noise_floor(centers):
    u = diag.uniformity(centers, samples_per_center=1000, repeats=20, seed=3)
    assert u["n"] == centers.shape[0]
    assert 0.75 < u["var_over_floor"] < 1.3, u
    assert u["std"] == pytest.approx(u["floor_std"], rel=0.15)


def test_clumped_centers_have_huge_variance():
    g = torch.Generator().manual_seed(1)
    clump = torch.nn.functional.normalize(torch.tensor([1.0] + [0.0] * 15) + 0.05 * torch.randn(11, 16, generator=g), dim=-1)
    centers = torch.cat([clump, -torch.eye(16)[:1]])  # 11 centers near e_0, one alone at -e_0
    u = diag.uniformity(centers, repeats=2, seed=0)
    assert u["var_over_floor"] > 100
    assert max(u["counts"]) > 5000  # the lone center owns about half the sphere


def test_random_centers_are_measurably_less_uniform_than_an_etf():
    n, dim = 40, 64
    rand = diag.uniformity(diag.random_centers(n, dim, seed=0), repeats=3)
    etf = diag.uniformity(diag.simplex_etf(n, dim), repeats=3)
    assert rand["var_over_floor"] > 3 * etf["var_over_floor"]


def test_identical_centers_tie_to_the_lowest_index():
    c = diag.orthoplex(4)
    c = torch.cat([c, c[2:3]])  # center 8 duplicates center 2
    counts = diag.nearest_center_counts(c, 500, torch.Generator().manual_seed(0))
    assert counts[8] == 0 and counts[2] > 0
    assert int(counts.sum()) == 500 * 9


# ------------------------------------------------------------------ collapse and cosines
def test_simplex_etf_cosines():
    c = diag.simplex_etf(10, 12)
    stats = diag.cosine_stats(c)
    assert stats["mean"] == pytest.approx(-1 / 9, abs=1e-12)
    assert stats["std"] < 1e-12 and stats["etf"] == pytest.approx(-1 / 9)
    assert stats["min_angle_deg"] == pytest.approx(math.degrees(math.acos(-1 / 9)), abs=1e-6)
    with pytest.raises(ValueError, match="dimension"):
        diag.simplex_etf(10, 5)


def test_cosine_stats_excludes_pairs_inside_groups():
    c = torch.cat([diag.orthoplex(3), diag.orthoplex(3)[:1]])  # 7 centers, #6 == #0
    assert diag.cosine_stats(c)["max"] == pytest.approx(1.0)
    assert diag.cosine_stats(c, [[0, 6]])["max"] == pytest.approx(0.0, abs=1e-12)


def test_nc1_collapsed_vs_not():
    g = torch.Generator().manual_seed(0)
    n, per, dim = 8, 50, 16
    labels = torch.arange(n).repeat_interleave(per)
    means = diag.simplex_etf(n, dim)
    collapsed = means[labels] + 1e-4 * torch.randn(n * per, dim, generator=g, dtype=torch.float64)
    spread = means[labels] + 1.0 * torch.randn(n * per, dim, generator=g, dtype=torch.float64)
    assert diag.nc1(collapsed, labels, n) < 1e-6
    assert diag.nc1(spread, labels, n) > 1.0
    assert diag.nc1(collapsed, labels, n) < diag.nc1(spread, labels, n)


def test_accuracy_ceiling_with_identical_classes():
    labels = torch.tensor([0, 0, 1, 1, 2, 2, 2])  # classes 0 and 1 are identical clips
    pred = torch.tensor([0, 0, 0, 0, 2, 2, 1])
    a = diag.accuracy_breakdown(pred, labels, 3, [[0, 1]])
    assert a["ceiling"] == pytest.approx(5 / 7)
    assert a["accuracy"] == pytest.approx(4 / 7)
    assert a["accuracy_excl_duplicates"] == pytest.approx(2 / 3)
    assert a["accuracy_duplicates_merged"] == pytest.approx(6 / 7)


def test_metric_loss_is_the_mean_cross_clip_cosine():
    g = torch.Generator().manual_seed(0)
    z = torch.nn.functional.normalize(torch.randn(30, 5, generator=g, dtype=torch.float64), dim=-1)
    labels = torch.randint(0, 4, (30,), generator=g)
    cos = z @ z.T
    diff = labels[:, None] != labels[None, :]
    assert float(metric_loss(z, labels, 4)) == pytest.approx(float(cos[diff].mean()), abs=1e-12)


# ------------------------------------------------------------------ training
def synthetic_windows(num_classes: int = 6, windows: int = 25, frames: int = 12, dim: int = 7, seed: int = 0) -> WindowDataset:
    """Per-class noisy sinusoids of different frequencies/phases; windows slide over each sequence."""
    g = torch.Generator().manual_seed(seed)
    tables, index, labels = [], [], []
    offset = 0
    for c in range(num_classes):
        t = torch.arange(windows + frames - 1, dtype=torch.float32)[:, None]
        freq = 0.1 + 0.05 * torch.rand(1, dim, generator=g)
        seq = torch.sin(freq * t + c) + 0.3 * c / num_classes + 0.05 * torch.randn(t.shape[0], dim, generator=g)
        tables.append(seq)
        index.append(offset + torch.arange(windows)[:, None] + torch.arange(frames)[None, :])
        labels.append(torch.full((windows,), c))
        offset += t.shape[0]
    return WindowDataset(
        table=torch.cat(tables), index=torch.cat(index), labels=torch.cat(labels), clip_names=[f"clip{c}" for c in range(num_classes)],
        durations=[1.0] * num_classes, dataset_hash="synthetic-" + str(seed), duplicate_groups=[], feature_name="amp",
        window_frames=frames, fps=30.0, stride_frames=1, character_name="none",
    )


def _cfg(*extra: str) -> EncoderConfig:
    return load_config(EncoderConfig, None, [*SMALL_NET, *extra])


def test_window_statistics_weight_frames_by_use():
    data = synthetic_windows()
    mean, std = window_statistics(data, std_floor=1e-6)
    frames = data.windows().reshape(-1, data.feature_dim).double()
    assert torch.allclose(mean.double(), frames.mean(0), atol=1e-5)
    assert torch.allclose(std.double(), frames.std(0, unbiased=False), atol=1e-5)


def test_classification_reaches_high_accuracy_and_is_deterministic():
    data = synthetic_windows()
    cfg = _cfg("train.epochs=60", "train.seed=3")
    a = train_encoder(data, cfg, progress=False)
    b = train_encoder(data, cfg, progress=False)
    acc = float((a.logits.argmax(1) == data.labels).double().mean())
    assert acc >= 0.98
    assert torch.equal(a.centers, b.centers)
    assert [h["loss"] for h in a.history] == [h["loss"] for h in b.history]
    assert a.history[-1]["nc1"] < a.history[0]["nc1"]
    c = train_encoder(data, _cfg("train.epochs=60", "train.seed=4"), progress=False)
    assert not torch.allclose(a.centers, c.centers)


def with_duplicate_of_clip(data: WindowDataset, clip: int) -> WindowDataset:
    """``data`` plus one more clip whose windows are exactly those of ``clip`` (as in Sword&Shield)."""
    rows = data.labels == clip
    n = data.num_classes
    return dataclasses.replace(
        data, index=torch.cat([data.index, data.index[rows]]), labels=torch.cat([data.labels, torch.full((int(rows.sum()),), n)]),
        clip_names=[*data.clip_names, f"copy_of_{data.clip_names[clip]}"], durations=[*data.durations, data.durations[clip]], duplicate_groups=[[clip, n]],
    )


def test_canonical_labels_map_groups_to_their_first_clip():
    labels = torch.tensor([0, 1, 2, 3, 4, 4, 3])
    assert diag.canonical_labels(labels, [[4, 1], [3, 2]]).tolist() == [0, 1, 2, 2, 1, 1, 2]


def test_identical_clips_train_as_one_class():
    """Two classes with identical windows cap per-clip accuracy; merged they are one class that the head learns fully."""
    data = with_duplicate_of_clip(synthetic_windows(), clip=2)
    merged = train_encoder(data, _cfg("train.epochs=60", "train.seed=3"), progress=False)
    pred = merged.logits.argmax(1)
    assert float((pred == diag.canonical_labels(data.labels, data.duplicate_groups)).double().mean()) >= 0.98
    assert not (pred == data.num_classes - 1).any()  # the copy's class is never a target, so never predicted
    assert torch.allclose(merged.centers[2], merged.centers[-1])  # identical windows, one shared center
    separate = train_encoder(data, _cfg("train.epochs=60", "train.seed=3", "train.merge_identical_clips=false"), progress=False)
    ceiling = diag.accuracy_breakdown(separate.logits.argmax(1), data.labels, data.num_classes, data.duplicate_groups)["ceiling"]
    assert float((separate.logits.argmax(1) == data.labels).double().mean()) <= ceiling + 1e-12 < 0.9


def test_minibatch_and_metric_methods_train():
    data = synthetic_windows()
    mb = train_encoder(data, _cfg("train.epochs=15", "train.batch_size=32"), progress=False)
    assert float((mb.logits.argmax(1) == data.labels).double().mean()) >= 0.9
    metric = train_encoder(data, _cfg("train.epochs=40", "train.method=metric"), progress=False)
    assert metric.logits is None and metric.model.head is None
    assert metric.history[-1]["loss"] < metric.history[0]["loss"]
    assert metric.history[-1]["loss"] < -0.1  # different clips pushed apart (mean cross-clip cosine < 0)


def test_contrastive_metric_variant_separates_clips():
    data = synthetic_windows()
    r = train_encoder(data, _cfg("train.epochs=40", "train.method=metric", "train.metric_loss=contrastive", "train.metric_anchors=64"), progress=False)
    assert r.history[-1]["loss"] < 0.5 * r.history[0]["loss"]
    assert r.history[-1]["nc1"] < r.history[0]["nc1"]


def test_contrastive_loss_by_hand():
    z = torch.nn.functional.normalize(torch.tensor([[1.0, 0.0], [1.0, 0.1], [0.0, 1.0], [1.0, 0.0]]), dim=-1)
    labels = torch.tensor([0, 0, 1, 1])
    anchors = torch.tensor([0, 2])
    d2 = ((z[:, None] - z[anchors][None]) ** 2).sum(-1)
    same = labels[:, None] == labels[anchors][None]
    self_pair = torch.tensor([[True, False], [False, False], [False, True], [False, False]])
    pull = d2[same & ~self_pair].mean()
    push = ((1.0 - d2[~same].sqrt()).clamp_min(0) ** 2).mean()
    assert float(contrastive_loss(z, labels, anchors, 1.0)) == pytest.approx(float(pull + push), abs=1e-6)


def test_conv_arch_trains():
    data = synthetic_windows()
    r = train_encoder(data, _cfg("train.epochs=40", "network.arch=conv", "network.conv_channels=[8,8]", "network.conv_kernel=3"), progress=False)
    assert float((r.logits.argmax(1) == data.labels).double().mean()) >= 0.9


# ------------------------------------------------------------------ artifact
def test_artifact_round_trip_and_dataset_refusal(tmp_path):
    data = synthetic_windows()
    cfg = _cfg("train.epochs=20")
    r = train_encoder(data, cfg, progress=False)
    path = save_encoder_artifact(artifact_from_training(data, cfg, r.method, r.centers, r.model, {"note": 1}), tmp_path / "run")
    art = load_encoder_artifact(tmp_path / "run", expected_dataset_hash=data.dataset_hash)
    assert path.name == "encoder.pt"
    assert torch.equal(art.centers, r.centers) and art.clip_names == data.clip_names
    assert art.config == cfg and art.summary == {"note": 1}
    windows = data.windows(torch.arange(10))
    z = art.encode(windows)
    assert torch.allclose(z, r.features[:10], atol=1e-6)
    assert torch.allclose(z.norm(dim=1), torch.ones(10), atol=1e-5)
    assert torch.equal(art.predict(windows), r.logits[:10].argmax(1))
    assert art.predict(windows, by="center").shape == (10,)
    # a clip's frame sequence gives the same features as its gathered windows
    seq = data.table[: 25 + data.window_frames - 1]
    assert torch.allclose(art.encode_sequence(seq), r.features[:25], atol=1e-6)
    with pytest.raises(EncoderDatasetMismatch, match="retrain"):
        load_encoder_artifact(path, expected_dataset_hash="another-dataset")
    with pytest.raises(ValueError, match="expects windows"):
        art.encode(windows[:, :5])
    assert art.check_features(data) < 1e-5
    moved = dataclasses.replace(data, table=data.table + 0.1 * torch.arange(data.feature_dim) / data.feature_dim)
    with pytest.raises(EncoderDatasetMismatch, match="feature pipeline changed"):
        art.check_features(moved)


def test_random_centers_artifact_has_no_encoder(tmp_path):
    data = synthetic_windows()
    cfg = _cfg("train.method=random")
    r = train_encoder(data, cfg, progress=False)
    assert torch.allclose(r.centers.norm(dim=1), torch.ones(data.num_classes))
    save_encoder_artifact(artifact_from_training(data, cfg, "random", r.centers, None), tmp_path / "rand")
    art = load_encoder_artifact(tmp_path / "rand")
    assert torch.equal(art.centers, r.centers)
    with pytest.raises(ValueError, match="no encoder network"):
        art.encode(data.windows(torch.arange(2)))


# ------------------------------------------------------------------ real clips
@pytest.fixture(scope="module")
def builtin_windows(warrior):
    from unimax.motion.motion_lib import MotionLib

    if not BUILTIN.exists():
        pytest.skip(f"built-in clips not present at {BUILTIN}")
    return build_window_dataset(MotionLib.from_path(BUILTIN, warrior))


def test_windows_of_builtin_clips(builtin_windows, warrior):
    from unimax.envs.observations import discriminator_observation_size

    d = builtin_windows
    assert d.feature_dim == discriminator_observation_size(warrior)
    assert d.index.shape == (d.num_windows, 60)
    # every distinct sample time appears once in the table
    assert d.table.shape[0] == int(torch.unique(d.index).numel())
    assert d.windows().shape == (d.num_windows, 60, d.feature_dim)


def test_cli_train_report_compare(builtin_windows, tmp_path, capsys):
    from unimax.cli import main

    out = tmp_path / "cmp"
    sets = sum((["--set", s] for s in SMALL_NET), [])
    assert main(["encoder", "compare", "--motions", str(BUILTIN), "--out", str(out), "--epochs", "30", "--quiet", *sets]) == 0
    table = capsys.readouterr().out
    for method in ("classification", "metric", "random", "noise floor"):
        assert method in table
    for name in ("encoder.pt", "metrics.json", "report.txt", "pca.png", "curves.png", "uniformity_curve.png", "counts.png"):
        assert (out / "classification" / name).exists(), name
    metrics = json.loads((out / "classification" / "metrics.json").read_text())
    assert metrics["num_windows"] == builtin_windows.num_windows
    assert metrics["accuracy"]["accuracy"] > 0.9
    (out / "classification" / "pca.png").unlink()
    assert main(["encoder", "report", str(out / "classification"), "--replot", "--motions", str(BUILTIN)]) == 0
    assert "uniformity" in capsys.readouterr().out
    assert (out / "classification" / "pca.png").exists()
    assert main(["encoder", "report", str(out / "metric"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["method"] == "metric"
    art = load_encoder_artifact(out / "classification", expected_dataset_hash=builtin_windows.dataset_hash)
    assert art.num_clips == builtin_windows.num_classes
    from unimax.character import load_character
    from unimax.motion.motion_lib import MotionLib

    assert art.check_motion_lib(MotionLib.from_path(BUILTIN, load_character("warrior"))) < 1e-4


def test_sword_shield_windows_and_duplicates(sword_shield_lib):
    d = build_window_dataset(sword_shield_lib)
    assert d.num_windows == 6819 and d.num_classes == 87
    names = [sorted(sword_shield_lib.clip_names[i] for i in g) for g in d.duplicate_groups]
    assert sorted(n[0] for n in names) == [f"RL_Avatar_Idle_{k}(0)_Motion" for k in ("Alert", "Battle", "Ready")]
    for g in d.duplicate_groups:  # identical clips give identical windows
        a, b = (d.windows(torch.nonzero(d.labels == i).flatten()) for i in g)
        assert torch.equal(a, b)


def test_duplicate_floor_matches_simulation():
    # 8 fair orthoplex cells, two of them shared by a second (identical) center
    base = diag.orthoplex(4)
    centers = torch.cat([base, base[:2]])
    stats = [diag.count_stats(diag.nearest_center_counts(centers, 1000, torch.Generator().manual_seed(i))) for i in range(20)]
    sim_var = sum(s["var"] for s in stats) / len(stats)
    assert sim_var == pytest.approx(diag.duplicate_floor(10, 8, 1000)["var"], rel=0.05)


def test_presets_load():
    assert load_config(EncoderConfig, "encoder") == EncoderConfig()  # the preset spells out the defaults
    dense = load_config(EncoderConfig, "encoder_dense")
    assert dense.network.frame_dim == 0 and dense.network.hidden == [512, 256]
