"""A Crazyflie firmware behind a cflib link driver, so ``Crazyflie``, ``Log``, ``Param``,
``Commander`` and ``Supervisor`` run for real in the tests.

:class:`FirmwareDriver` is a ``cflib.crtp.crtpdriver.CRTPDriver`` for URIs ``fake://N``; add it to
``cflib.crtp.CLASSES`` and ``SyncCrazyflie("fake://N")`` connects to the :class:`Firmware`
registered under N. The firmware answers the CRTP services cflib's connection sequence and the
backend use, as the Crazyflie firmware does (CRTP protocol version 12):

- link control (port 15): the "Bitcraze Crazyflie" source string, echo;
- platform (13): the protocol version;
- log (5): reset, TOC v2 (info with CRC, items), create/append block v2, start/stop/delete, and
  data packets for each started block at its period (``id``, 3-byte timestamp, values packed as
  each variable's fetch type);
- param (2): TOC v2, read v2 (``id``, status, value), write v2 (echo of the new value);
- memory (4): no memories;
- generic commander (7): hover, stop and notify-stop set-points, recorded with their time;
- supervisor (9, command channel): arm / disarm.

It flies nothing: the test sets :attr:`Firmware.values` (what the log blocks report), and reads
:attr:`Firmware.setpoints` (what the backend commanded) and the watchdog's view of them.
"""

from __future__ import annotations

import queue
import struct
import threading
import time
import zlib

from cflib.crtp.crtpdriver import CRTPDriver
from cflib.crtp.crtpstack import CRTPPacket, CRTPPort
from cflib.crtp.exceptions import WrongUriType

PROTOCOL_VERSION = 12
LOG_TYPES = {"uint8_t": (0x01, "<B"), "uint16_t": (0x02, "<H"), "float": (0x07, "<f")}
LOG_TYPE_BY_ID = {
    0x01: "<B",
    0x02: "<H",
    0x03: "<L",
    0x04: "<b",
    0x05: "<h",
    0x06: "<i",
    0x07: "<f",
    0x08: "<e",
}
PARAM_TYPES = {"uint8_t": (0x08, "<B"), "float": (0x06, "<f")}
PARAM_RO = 0x40

LOG_TOC = [
    ("range", "front", "uint16_t"),
    ("range", "back", "uint16_t"),
    ("range", "left", "uint16_t"),
    ("range", "right", "uint16_t"),
    ("range", "up", "uint16_t"),
    ("range", "zrange", "uint16_t"),
    ("stateEstimate", "x", "float"),
    ("stateEstimate", "y", "float"),
    ("stateEstimate", "z", "float"),
    ("stateEstimate", "vx", "float"),
    ("stateEstimate", "vy", "float"),
    ("stateEstimate", "vz", "float"),
    ("stabilizer", "roll", "float"),
    ("stabilizer", "pitch", "float"),
    ("stabilizer", "yaw", "float"),
]
PARAM_TOC = [
    ("deck", "bcMultiranger", "uint8_t", True),
    ("deck", "bcFlow2", "uint8_t", True),
    ("kalman", "resetEstimation", "uint8_t", False),
    ("commander", "enHighLevel", "uint8_t", False),
]

FIRMWARES: dict[str, Firmware] = {}


def _toc_crc(entries) -> int:
    return zlib.crc32(repr(entries).encode()) & 0xFFFFFFFF


class Firmware:
    """The Crazyflie side of a ``fake://`` link (module docstring).

    Attributes
    ----------
    values : dict
        ``"group.name" -> value`` the log blocks report (ranges in mm, angles in degrees).
    params : dict
        ``"group.name" -> value`` of the parameter TOC.
    setpoints : list of (monotonic time, kind, tuple)
        Every commander packet: ``("hover", (vx, vy, yawrate, z))``, ``("stop", ())``,
        ``("notify_stop", ())``.
    armed : bool
        Set by the supervisor's arming requests.
    """

    def __init__(self, deck_multiranger: bool = True, deck_flow: bool = True) -> None:
        self.values = {f"{g}.{n}": 0.0 for g, n, _ in LOG_TOC}
        self.values.update({"range.front": 8190, "range.back": 8190, "range.left": 8190, "range.right": 8190})
        self.values.update({"range.up": 8190, "range.zrange": 0})
        self.params = {
            "deck.bcMultiranger": int(deck_multiranger),
            "deck.bcFlow2": int(deck_flow),
            "kalman.resetEstimation": 0,
            "commander.enHighLevel": 0,
        }
        self.setpoints: list[tuple[float, str, tuple]] = []
        self.armed = False
        self.silent = threading.Event()
        """Set to stop every outgoing packet (the radio goes quiet)."""
        self._out: queue.Queue[CRTPPacket] = queue.Queue()
        self._blocks: dict[int, list[tuple[int, int]]] = {}  # id -> [(storage byte, toc id)]
        self._running: dict[int, float] = {}  # id -> period s
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._log_loop, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()

    # ---- CRTP in --------------------------------------------------------------------------------

    def _reply(self, port: int, channel: int, data: bytes) -> None:
        if self.silent.is_set():
            return
        pk = CRTPPacket()
        pk.set_header(port, channel)
        pk.data = data
        self._out.put(pk)

    def handle(self, pk: CRTPPacket) -> None:
        port, ch, data = pk.port, pk.channel, bytes(pk.data)
        if port == CRTPPort.LINKCTRL:
            if ch == 1:
                self._reply(port, 1, b"Bitcraze Crazyflie")
            elif ch == 0:
                self._reply(port, 0, data)  # echo: cflib's latency probe
        elif port == CRTPPort.PLATFORM and ch == 1 and data[:1] == b"\x00":
            self._reply(port, 1, bytes([0, PROTOCOL_VERSION]))
        elif port == CRTPPort.MEM and ch == 0 and data[:1] == b"\x01":
            self._reply(port, 0, bytes([1, 0]))  # no memories
        elif port == CRTPPort.LOGGING:
            self._log(ch, data)
        elif port == CRTPPort.PARAM:
            self._param(ch, data)
        elif port == CRTPPort.COMMANDER_GENERIC:
            self._commander(ch, data)
        elif port == CRTPPort.SUPERVISOR and ch == 1 and data[:1] == b"\x01":  # arm / disarm
            self.armed = bool(data[1])

    def _toc(self, port: int, entries, data: bytes, element) -> None:
        if data[0] == 3:  # TOC info v2: count, CRC, max packet, max ops
            self._reply(port, 0, struct.pack("<BHIBB", 3, len(entries), _toc_crc(entries), 16, 128))
        elif data[0] == 2:  # TOC item v2
            i = struct.unpack("<H", data[1:3])[0]
            self._reply(port, 0, struct.pack("<BH", 2, i) + element(entries[i]))

    def _log(self, ch: int, data: bytes) -> None:
        if ch == 0:

            def element(e):
                g, n, t = e
                return bytes([LOG_TYPES[t][0]]) + g.encode() + b"\0" + n.encode() + b"\0"

            self._toc(CRTPPort.LOGGING, LOG_TOC, data, element)
            return
        cmd = data[0]
        with self._lock:
            if cmd == 5:  # reset
                self._blocks.clear()
                self._running.clear()
                self._reply(CRTPPort.LOGGING, 1, bytes([5, 0, 0]))
            elif cmd in (6, 7):  # create / append v2: (storage byte, toc id u16)...
                bid = data[1]
                items = [
                    (data[k], struct.unpack("<H", data[k + 1 : k + 3])[0]) for k in range(2, len(data), 3)
                ]
                if cmd == 6:
                    self._blocks[bid] = items
                else:
                    self._blocks.setdefault(bid, []).extend(items)
                self._reply(CRTPPort.LOGGING, 1, bytes([cmd, bid, 0]))
            elif cmd == 3:  # start: period in 10 ms
                self._running[data[1]] = data[2] * 0.01
                self._reply(CRTPPort.LOGGING, 1, bytes([3, data[1], 0]))
            elif cmd in (2, 4):  # delete, stop
                self._running.pop(data[1], None)
                if cmd == 2:
                    self._blocks.pop(data[1], None)
                self._reply(CRTPPort.LOGGING, 1, bytes([cmd, data[1], 0]))

    def _param(self, ch: int, data: bytes) -> None:
        if ch == 0:

            def element(e):
                g, n, t, ro = e
                return (
                    bytes([PARAM_TYPES[t][0] | (PARAM_RO if ro else 0)])
                    + g.encode()
                    + b"\0"
                    + n.encode()
                    + b"\0"
                )

            self._toc(CRTPPort.PARAM, PARAM_TOC, data, element)
            return
        i = struct.unpack("<H", data[:2])[0]
        g, n, t, ro = PARAM_TOC[i]
        name, fmt = f"{g}.{n}", PARAM_TYPES[t][1]
        if ch == 1:  # read v2: id, status 0, value
            self._reply(CRTPPort.PARAM, 1, data[:2] + b"\0" + struct.pack(fmt, self.params[name]))
        elif ch == 2 and not ro:  # write v2: id, value; the firmware answers with the value
            self.params[name] = struct.unpack(fmt, data[2:])[0]
            self._reply(CRTPPort.PARAM, 2, data[:2] + struct.pack(fmt, self.params[name]))

    def _commander(self, ch: int, data: bytes) -> None:
        now = time.monotonic()
        if ch == 1 and data[:1] == b"\x00":
            self.setpoints.append((now, "notify_stop", ()))
        elif ch == 0 and data[:1] == bytes([10]):
            self.setpoints.append((now, "hover", struct.unpack("<ffff", data[1:17])))
        elif ch == 0 and data[:1] == b"\x00":
            self.setpoints.append((now, "stop", ()))

    # ---- log data out ---------------------------------------------------------------------------

    def _log_loop(self) -> None:
        due: dict[int, float] = {}
        while not self._stop.wait(0.005):
            now = time.monotonic()
            with self._lock:
                running = dict(self._running)
                blocks = {k: list(v) for k, v in self._blocks.items()}
            for bid, period in running.items():
                if now < due.get(bid, 0.0):
                    continue
                due[bid] = now + period
                stamp = int((now - self._t0) * 1000) & 0xFFFFFF
                payload = bytes([bid]) + struct.pack("<I", stamp)[:3]
                for storage, tid in blocks.get(bid, []):
                    g, n, _ = LOG_TOC[tid]
                    fmt = LOG_TYPE_BY_ID[storage & 0x0F]
                    v = self.values[f"{g}.{n}"]
                    payload += struct.pack(fmt, int(v) if fmt[1] in "BHLbhi" else float(v))
                self._reply(CRTPPort.LOGGING, 2, payload)

    # ---- the watchdog's view --------------------------------------------------------------------

    def hover_gaps(self, since: float = 0.0) -> list[float]:
        """Seconds between consecutive hover set-points after ``since`` (monotonic)."""
        t = [s for s, kind, _ in self.setpoints if kind == "hover" and s >= since]
        return [b - a for a, b in zip(t, t[1:], strict=False)]


class FirmwareDriver(CRTPDriver):
    """cflib link driver for ``fake://N``: packets go to and come from ``FIRMWARES[N]``."""

    def __init__(self) -> None:
        super().__init__()
        self.firmware: Firmware | None = None

    def connect(self, uri, radio_link_statistics_callback, link_error_callback):
        if not uri.startswith("fake://"):
            raise WrongUriType("not a fake:// URI")
        self.firmware = FIRMWARES[uri[len("fake://") :]]
        self.uri = uri

    def send_packet(self, pk):
        if self.firmware is not None:
            self.firmware.handle(pk)

    def receive_packet(self, wait=0):
        if self.firmware is None:
            return None
        try:
            if wait == 0:
                return self.firmware._out.get_nowait()
            return self.firmware._out.get(timeout=None if wait < 0 else wait)
        except queue.Empty:
            return None

    def get_status(self):
        return "ok"

    def get_name(self):
        return "fake"

    def scan_interface(self, address=None):
        return [[f"fake://{k}", ""] for k in FIRMWARES]

    def close(self):
        self.firmware = None
