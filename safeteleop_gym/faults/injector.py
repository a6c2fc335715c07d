"""The fault injector: corrupts each :class:`~safeteleop_gym.SensorFrame` as a :class:`FaultConfig` says.

The environment passes every frame the backend returns through :meth:`FaultInjector.apply`
before the shield and the observation see it, so a shield meets the faults exactly as it would
meet a misbehaving vehicle. One frame goes through these stages, in order:

1. **stuck** — from ``stuck_from`` on, sonar ``stuck_sonar`` repeats the reading (range and
   status) it had in the first frame at or after that time; the stages below leave it alone.
2. **noise** — each echo (``VALID``) gains Gaussian noise of std ``noise_scale * sigma_i``
   (``sigma_i`` the sonar's own ``noise_std``), clipped into ``[min_range, max_range]``.
3. **spurious echoes** — with probability ``spurious_echo`` a sonar reports an echo at
   ``u ~ U(lo, hi)`` (clipped into its range limits) if that is shorter than what it read: a
   false near obstacle (cross-talk, multipath, a propeller's wash), never a hidden one.
4. **dropout** — with probability ``sonar_dropout`` a reading is lost: ``INVALID``, range NaN.
5. **biases** — ``yaw_bias`` is added to the IMU yaw (wrapped to [-pi, pi)), ``velocity_bias``
   to the velocity estimate (NaN, where the backend has none, stays NaN).
6. **latency** — the frame handed out is the one corrupted ``latency / dt`` periods ago, stamped
   with the current time ``t``: a consumer cannot tell the data is late, as with an unmodelled
   transport delay. Until that many frames exist, the reset frame is repeated.

Every frame handed out is a valid frame of the contract: ``VALID`` ranges are finite and within
the sonar's limits, ``NO_ECHO`` reads ``max_range``, NaN only for ``INVALID`` ranges and where
the source frame had NaN (altitude, velocity); attitude stays finite.

Randomness: three independent streams (noise, spurious echoes, dropout) spawned from the
Generator handed to the constructor or to :meth:`FaultInjector.reset`, so switching one fault
on does not reshuffle the others, and a disabled fault draws nothing. A configuration without
any fault passes frames through untouched and draws nothing at all.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.faults.profiles import FaultConfig, resolve_faults
from safeteleop_gym.sensor_frame import SensorFrame, SensorLayout, SonarStatus

DEFAULT_NOISE_STD = 0.02
"""Sonar noise std (m) that ``noise_scale`` multiplies when the suite's own is not given
(the ``paper-sim`` sonars')."""
_EPS_T = 1e-9
_VALID = np.int8(SonarStatus.VALID)
_INVALID = np.int8(SonarStatus.INVALID)


def _streams(rng: np.random.Generator | int, n: int) -> list[np.random.Generator]:
    """``n`` independent Generators derived from ``rng`` (a Generator or an integer seed)."""
    if isinstance(rng, np.random.Generator):
        try:
            return list(rng.spawn(n))  # does not consume the parent's stream
        except (AttributeError, TypeError):  # no SeedSequence behind it: draw the seeds instead
            return [np.random.default_rng(s) for s in np.random.SeedSequence(rng.integers(2**63)).spawn(n)]
    if isinstance(rng, bool) or not isinstance(rng, int | np.integer):
        raise ConfigError(f"rng: expected a numpy Generator or an integer seed, got {type(rng).__name__}")
    return [np.random.default_rng(s) for s in np.random.SeedSequence(int(rng)).spawn(n)]


class FaultInjector:
    """Applies a :class:`FaultConfig` to a stream of sensor frames (see the module docstring).

    Parameters
    ----------
    config : FaultConfig, str, dict or None
        Anything :func:`~safeteleop_gym.faults.resolve_faults` takes.
    rng : numpy.random.Generator or int
        Source of the fault draws (the env hands in its ``np_random``). :meth:`reset` may
        hand in a new one.
    dt : float
        Control period, s; the latency must be a whole number of it.
    layout : SensorLayout, optional
        Checked against ``stuck_sonar`` now (otherwise at the first frame).
    noise_std : array_like (n,) or float, optional
        Each sonar's own range noise std, m (what ``noise_scale`` multiplies); default
        :data:`DEFAULT_NOISE_STD`.

    Raises
    ------
    ConfigError
        For a bad configuration, a latency that is not a whole number of periods, or a stuck
        sonar the layout does not have.

    Examples
    --------
    >>> import numpy as np
    >>> inj = FaultInjector("harsh", np.random.default_rng(0), dt=0.05)
    >>> inj.latency_steps
    2
    """

    def __init__(
        self,
        config: FaultConfig | str | Mapping[str, Any] | None,
        rng: np.random.Generator | int,
        *,
        dt: float = 0.05,
        layout: SensorLayout | None = None,
        noise_std: np.ndarray | float | None = None,
    ) -> None:
        self.config = cfg = resolve_faults(config)
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt: must be a positive number of seconds, got {dt!r}")
        self.dt = float(dt)
        self.latency_steps = cfg.latency_steps(self.dt)
        self._noise_std = None if noise_std is None else np.asarray(noise_std, dtype=np.float64)
        if self._noise_std is not None and not np.all(np.isfinite(self._noise_std) & (self._noise_std >= 0)):
            raise ConfigError(f"noise_std: must be finite numbers >= 0 (m), got {self._noise_std.tolist()}")
        if layout is not None:
            self._check_layout(layout)
        self._rng_noise, self._rng_spurious, self._rng_dropout = _streams(rng, 3)
        self._stuck: tuple[float, np.int8] | None = None
        self._buffer: deque[SensorFrame] = deque(maxlen=self.latency_steps + 1)

    @property
    def active(self) -> bool:
        """Whether frames are changed at all."""
        return self.config.active

    def _check_layout(self, layout: SensorLayout) -> None:
        s = self.config.stuck_sonar
        if s is not None and s >= layout.n:
            raise ConfigError(
                f"faults.stuck_sonar: index {s} out of range for {layout.n} sonars (0 to {layout.n - 1})"
            )
        if self._noise_std is not None and self._noise_std.ndim and self._noise_std.shape != (layout.n,):
            raise ConfigError(
                f"noise_std: expected {layout.n} values (one per sonar), got shape {self._noise_std.shape}"
            )

    def reset(self, frame: SensorFrame, rng: np.random.Generator | int | None = None) -> SensorFrame:
        """Start an episode with its first frame; returns that frame as the faults make it.

        With ``rng``, the fault streams are re-derived from it (the env hands in its
        ``np_random`` after seeding it), so an episode depends on its seed alone.
        """
        if rng is not None:
            self._rng_noise, self._rng_spurious, self._rng_dropout = _streams(rng, 3)
        self._stuck = None
        self._buffer.clear()
        if not self.active:
            return frame
        self._check_layout(frame.layout)
        first = self._corrupt(frame)
        self._buffer.extend([first] * self._buffer.maxlen)
        return first

    def apply(self, frame: SensorFrame) -> SensorFrame:
        """The frame the shield and the observation get in place of ``frame`` (from the backend)."""
        if not self.active:
            return frame
        if not self._buffer:  # no reset: start the stream here
            return self.reset(frame)
        self._buffer.append(self._corrupt(frame))
        out = self._buffer[0]
        return out if out.t == frame.t else dataclasses.replace(out, t=frame.t)

    __call__ = apply

    def _corrupt(self, frame: SensorFrame) -> SensorFrame:
        """Stages 1-5 of the module docstring."""
        cfg = self.config
        lay = frame.layout
        n = lay.n
        rng_r = frame.sonar_range.copy()
        status = frame.sonar_status.copy()
        live = np.ones(n, dtype=bool)
        if cfg.stuck_sonar is not None and frame.t + _EPS_T >= cfg.stuck_from:
            i = cfg.stuck_sonar
            if self._stuck is None:
                self._stuck = (float(rng_r[i]), status[i])
            rng_r[i], status[i] = self._stuck
            live[i] = False
        if cfg.noise_scale > 0:
            z = self._rng_noise.standard_normal(n)
            sigma = DEFAULT_NOISE_STD if self._noise_std is None else self._noise_std
            echo = live & (status == _VALID)
            noisy = np.clip(rng_r + cfg.noise_scale * sigma * z, lay.min_range, lay.max_range)
            rng_r = np.where(echo, noisy, rng_r)
        if cfg.spurious_echo > 0:
            u = self._rng_spurious.random(n)
            lo, hi = cfg.spurious_range
            fake = np.clip(self._rng_spurious.uniform(lo, hi, n), lay.min_range, lay.max_range)
            shorter = (status != _VALID) | (fake < rng_r)
            hit = live & (u < cfg.spurious_echo) & shorter
            rng_r = np.where(hit, fake, rng_r)
            status = np.where(hit, _VALID, status).astype(np.int8)
        if cfg.sonar_dropout > 0:
            lost = live & (self._rng_dropout.random(n) < cfg.sonar_dropout)
            rng_r = np.where(lost, np.nan, rng_r)
            status = np.where(lost, _INVALID, status).astype(np.int8)
        attitude = frame.attitude
        if cfg.yaw_bias != 0:
            attitude = attitude.copy()
            attitude[2] = (attitude[2] + cfg.yaw_bias + math.pi) % (2.0 * math.pi) - math.pi
        velocity = frame.velocity
        if any(b != 0 for b in cfg.velocity_bias):
            velocity = velocity + np.asarray(cfg.velocity_bias)
        return SensorFrame(
            t=frame.t,
            sonar_range=rng_r,
            sonar_status=status,
            altitude=frame.altitude,
            attitude=attitude,
            velocity=velocity,
            layout=lay,
        )
