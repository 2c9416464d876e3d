"""A robot's devices' health (companion/device_health.py) and their start-up
(companion/robot_devices.py): first good readings before ready, silences and faults degrade
health, trigger the device failsafe (HOLD with suction) and are logged; a serial device is
re-opened after it comes back. Clocks are injected (conftest.ManualClock) where the test
asserts on times; the UWB bytes go through real pseudo-terminals."""

from __future__ import annotations

import errno
import math
import os
import select

import pytest

from companion import robot_devices as rd
from companion.device_health import DeviceHealth, plausible
from companion.drivers import nlink
from companion.hw_robot import RobotHardware
from companion.params import Params
from companion.robot_file import load
from common.messages import EncoderMeasurement, Health, ImuMeasurement, PressureMeasurement, TrackCommand, UwbMeasurement
from sitl.devices.pty_port import PtyPort
from test_hw_robot import FakeFan, FakeTracks, ScriptedSensor, stationary_imu, tag_frame
from test_robot_file import EMULATED

P = Params()
ROLES = {"uwb": ("uwb",), "imu": ("imu",), "gauge": ("gauge",)}


def test_plausible_readings_are_those_a_robot_on_its_wall_can_give():
    g = P.g
    assert plausible(UwbMeasurement(0.0, 1.0, 1.0), P)
    assert not plausible(UwbMeasurement(0.0, math.nan, 1.0), P)
    assert not plausible(UwbMeasurement(0.0, 1.0, P.wall_y_max_m + 2.5), P)  # a reflection off the wall's end
    assert plausible(stationary_imu(P, 0.0), P)
    assert not plausible(ImuMeasurement(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), P)  # 0 g: a dead accelerometer
    assert not plausible(ImuMeasurement(0.0, 0.0, 0.0, 0.0, 3 * g, 0.0), P)
    assert plausible(PressureMeasurement(0.0, 2500.0), P)
    assert not plausible(PressureMeasurement(0.0, 101325.0), P)  # an absolute reading taken for dp


def test_waiting_ok_silent_ok_again_faulted_with_events_and_bits(manual_clock):
    clock = manual_clock
    h = DeviceHealth(P, ROLES, clock)
    h.update({})
    assert not h.ready and h.faults == () and h.unhealthy_bits  # waiting: not ready, no failsafe yet
    for name, rec in (("uwb", UwbMeasurement(clock(), 1.0, 1.0)), ("imu", stationary_imu(P, clock())),
                      ("gauge", PressureMeasurement(clock(), 2000.0))):
        clock.advance(0.1)
        assert h.saw(name, [rec]) == [rec]
    h.update({})
    assert h.ready and h.unhealthy_bits == 0
    assert h.events[-1] == ("info", "devices ready after 0.30 s: uwb 0.10 s, imu 0.20 s, gauge 0.30 s")
    assert h.saw("gauge", [PressureMeasurement(clock(), math.nan)]) == []  # dropped, counted, said once
    assert h.devices["gauge"].implausible == 1 and "implausible" in h.events[-1][1]
    clock.advance(P.fs_dev_silent_s + 0.01)
    h.saw("uwb", [UwbMeasurement(clock(), 1.0, 1.0)])
    h.saw("gauge", [PressureMeasurement(clock(), 2000.0)])
    h.update({})
    assert h.faults == ("imu",) and h.events[-1] == ("error", "device imu: silent for 0.5 s")
    assert h.unhealthy_bits == 0x1 | 0x2 | 0x200000  # gyro, accelerometer, AHRS
    h.saw("imu", [stationary_imu(P, clock())])

    class Faulty:
        fault = "over-temperature"
    h.update({"gauge": Faulty()})
    assert h.faults == ("gauge",) and h.unhealthy_bits == 0x10
    assert ("info", "device imu: ok again") in h.events and h.events[-1] == ("error", "device gauge: fault: over-temperature")


def test_the_implausible_reading_said_is_the_first_one_dropped(manual_clock):
    h = DeviceHealth(P, ROLES, manual_clock)
    good, bad = PressureMeasurement(0.0, 2000.0), PressureMeasurement(0.0, 101325.0)
    assert h.saw("gauge", [good, bad, bad]) == [good]
    assert h.devices["gauge"].implausible == 2 and h.devices["gauge"].good == 1
    assert h.events == [("warning", f"device gauge: implausible reading dropped ({bad!r:.80})")]


def test_a_silent_device_holds_the_robot_with_suction_and_says_so(manual_clock):
    """The companion on RobotHardware with a device monitor: the IMU falls silent, the device
    failsafe takes HOLD (tracks stopped), the fan is not lowered, the log and the ground station
    are told, arming is refused; the IMU back, it clears."""
    from companion.app import Companion
    from companion.mavlink.params_protocol import ParamStore
    clock = manual_clock
    store = ParamStore(Params(), None)
    uwb, imu, gauge = ScriptedSensor(), ScriptedSensor(), ScriptedSensor()
    tracks, fan = FakeTracks(), FakeFan()
    health = DeviceHealth(store.params, ROLES, clock)
    hw = RobotHardware(store.params, [uwb, imu, gauge], tracks, fan, (1.1, 0.95, math.pi / 2), clock=clock,
                       health=health, names=list(ROLES))
    said = []
    app = Companion(store, hw, None, wall_clock=clock, log=lambda sev, text: said.append(text))

    def period(with_imu: bool = True) -> None:
        clock.advance(0.01)
        uwb.push(UwbMeasurement(clock() - 0.05, 1.1, 0.95))
        gauge.push(PressureMeasurement(clock(), 3000.0))
        if with_imu:
            imu.push(stationary_imu(store.params, clock()))
        app.tick()

    for _ in range(50):
        period()
    assert health.ready and hw.device_faults == () and not app.failsafe_active
    assert any(t.startswith("devices ready after") for t in said)
    app.mode_before = app.mode
    fan_ok = fan.calls[-1]
    for _ in range(60):  # 0.6 s without the IMU
        period(with_imu=False)
    assert hw.device_faults == ("imu",) and app.failsafe_active
    assert "device imu: silent for 0.5 s" in said
    assert said.count("device imu: silent for 0.5 s") == 1  # logged once (the STATUSTEXT's own log)
    ready = [t for t in said if t.startswith("devices ready after")]
    assert len(ready) == 1 and ready[0].endswith("gauge 0.01 s") and len(ready[0]) > 50  # whole
    assert any("failsafe device" in t and "action hold" in t for t in said)
    assert app.arm(True, False) == "arming refused: device not ok: imu"
    assert tracks.calls[-1] == (0.0, 0.0) and min(fan.calls[-60:]) >= 0.95 * fan_ok  # suction kept
    for _ in range(5):
        period()
    assert hw.device_faults == () and not app.failsafe_active and "device imu: ok again" in said
    assert app.sample.estimate.health != Health.FAILED
    app.close()


def test_device_events_go_to_the_ground_station_once_and_whole():
    """say is the vehicle's statustext, which logs the text and splits it into 50-byte chunks
    itself: nothing is logged beside it nor cut here."""
    from companion.device_health import report_events
    long = "devices ready after 0.30 s: uwb 0.10 s, imu 0.20 s, gauge 0.30 s, tracks 0.30 s"
    events, said = [("info", long), ("error", "device imu: silent"), ("warning", "w")], []
    report_events(events, lambda sev, text: said.append((sev, text)))
    assert said == [(6, long), (3, "device imu: silent"), (4, "w")] and events == []


def test_a_serial_device_unplugged_is_reopened_when_it_comes_back(tmp_path, manual_clock):
    link = tmp_path / "uwb"
    port = PtyPort(link=link)
    drv = rd.Reopening(lambda: nlink.SerialReader(str(link), clock=manual_clock), manual_clock)
    try:
        port.write(tag_frame(1000))
        assert select.select([drv.fileno()], [], [], 1.0)[0]
        assert len(drv.measurements(0.0)) == 1 and not drv.gone
        port.close()  # unplugged: the driver's side reads EIO / hang-up
        with pytest.raises(OSError):
            for _ in range(3):
                drv.measurements(0.05)
        assert drv.gone and drv.lost == 1
        assert drv.measurements(0.0) == []  # while gone: nothing, no error
        port = PtyPort(link=link)  # plugged in again (a new tty behind the same name)
        manual_clock.advance(rd.REOPEN_S)
        assert drv.measurements(0.0) == [] and not drv.gone and drv.reopened == 1
        port.write(tag_frame(2000))
        assert select.select([drv.fileno()], [], [], 1.0)[0]
        assert drv.measurements(0.0)[0].x_m == pytest.approx(1.10)
    finally:
        drv.close()
        port.close()


def test_a_replugged_imu_is_reopened_without_configuring_it_again(tmp_path, manual_clock):
    """The configuration (5 commands 0.1 s apart, then a save to the sensor's flash) went at the
    first open; a re-open after a replug must neither hold the loop that long nor rewrite the
    flash every time a cable wobbles."""
    import time
    from types import SimpleNamespace
    from companion.robot_file import Device
    from sitl.devices.witmotion_emu import WitMotionEmulator
    link = tmp_path / "imu"
    d = Device("imu", "witmotion", ("imu",), str(link), None, {"baud": 115200}, {})
    port = PtyPort(link=link)
    drv = rd._build(d, SimpleNamespace(params=P), manual_clock, tmp_path / "robot.toml")
    try:
        emu = WitMotionEmulator(port)
        emu.poll()
        assert emu.commands == 5 and emu.saves == 1  # configured at the first open
        port.close()  # unplugged
        with pytest.raises(OSError):
            for _ in range(3):
                drv.measurements(0.05)
        port = PtyPort(link=link)  # plugged in again
        emu = WitMotionEmulator(port)
        manual_clock.advance(rd.REOPEN_S)
        t0 = time.monotonic()
        assert drv.measurements(0.0) == [] and drv.reopened == 1
        assert time.monotonic() - t0 < 0.1  # configuring sleeps 0.5 s
        emu.poll()
        assert emu.commands == 0 and emu.saves == 0
        for k in range(3):  # the first sample ends when the next begins (witmotion.py _add)
            emu.emit(stationary_imu(P, 0.01 * k))
        assert select.select([drv.fileno()], [], [], 1.0)[0] and len(drv.measurements(0.05)) >= 2
    finally:
        drv.close()
        port.close()


class FakeODrive(ScriptedSensor, FakeTracks):
    """Tracks that are also the encoders' SensorDriver, as the ODrives are."""

    def __init__(self) -> None:
        ScriptedSensor.__init__(self)
        FakeTracks.__init__(self)


@pytest.fixture
def emulated_uwb_robot(tmp_path, monkeypatch):
    """The emulated robot file on a pty for the UWB (the real NLink driver) and doubles for
    the devices whose drivers are others' (BUILDERS patched)."""
    text = EMULATED.read_text().replace("/tmp/wallclimb-emu", str(tmp_path))
    path = tmp_path / "robot.toml"
    path.write_text(text)
    port = PtyPort(link=tmp_path / "uwb")
    imu_pty = PtyPort(link=tmp_path / "imu")
    doubles = {"imu": ScriptedSensor(), "gauge": ScriptedSensor(), "tracks": FakeODrive(), "fan": FakeFan()}
    for drv, dev in (("witmotion", "imu"), ("bmp3xx", "gauge"), ("odrive_can", "tracks"),
                     ("vesc_can", "fan")):
        monkeypatch.setitem(rd.BUILDERS, drv, lambda d, buses, clock, _dev=dev: doubles[_dev])
    monkeypatch.setattr(rd, "check_ports", lambda robot, names=None: None)  # the CAN and I2C ends are doubles here
    yield load(path), port, doubles
    port.close()
    imu_pty.close()


def test_start_up_waits_for_every_device_then_reports_ready(emulated_uwb_robot):
    robot, port, doubles = emulated_uwb_robot
    hw = rd.open_robot(robot)
    try:
        assert isinstance(hw.sensors[0], rd.Reopening) and isinstance(hw.sensors[0].drv, nlink.SerialReader)
        assert hw.names == ["uwb", "imu", "gauge", "tracks"]  # the fan double has no status: not watched
        with pytest.raises(TimeoutError, match=r"uwb \(waiting\).*imu \(waiting\).*tracks \(waiting\)"):
            rd.wait_ready(hw, 0.05)
        t = hw.clock()
        port.write(tag_frame(5000))
        doubles["imu"].push(stationary_imu(robot.params, t))
        doubles["gauge"].push(PressureMeasurement(t, 2500.0))
        doubles["tracks"].push(EncoderMeasurement(t, 0.0, 0.0))
        took = rd.wait_ready(hw, 2.0)
        assert 0.0 <= took < 2.0 and hw.health.ready
        assert hw.device_events[-1][1].startswith("devices ready after")
        assert hw.health.devices["uwb"].good == 1  # the tag's frame, through the NLink driver
    finally:
        hw.close()
    assert all(d.closed for d in (doubles["imu"], doubles["gauge"], doubles["tracks"]))
    tracks, fan, p = doubles["tracks"], doubles["fan"], robot.params
    # nothing left uncommanded while waiting: the tracks armed at open and told 0 every poll; the
    # fan at full speed while no gauge had spoken, then (2500 Pa >= dp_min) at the holding speed
    assert tracks.started == 1 and tracks.stopped == 1 and set(tracks.calls) == {(0.0, 0.0)}
    n_blind = fan.calls.index(rd.StartupFan(p).hold_rpm)
    assert n_blind >= 2 and set(fan.calls[:n_blind]) == {p.fan_max_rpm}
    assert len(fan.calls) == len(tracks.calls) and fan.calls[-1] == rd.StartupFan(p).hold_rpm


def test_the_start_up_fan_follows_the_suction_failsafe_while_dp_is_unknown():
    """While the devices are awaited: fan_max_rpm until the gauge shows dp_min at the heading
    that needs most (the suction failsafe's 'stop'), then the holding speed there."""
    from companion.core import ControlCore
    f = rd.StartupFan(P)
    worst = max(range(72), key=lambda k: ControlCore(P).holding_fan_rpm(2 * math.pi * k / 72))
    assert f.hold_rpm == pytest.approx(ControlCore(P).holding_fan_rpm(2 * math.pi * worst / 72))
    assert 0.0 < f.hold_rpm < P.fan_max_rpm
    assert f.rpm(None) == f.rpm(0.0) == f.rpm(f.dp_min_pa - 1.0) == P.fan_max_rpm
    assert f.rpm(f.dp_min_pa) == f.hold_rpm
    assert f.dp_min_pa == pytest.approx(max(ControlCore(P).model.dp_min(2 * math.pi * k / 72) for k in range(72)))
    assert rd.StartupFan(P.replace(fs_dp_action="hold")).rpm(None) == f.hold_rpm  # no full suction asked


def test_a_driver_not_in_this_tree_is_named_with_its_device(emulated_uwb_robot, monkeypatch):
    robot, _, _ = emulated_uwb_robot

    def missing(d, buses, clock):
        raise ImportError("No module named 'companion.drivers.witmotion'")
    monkeypatch.setitem(rd.BUILDERS, "witmotion", missing)
    with pytest.raises(rd.MissingDriverError, match=r"devices.imu: driver 'witmotion'"):
        rd.open_robot(robot)


def test_the_estimate_failing_is_not_a_device_fault(manual_clock):
    """A hung-up tty (EIO) is counted by RobotHardware and the device shows as gone."""
    class Gone(ScriptedSensor):
        gone = True

        def measurements(self, timeout_s=0.0):
            raise OSError(errno.EIO, "gone")
    h = DeviceHealth(P, {"uwb": ("uwb",)}, manual_clock)
    hw = RobotHardware(P, [Gone()], FakeTracks(), FakeFan(), (1.0, 1.0, 0.0), clock=manual_clock,
                       health=h, names=["uwb"])
    hw.read()
    hw.write(TrackCommand(0.0, 0.0, 0.0), 10000.0)
    assert hw.errors["sensor"] == 1 and hw.device_faults == ("uwb",) and hw.unhealthy_sensors == 0x20
    assert hw.device_events[-1] == ("error", "device uwb: port closed, re-opening")
    hw.close()


# --- the order of the start-up: the tracks and the fan before any other device ---------------
class RecordingTracks(FakeODrive):
    def __init__(self, events: list, fail_start: int = 0) -> None:
        super().__init__()
        self.events, self.fail_start = events, fail_start

    def start(self) -> None:
        self.events.append(("arm tracks",))
        super().start()
        if self.started <= self.fail_start:
            raise OSError(errno.ENOBUFS, "CAN: no buffer space")

    def set_speeds(self, omega1_rps: float, omega2_rps: float) -> None:
        self.events.append(("tracks", omega1_rps, omega2_rps))
        super().set_speeds(omega1_rps, omega2_rps)


class RecordingFan(FakeFan):
    def __init__(self, events: list) -> None:
        super().__init__()
        self.events = events

    def set_rpm(self, rpm: float) -> None:
        self.events.append(("fan", rpm))
        super().set_rpm(rpm)


@pytest.fixture
def recording_robot(tmp_path, monkeypatch):
    """The emulated robot file in tmp_path, every builder recording when it opens its device;
    the tracks and the fan recording what they are sent, in one list of events."""
    path = tmp_path / "robot.toml"
    path.write_text(EMULATED.read_text().replace("/tmp/wallclimb-emu", str(tmp_path)))
    events: list = []
    doubles = {"uwb": ScriptedSensor(), "imu": ScriptedSensor(), "gauge": ScriptedSensor(),
               "tracks": RecordingTracks(events), "fan": RecordingFan(events)}

    def builder(dev):
        def build(d, buses, clock, reopen=False):
            events.append(("open", dev))
            return doubles[dev]
        return build
    for drv, dev in (("nlink", "uwb"), ("witmotion", "imu"), ("bmp3xx", "gauge"), ("odrive_can", "tracks"),
                     ("vesc_can", "fan")):
        monkeypatch.setitem(rd.BUILDERS, drv, builder(dev))
    return load(path), events, doubles


def test_the_tracks_are_armed_and_the_fan_commanded_before_any_other_device_is_opened(recording_robot,
                                                                                        monkeypatch):
    robot, events, doubles = recording_robot
    monkeypatch.setattr(rd, "check_ports", lambda robot, names=None: events.append(("check", *names)))
    hw = rd.open_robot(robot)
    try:
        full = robot.params.fan_max_rpm
        assert events == [("check", "tracks", "fan"), ("open", "tracks"), ("open", "fan"),
                          ("arm tracks",), ("fan", full), ("tracks", 0.0, 0.0),  # what wait_ready sends first
                          ("check", "uwb", "imu", "gauge"), ("open", "uwb"), ("open", "imu"), ("open", "gauge")]
        assert rd.StartupFan(robot.params).rpm(None) == full
        assert hw.names == ["uwb", "imu", "gauge", "tracks"]  # the file's order, as before
        assert doubles["tracks"].started == 1 and hw.errors["tracks"] == 0
    finally:
        hw.close()


def test_a_fan_controller_that_polls_its_status_is_watched_once(recording_robot, monkeypatch):
    """VescFan has measurements() (it polls its status, no records): read every period and
    watched among the sensors, its status answers its good readings."""
    from types import SimpleNamespace
    robot, events, doubles = recording_robot
    monkeypatch.setattr(rd, "check_ports", lambda robot, names=None: None)
    fan = doubles["fan"]
    fan.measurements, fan.close = lambda timeout_s=0.0: [], lambda: None
    fan.status = SimpleNamespace(last_rx_s=math.nan, fault=None)
    hw = rd.open_robot(robot)
    try:
        assert hw.names == ["uwb", "imu", "gauge", "tracks", "fan"] and hw.sensors[-1] is fan
        assert list(hw.health.devices) == hw.names
    finally:
        hw.close()


def test_a_missing_serial_device_stops_the_start_up_after_the_tracks_and_fan_are_commanded(
        recording_robot, tmp_path):
    """The real port checks: the SLCAN adapter is there (a pty), the UWB tag too, the IMU's tty
    is not. The start-up fails naming it, after the tracks were armed and the fan commanded,
    and nothing is sent to either on the way out (the tracks not freed, the fan not stopped)."""
    from companion.robot_file import RobotFileError
    robot, events, doubles = recording_robot
    can, uwb = PtyPort(link=tmp_path / "can"), PtyPort(link=tmp_path / "uwb")
    try:
        with pytest.raises(RobotFileError) as ei:
            rd.open_robot(robot)
    finally:
        can.close()
        uwb.close()
    assert ei.value.key == "devices.imu.port" and "does not exist" in ei.value.reason
    tracks, fan = doubles["tracks"], doubles["fan"]
    assert events == [("open", "tracks"), ("open", "fan"), ("arm tracks",), ("fan", robot.params.fan_max_rpm),
                      ("tracks", 0.0, 0.0)]  # no serial device opened, nothing sent after the failure
    assert tracks.started == 1 and tracks.stopped == 0 and fan.calls == [robot.params.fan_max_rpm]


@pytest.mark.parametrize("fails", [1, 2])
def test_arming_that_fails_at_once_is_tried_again_and_its_failure_counted(recording_robot, monkeypatch, fails):
    """The first arming failing (a full CAN queue) does not stop the fan's command; the tracks
    are armed again once the hardware is composed, a failure then counted as a write's."""
    robot, events, doubles = recording_robot
    monkeypatch.setattr(rd, "check_ports", lambda robot, names=None: None)
    doubles["tracks"].fail_start = fails
    hw = rd.open_robot(robot)
    try:
        assert events[2:5] == [("arm tracks",), ("fan", robot.params.fan_max_rpm), ("tracks", 0.0, 0.0)]
        assert doubles["tracks"].started == 2 and events.count(("arm tracks",)) == 2
        assert hw.errors["tracks"] == fails - 1 and (("tracks" in hw.fault) == (fails == 2))
    finally:
        hw.close()
