"""Rotation helpers: known matrices, inverses, and the up-axis convention."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from manicast.data.rotations import (
    UP_AXES,
    axis_angle_to_matrix,
    axis_rotation,
    euler_to_matrix,
    matrix_to_euler,
    quaternion_to_matrix,
    up_axis_rotation,
)

HALF_PI = np.pi / 2


def test_axis_rotation_quarter_turns() -> None:
    x, y, z = np.eye(3)
    np.testing.assert_allclose(axis_rotation("z", HALF_PI) @ x, y, atol=1e-12)
    np.testing.assert_allclose(axis_rotation("x", HALF_PI) @ y, z, atol=1e-12)
    np.testing.assert_allclose(axis_rotation("Y", HALF_PI) @ z, x, atol=1e-12)


def test_euler_multiplies_in_listed_order() -> None:
    # R = Rz(90) @ Rx(90): x stays x under Rx, then becomes y; y -> z under Rx, z is kept by Rz.
    r = euler_to_matrix(np.array([HALF_PI, HALF_PI]), "ZX")
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix(np.zeros((4, 0)), ""), np.broadcast_to(np.eye(3), (4, 3, 3)))


def test_matrix_to_euler_inverts_euler() -> None:
    rng = np.random.default_rng(0)
    angles = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], size=(50, 3))
    for axes in ("ZYX", "XYZ", "ZXY", "YZX"):
        back = matrix_to_euler(euler_to_matrix(angles, axes), axes)
        np.testing.assert_allclose(euler_to_matrix(back, axes), euler_to_matrix(angles, axes), atol=1e-12)
        np.testing.assert_allclose(back, angles, atol=1e-9)
    with pytest.raises(ValueError, match="distinct"):
        matrix_to_euler(np.eye(3), "ZYZ")


def test_matrix_to_euler_at_gimbal_lock_rebuilds_the_matrix() -> None:
    locked = euler_to_matrix(np.array([[0.3, HALF_PI, -0.2], [1.0, -HALF_PI, 0.5]]), "ZYX")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = matrix_to_euler(locked, "ZYX")
    np.testing.assert_allclose(euler_to_matrix(back, "ZYX"), locked, atol=1e-9)


def test_axis_angle_matches_axis_rotation_and_zero_is_identity() -> None:
    vec = np.array([[0.0, 0.0, HALF_PI], [0.3, 0.0, 0.0], [0.0, 0.0, 0.0]])
    r = axis_angle_to_matrix(vec)
    np.testing.assert_allclose(r[0], axis_rotation("z", HALF_PI), atol=1e-12)
    np.testing.assert_allclose(r[1], axis_rotation("x", 0.3), atol=1e-12)
    np.testing.assert_allclose(r[2], np.eye(3))


def test_quaternion_orders() -> None:
    s = np.sqrt(0.5)
    xyzw = np.array([0.0, 0.0, s, s])  # 90 degrees about z
    np.testing.assert_allclose(quaternion_to_matrix(xyzw), axis_rotation("z", HALF_PI), atol=1e-12)
    wxyz = np.array([s, 0.0, 0.0, s])
    np.testing.assert_allclose(
        quaternion_to_matrix(wxyz, scalar_first=True), axis_rotation("z", HALF_PI), atol=1e-12
    )


@pytest.mark.parametrize("up", UP_AXES)
def test_up_axis_rotation_is_proper_and_sends_up_to_z(up: str) -> None:
    r = up_axis_rotation(up)
    source_up = np.zeros(3)
    source_up["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    np.testing.assert_allclose(r @ source_up, [0, 0, 1], atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_y_up_mapping_is_x_minus_z_y() -> None:
    np.testing.assert_allclose(up_axis_rotation("y") @ [1.0, 2.0, 3.0], [1.0, -3.0, 2.0])
    with pytest.raises(ValueError, match="up_axis"):
        up_axis_rotation("up")
