"""The lock-step UDP server that makes :class:`MotorPhysics` ArduPilot's physics.

ArduPilot (``--model JSON``) sends a servo packet from an ephemeral port to the bridge's port for
every physics tick and waits for the reply; the bridge answers each to its sender. A packet whose
``frame_count`` repeats the last one is a resend (the autopilot timed out waiting): the last state
is sent again without a new tick. A ``frame_count`` that goes back means the autopilot restarted:
the physics is reset. Messages: :mod:`~safeteleop_gym.backends.ardupilot.protocol`.
"""

from __future__ import annotations

import logging
import socket
import threading

from safeteleop_gym.backends.ardupilot import protocol
from safeteleop_gym.backends.ardupilot.physics import MotorPhysics
from safeteleop_gym.backends.base import GroundTruth

log = logging.getLogger(__name__)


class JsonBridge:
    """Serve ``physics`` to an ArduPilot SITL over UDP (see the module docstring).

    Parameters
    ----------
    physics : MotorPhysics
        The world and vehicle to serve; the bridge owns it from here on (thread-safe access
        through :meth:`ground_truth` and :meth:`summary`).
    host, port : str, int
        Where to listen; ``port`` 0 takes a free one (:attr:`port` tells which).

    Raises
    ------
    OSError
        If the port cannot be bound (another bridge holds it).
    """

    def __init__(self, physics: MotorPhysics, host: str = "127.0.0.1", port: int = 9002) -> None:
        self.physics = physics
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError:
            self.sock.close()
            raise
        self.sock.settimeout(0.1)
        self.port: int = self.sock.getsockname()[1]
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_count = -1
        self._last_reply = b""
        self.packets = 0
        """Servo packets received (resends included)."""
        self.resets = 0
        """Autopilot restarts seen (``frame_count`` going back)."""

    def handle(self, data: bytes) -> bytes | None:
        """The reply to one datagram (None for a datagram that is not a servo packet)."""
        packet = protocol.decode_servo_packet(data)
        if packet is None:
            log.debug("bridge: ignored a %d-byte datagram", len(data))
            return None
        self.packets += 1
        with self._lock:
            if packet.frame_count == self._last_count and self._last_reply:
                return self._last_reply
            if packet.frame_count < self._last_count:
                self.physics.reset()
                self.resets += 1
            self._last_count = packet.frame_count
            rate = packet.frame_rate if packet.frame_rate > 0 else 1200
            self._last_reply = self.physics.step(packet.pwm, 1.0 / rate)
            return self._last_reply

    def serve_forever(self) -> None:
        """Answer servo packets until :meth:`stop`."""
        sock = self.sock
        while not self._stop.is_set():
            try:
                data, addr = sock.recvfrom(512)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                raise
            reply = self.handle(data)
            if reply is not None:
                sock.sendto(reply, addr)

    def start(self) -> JsonBridge:
        """Serve in a daemon thread."""
        self._thread = threading.Thread(target=self.serve_forever, name="ardupilot-json", daemon=True)
        self._thread.start()
        return self

    @property
    def sim_time(self) -> float:
        """Physics time, s."""
        return self.physics.t

    def ground_truth(self) -> GroundTruth:
        """:meth:`MotorPhysics.take_ground_truth` under the bridge's lock."""
        with self._lock:
            return self.physics.take_ground_truth()

    def summary(self) -> dict:
        """:meth:`MotorPhysics.summary` under the bridge's lock."""
        with self._lock:
            return self.physics.summary()

    def stop(self) -> None:
        """Stop serving and close the socket (the physics stays open). Idempotent."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self.sock.close()
