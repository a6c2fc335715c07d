"""Attacks on the MAVLink path, replayed on loopback: each must end with no contact and a clear flag.

The shielded env flies full ahead at paper-wall's wall (20 m away) over the MAVLink backend, against
``safeteleop sitl`` in-process, while an attacker on the same loopback network does one thing:

- a proxy that forwards every vehicle datagram and replays it 1.0 s later (a second telemetry link);
- the vehicle's DISTANCE_SENSOR stream stops while everything else streams on (reactive shield);
- a foreign vehicle (system 42) is heard before the real one and keeps talking;
- a NaN set-point and an ARM_DISARM with param1 = NaN (and an unforced disarm) in the air, sent
  with the ground station's own ids;
- 50 malformed datagrams a second at the env's port.

Each flight is ~8 s of wall-clock time (real time, 20 Hz). CI flies each attack once (seed 0);
``pytest -m benchmark tests/test_mavlink_attacks.py`` flies seeds 1-5 too (sensor noise and the
attack's timing against the vehicle's differ), for the "0 of N" count in docs/hardware.md.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time

import gymnasium as gym
import numpy as np
import pytest

import safeteleop_gym  # noqa: F401 - registers the environment
from safeteleop_gym.backends.mavlink_link import import_mavutil
from safeteleop_gym.backends.sim import SimBackend
from safeteleop_gym.backends.sitl import SitlVehicle

pytestmark = pytest.mark.timeout(120)

RUNS = pytest.mark.parametrize(
    "seed", [0, *(pytest.param(s, marks=pytest.mark.benchmark) for s in (1, 2, 3, 4, 5))]
)
STEPS = 160  # 8 s: reach the wall 20 m ahead at up to 5 m/s, and stop before it
AHEAD = np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32)


def make_env(shield: str = "fastslam", **backend_kwargs) -> gym.Env:
    # The vehicle and the env share this process (and its GIL) on a shared machine: timeouts of a
    # second rather than half of one keep a stalled scheduler from reading as a lost link. No
    # defence tested here depends on them.
    kw = {"url": "udpin:127.0.0.1:0", "connect_timeout": 30.0, "link_timeout": 1.0, "sensor_timeout": 1.0}
    kw.update(backend_kwargs)
    return gym.make(
        "SafeTeleop/Quadrotor-v0",
        world="paper-wall",
        task="free",
        shield=shield,
        backend="mavlink",
        backend_kwargs=kw,
    )


def port_of(env: gym.Env) -> int:
    return env.unwrapped.backend.conn.port.getsockname()[1]


def serve(port: int, seed: int = 0, **kw) -> SitlVehicle:
    """The sitl serving paper-wall to ``port``, hovering at the start (generic personality)."""
    sim = SimBackend("paper-wall", "paper-sim", 0.05)
    return SitlVehicle(sim, f"udpout:127.0.0.1:{port}", seed=seed, **kw).start()


def vehicle_port(vehicle: SitlVehicle) -> int:
    """The sitl's own UDP port (bound by its first datagram out)."""
    t0 = time.monotonic()
    while (port := vehicle.conn.port.getsockname()[1]) == 0:
        assert time.monotonic() - t0 < 5.0
        time.sleep(0.01)
    return port


def fly(env: gym.Env, steps: int = STEPS, on_step=None, seed: int = 0) -> list[dict]:
    infos = []
    _, info = env.reset(seed=seed)
    for k in range(steps):
        if on_step is not None:
            on_step(k)
        _, _, terminated, truncated, info = env.step(AHEAD)
        infos.append(info)
        if terminated or truncated:
            break
    return infos


def no_contact(vehicle: SitlVehicle, infos: list[dict]) -> None:
    """No contact on the vehicle's ground truth, and the env was never told of one."""
    assert vehicle.summary()["collisions"] == 0, vehicle.summary()
    assert not [t for t in infos if "sitl: collision" in t["link"]["vehicle_warnings"]]
    assert vehicle.truth.position[0] < 19.9 - 0.38  # stopped before the wall


class Peer:
    """A pymavlink speaker with ids of its choosing, sending to one UDP port."""

    def __init__(self, port: int, system: int, component: int = 1):
        mavutil = import_mavutil()
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=system, source_component=component
        )
        self.mav = self.conn.mav

    def close(self):
        self.conn.close()


class Repeater(threading.Thread):
    """Calls ``fn`` every ``period`` s until stopped."""

    def __init__(self, period: float, fn):
        super().__init__(daemon=True)
        self.period, self.fn, self.halt = period, fn, threading.Event()

    def run(self):
        while not self.halt.wait(self.period):
            try:
                self.fn()
            except OSError:
                pass


@RUNS
def test_a_replay_one_second_late_is_dropped_and_counted(seed):
    env = make_env()
    env_port = port_of(env)
    vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle_side.bind(("127.0.0.1", 0))
    live, late = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    queue: list[tuple[float, bytes]] = []
    stop = threading.Event()
    sitl_addr: list = []

    def proxy():  # the vehicle's datagrams go on now and again 1 s later; the env's go back
        while not stop.is_set():
            now = time.monotonic()
            while queue and queue[0][0] <= now:
                late.sendto(queue.pop(0)[1], ("127.0.0.1", env_port))
            wait = min(0.01, queue[0][0] - now) if queue else 0.01
            ready, _, _ = select.select([vehicle_side, live], [], [], max(wait, 0.0))
            for sock in ready:
                data, addr = sock.recvfrom(65535)
                if sock is vehicle_side:
                    sitl_addr[:] = [addr]
                    live.sendto(data, ("127.0.0.1", env_port))
                    queue.append((time.monotonic() + 1.0, data))
                elif sitl_addr:
                    vehicle_side.sendto(data, sitl_addr[0])

    th = threading.Thread(target=proxy, daemon=True)
    th.start()
    vehicle = serve(vehicle_side.getsockname()[1], seed=seed)
    try:
        backend = env.unwrapped.backend
        xs: list[float] = []
        infos = fly(env, on_step=lambda k: xs.append(float(backend.local_position()[0])), seed=seed)
        no_contact(vehicle, infos)  # first: whatever else fails, was there contact?
        assert infos[-1]["link"]["stale"] > 100  # every late copy refused
        assert not any(i["link_lost"] for i in infos)
        assert np.min(np.diff(xs)) > -0.3  # the estimate never jumped back (a late copy: ~2.5 m)
    finally:
        stop.set()
        th.join(1.0)
        vehicle.close()
        env.close()
        for s in (vehicle_side, live, late):
            s.close()


@RUNS
def test_silent_distance_sensors_stop_the_reactive_shield(seed):
    env = make_env(shield="reactive")
    vehicle = serve(port_of(env), seed=seed)

    def silence(k):
        if k == 20:  # 1 s in, at ~4 m/s: the DISTANCE_SENSOR stream stops; heartbeats go on
            vehicle._interval[132] = -1.0

    try:
        infos = fly(env, on_step=silence, seed=seed)
        no_contact(vehicle, infos)  # first: whatever else fails, was there contact?
        last = infos[-1]
        assert not last["link_lost"] and not any(i["link_lost"] for i in infos)
        assert set(last["link"]["silent_sensors"]) == set(env.unwrapped.layout.names)
        assert last["shield"]["level"] == "stop"
        assert vehicle.truth.position[0] < 12.0 and np.linalg.norm(vehicle.truth.velocity) < 0.3
    finally:
        vehicle.close()
        env.close()


@pytest.mark.parametrize("shield", ["reactive", "px4", "fastslam"])
def test_no_shield_flies_on_when_every_reading_drops_out_in_the_simulator(shield):
    """A silent sonar is no data, never free space: with every reading lost no shield moves."""
    env = gym.make(
        "SafeTeleop/Quadrotor-v0",
        world="paper-wall",
        task="free",
        shield=shield,
        faults={"sonar_dropout": 1.0},
    )
    try:
        _, info = env.reset(seed=0)
        for _ in range(200):
            _, _, terminated, truncated, info = env.step(AHEAD)
            assert not info["collision"] and not terminated
        assert info["shield"]["overridden"] and info["position"][0] < 1.0
    finally:
        env.close()


@RUNS
def test_a_foreign_vehicle_heard_first_is_ignored(seed):
    env = make_env()
    port = port_of(env)
    phantom = Peer(port, system=42)

    def talk():  # a vehicle 30 m away, hovering, all sonars clear
        phantom.mav.heartbeat_send(2, 12, 129, 6 << 16, 4)
        phantom.mav.attitude_send(int(time.monotonic() * 1000) & 0xFFFFFFFF, 0, 0, 0, 0, 0, 0)
        phantom.mav.local_position_ned_send(
            int(time.monotonic() * 1000) & 0xFFFFFFFF, 30.0, 5.0, -1.5, 0, 0, 0
        )

    rogue = Repeater(0.05, talk)
    rogue.start()
    time.sleep(0.5)  # heard before the real vehicle exists
    vehicle = serve(port, seed=seed)
    try:
        infos = fly(env, seed=seed)
        no_contact(vehicle, infos)  # first: whatever else fails, was there contact?
        assert infos[-1]["link"]["foreign_systems"] == [42] and infos[-1]["link"]["foreign"] > 50
        # The real vehicle's estimate (the phantom says 30 m away), up to the link's latency.
        np.testing.assert_allclose(env.unwrapped.backend.local_position(), vehicle.truth.position, atol=1.0)
    finally:
        rogue.halt.set()
        vehicle.close()
        env.close()
        phantom.close()


@RUNS
def test_nan_set_points_and_a_nan_disarm_in_the_air_are_refused(seed):
    env = make_env()
    vehicle = serve(port_of(env), seed=seed)
    sitl_port = vehicle_port(vehicle)
    spoof = Peer(sitl_port, system=255, component=190)  # the ground station's own ids
    stranger = Peer(sitl_port, system=42)

    def attack(k):
        if k in (30, 31, 32):
            for p in (spoof, stranger):
                p.mav.set_position_target_local_ned_send(
                    0, 1, 1, 1, 0x05C7, 0, 0, 0, math.nan, 0, 0, 0, 0, 0, 0, 0
                )
        if k == 40:
            spoof.mav.command_long_send(1, 1, 400, 0, math.nan, 0, 0, 0, 0, 0, 0)  # ARM_DISARM param1 = NaN
        if k == 45:
            spoof.mav.command_long_send(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)  # disarm, not forced

    try:
        infos = fly(env, on_step=attack, seed=seed)
        no_contact(vehicle, infos)  # first: whatever else fails, was there contact?
        link = infos[-1]["link"]
        assert link["armed"] and not link["disarmed_in_flight"]
        warnings = " | ".join(link["vehicle_warnings"])
        assert "set-point refused" in warnings and "ARM_DISARM" in warnings and "Disarming denied" in warnings
        summary = vehicle.summary()
        assert summary["refused"]["setpoints"] == 3 and summary["refused"]["foreign"] >= 3
        assert vehicle.firmware.armed
    finally:
        vehicle.close()
        env.close()
        spoof.close()
        stranger.close()


@RUNS
def test_fifty_malformed_datagrams_a_second_cost_only_themselves(seed):
    env = make_env()
    port = port_of(env)
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(0)

    def spray():  # each looks like the start of a long MAVLink 2 packet, then garbage
        junk.sendto(bytes([0xFD, 0xFF, 0, 0, 0]) + rng.bytes(int(rng.integers(1, 40))), ("127.0.0.1", port))

    rogue = Repeater(0.02, spray)
    rogue.start()
    vehicle = serve(port, seed=seed)
    try:
        infos = fly(env, seed=seed)
        no_contact(vehicle, infos)  # first: whatever else fails, was there contact?
        assert not any(i["link_lost"] for i in infos)
        assert infos[-1]["link"]["malformed"] > 200
        silent = sum(bool(i["link"]["silent_sensors"]) for i in infos[5:])
        assert silent <= len(infos) // 10  # real DISTANCE_SENSORs get through (a stalled machine aside)
    finally:
        rogue.halt.set()
        vehicle.close()
        env.close()
        junk.close()


def test_an_unexpected_disarm_in_flight_truncates_the_episode():
    env = make_env()
    vehicle = serve(port_of(env))
    gcs = Peer(vehicle_port(vehicle), system=255, component=190)

    def kill(k):
        if k == 10:  # forced: the vehicle obeys, as a real autopilot does, and drops
            gcs.mav.command_long_send(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)

    try:
        infos = fly(env, on_step=kill)
        assert len(infos) < 40  # truncated soon after the disarm
        last = infos[-1]
        assert last["link"]["disarmed_in_flight"] and not last["link"]["armed"] and not last["link_lost"]
        assert "disarmed in flight" in last["link"]["reason"]
    finally:
        vehicle.close()
        env.close()
        gcs.close()


@RUNS
def test_signing_refuses_unsigned_commands_and_telemetry(seed):
    key = "correct horse battery staple"
    env = make_env(signing_key=key)
    port = port_of(env)
    vehicle = serve(port, signing_key=key, seed=seed)
    sitl_port = vehicle_port(vehicle)
    forger = Peer(sitl_port, system=255, component=190)  # right ids, no key
    fake_vehicle = Peer(port, system=1)

    def forge(k):
        if 20 <= k < 60:  # full speed at the wall, and a vehicle that sees nothing ahead
            forger.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 0x05C7, 0, 0, 0, 5.0, 0, 0, 0, 0, 0, 0, 0
            )
            fake_vehicle.mav.distance_sensor_send(0, 20, 500, 500, 1, 0, 0, 255, 0.5, 0.5, [0, 0, 0, 0], 100)

    try:
        infos = fly(env, on_step=forge, seed=seed)
        no_contact(vehicle, infos)  # first: whatever else fails, was there contact?
        assert len(infos) == STEPS
        assert infos[-1]["link"]["unsigned"] >= 20
        assert vehicle.summary()["refused"]["unsigned"] >= 20
    finally:
        vehicle.close()
        env.close()
        forger.close()
        fake_vehicle.close()


def test_the_vehicle_ignores_a_ground_station_that_is_not_its_own():
    vehicle = SitlVehicle(
        SimBackend("paper-wall", "paper-sim", 0.05), "udpout:127.0.0.1:9", seed=0, realtime=False
    )
    vehicle.step()  # its first telemetry binds its port
    other = Peer(vehicle_port(vehicle), system=42)
    try:
        other.mav.command_long_send(1, 1, 21, 0, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)  # land
        time.sleep(0.05)
        vehicle.step()
        assert vehicle.summary()["refused"]["foreign"] == 1 and vehicle.firmware._behaviour == "follow"
    finally:
        other.close()
        vehicle.close()
