"""The sensor kernels (numba) equal their numpy references on random inputs."""

from __future__ import annotations

import numpy as np
import pytest

from safeteleop_gym.sensors import _kernels, _reference


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


@pytest.mark.parametrize("seed", range(5))
def test_ray_endpoints(seed):
    rng = np.random.default_rng(seed)
    n = 40
    origins, dirs = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    lengths, p, R = rng.uniform(1, 5, n), rng.normal(size=3), _rotation(rng)
    out = [np.empty((n, 3)) for _ in range(4)]
    _kernels.ray_endpoints(origins, dirs, lengths, p, R, out[0], out[1])
    _reference.ray_endpoints(origins, dirs, lengths, p, R, out[2], out[3])
    np.testing.assert_allclose(out[0], out[2], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out[1], out[3], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_nearest_echo(seed):
    rng = np.random.default_rng(seed)
    counts = rng.choice([1, 7, 13, 19], size=6)
    first = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    r = int(first[-1])
    fraction = np.where(rng.random(r) < 0.4, 1.0, rng.random(r))
    lengths = rng.uniform(1, 5, r)
    cos, spec = rng.uniform(-1, 1, r), np.where(rng.random(r) < 0.5, -1.0, 0.7)
    a, b = np.empty(6), np.empty(6)
    _kernels.nearest_echo(fraction, lengths, cos, spec, first, a)
    _reference.nearest_echo(fraction, lengths, cos, spec, first, b)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("seed", range(5))
def test_sonar_readings(seed):
    rng = np.random.default_rng(seed)
    n = 8
    nearest = np.where(rng.random(n) < 0.3, np.inf, rng.uniform(0, 6, n))
    noise, lost, due = rng.normal(0, 0.1, n), rng.random(n) < 0.2, rng.random(n) < 0.7
    lo, hi = np.full(n, 0.2), np.full(n, 5.0)
    ra, sa = np.full(n, 7.0), np.full(n, 2, dtype=np.int8)
    rb, sb = ra.copy(), sa.copy()
    _kernels.sonar_readings(nearest, noise, lost, due, lo, hi, ra, sa)
    _reference.sonar_readings(nearest, noise, lost, due, lo, hi, rb, sb)
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(sa, sb)


@pytest.mark.parametrize("seed", range(3))
def test_incidence_cosines(seed):
    rng = np.random.default_rng(seed)
    starts, ends, normals = rng.normal(size=(30, 3)), rng.normal(size=(30, 3)), rng.normal(size=(30, 3))
    a, b = np.empty(30), np.empty(30)
    _kernels.incidence_cosines(starts, ends, normals, a)
    _reference.incidence_cosines(starts, ends, normals, b)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
