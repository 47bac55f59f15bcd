"""The angle from a joint rotation to the nearest one its hinge ranges allow (`unimax.character.reach`)."""

import math

import pytest
import torch

from unimax import rotations as rot
from unimax.character.reach import nearest_euler_in_range, unreachable_angles

# ASE's right hip: x [-60, 15], y [-140, 60], z [-60, 35] degrees
HIP_LO = torch.tensor([-60.0, -140.0, -60.0], dtype=torch.float64).deg2rad()
HIP_HI = torch.tensor([15.0, 60.0, 35.0], dtype=torch.float64).deg2rad()


def _grid_nearest(q: torch.Tensor, step_deg: float) -> torch.Tensor:
    """Brute force: the best of every in-range Euler triple on a grid (an upper bound on the optimum)."""
    axes = [torch.arange(float(lo), float(hi) + 1e-9, math.radians(step_deg), dtype=torch.float64) for lo, hi in zip(HIP_LO, HIP_HI)]
    grid = torch.cartesian_prod(*axes)
    grid_q = rot.quat_from_euler_xyz(grid)  # (G, 4)
    dots = (q @ grid_q.T).abs().clamp(max=1.0)  # (N, G)
    return 2.0 * torch.acos(dots.max(dim=1).values)


def test_in_range_rotation_is_reachable_exactly():
    e = torch.tensor([[-0.5, -1.0, 0.3], [0.1, 0.5, -0.9]], dtype=torch.float64)
    assert torch.equal(nearest_euler_in_range(rot.quat_from_euler_xyz(e), HIP_LO, HIP_HI), torch.zeros(2, dtype=torch.float64))


def test_single_axis_overshoot_is_the_overshoot():
    """Rx(-100°) with x allowed down to -60°: the nearest reachable rotation is Rx(-60°), 40° away."""
    q = rot.quat_from_euler_xyz(torch.tensor([[math.radians(-100.0), 0.0, 0.0]], dtype=torch.float64))
    assert math.degrees(float(nearest_euler_in_range(q, HIP_LO, HIP_HI)[0])) == pytest.approx(40.0, abs=0.05)


def test_optimum_matches_a_grid_search():
    """Random rotations outside the ranges: never worse than the best grid point, never below it by more than the grid's resolution."""
    g = torch.Generator().manual_seed(3)
    e = torch.stack([torch.empty(400, dtype=torch.float64).uniform_(-math.pi, math.pi, generator=g) for _ in range(3)], dim=-1)
    q = rot.quat_from_euler_xyz(e)
    first, second = rot.euler_xyz_from_quat(q)
    outside = ~(((first >= HIP_LO) & (first <= HIP_HI)).all(-1) | ((second >= HIP_LO) & (second <= HIP_HI)).all(-1))
    q = q[outside][:40]
    assert len(q) == 40
    ours = nearest_euler_in_range(q, HIP_LO, HIP_HI)
    grid = _grid_nearest(q, step_deg=2.5)
    assert (ours > 0).all()
    assert (ours <= grid + math.radians(0.1)).all(), torch.rad2deg(ours - grid).max()
    # a 2.5° grid lies within 2.2° (half its cell's diagonal) of any in-range point
    assert (ours >= grid - math.radians(2.2)).all()


def test_sword_shield_kick_is_out_of_reach_less_than_its_angles_say(sword_shield_dir, warrior):
    """The kick overshoots the right hip's x range by ~68° but is ~26° from a reachable hip rotation."""
    from unimax.motion.check import check_clip
    from unimax.motion.manifest import load_motion_file

    kick = check_clip(load_motion_file(sword_shield_dir / "RL_Avatar_Atk_Kick_Motion.npy"), warrior)
    assert kick.worst_limit_joint == "right_hip_x" and kick.worst_limit_violation_deg > 60.0
    assert kick.worst_unreachable_joint == "right_hip"
    assert 20.0 < kick.worst_unreachable_deg < 30.0
    block = check_clip(load_motion_file(sword_shield_dir / "RL_Avatar_Shield_BlockUp_Motion.npy"), warrior)
    assert block.worst_unreachable_deg < 3.0


def test_unreachable_angles_cover_every_joint(warrior):
    """The standing pose is reachable everywhere; one elbow bent past its range counts on that joint only."""
    from unimax.character.kinematics import local_rotations_from_dofs

    dof = torch.as_tensor(warrior.standing_qpos()[7:], dtype=torch.float64).unsqueeze(0).repeat(2, 1)
    elbow = next(j for j in warrior.joints if j.dof_count == 1)
    dof[1, elbow.dof_start] = float(warrior.dof_upper[elbow.dof_start]) + math.radians(30.0)
    angles = unreachable_angles(warrior, local_rotations_from_dofs(warrior, dof))
    assert torch.all(angles[0] == 0)
    j = warrior.joints.index(elbow)
    assert math.degrees(float(angles[1, j])) == pytest.approx(30.0, abs=0.01)
    assert torch.all(torch.cat([angles[1, :j], angles[1, j + 1 :]]) == 0)
