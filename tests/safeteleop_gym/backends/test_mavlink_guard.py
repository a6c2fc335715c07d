"""The link's defences without a clock: datagram framing, the message guard, signing keys."""

from __future__ import annotations

import hashlib
import socket
import time

import pytest

from safeteleop_gym.backends.mavlink_link import (
    LinkCounters,
    MessageGuard,
    open_link,
    receive,
    signing_secret,
)
from safeteleop_gym.errors import ConfigError


def mav(system: int = 1, component: int = 1):
    return open_link("udpout:127.0.0.1:9", source_system=system, source_component=component).mav


def packet(m, name: str, *fields) -> bytes:
    return getattr(m, f"{name}_encode")(*fields).pack(m)


def test_a_junk_datagram_costs_only_itself():
    rx = open_link("udpin:127.0.0.1:0", source_system=255, source_component=190)
    port = rx.port.getsockname()[1]
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    m = mav()
    real = packet(m, "attitude", 10, 0.1, 0.2, 0.3, 0, 0, 0)
    counters = LinkCounters()
    try:
        for _ in range(20):  # each junk datagram announces a 255-byte payload
            tx.sendto(bytes([0xFD, 0xFF, 0, 0, 0, 1, 1, 30]), ("127.0.0.1", port))
            tx.sendto(real, ("127.0.0.1", port))
        time.sleep(0.1)
        got = []
        while msgs := receive(rx, 0.05, counters):
            got.extend(msgs)
        assert [g.get_type() for g in got] == ["ATTITUDE"] * 20
        assert counters.malformed == 20
    finally:
        tx.close()
        rx.close()


def decode(m, data: bytes):
    rx = open_link("udpout:127.0.0.1:9", source_system=255, source_component=190)
    return rx.mav.parse_buffer(data)[0]


def test_the_guard_takes_only_the_configured_vehicle_and_never_an_older_message():
    counters = LinkCounters()
    guard = MessageGuard(1, 1, counters)
    ours, theirs = mav(1), mav(42)
    assert guard.accept(decode(ours, packet(ours, "attitude", 1000, 0, 0, 0, 0, 0, 0)))
    assert not guard.accept(decode(ours, packet(ours, "attitude", 1000, 0, 0, 0, 0, 0, 0)))  # a copy
    assert not guard.accept(decode(ours, packet(ours, "attitude", 900, 0, 0, 0, 0, 0, 0)))  # late
    assert guard.accept(decode(ours, packet(ours, "attitude", 1050, 0, 0, 0, 0, 0, 0)))
    assert guard.accept(decode(ours, packet(ours, "local_position_ned", 950, 0, 0, 0, 0, 0, 0)))  # own kind
    assert not guard.accept(decode(theirs, packet(theirs, "attitude", 5000, 0, 0, 0, 0, 0, 0)))

    # each range sensor is its own kind; a boot time of 0 is "unknown" and not ordered
    def sonar(t_ms: int, sensor_id: int):
        fields = (t_ms, 20, 500, 100, 1, sensor_id, 0, 255, 0.5, 0.5, [0, 0, 0, 0], 0)
        return decode(ours, packet(ours, "distance_sensor", *fields))

    assert guard.accept(sonar(700, 3)) and guard.accept(sonar(700, 4)) and guard.accept(sonar(0, 4))
    assert (counters.stale, counters.foreign, guard.foreign_systems) == (2, 1, {42})
    guard.reset()  # a rebooted vehicle's clock starts again
    assert guard.accept(decode(ours, packet(ours, "attitude", 5, 0, 0, 0, 0, 0, 0)))


def test_signing_keys_as_mavproxy_makes_them():
    assert signing_secret("swordfish") == hashlib.sha256(b"swordfish").digest()
    assert signing_secret("ab" * 32) == bytes([0xAB]) * 32
    assert signing_secret(bytes(range(32))) == bytes(range(32))
    with pytest.raises(ConfigError, match="signing_key: a bytes key must be 32 bytes"):
        signing_secret(b"short")
    with pytest.raises(ConfigError, match="signing_key"):
        signing_secret("")
