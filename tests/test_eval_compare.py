"""``unimax compare`` on synthetic evaluations: values, budgets, "—" for what is missing, the paper's rows."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from unimax.cli import main
from unimax.eval import paper
from unimax.eval.comparison import budget_from_scalars, load_entries, paper_dataset, paper_entries
from unimax.eval.comparison_report import MISSING, markdown


def _write_run(run: Path, rows: list[tuple[int, float]]) -> Path:
    run.mkdir(parents=True)
    (run / "snapshots").mkdir()
    (run / "checkpoint.pt").write_bytes(b"")  # only its path is read
    (run / "snapshots" / "iter_000002.pt").write_bytes(b"")
    (run / "scalars.csv").write_text("samples,wall_s,style_reward\n" + "".join(f"{s},{w},0.5\n" for s, w in rows))
    return run


def _full_subject(checkpoint: str, samples: int) -> dict:
    return {
        "description": f"UniMax checkpoint {checkpoint} ({samples:,} samples, iteration 2); deterministic actions",
        "trained_samples": samples,
        "coverage": {"sources": {"sphere": {"coverage": 0.8}, "clip_features": {"coverage": 0.7}}},
        "completeness": {"completeness": 0.25, "completeness_literal": 0.5},
        "controllability": {"balanced_accuracy": 0.4, "start": "clip_start", "sampled_actions": False},
        "diversity": {"clips": {
            "A": {"conditions": {"center": {"final_spread_m": 1.0}, "vmf": {"final_spread_m": 3.0}}},
            "B": {"conditions": {"center": {"final_spread_m": 2.0}, "vmf": {"final_spread_m": 5.0}}},
        }},
    }


def _write_eval(folder: Path, subjects: dict, label: str = "Sword&Shield-like (12 clips)") -> Path:
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps({"dataset": {"label": label}, "protocols": [], "subjects": subjects}))
    return folder


def test_values_budget_and_missing(tmp_path):
    run = _write_run(tmp_path / "runs" / "r1", [(100, 10.0), (200, 20.0), (300, 30.0)])
    full = _write_eval(tmp_path / "eval_full", {"r1": _full_subject(str(run / "checkpoint.pt"), 300)})
    # a snapshot named only in the description, at a sample count that was not logged: the row before it
    part = _write_eval(tmp_path / "eval_part", {"snap": {"description": f"UniMax checkpoint {run}/snapshots/iter_000002.pt (250 samples)",
                                                          "trained_samples": 250, "survival": {"survival_rate": 1.0}}})
    entries, datasets = load_entries([full, part], base=tmp_path)
    assert [e.name for e in entries] == ["eval_full: r1", "eval_part: snap"]
    e, s = entries
    assert e.values == {"coverage_sphere": 0.8, "coverage_encoded": 0.7, "completeness_strict": 0.25, "completeness_literal": 0.5,
                        "controllability": 0.4, "spread_center": 1.5, "spread_vmf": 4.0}
    assert (e.samples, e.wall_s) == (300, 30.0)
    assert (s.samples, s.wall_s) == (250, 20.0)
    assert all(v is None for v in s.values.values())
    table = markdown(entries)
    snap_row = next(line for line in table.splitlines() if line.startswith("| eval_part"))
    assert snap_row.count(MISSING) == 7 and "0.0M" in snap_row and "0 min" in snap_row
    assert "| eval_full: r1 | 80.0% | 70.0% | 25.0% | 50.0% | 40.0% | 1.50 | 4.00 | 0.0M | 0 min |" in table
    assert paper_dataset(datasets) == "Sword&Shield"


def test_a_run_folder_alone_gives_its_budget(tmp_path):
    run = _write_run(tmp_path / "r2", [(1_000_000, 60.0), (2_000_000, 120.0)])
    (entry,), _ = load_entries([run])
    assert (entry.samples, entry.wall_s) == (2_000_000, 120.0)
    assert "| r2 | " + " | ".join([MISSING] * 7) + " | 2.0M | 2 min | not evaluated |" in markdown([entry])


def test_budget_without_scalars_keeps_samples(tmp_path):
    assert budget_from_scalars(tmp_path, 5) == (5, None)


def test_paper_rows_follow_paper_py():
    rows = {e.name: e for e in paper_entries("Sword&Shield")}
    assert rows["paper: UniMax"].values["coverage_sphere"] == paper.COVERAGE["Sword&Shield"]["UniMax (sphere)"] == 0.912
    assert rows["paper: CALM"].values["coverage_encoded"] == 0.735 and rows["paper: CALM"].values["completeness_strict"] == 0.531
    assert rows["paper: UniMax w/o Embedding Expansion"].values["coverage_sphere"] == 0.608
    assert rows["paper: UniMax w/o Embedding Expansion"].values["controllability"] is None
    assert all(e.values["completeness_strict"] is None for e in paper_entries("MSA"))  # completeness: Sword&Shield only
    assert paper_entries(None) == []


def test_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metrics.json").write_text("{not json")
    with pytest.raises(ValueError, match="bad/metrics.json: not valid JSON"):
        load_entries([bad])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="empty: neither a metrics.json"):
        load_entries([empty])


def test_cli_writes_table_and_figure(tmp_path, capsys):
    run = _write_run(tmp_path / "r1", [(100, 600.0)])
    parent = tmp_path / "eval_many"
    _write_eval(parent / "coverage", {"r1": _full_subject(str(run), 100)})
    _write_eval(parent / "survival", {"r1": {"trained_samples": 100}})
    out = tmp_path / "cmp"
    assert main(["compare", str(parent), "--out", str(out)]) == 0
    text = (out / "comparison.md").read_text()
    assert "| coverage: r1 | 80.0%" in text and "| survival: r1 |" in text and "| paper: CALM |" in text
    assert "10 min" in text  # the run's wall time at its 100 samples
    assert (out / "comparison.png").stat().st_size > 1000


def test_a_packed_model_gives_its_checkpoints_wall_time(tmp_path):
    import torch

    model = tmp_path / "models" / "m"
    model.mkdir(parents=True)
    torch.save({"samples": 4_000_000, "wall_s": 1800.0}, model / "checkpoint.pt")
    ev = _write_eval(tmp_path / "ev", {"m": {"checkpoint": str(model), "trained_samples": 4_000_000}})
    (entry,), _ = load_entries([ev])
    assert (entry.samples, entry.wall_s) == (4_000_000, 1800.0)
    # a checkpoint that stores another sample count than the evaluation is not this policy's budget
    ev2 = _write_eval(tmp_path / "ev2", {"m": {"checkpoint": str(model), "trained_samples": 5}})
    (entry2,), _ = load_entries([ev2])
    assert (entry2.samples, entry2.wall_s) == (5, None)


def test_the_sampled_z_spread_is_each_methods_own_variety_condition(tmp_path):
    """UniMax's vMF condition, CALM's encoded windows, C·ASE's sampled latents fill the same column."""
    from unimax.eval.comparison import subject_entry

    for condition in ("vmf", "encoded", "sampled"):
        clips = {"RunForward": {"conditions": {condition: {"final_spread_m": 2.0}}}, "Dodgle_Right": {"conditions": {condition: {"final_spread_m": 1.0}}}}
        entry = subject_entry("s", {"trained_samples": 1, "diversity": {"clips": clips}}, tmp_path, tmp_path)
        assert entry.values["spread_vmf"] == pytest.approx(1.5), condition
        assert entry.values["spread_center"] is None
