"""``safeteleop perf anchor``: the env's speed as a multiple of gym-pybullet-drones', in one run.

gym-pybullet-drones (utiasDSL, MIT) is the usual PyBullet quadrotor simulator to compare against.
This command times it and ``SafeTeleop/Quadrotor-v0`` in one process, by the process's CPU time,
interleaved over ``--rounds`` (each round times every env once, so the machine's drift between
rounds stays out of a ratio), and prints every real-time factor and each of ours over theirs,
paired by round (median and range over rounds).

* **gym-pybullet-drones**: its ``CtrlAviary`` as its ``examples/pid.py`` flies it, with its
  defaults there: PyBullet physics (``Physics.PYB``) at 240 Hz, control at 48 Hz, one CF2X, no GUI,
  no recording, no obstacles; at every control step its ``DSLPIDControl`` turns a target into the
  four RPMs (``computeControlFromState``). The target: hold 1 m of altitude and a horizontal
  velocity drawn uniformly within its speed limit (``VelocityAviary``'s: 3 % of the URDF's
  ``max_speed_kmh``) and held ``--hold`` s, like a stick.
* **SafeTeleop-Gym**: ``safeteleop perf env``'s flight (``room``, ``paper-sim`` sensors, the goal
  task, 20 Hz, random commands held ``--hold`` s, resets timed) bare and under each shield.

Theirs steps at 48 Hz and senses nothing; ours steps at 20 Hz and casts six sonar cones and an
altimeter every step. Each real-time factor is simulated seconds per CPU second of whole steps.

gym-pybullet-drones is not on PyPI: install it from its repository (:data:`INSTALL_HINT`); without
it the command says so in one line and exits with status 2. Targets (issues 12 and 18): bare
>= 6x, ``fastslam`` >= 3.5x, ``fastslam-guard`` >= 3x. ``docs/performance.md`` records the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import time
import warnings
from collections.abc import Callable

import numpy as np

from safeteleop_gym.errors import DependencyNotInstalled
from safeteleop_gym.perf import paired

#: The upstream commit whose ``CtrlAviary`` / ``DSLPIDControl`` step path the figures were taken on.
UPSTREAM_COMMIT = "00ca90a9d3ee4ae83f5654965c25c71481181e9d"
INSTALL_HINT = (
    f"pip install 'setuptools<81' git+https://github.com/utiasDSL/gym-pybullet-drones@{UPSTREAM_COMMIT[:7]}"
)
ANCHOR = "gym-pybullet-drones"
#: Our real-time factor over theirs, at least (issues 12 and 18).
TARGETS = {"none": 6.0, "fastslam": 3.5, "fastslam-guard": 3.0}

PYB_FREQ = 240  # Hz, its physics (BaseAviary's default)
CTRL_FREQ = 48  # Hz, its control (examples/pid.py's default)
ALTITUDE = 1.0  # m, held while the horizontal velocity target changes


def load_anchor() -> tuple[type, type, object]:
    """``(CtrlAviary, DSLPIDControl, DroneModel.CF2X)`` from gym-pybullet-drones, or raise.

    Raises :class:`DependencyNotInstalled` with the install line when it cannot be imported
    (including its own imports failing, e.g. ``pkg_resources`` gone from setuptools >= 81).
    """
    why = "is not installed"
    try:
        import gym_pybullet_drones  # noqa: F401

        why = "does not import"
        with warnings.catch_warnings():  # its pkg_resources import warns of deprecation
            warnings.simplefilter("ignore")
            from gym_pybullet_drones.control.DSLPIDControl import DSLPIDControl
            from gym_pybullet_drones.envs.CtrlAviary import CtrlAviary
            from gym_pybullet_drones.utils.enums import DroneModel
    except ImportError as e:
        detail = "" if why == "is not installed" else f" ({e})"
        raise DependencyNotInstalled(
            f"{ANCHOR} {why}{detail}; it is not on PyPI, install it from its repository: {INSTALL_HINT}"
        ) from e
    return CtrlAviary, DSLPIDControl, DroneModel.CF2X


def make_anchor():
    """gym-pybullet-drones' env and controller as timed: ``(CtrlAviary, DSLPIDControl)``."""
    ctrl_aviary, pid_control, cf2x = load_anchor()
    # Its constructor prints the URDF's parameters and its float64 Box bounds warn: not our output.
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = ctrl_aviary(
            drone_model=cf2x,
            num_drones=1,
            initial_xyzs=np.array([[0.0, 0.0, ALTITUDE]]),
            pyb_freq=PYB_FREQ,
            ctrl_freq=CTRL_FREQ,
            gui=False,
            record=False,
            obstacles=False,
            user_debug_gui=False,
        )
    return env, pid_control(drone_model=cf2x)


def fly_anchor(env, ctrl, obs: np.ndarray, steps: int, hold_steps: int, rng: np.random.Generator):
    """Fly ``env`` from ``obs`` ``steps`` control steps under held random velocity targets.

    Returns ``(last observation, simulated seconds)``.
    """
    speed = 0.03 * env.MAX_SPEED_KMH / 3.6  # m/s, VelocityAviary's SPEED_LIMIT
    dt = env.CTRL_TIMESTEP
    target_vel = np.zeros(3)
    for i in range(steps):
        if i % hold_steps == 0:
            target_vel = np.append(rng.uniform(-speed, speed, 2), 0.0)
        state = obs[0]
        rpm, _, _ = ctrl.computeControlFromState(
            control_timestep=dt,
            state=state,
            target_pos=np.array([state[0], state[1], ALTITUDE]),
            target_rpy=np.array([0.0, 0.0, state[9]]),
            target_vel=target_vel,
        )
        obs, _, terminated, truncated, _ = env.step(rpm.reshape(1, 4))
        if terminated or truncated:
            obs, _ = env.reset()
            ctrl.reset()
    return obs, steps * dt


def measure_anchor(
    seconds: float = 30.0,
    hold: float = 1.0,
    seed: int = 0,
    make: Callable[[], tuple] = make_anchor,
    clock: Callable[[], float] = time.process_time,
) -> dict:
    """Real-time factor by CPU time of gym-pybullet-drones flying ``seconds`` simulated s.

    ``make`` returns ``(env, controller)``; the reset and a simulated second are flown untimed.
    """
    env, ctrl = make()
    try:
        rng = np.random.default_rng(seed)
        hold_steps = max(1, round(hold / env.CTRL_TIMESTEP))
        obs, _ = env.reset(seed=seed)
        obs, _ = fly_anchor(env, ctrl, obs, round(1.0 / env.CTRL_TIMESTEP), hold_steps, rng)
        steps = max(1, round(seconds / env.CTRL_TIMESTEP))
        c0 = clock()
        _, sim = fly_anchor(env, ctrl, obs, steps, hold_steps, rng)
        cpu = clock() - c0
    finally:
        env.close()
    return {"steps": steps, "sim_s": sim, "cpu_s": cpu, "rtf_cpu": sim / cpu if cpu > 0 else float("inf")}


def paired_ratios(rounds: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per env of ours, its real-time factor over the anchor's, paired by round
    (:func:`safeteleop_gym.perf.paired.paired_ratios`), and ``rtf``, its median real-time factor.

    ``rounds``: one dict per round, name -> real-time factor by CPU time, holding :data:`ANCHOR`.
    """
    out = paired.paired_ratios(rounds, ANCHOR)
    for name, q in out.items():
        q["rtf"] = float(np.median([r[name] for r in rounds]))
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    parser.add_argument(
        "--seconds", type=float, default=30.0, help="simulated seconds per env per round (default 30)"
    )
    parser.add_argument(
        "--shields",
        default="fastslam,fastslam-guard",
        help="shields timed beside the bare env, comma-separated (default fastslam,fastslam-guard)",
    )
    parser.add_argument("--world", default="room", help="our world preset or file (default room)")
    parser.add_argument(
        "--hold", type=float, default=1.0, help="seconds each random command is held (default 1)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the commands (round r uses seed + r)")


def run(args: argparse.Namespace) -> int:
    if args.rounds <= 0 or args.seconds <= 0 or args.hold < 0:
        print("perf anchor: --rounds and --seconds must be positive, --hold non-negative")
        return 2
    from safeteleop_gym.perf.shield import measure_env
    from shields.registry import resolve_shield

    shields = [s for s in args.shields.split(",") if s]
    for name in shields:  # a misspelt shield fails now, not after the first round
        resolve_shield(name)
    load_anchor()  # before any timing: a missing anchor is one line, exit status 2
    names = ["none", *shields]
    steps = max(1, round(args.seconds / 0.05))
    print(
        f"by process CPU time, {args.rounds} rounds of {args.seconds:g} simulated s each: "
        f"{ANCHOR} CtrlAviary + DSLPIDControl ({PYB_FREQ} Hz physics, {CTRL_FREQ} Hz control); "
        f"ours in {args.world} (paper-sim, 20 Hz), commands held {args.hold:g} s; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    rounds = []
    for r in range(args.rounds):
        seed = args.seed + r
        row = {ANCHOR: measure_anchor(args.seconds, args.hold, seed)["rtf_cpu"]}
        for name in names:
            shield = None if name == "none" else name
            row[name] = measure_env(shield, args.world, steps, 200, args.hold, seed)["rtf_cpu"]
        rounds.append(row)
        print(f"round {r + 1}: " + ", ".join(f"{k} {v:.1f}x" for k, v in row.items()), flush=True)
    anchor_rtf = float(np.median([row[ANCHOR] for row in rounds]))
    print(f"{ANCHOR}: {anchor_rtf:.1f}x real time (median); load average {os.getloadavg()[0]:.1f}")
    met = True
    for name, q in paired_ratios(rounds).items():
        target = TARGETS.get(name)
        verdict = ""
        if target is not None:
            ok = q["median"] >= target
            met &= ok
            verdict = f"   target >= {target:g}x: {'met' if ok else 'not met'}"
        print(
            f"{name:<16} {q['rtf']:7.1f}x real time   {q['median']:5.2f}x {ANCHOR} "
            f"({q['min']:.2f}-{q['max']:.2f}){verdict}"
        )
    return 0 if met else 1
