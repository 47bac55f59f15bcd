"""The demo's shipped-controller step: renders and measures a model folder, or skips when none ships."""

from __future__ import annotations

from pathlib import Path

import torch

import unimax.demo as demo
from test_eval_checkpoint import write_checkpoint


def _context(out: Path) -> demo.DemoContext:
    return demo.DemoContext(out=out, quick=True, motions=None, render=demo.QUICK)


def test_shipped_controller_step_skips_without_a_model(tmp_path, monkeypatch):
    monkeypatch.setattr(demo, "SHIPPED_BUILTIN_MODEL", tmp_path / "absent")
    ctx = _context(tmp_path / "out")
    assert demo.step_shipped_controller(ctx) is True  # the README's first command must still succeed
    assert "Skipped" in ctx.sections[-1] and not ctx.files


def test_shipped_controller_step_renders_and_measures_survival(tmp_path, monkeypatch, warrior):
    from unimax.motion.builtin_clips import builtin_manifest
    from unimax.motion.motion_lib import MotionLib

    lib = MotionLib.from_path(builtin_manifest(), warrior)
    model = tmp_path / "model"
    model.mkdir()
    write_checkpoint(model, lib, torch.nn.functional.normalize(torch.randn(lib.num_clips, 8), dim=-1))
    monkeypatch.setattr(demo, "SHIPPED_BUILTIN_MODEL", model)
    ctx = _context(tmp_path / "out")
    assert demo.step_shipped_controller(ctx) is True
    names = sorted(p.name for p in ctx.files)
    assert names == ["builtin_controller.mp4", "builtin_controller.png"]
    assert all(p.stat().st_size > 0 for p in ctx.files)
    section = ctx.sections[-1]
    assert "of rollouts stay up" in section and all(name in section for name in lib.clip_names)
