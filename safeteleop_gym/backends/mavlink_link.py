"""The MAVLink link under both ends of this project: datagram framing, signing, and a guard.

:mod:`~safeteleop_gym.backends.mavlink` (the ground-station end) and
:mod:`~safeteleop_gym.backends.sitl` (the vehicle end) open their pymavlink connection here and read
it through :func:`receive`, so both survive what a shared radio or network carries besides them:

- **Malformed datagrams.** pymavlink's parser keeps one byte stream per link: a datagram that
  starts like a packet and announces a long payload swallows the real datagrams behind it, and a
  steady trickle of such junk starves the link of every real message. On UDP every datagram is
  a whole number of packets, so :func:`receive` parses each one on its own and throws away what
  is left of it: junk costs only itself (:attr:`LinkCounters.malformed` counts it).
- **Foreign and stale messages.** :class:`MessageGuard` accepts only the configured system and
  component, and only messages newer (by their own ``time_boot_ms``) than the newest of the same
  kind already taken: a copy replayed late, by a second telemetry link or by a man in the middle,
  is dropped (:attr:`LinkCounters.stale`) instead of moving the vehicle back in time.
- **Forged commands.** With a secret key, every packet sent is signed (MAVLink 2 signing) and
  unsigned or wrongly signed packets are rejected by pymavlink (:attr:`LinkCounters.unsigned`);
  the signature's timestamp also refuses a signed packet replayed later.
"""

from __future__ import annotations

import hashlib
import os
import select
from dataclasses import dataclass
from typing import Any

from safeteleop_gym.errors import ConfigError, DependencyNotInstalled

# Messages carrying the sender's boot time, by the field holding it (ms unless noted).
_BOOT_TIME_MS = {
    "ATTITUDE": "time_boot_ms",
    "ATTITUDE_QUATERNION": "time_boot_ms",
    "LOCAL_POSITION_NED": "time_boot_ms",
    "GLOBAL_POSITION_INT": "time_boot_ms",
    "DISTANCE_SENSOR": "time_boot_ms",
    "POSITION_TARGET_LOCAL_NED": "time_boot_ms",
    "SYSTEM_TIME": "time_boot_ms",
}
_BOOT_TIME_US = {"ALTITUDE": "time_usec"}


def import_mavutil():
    """pymavlink's ``mavutil`` speaking MAVLink 2, or :class:`DependencyNotInstalled`.

    MAVLink 2 carries DISTANCE_SENSOR's ``signal_quality`` and ``quaternion`` (extension fields
    MAVLink 1 drops) and signing; PX4 and ArduPilot both speak it.
    """
    os.environ.setdefault("MAVLINK20", "1")
    try:
        from pymavlink import mavutil
    except ImportError as e:  # pragma: no cover - pymavlink is a declared dependency of [hardware]
        raise DependencyNotInstalled(
            "the MAVLink backend needs pymavlink: pip install 'safeteleop-gym[hardware]'"
        ) from e
    if ".v20." not in mavutil.mavlink.__name__:
        mavutil.set_dialect(mavutil.current_dialect)
    return mavutil


def signing_secret(key: str | bytes) -> bytes:
    """The 32-byte MAVLink 2 signing secret of ``key``.

    ``bytes`` of length 32 are the secret itself; a string of 64 hex digits is its hex; any other
    string is a passphrase, hashed by SHA-256 as MAVProxy's ``signing setup PASSPHRASE`` and
    QGroundControl do, so the same words configure all of them.
    """
    if isinstance(key, bytes | bytearray):
        if len(key) != 32:
            raise ConfigError(f"signing_key: a bytes key must be 32 bytes long, got {len(key)}")
        return bytes(key)
    if not isinstance(key, str) or not key:
        raise ConfigError(f"signing_key: expected 32 bytes or a non-empty string, got {key!r}")
    if len(key) == 64:
        try:
            return bytes.fromhex(key)
        except ValueError:
            pass
    return hashlib.sha256(key.encode("utf-8")).digest()


def open_link(
    url: str,
    *,
    source_system: int,
    source_component: int,
    baud: int = 57600,
    signing_key: str | bytes | None = None,
) -> Any:
    """A pymavlink connection to ``url`` (signing with ``signing_key`` if given).

    Raises
    ------
    ConfigError
        If ``url`` cannot be opened (the message names it and says why).
    """
    mavutil = import_mavutil()
    try:
        conn = mavutil.mavlink_connection(
            url, baud=baud, source_system=source_system, source_component=source_component
        )
    except (OSError, ValueError) as e:
        raise ConfigError(f"url: cannot open MAVLink link {url!r}: {e}") from e
    conn.mav.robust_parsing = True  # junk becomes BAD_DATA, never an exception
    if signing_key is not None:
        conn.setup_signing(signing_secret(signing_key), sign_outgoing=True)
    return conn


@dataclass
class LinkCounters:
    """What the link dropped since the last reset (all counts of packets)."""

    malformed: int = 0
    """Bytes that parsed as no packet, or packets whose checksum failed."""
    unsigned: int = 0
    """Packets without a valid signature while signing is on."""
    foreign: int = 0
    """Packets from another system or component than the configured one."""
    stale: int = 0
    """Packets older (by the sender's boot time) than the newest of their kind already taken."""

    def reset(self) -> None:
        """Count from zero again."""
        self.malformed = self.unsigned = self.foreign = self.stale = 0


def _is_udp(conn: Any) -> bool:
    return type(conn).__name__ == "mavudp"


def receive(conn: Any, timeout: float, counters: LinkCounters) -> list[Any]:
    """The packets that arrive on ``conn`` within ``timeout`` s (at least one read), BAD_DATA dropped.

    On UDP each datagram is parsed alone (module docstring); other links go through pymavlink's
    own stream parser.
    """
    if not _is_udp(conn):
        msg = conn.recv_match(blocking=True, timeout=timeout)
        if msg is None:
            return []
        if msg.get_type() == "BAD_DATA":
            _count_bad(msg, counters)
            return []
        return [msg]
    ready, _, _ = select.select([conn.port], [], [], timeout)
    if not ready:
        return []
    out: list[Any] = []
    for _ in range(64):  # drain what is queued, but never spin on a flood
        try:
            data = conn.recv()
        except OSError:
            break
        if not data:
            break
        out.extend(_parse_datagram(conn, data, counters))
    return out


def _parse_datagram(conn: Any, data: bytes, counters: LinkCounters) -> list[Any]:
    mav = conn.mav
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = import_mavutil().mavlink.HEADER_LEN_V1 + 2
    msgs = mav.parse_buffer(data) or []
    if mav.buf_len() > 0:  # a packet cut short: it will never be completed by the next datagram
        counters.malformed += 1
    mav.buf = bytearray()
    mav.buf_index = 0
    good = []
    for m in msgs:
        if m.get_type() == "BAD_DATA":
            _count_bad(m, counters)
            continue
        conn.post_message(m)
        good.append(m)
    return good


def _count_bad(msg: Any, counters: LinkCounters) -> None:
    if "signature" in str(getattr(msg, "reason", "")).lower():
        counters.unsigned += 1
    else:
        counters.malformed += 1


class MessageGuard:
    """Admit only messages from one system and component, and never an older one of a kind.

    Parameters
    ----------
    system, component : int
        The peer's MAVLink ids (an autopilot is system 1, component 1 unless configured otherwise).
    counters : LinkCounters
        Where drops are counted.

    A message's kind is its type (and the sensor ``id`` for DISTANCE_SENSOR); its age is the
    sender's ``time_boot_ms`` (``time_usec`` for ALTITUDE). A boot time of 0 means the sender does
    not know it, and such a message is not ordered. Messages without a boot time (HEARTBEAT,
    COMMAND_ACK, STATUSTEXT) are only filtered by sender. A rebooted peer starts its clock again:
    its messages are stale until :meth:`reset`, which the backend does on each episode's reset;
    in flight that reads as a lost link, as it should.
    """

    def __init__(self, system: int, component: int, counters: LinkCounters) -> None:
        self.system = int(system)
        self.component = int(component)
        self.counters = counters
        self._newest: dict[tuple[str, int], float] = {}
        self.foreign_systems: set[int] = set()
        """System ids heard that are not the configured one (other vehicles, ground stations)."""

    def reset(self) -> None:
        """Forget the newest times (a peer that rebooted is taken as it is now)."""
        self._newest.clear()

    def from_peer(self, msg: Any) -> bool:
        """Whether ``msg`` comes from the configured system and component (counted if not)."""
        if msg.get_srcSystem() == self.system and msg.get_srcComponent() == self.component:
            return True
        self.counters.foreign += 1
        if msg.get_srcSystem() != self.system:
            self.foreign_systems.add(int(msg.get_srcSystem()))
        return False

    def accept(self, msg: Any) -> bool:
        """Whether to take ``msg``: from the peer, and not older than the newest of its kind."""
        if not self.from_peer(msg):
            return False
        mtype = msg.get_type()
        field = _BOOT_TIME_MS.get(mtype) or _BOOT_TIME_US.get(mtype)
        if field is None:
            return True
        t = float(getattr(msg, field))
        if mtype in _BOOT_TIME_US:
            t /= 1000.0
        if t <= 0.0:
            return True
        key = (mtype, int(getattr(msg, "id", 0)) if mtype == "DISTANCE_SENSOR" else 0)
        newest = self._newest.get(key, -1.0)
        if t <= newest:
            self.counters.stale += 1
            return False
        self._newest[key] = t
        return True
