import math

import numpy as np
import pytest

from safeteleop_gym.geometry import rotation, rotation_kernel, world_z_row

ATTITUDES = [(0.0, 0.0, 0.0), (0.1, -0.2, 2.5), (-0.4, 0.3, -1.0), (math.pi / 2, 0.01, -math.pi)]


@pytest.mark.parametrize("att", ATTITUDES)
def test_the_kernel_equals_the_numpy_rotation_bit_for_bit(att):
    np.testing.assert_array_equal(rotation_kernel(*att), rotation(*att))


@pytest.mark.parametrize("att", ATTITUDES)
def test_it_is_rz_ry_rx_and_a_rotation(att):
    roll, pitch, yaw = att
    c, s = math.cos, math.sin
    rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    ry = np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
    rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    r = rotation(*att)
    np.testing.assert_allclose(r, rz @ ry @ rx, atol=1e-15)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert world_z_row(roll, pitch) == tuple(r[2])


def test_positive_pitch_puts_the_nose_down_and_yaw_turns_left():
    assert (rotation(0.0, 0.3, 0.0) @ [1, 0, 0])[2] < 0
    np.testing.assert_allclose(rotation(0.0, 0.0, math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
