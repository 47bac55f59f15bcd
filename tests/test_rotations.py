"""Quaternion helpers against rotation matrices and closed forms."""

import math

import torch

from unimax import rotations as rot


def _random_quats(n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return rot.quat_normalize(torch.randn(n, 4, generator=g, dtype=torch.float64))


def test_rotate_matches_matrix():
    q = _random_quats(500)
    v = torch.randn(500, 3, dtype=torch.float64)
    expected = (rot.quat_to_matrix(q) @ v.unsqueeze(-1)).squeeze(-1)
    assert torch.allclose(rot.quat_rotate(q, v), expected, atol=1e-12)
    assert torch.allclose(rot.quat_rotate_inverse(q, rot.quat_rotate(q, v)), v, atol=1e-12)


def test_mul_composes_rotations():
    a, b = _random_quats(200, 1), _random_quats(200, 2)
    assert torch.allclose(rot.quat_to_matrix(rot.quat_mul(a, b)), rot.quat_to_matrix(a) @ rot.quat_to_matrix(b), atol=1e-12)


def test_axis_angle_known_value():
    q = rot.quat_from_axis_angle(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), torch.tensor(math.pi / 2, dtype=torch.float64))
    v = rot.quat_rotate(q, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))
    assert torch.allclose(v, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64), atol=1e-12)


def test_wxyz_roundtrip():
    q = _random_quats(10)
    assert torch.equal(rot.wxyz_to_xyzw(rot.xyzw_to_wxyz(q)), q)
    assert torch.equal(rot.xyzw_to_wxyz(q)[:, 0], q[:, 3])


def test_both_euler_solutions_reproduce_rotation():
    q = _random_quats(2000, 3)
    for e in rot.euler_xyz_from_quat(q):
        assert torch.allclose(rot.quat_to_matrix(rot.quat_from_euler_xyz(e)), rot.quat_to_matrix(q), atol=1e-10)
        assert (e.abs() <= math.pi + 1e-9).all()


def test_slerp_endpoints_and_midpoint():
    a, b = _random_quats(50, 4), _random_quats(50, 5)
    t0, t1 = torch.zeros(50, 1, dtype=torch.float64), torch.ones(50, 1, dtype=torch.float64)
    assert torch.allclose(rot.quat_angle_between(rot.quat_slerp(a, b, t0), a), torch.zeros(50, dtype=torch.float64), atol=1e-6)
    assert torch.allclose(rot.quat_angle_between(rot.quat_slerp(a, b, t1), b), torch.zeros(50, dtype=torch.float64), atol=1e-6)
    mid = rot.quat_slerp(a, b, torch.full((50, 1), 0.5, dtype=torch.float64))
    half = rot.quat_angle_between(a, b) / 2
    assert torch.allclose(rot.quat_angle_between(a, mid), half, atol=1e-6)
    assert torch.allclose(rot.quat_angle_between(mid, b), half, atol=1e-6)


def test_heading_removal_leaves_no_yaw():
    q = _random_quats(300, 6)
    local = rot.quat_mul(rot.heading_quat_inverse(q), q)
    assert torch.allclose(rot.heading_angle(local), torch.zeros(300, dtype=torch.float64), atol=1e-9)
    assert torch.allclose(rot.quat_mul(rot.heading_quat(q), local), q, atol=1e-12) or torch.allclose(
        rot.quat_mul(rot.heading_quat(q), local), -q, atol=1e-12
    )


def test_tan_norm_of_identity_and_exp_map_roundtrip():
    ident = torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=torch.float64)
    assert torch.allclose(rot.quat_to_tan_norm(ident), torch.tensor([[1.0, 0, 0, 0, 0, 1]], dtype=torch.float64))
    q = _random_quats(100, 7)
    back = rot.quat_from_exp_map(rot.quat_to_exp_map(q))
    assert torch.allclose(rot.quat_to_matrix(back), rot.quat_to_matrix(q), atol=1e-10)


def test_log_velocity_of_constant_rate():
    axis = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    q0 = rot.quat_from_axis_angle(axis, torch.tensor(0.3, dtype=torch.float64))
    q1 = rot.quat_from_axis_angle(axis, torch.tensor(0.5, dtype=torch.float64))
    w = rot.quat_log_velocity(q0, q1, 0.1)
    assert torch.allclose(w, torch.tensor([0.0, 2.0, 0.0], dtype=torch.float64), atol=1e-12)


def test_tan_norm_is_the_rotated_x_and_z_axes():
    q = _random_quats(300, 8)
    ex = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64).expand(300, 3)
    ez = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(300, 3)
    expected = torch.cat([rot.quat_rotate(q, ex), rot.quat_rotate(q, ez)], dim=-1)
    assert torch.allclose(rot.quat_to_tan_norm(q), expected, atol=1e-12)


def test_heading_cos_sin_and_rotation_about_z_match_the_heading_quaternion():
    q = _random_quats(300, 9)
    cos, sin = rot.heading_cos_sin(q)
    angle = rot.heading_angle(q)
    assert torch.allclose(cos, torch.cos(angle), atol=1e-12) and torch.allclose(sin, torch.sin(angle), atol=1e-12)
    v = torch.randn(300, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(10))
    assert torch.allclose(rot.rotate_about_z(v, cos, -sin), rot.quat_rotate(rot.heading_quat_inverse(q), v), atol=1e-12)
    # x axis turned straight up: no heading, as atan2(0, 0) = 0
    up = rot.quat_from_axis_angle(torch.tensor([[0.0, 1.0, 0.0]], dtype=torch.float64), torch.tensor([-math.pi / 2], dtype=torch.float64))
    assert torch.allclose(rot.quat_rotate(up, torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64)), torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64), atol=1e-12)
    c, s = rot.heading_cos_sin(up)
    assert abs(float(c) - 1.0) < 1e-6 and abs(float(s)) < 1e-6
