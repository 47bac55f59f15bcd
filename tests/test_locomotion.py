"""The locomotion protocol (unimax/eval/locomotion.py): root travel of rollouts against their clips.

The path summary is checked on paths with known answers; the protocol on the kinematic oracle,
which replays the clips and so must match them exactly (speed ratio 1, no direction or turn
error), and on the zero-action policy, whose falls must be counted rather than measured.
"""

from __future__ import annotations

import math

import pytest
import torch

from unimax import rotations as rot
from unimax.eval.config import EvalConfig, LocomotionConfig
from unimax.eval.locomotion import foot_skating, run_locomotion, travel_summary, wrap_degrees
from unimax.eval.subjects import SkillSpace, reference_subject

from conftest import HoldZeroTargets

QUIET = lambda line: None  # noqa: E731
DT = 1.0 / 30.0


def _yaw_quat(deg: torch.Tensor) -> torch.Tensor:
    """xyzw rotations about z by ``deg`` degrees."""
    half = torch.deg2rad(deg.double()) / 2
    zeros = torch.zeros_like(half)
    return torch.stack([zeros, zeros, half.sin(), half.cos()], dim=-1)


def test_a_straight_path_at_a_known_speed_direction_and_turn():
    # facing 90° (world +y), moving at 2 m/s toward world 120°: 30° left of the heading; turning to 60°
    t = torch.arange(31, dtype=torch.float64) * DT
    direction = torch.tensor([math.cos(math.radians(120)), math.sin(math.radians(120))], dtype=torch.float64)
    pos = torch.zeros(1, 31, 3, dtype=torch.float64)
    pos[0, :, :2] = 2.0 * t[:, None] * direction
    yaw = 90.0 - 30.0 * t / t[-1]
    s = travel_summary(pos, _yaw_quat(yaw)[None], DT)
    assert float(s["ground_speed"]) == pytest.approx(2.0, rel=1e-9)
    assert float(s["travel_speed"]) == pytest.approx(2.0, rel=1e-9)
    assert float(s["direction_deg"]) == pytest.approx(30.0, abs=1e-6)
    assert float(s["turn_deg"]) == pytest.approx(-30.0, abs=1e-6)
    assert rot.heading_cos_sin(_yaw_quat(torch.tensor([90.0])))[1].item() == pytest.approx(1.0)


def test_out_and_back_counts_the_path_but_not_the_travel_and_lengths_cut_it():
    # 1 m/s along +x for 15 steps, then back: ground speed 1, net travel 0; cut at 15 steps: travel 1 m/s
    x = torch.cat([torch.arange(16), 15 - torch.arange(1, 16)]).double() * DT
    pos = torch.zeros(1, 31, 3, dtype=torch.float64)
    pos[0, :, 0] = x
    q = _yaw_quat(torch.zeros(31))[None]
    full = travel_summary(pos, q, DT)
    assert float(full["ground_speed"]) == pytest.approx(1.0) and float(full["travel_speed"]) == pytest.approx(0.0, abs=1e-9)
    half = travel_summary(pos, q, DT, lengths=torch.tensor([15]))
    assert float(half["travel_speed"]) == pytest.approx(1.0) and float(half["direction_deg"]) == pytest.approx(0.0)


def test_foot_skating_counts_low_steps_only():
    # foot 0 planted at 5 cm for 10 steps, then slides at 0.6 m/s for 10 low steps, then lifts to 30 cm;
    # foot 1 swings at 3 m/s, always above the threshold (8 cm): mean over the 20 low steps = 0.3 m/s
    feet = torch.zeros(1, 31, 2, 3, dtype=torch.float64)
    feet[0, :, :, 2] = 0.05
    feet[0, 11:21, 0, 0] = 0.6 * DT * torch.arange(1, 11, dtype=torch.float64)
    feet[0, 21:, 0, 0] = feet[0, 20, 0, 0]
    feet[0, 21:, 0, 2] = 0.30
    feet[0, :, 1, 0] = 3.0 * DT * torch.arange(31, dtype=torch.float64)
    feet[0, :, 1, 2] = 0.20
    low = torch.tensor([[0.08, 0.08]])
    skate, share = foot_skating(feet, low, DT)
    assert float(skate) == pytest.approx(0.3, rel=1e-9) and float(share) == pytest.approx(20 / 60)
    cut, _ = foot_skating(feet, low, DT, lengths=torch.tensor([10]))  # the planted part only
    assert float(cut) == pytest.approx(0.0, abs=1e-12)
    never, none = foot_skating(feet, torch.tensor([[0.01, 0.01]]), DT)
    assert math.isnan(float(never)) and float(none) == 0.0


def test_wrap_degrees():
    assert wrap_degrees(torch.tensor([190.0, -190.0, 360.0, 45.0])).tolist() == [-170.0, 170.0, 0.0, 45.0]


def _space(lib) -> SkillSpace:
    return SkillSpace(dim=8, centers=torch.nn.functional.normalize(torch.randn(lib.num_clips, 8, generator=torch.Generator().manual_seed(0)), dim=-1))


def test_the_oracle_travels_like_the_sword_and_shield_clips(sword_shield_lib):
    cfg = EvalConfig().locomotion
    m = run_locomotion(reference_subject("oracle", sword_shield_lib), sword_shield_lib, _space(sword_shield_lib), cfg, log=QUIET).metrics
    assert m["rollouts_fallen"] == 0 and m["moving_clips"] >= 9
    assert m["travel_speed_ratio_mean"] == pytest.approx(1.0, abs=1e-4)
    assert m["direction_error_mean_deg"] < 0.1 and m["turn_error_mean_deg"] < 0.1 and m["ground_speed_error_mean"] < 1e-4
    # the replay's feet are the clip's: the same skating, and the captured fighter plants them (< 0.3 m/s)
    assert m["foot_skate_mean"] == pytest.approx(m["foot_skate_clips_mean"], abs=1e-4) and m["foot_skate_clips_mean"] < 0.3
    run = m["per_clip"]["RL_Avatar_RunForward_Motion"]["reference"]
    # the fighter runs with its body turned: its travel is ~49° left of the pelvis heading, at ~1.6 m/s
    assert 40.0 < run["direction_deg"] < 58.0 and 1.3 < run["travel_speed"] < 1.9


def test_falls_are_counted_not_measured(warrior):
    from pathlib import Path

    from unimax.motion.motion_lib import MotionLib

    lib = MotionLib.from_path(Path(__file__).resolve().parents[1] / "unimax/motion/builtin/manifest.yaml", warrior)
    cfg = EvalConfig().locomotion
    zero = run_locomotion(reference_subject("zero", lib, sim_threads=1), lib, _space(lib), cfg, log=QUIET).metrics
    measured = [e for e in zero["per_clip"].values() if "rollout" in e]
    assert zero["rollouts_fallen"] >= 3 and len(measured) == lib.num_clips - zero["rollouts_fallen"]
    oracle = run_locomotion(reference_subject("oracle", lib), lib, _space(lib), cfg, log=QUIET).metrics
    assert oracle["rollouts_fallen"] == 0 and oracle["ground_speed_error_mean"] < 1e-6 and oracle["turn_error_mean_deg"] < 1e-6
    assert "skipped" in oracle["sphere"] and "skipped" in oracle["held_centers"]  # a replay of the clips ignores z
    held = zero["held_centers"]
    assert held["rollouts"] == lib.num_clips and held["fallen"] >= lib.num_clips // 2
    assert sum("fallen" in e for e in held["per_clip"].values()) == held["fallen"]
    assert zero["sphere"]["fallen"] >= zero["sphere"]["rollouts"] // 2  # the zero-action character collapses from standing too


def test_sphere_travel_of_a_character_that_stands_still(warrior):
    from pathlib import Path

    from unimax.eval.subjects import PolicySubject
    from unimax.motion.motion_lib import MotionLib

    lib = MotionLib.from_path(Path(__file__).resolve().parents[1] / "unimax/motion/builtin/manifest.yaml", warrior)
    cfg = LocomotionConfig(sphere_rollouts=8, max_seconds=2.0)
    stand = PolicySubject("stand", HoldZeroTargets(warrior), warrior, lib, sim_threads=1)
    sph = run_locomotion(stand, lib, _space(lib), cfg, log=QUIET).metrics["sphere"]
    assert sph["fallen"] == 0 and sph["rollouts"] == 8 and sph["seconds"] == pytest.approx([1.0, 2.0])
    assert sph["travel_speed_max"] < 0.05 and sph["turn_abs_mean_deg"] < 2.0, sph
    # each center held: the stander goes nowhere under any of them; the built-in clips stay on the spot
    # (none travels 0.3 m/s), so there is no speed ratio to average
    held = run_locomotion(stand, lib, _space(lib), cfg, log=QUIET).metrics["held_centers"]
    assert held["fallen"] == 0 and held["rollouts"] == lib.num_clips and held["seconds"] == pytest.approx([1.0, 2.0]), held
    assert all(e["travel_speed"] < 0.05 for e in held["per_clip"].values())
    assert held["moving_clips"] == 0 and "travel_speed_ratio_mean" not in held
