"""A model of a tired human operator flying to a goal: late, noisy, overshooting, and sometimes absent.

The operator steers toward the goal by eye (ground truth from ``info``, as a person watching the
vehicle would see it) with a proportional law on a delayed percept, adds motor noise to the stick,
and now and then stops attending while still holding the stick where it was. Each effect has one
parameter; defaults and where they come from:

==========================  ===========  ============================================================
parameter                   default      justification
==========================  ===========  ============================================================
``reaction_time``           0.35 s       Rested simple visual reaction time is ~0.2-0.25 s and the
                                         effective delay of a human in a manual tracking loop
                                         ~0.1-0.2 s plus neuromuscular lag (McRuer & Jex 1967, "A
                                         review of quasi-linear pilot models", IEEE Trans. HFE-8);
                                         sleep loss slows psychomotor vigilance task (PVT) reaction
                                         times by ~0.1 s or more (Lim & Dinges 2008, Ann. N.Y. Acad.
                                         Sci. 1129). 0.35 s is a tired operator.
``gain``                    1.5 1/s      Commanded speed ``gain * distance`` (capped at full speed):
                                         the operator slows only inside ``max_speed / gain`` = 3.3 m.
                                         With the delay this is what makes the operator overshoot:
                                         the loop ``e' = -gain e(t - tau)`` oscillates once
                                         ``gain * tau > 1/e`` (a classic result on delay equations);
                                         here ``gain * tau = 0.53``, and the vehicle's own lag adds to it.
``heading_noise``           0.15 rad     Standard deviation of a slowly varying steering error in the
                                         horizontal direction (~9 deg). Directional errors of aimed
                                         arm movements have a standard deviation of a few degrees
                                         (Gordon, Ghilardi & Ghez 1994, Exp. Brain Res. 99); doubled
                                         for a thumb on a stick, tired.
``speed_noise``             0.10         Relative standard deviation of the stick deflection:
                                         motor noise grows in proportion to the command
                                         (signal-dependent noise, Harris & Wolpert 1998, Nature 394;
                                         force coefficient of variation ~5-10 %, Jones, Hamilton &
                                         Wolpert 2002, J. Neurophysiol. 88).
``noise_time_constant``     0.5 s        Correlation time of both noise terms: a stick moves
                                         smoothly, so the noise is band-limited (low-passed
                                         Ornstein-Uhlenbeck, :class:`agents.base.SmoothNoise`)
                                         rather than 20 Hz jitter.
``lapse_interval``          20 s         Mean time between lapses of attention (exponential).
                                         A PVT lapse is a response slower than 0.5 s; after a night
                                         without sleep subjects show of the order of one a minute
                                         (Dinges & Powell 1985, Behav. Res. Methods 17; Basner &
                                         Dinges 2011, Sleep 34). One per 20 s is a deliberately
                                         pessimistic operator, so lapses show up in short episodes.
``lapse_duration``          0.5 s +      Length of a lapse: at least the PVT threshold (0.5 s) plus
                            Exp(0.75 s)  an exponential tail (mean 1.25 s in all). During a lapse the
                                         stick stays where it was: full speed stays full speed.
==========================  ===========  ============================================================

Without a goal (task ``free``) the operator holds the vehicle still (zero command, noise-free).
Set ``reaction_time=0``, ``heading_noise=0``, ``speed_noise=0`` and ``lapse_interval=inf`` for an
ideal greedy operator.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.base import (
    DEFAULT_DT,
    DEFAULT_MAX_SPEED,
    DEFAULT_MAX_VERTICAL_SPEED,
    BasePilot,
    SmoothNoise,
    check_positive,
    goal_vector,
    velocity_to_action,
)
from agents.registry import register_pilot
from safeteleop_gym import validation
from safeteleop_gym.errors import ConfigError


def _non_negative(owner: str, **values: float) -> None:
    for key, value in values.items():
        validation.non_negative(f"{owner}.{key}", value)


class HumanModelPilot(BasePilot):
    """A tired operator flying to the goal: see the module docstring for the model and its sources.

    One control period (``dt``):

    1. perceive ``e = goal - position`` as it was ``round(reaction_time / dt)`` periods ago;
    2. intend ``v = min(max_speed, gain |e|) e / |e|`` (m/s, world frame);
    3. steer it with noise: rotate ``(vx, vy)`` by the heading error ``psi`` and scale ``v`` by
       ``1 + s``, smooth Gaussian processes (:class:`agents.base.SmoothNoise`) of time constant
       ``noise_time_constant`` and standard deviations ``heading_noise`` (rad) and ``speed_noise``;
    4. unless in a lapse: a lapse starts with probability ``1 - exp(-dt / lapse_interval)`` per
       period and lasts ``0.5 s + Exp(lapse_duration_tail)``, holding the last command.

    Parameters
    ----------
    reaction_time, gain, heading_noise, speed_noise, noise_time_constant, lapse_interval,
    lapse_duration_min, lapse_duration_tail
        See the module docstring (s, 1/s, rad, fraction, s, s, s, s).
    dt : float
        Control period, s (the environment's ``dt``).
    max_speed, max_vertical_speed : float
        The environment's scales, m/s.
    seed : int or None
        Seed of the generator behind the noise and the lapses.
    """

    name = "human-model"

    def __init__(
        self,
        reaction_time: float = 0.35,
        gain: float = 1.5,
        heading_noise: float = 0.15,
        speed_noise: float = 0.10,
        noise_time_constant: float = 0.5,
        lapse_interval: float = 20.0,
        lapse_duration_min: float = 0.5,
        lapse_duration_tail: float = 0.75,
        dt: float = DEFAULT_DT,
        max_speed: float = DEFAULT_MAX_SPEED,
        max_vertical_speed: float = DEFAULT_MAX_VERTICAL_SPEED,
        seed: int | None = None,
    ) -> None:
        check_positive(
            "human-model",
            gain=gain,
            noise_time_constant=noise_time_constant,
            dt=dt,
            max_speed=max_speed,
            max_vertical_speed=max_vertical_speed,
        )
        _non_negative(
            "human-model",
            reaction_time=reaction_time,
            heading_noise=heading_noise,
            speed_noise=speed_noise,
            lapse_duration_min=lapse_duration_min,
            lapse_duration_tail=lapse_duration_tail,
        )
        if not (isinstance(lapse_interval, (int, float, np.floating)) and lapse_interval > 0):
            raise ConfigError(
                f"human-model.lapse_interval: must be a positive number (inf: never), got {lapse_interval!r}"
            )
        self.dt = float(dt)
        self.delay_steps = int(round(reaction_time / dt))
        self.gain = float(gain)
        self.max_speed = float(max_speed)
        self.max_vertical_speed = float(max_vertical_speed)
        self._noise = SmoothNoise(np.array([heading_noise, speed_noise]), noise_time_constant, dt)
        self._lapse_p = float(-np.expm1(-dt / lapse_interval))  # 1 - exp(-dt / interval), 0 for inf
        self._lapse_min = float(lapse_duration_min)
        self._lapse_tail = float(lapse_duration_tail)
        super().__init__(seed)

    def _reset_state(self) -> None:
        self._percepts: deque[np.ndarray | None] = deque(maxlen=self.delay_steps + 1)
        self._noise.reset()
        self._error = np.zeros(2)  # (heading error rad, relative speed error)
        self._lapse_left = 0.0  # s of the current lapse still to run
        self._last = np.zeros(4)
        self.in_lapse = False
        """Whether the last command was held through a lapse of attention."""

    def _act(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        # A fixed number of draws per period keeps the random stream aligned whatever happens.
        self._error = self._noise.sample(self.rng)
        u_lapse, lapse_len = self.rng.random(), self.rng.exponential(self._lapse_tail)

        e = goal_vector(obs, info)
        self._percepts.append(None if e is None else e.copy())
        # Until the buffer fills, the oldest percept stands in (the operator saw the start pose).
        seen = self._percepts[0]

        if self._lapse_left > 0.0:
            self._lapse_left -= self.dt
            self.in_lapse = True
            return self._last
        if u_lapse < self._lapse_p:
            self._lapse_left = self._lapse_min + lapse_len - self.dt
            self.in_lapse = True
            return self._last
        self.in_lapse = False

        if seen is None:
            command = np.zeros(4)
        else:
            command = velocity_to_action(self._steer(seen), 0.0, self.max_speed, self.max_vertical_speed)
        self._last = command
        return command

    def _steer(self, e: np.ndarray) -> np.ndarray:
        """Intended velocity toward ``e`` (m/s) with the steering noise applied."""
        dist = float(np.linalg.norm(e))
        if dist < 1e-9:
            return np.zeros(3)
        v = min(self.max_speed, self.gain * dist) * e / dist  # the greedy intent
        psi, rel = self._error
        c, s = np.cos(psi), np.sin(psi)
        v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])  # heading error about z
        return v * max(0.0, 1.0 + rel)  # signal-dependent deflection error


register_pilot("human-model", HumanModelPilot, "a tired operator: delay, noise, overshoot, lapses")
