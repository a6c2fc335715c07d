"""The Crazyflie backend: Multi-ranger/Flow conversions and the firmware's set-point watchdogs,
against a fake ``Crazyflie`` (and cflib's own code where cflib is installed)."""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
import pytest

from safeteleop_gym.backends import crazyflie as cfb
from safeteleop_gym.backends.crazyflie import CrazyflieBackend
from safeteleop_gym.errors import BackendError, ConfigError, DependencyNotInstalled
from safeteleop_gym.sensor_frame import SonarStatus
from safeteleop_gym.sensors.presets import load_sensors


@pytest.mark.parametrize("mm", [0, 40, 1234, 3999, 4000, 7999, 8000, 8190, 65535])
def test_range_conversion_matches_cflib_multiranger(mm):
    expected = None if mm >= 8000 else mm / 1000.0
    assert cfb.range_from_mm(mm) == expected
    multiranger = pytest.importorskip("cflib.utils.multiranger")
    assert cfb.range_from_mm(mm) == multiranger.Multiranger._convert_log_to_distance(None, mm)


def test_ranger_reading_rules():
    assert cfb.ranger_reading(1.234, 0.04, 4.0) == (1.234, SonarStatus.VALID)
    assert cfb.ranger_reading(None, 0.04, 4.0) == (4.0, SonarStatus.NO_ECHO)
    r, s = cfb.ranger_reading(None, 0.04, 4.0, SonarStatus.INVALID)
    assert s == SonarStatus.INVALID and math.isnan(r)
    assert cfb.ranger_reading(5.5, 0.04, 4.0) == (4.0, SonarStatus.NO_ECHO)  # beyond the rated 4 m
    assert cfb.ranger_reading(0.01, 0.04, 4.0)[1] == SonarStatus.INVALID


def test_attitude_and_frames():
    # Legacy pitch sign: a nose-up logged pitch is a negative pitch in the FLU convention.
    expected = [math.radians(10), -math.radians(20), math.pi / 2]
    np.testing.assert_allclose(cfb.attitude_from_log(10, 20, 90), expected)
    # Facing world +y, a world +x velocity is to the vehicle's right: body -y.
    np.testing.assert_allclose(cfb.world_to_body(1.0, 0.0, math.pi / 2), (0.0, -1.0), atol=1e-12)
    bx, by, rate, z = cfb.hover_setpoint([0.0, 1.0, 0.3, math.radians(30)], math.pi / 2, 0.7)
    assert (round(bx, 12), round(by, 12), rate, z) == (1.0, 0.0, pytest.approx(30.0), 0.7)


def test_yaw_rate_sign_matches_motion_commander():
    """cflib's MotionCommander turns left (counter-clockwise) with a positive hover yaw rate."""
    mc_mod = pytest.importorskip("cflib.positioning.motion_commander")

    class Thread:
        def set_vel_setpoint(self, *args):
            self.args = args

    mc = mc_mod.MotionCommander.__new__(mc_mod.MotionCommander)
    mc._is_flying, mc._thread = True, Thread()
    mc.start_turn_left(30.0)
    assert mc._thread.args[3] == 30.0
    assert cfb.hover_setpoint([0, 0, 0, math.radians(30.0)], 0.0, 0.5)[2] == pytest.approx(30.0)
    mc.start_linear_motion(0.1, 0.2, 0.0)  # x forward, y left: the body FLU frame we send
    assert mc._thread.args[:2] == (0.1, 0.2)


def test_layout_sonars_take_the_ranger_along_their_axis():
    assert cfb.assign_rangers(load_sensors("multiranger")[0]) == ["front", "left", "back", "right", "up"]
    assert cfb.assign_rangers(load_sensors("paper-sim")[0])[-1] == "down"


class Caller:
    def __init__(self):
        self.callbacks = []

    def add_callback(self, cb):
        self.callbacks.append(cb)

    def call(self, *args):
        for cb in self.callbacks:
            cb(*args)


class FakeCommander:
    def __init__(self):
        self.hover = []  # (monotonic time, args)
        self.calls = []

    def send_hover_setpoint(self, vx, vy, yawrate, z):
        self.hover.append((time.monotonic(), (vx, vy, yawrate, z)))

    def send_stop_setpoint(self):
        self.calls.append("stop")

    def send_notify_setpoint_stop(self, remain_valid_milliseconds=0):
        self.calls.append("notify_stop")


class FakeParam:
    def __init__(self):
        self.values = {}

    def set_value(self, name, value):
        self.values[name] = value


class FakeSupervisor:
    armed = False

    def send_arming_request(self, do_arm):
        self.armed = do_arm


class FakeCrazyflie:
    """What the backend uses of cflib's ``Crazyflie``: commander, param, supervisor, connection_lost."""

    def __init__(self):
        self.commander = FakeCommander()
        self.param = FakeParam()
        self.supervisor = FakeSupervisor()
        self.connection_lost = Caller()


class FakeLog:
    """Plays the two log blocks at 50 Hz from a thread, like cflib's link thread, until stopped."""

    def __init__(self, ranges_mm=None, state=None):
        self.ranges = dict(
            ranges_mm
            or {
                "range.front": 1234,
                "range.back": 8190,
                "range.left": 20,
                "range.right": 3000,
                "range.up": 65535,
                "range.zrange": 500,
            }
        )
        self.ranges.setdefault("stateEstimate.z", 0.5)
        self.state = dict(
            state
            or {
                "stabilizer.roll": 0.0,
                "stabilizer.pitch": 0.0,
                "stabilizer.yaw": 0.0,
                "stateEstimate.vx": 0.1,
                "stateEstimate.vy": -0.2,
                "stateEstimate.vz": 0.0,
            }
        )
        self.blocks = {}
        self.alive = threading.Event()
        self.alive.set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def subscribe(self, cf, name, variables, period_ms, callback):
        self.blocks[name] = (variables, callback)
        if not self._thread.is_alive():
            self._thread.start()
        return None

    def _run(self):
        while not self._stop.wait(0.02):
            if not self.alive.is_set():
                continue
            for name, (_, cb) in list(self.blocks.items()):
                cb(0, dict(self.ranges if "ranges" in name else self.state), None)

    def stop(self):
        self._stop.set()


@pytest.fixture
def rig():
    made = []

    def make(**kw):
        cf, logs = FakeCrazyflie(), FakeLog()
        kw.setdefault("estimator_settle", 0.0)
        kw.setdefault("climb_rate", 3.0)
        backend = CrazyflieBackend(cf=cf, subscribe=logs.subscribe, **kw)
        made.append((backend, logs))
        return backend, cf, logs

    yield make
    for backend, logs in made:
        logs.stop()
        backend.close()


def test_readings_become_a_sensor_frame(rig):
    backend, cf, logs = rig(takeoff_height=None)  # motors-off: never streams set-points
    logs.state.update({"stabilizer.roll": 10.0, "stabilizer.pitch": 5.0, "stabilizer.yaw": 45.0})
    frame = backend.reset()
    names = backend.layout.names
    got = {
        n: (r, SonarStatus(int(s)))
        for n, r, s in zip(names, frame.sonar_range, frame.sonar_status, strict=True)
    }
    assert got["front"] == (1.234, SonarStatus.VALID)
    assert got["back"] == (4.0, SonarStatus.NO_ECHO)  # None (>= 8 m) -> no echo
    assert got["left"][1] == SonarStatus.INVALID  # 2 cm: inside the blind zone
    assert got["right"] == (3.0, SonarStatus.VALID)
    assert got["up"] == (4.0, SonarStatus.NO_ECHO)
    np.testing.assert_allclose(frame.attitude, [math.radians(10), -math.radians(5), math.radians(45)])
    np.testing.assert_allclose(frame.velocity, [0.1, -0.2, 0.0])
    assert frame.altitude == pytest.approx(0.5 * math.cos(math.radians(10)) * math.cos(math.radians(5)))
    for _ in range(5):
        backend.send_command(np.array([1.0, 0, 0, 0]))
        backend.read_frame()
    assert cf.commander.hover == [] and not backend.flying


def test_none_can_mean_invalid(rig):
    backend, _, _ = rig(takeoff_height=None, none_status="invalid")
    frame = backend.reset()
    assert frame.sonar_status[backend.layout.names.index("back")] == SonarStatus.INVALID


def test_keep_alive_beats_the_firmware_watchdogs_while_the_link_lives(rig):
    backend, cf, logs = rig(takeoff_height=0.5)
    logs.state["stabilizer.yaw"] = 90.0  # facing world +y
    backend.reset()
    assert backend.flying and cf.supervisor.armed
    n0 = len(cf.commander.hover)
    backend.send_command(np.array([1.0, 0.0, 0.0, 0.0]))  # world +x: the vehicle's right
    time.sleep(0.25)
    vx, vy, rate, z = cf.commander.hover[-1][1]
    assert abs(vx) < 1e-9 and vy == pytest.approx(-1.0) and z == pytest.approx(0.5, abs=0.31)
    time.sleep(1.3)  # the environment stops stepping for longer than both watchdogs
    times = np.array([t for t, _ in cf.commander.hover[n0:]])
    gaps = np.diff(times)
    assert len(times) > 10 and gaps.max() < 0.25  # never 0.5 s (level) or 2 s (motors cut) without one
    assert cf.commander.hover[-1][1][:3] == (0.0, 0.0, 0.0)  # a stale command became a hover
    assert not backend.link_lost


def test_link_loss_is_reported_and_hover_is_kept(rig):
    backend, cf, logs = rig(takeoff_height=0.5)
    backend.reset()
    logs.alive.clear()  # the radio goes quiet
    t0 = time.monotonic()
    while not backend.link_lost:
        assert time.monotonic() - t0 < 1.0
        time.sleep(0.01)
    assert 0.4 < time.monotonic() - t0 < 0.8
    assert "no log packet" in backend.link_lost_reason
    frame = backend.read_frame()
    time.sleep(0.6)
    assert np.all(backend.read_frame().sonar_status == SonarStatus.INVALID)
    assert frame.t > 0
    assert cf.commander.hover[-1][1][:3] == (0.0, 0.0, 0.0)  # hovers if the radio comes back


def test_cflib_connection_lost_is_immediate_and_final(rig):
    backend, cf, _ = rig(takeoff_height=None)
    backend.reset()
    cf.connection_lost.call("radio://0/80/2M", "too many packets lost")
    assert backend.link_lost and "cflib" in backend.link_lost_reason
    with pytest.raises(BackendError, match="gone"):
        backend.reset()


def test_close_lands_and_stops_streaming(rig):
    backend, cf, _ = rig(takeoff_height=0.5)
    backend.reset()
    backend.close()
    assert cf.commander.calls == ["stop", "notify_stop"]
    assert cf.commander.hover[-1][1][3] == pytest.approx(backend.min_height, abs=0.31)
    n = len(cf.commander.hover)
    time.sleep(0.3)
    assert len(cf.commander.hover) == n
    backend.close()
    with pytest.raises(BackendError, match="closed"):
        backend.read_frame()


def test_bad_arguments_name_the_field():
    with pytest.raises(ConfigError, match="keepalive_period"):
        CrazyflieBackend(cf=FakeCrazyflie(), subscribe=FakeLog().subscribe, keepalive_period=0.6)
    with pytest.raises(ConfigError, match="none_status"):
        CrazyflieBackend(cf=FakeCrazyflie(), subscribe=FakeLog().subscribe, none_status="free")
    with pytest.raises(ConfigError, match="takeoff_height"):
        CrazyflieBackend(cf=FakeCrazyflie(), subscribe=FakeLog().subscribe, takeoff_height=9.0)


def test_missing_cflib_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "cflib", None)
    with pytest.raises(DependencyNotInstalled, match=r"safeteleop-gym\[crazyflie\]"):
        cfb.import_cflib()
    with pytest.raises(DependencyNotInstalled):
        CrazyflieBackend("radio://0/80/2M/E7E7E7E7E7")


def test_log_blocks_fit_a_cflib_log_packet():
    log_mod = pytest.importorskip("cflib.crazyflie.log")
    toc = log_mod.LogTocElement
    for block in (cfb.RANGE_BLOCK, cfb.STATE_BLOCK):
        size = sum(toc.get_size_from_id(toc.get_id_from_cstring(t)) for _, t in block)
        assert size <= log_mod.LogConfig.MAX_LEN
        lc = log_mod.LogConfig("x", 50)
        for var, t in block:
            lc.add_variable(var, t)
        assert [v.name for v in lc.variables] == [v for v, _ in block]


# ---- the backend through cflib's own Crazyflie, Log, Param, Commander and Supervisor ---------------


@pytest.fixture
def firmware(monkeypatch, tmp_path):
    """A fake Crazyflie firmware behind a cflib link driver (``tests/cflib_firmware.py``) at fake://0."""
    crtp = pytest.importorskip("cflib.crtp")
    from cflib_firmware import FIRMWARES, Firmware, FirmwareDriver

    monkeypatch.chdir(tmp_path)  # cflib's TOC cache goes to ./cache
    monkeypatch.setattr(crtp, "CLASSES", [FirmwareDriver])  # init_drivers adds the real ones after it
    fw = Firmware()
    fw.values.update(
        {"range.front": 1234, "range.zrange": 500, "stabilizer.yaw": 90.0, "stateEstimate.vx": 0.25}
    )
    FIRMWARES["0"] = fw
    yield fw
    fw.close()
    FIRMWARES.pop("0", None)


def test_cflib_connects_logs_and_reads_parameters_through_the_link(firmware):
    backend = CrazyflieBackend("fake://0", takeoff_height=None, connect_timeout=10.0)
    try:
        frame = backend.reset()
        names = backend.layout.names
        assert frame.sonar_range[names.index("front")] == pytest.approx(1.234)
        assert frame.sonar_status[names.index("back")] == SonarStatus.NO_ECHO  # 8190 mm: cflib's None
        assert frame.attitude[2] == pytest.approx(math.pi / 2)
        assert frame.velocity[0] == pytest.approx(0.25)
        assert backend.cf.param.get_value("deck.bcMultiranger") == "1"
        firmware.values["range.front"] = 600
        time.sleep(0.2)
        assert backend.read_frame().sonar_range[names.index("front")] == pytest.approx(0.6)
        assert not [s for s in firmware.setpoints if s[1] == "hover"]  # motors-off: nothing commanded
    finally:
        backend.close()


def test_cflib_commander_streams_hover_set_points_that_beat_the_watchdogs(firmware):
    backend = CrazyflieBackend("fake://0", takeoff_height=0.5, estimator_settle=0.1, climb_rate=3.0)
    try:
        backend.reset()
        assert firmware.armed and backend.flying
        assert firmware.params["kalman.resetEstimation"] == 0  # set to 1 and back through Param
        t0 = time.monotonic()
        backend.send_command(np.array([1.0, 0.0, 0.0, 0.0]))  # world +x; the vehicle faces +y
        time.sleep(0.3)
        vx, vy, rate, z = firmware.setpoints[-1][2]
        assert abs(vx) < 1e-6 and vy == pytest.approx(-1.0) and z == pytest.approx(0.5, abs=0.31)
        time.sleep(1.2)  # the program stops stepping for longer than both firmware watchdogs
        gaps = firmware.hover_gaps(since=t0)
        assert len(gaps) > 10 and max(gaps) < 0.3  # never 0.5 s (level) nor 2 s (motors cut)
        assert firmware.setpoints[-1][2][:3] == (0.0, 0.0, 0.0)  # the stale command became a hover
    finally:
        backend.close()
    assert [kind for _, kind, _ in firmware.setpoints[-2:]] == ["stop", "notify_stop"]


def test_cflib_radio_silence_is_link_loss(firmware):
    backend = CrazyflieBackend("fake://0", takeoff_height=None, connect_timeout=10.0)
    try:
        backend.reset()
        firmware.silent.set()
        t0 = time.monotonic()
        while not backend.link_lost:
            assert time.monotonic() - t0 < 1.5
            time.sleep(0.01)
        assert "no log packet" in backend.link_lost_reason
    finally:
        backend.close()


def test_cflib_a_missing_deck_is_refused(firmware):
    firmware.params["deck.bcFlow2"] = 0
    with pytest.raises(BackendError, match="no Flow2 deck"):
        CrazyflieBackend("fake://0", takeoff_height=None, connect_timeout=10.0)
