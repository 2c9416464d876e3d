"""The robot's devices emulated (sitl/devices/emulator.py, nlink_emu.py): a record through the
emulated device and its real driver comes back within the device's resolution, and the
companion's estimator on the emulated UWB tag (through the NLink driver, on a pty, in real
time) follows the plant's truth."""

from __future__ import annotations

import math
import select
import threading
import time

import pytest

from common.messages import UwbMeasurement
from companion.device_health import DeviceHealth
from companion.drivers.nlink import SerialReader
from companion.hw_robot import RobotHardware
from companion.robot_file import load
from sitl.devices.emulator import DeviceEmulator, MissingEmulatorError, load_world
from sitl.devices.nlink_emu import NlinkTagEmulator
from sitl.devices.pty_port import PtyPort
from test_hw_robot import FakeFan, FakeTracks
from test_robot_file import EMULATED


def robot_in(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(EMULATED.read_text().replace("/tmp/wallclimb-emu", str(tmp_path)))
    return load(path)


@pytest.mark.parametrize("origin, yaw_deg", [((0.0, 0.0), 0.0), ((0.5, -0.25), 30.0)])
def test_a_uwb_record_through_the_emulated_tag_and_the_driver_comes_back(tmp_path, origin, yaw_deg):
    """NLink Tag Frame0 carries position in mm (int24 / 1000) and eop in cm (u8 / 100):
    companion/drivers/nlink_frames.py after Nooploop's published layout."""
    port = PtyPort(link=tmp_path / "uwb")
    emu = NlinkTagEmulator(port, origin_m=origin, yaw_rad=math.radians(yaw_deg))
    drv = SerialReader(str(tmp_path / "uwb"), origin_m=origin, yaw_rad=math.radians(yaw_deg))
    recs = [UwbMeasurement(0.02 * k, 1.0 + 0.0123 * k, 2.5 - 0.0071 * k, sigma_m=0.05) for k in range(20)]
    try:
        for r in recs:
            assert emu.emit(r) == 128
        got = []
        for _ in range(50):
            if len(got) == len(recs) or not select.select([drv.fileno()], [], [], 1.0)[0]:
                break
            got += drv.poll(0.0)
        assert len(got) == len(recs)
        for r, f in zip(recs, got):
            assert f.system_time_ms == emu.boot_ms + round(r.t_s * 1000)
        from companion.drivers.nlink import to_uwb
        for r, f in zip(recs, got):
            u = to_uwb(f, 0.0, origin_m=origin, yaw_rad=math.radians(yaw_deg))
            assert math.hypot(u.x_m - r.x_m, u.y_m - r.y_m) <= math.sqrt(2) * 0.0005 + 1e-9
            assert u.sigma_m == pytest.approx(0.05)
    finally:
        drv.close()
        port.close()


def test_an_emulator_missing_is_refused_unless_allowed(tmp_path, monkeypatch):
    import sitl.devices.emulator as em

    class Absent:
        def __init__(self, d, ctx):
            raise ImportError("No module named 'sitl.devices.witmotion_emu'")
    monkeypatch.setitem(em.EMULATORS, "witmotion", Absent)
    robot = robot_in(tmp_path)
    p, start, _, belief = load_world(robot, None, [], 3)
    with pytest.raises(MissingEmulatorError, match=r"devices.imu: no emulator for driver 'witmotion'"):
        DeviceEmulator(robot, p, start, belief=belief)
    assert not (tmp_path / "uwb").exists()  # what was made before is undone


def test_the_estimator_on_the_emulated_tag_and_imu_follows_the_truth(tmp_path, monkeypatch):
    """UWB and IMU (the others not emulated here): the plant parked in real time, the
    companion's RobotHardware reading the tag and the IMU through their drivers (built from
    the robot file as ``companion --robot`` builds them); after 1.5 s its estimate is where
    the truth is, to the UWB's noise, and heads where the truth heads."""
    import sitl.devices.emulator as em
    from companion import robot_devices as rd
    for drv in ("bmp3xx", "odrive_can", "vesc_can"):
        monkeypatch.setitem(em.EMULATORS, drv, _absent)
    robot = robot_in(tmp_path)
    p, start, _, belief = load_world(robot, None, [], 3)
    log = tmp_path / "truth.mcap"
    emu = DeviceEmulator(robot, p, start, belief=belief, log_path=log, allow_missing=True, say=lambda s: None)
    assert emu.missing == ["gauge", "tracks", "fan"] and set(emu.ports()) == {"uwb", "imu"}
    stop = threading.Event()
    th = threading.Thread(target=lambda: emu.run(stop=stop.is_set), daemon=True)
    th.start()
    names = ["uwb", "imu"]
    drivers = [rd._build(robot.devices[n], rd._Buses(robot, robot.params, time.monotonic), time.monotonic,
                         robot.path) for n in names]
    hw = RobotHardware(robot.params, drivers, FakeTracks(), FakeFan(), (start[0] + 0.05, start[1] - 0.05, start[2]),
                       health=DeviceHealth(robot.params, {n: (n,) for n in names}, time.monotonic), names=names)
    try:
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            s = hw.read()
            time.sleep(0.01)
    finally:
        stop.set()
        th.join(5.0)
        emu.close("test end")
        hw.close()
    tr = emu.world.truth()
    assert hw.health.devices["uwb"].good >= 50  # 50 Hz for 1.5 s, less dropouts and the first latency
    assert hw.health.devices["imu"].good >= 100 and hw.health.ready
    assert math.hypot(s.estimate.x_m - tr.x_m, s.estimate.y_m - tr.y_m) < 0.03
    assert abs(math.remainder(s.estimate.psi_rad - tr.psi_rad, 2 * math.pi)) < math.radians(2.0)
    from companion.mcap_recover import read_log
    lg = read_log(log)
    assert len(lg.series["/truth"]["t_s"]) >= 50 and float(lg.metadata["clock"]["monotonic_origin_s"]) > 0


def _absent(d, ctx):
    raise ImportError("not in this test")


def test_the_emulators_log_reads_back_on_its_own_clock(tmp_path, monkeypatch):
    """The truth log's clock survives the origin the run adds: the events and the series read
    back at the run's times (sim time from 0), not at the epoch's (a clock record holding only
    the origin once read back with epoch 0: events at 1.77e9 s)."""
    import sitl.devices.emulator as em
    from companion.mcap_recover import read_log
    from companion.mcaplog import SIM_EPOCH_NS
    for drv in list(em.EMULATORS):
        monkeypatch.setitem(em.EMULATORS, drv, _absent)
    robot = robot_in(tmp_path)
    p, start, _, belief = load_world(robot, None, [], 3)
    log = tmp_path / "truth.mcap"
    emu = DeviceEmulator(robot, p, start, belief=belief, log_path=log, allow_missing=True, say=lambda s: None)
    reason = emu.run(0.3)
    t_end = emu.world.truth().t_s
    emu.close(reason)
    lg = read_log(log)
    assert lg.epoch_ns == SIM_EPOCH_NS
    clock = lg.metadata["clock"]
    assert int(clock["epoch_ns"]) == SIM_EPOCH_NS and clock["time_base"] == "sim"
    assert float(clock["monotonic_origin_s"]) > 0
    times = [e.t_s for e in lg.events]
    assert len(times) == 2 and times[0] == pytest.approx(0.0, abs=1e-6)
    assert times[-1] == pytest.approx(t_end, abs=1e-6) and 0.29 <= t_end <= 0.31
    t = lg.series["/truth"]["t_s"]
    assert t[0] == pytest.approx(0.0, abs=1e-9) and t[-1] <= t_end


@pytest.mark.parametrize("step_ms", [2.5, 0.5, 0.0, -5.0])
def test_a_step_not_a_whole_number_of_plant_periods_is_refused(tmp_path, step_ms):
    """The plant steps whole periods (1 ms at plant_rate_hz 1000): a 2.5 ms step ran it at
    0.8x real time, silently. Refused before any port is made; the command line exits 2."""
    from sitl.devices.emulator import main
    robot = robot_in(tmp_path)
    p, start, _, belief = load_world(robot, None, [], 3)
    assert p.plant_rate_hz == 1000.0
    with pytest.raises(ValueError, match=r"whole periods of 1 ms .* one of 1, 2, 3, \.\.\. ms"):
        DeviceEmulator(robot, p, start, belief=belief, step_s=step_ms / 1000.0)
    assert not (tmp_path / "uwb").exists()
    assert main(["--robot", str(robot.path), "--step-ms", str(step_ms)]) == 2
    assert not (tmp_path / "uwb").exists()


def test_a_step_of_whole_plant_periods_is_taken(tmp_path, monkeypatch):
    import sitl.devices.emulator as em
    for drv in list(em.EMULATORS):
        monkeypatch.setitem(em.EMULATORS, drv, _absent)
    robot = robot_in(tmp_path)
    p, start, _, belief = load_world(robot, None, [], 3)
    for step_ms in (1.0, 2.0, 5.0, 10.0):
        emu = DeviceEmulator(robot, p, start, belief=belief, step_s=step_ms / 1000.0, allow_missing=True)
        assert emu.step_s == step_ms / 1000.0
        emu.close()


def test_the_world_is_given_what_the_motor_controllers_hold(tmp_path, monkeypatch):
    """Each step commands the world (SimWorld.command, then step and observe): world.cmd is
    the set-points the plant ran on, not the start's."""
    import sitl.devices.emulator as em
    for drv in list(em.EMULATORS):
        monkeypatch.setitem(em.EMULATORS, drv, _absent)
    robot = robot_in(tmp_path)
    p, start, _, belief = load_world(robot, None, [], 3)
    emu = DeviceEmulator(robot, p, start, belief=belief, allow_missing=True)
    assert emu.world.cmd == (0.0, 0.0, emu.world.initial_fan_rpm)
    monkeypatch.setattr(emu, "actuators", lambda t_s: (0.5, -0.5, 0.9 * emu.world.initial_fan_rpm))
    emu.step(0.0)
    assert emu.world.cmd == (0.5, -0.5, 0.9 * emu.world.initial_fan_rpm)
    assert emu.world.truth().t_s == pytest.approx(emu.step_s)
    emu.close()


def test_an_axis_leaving_closed_loop_velocity_control_is_a_warning_in_the_log(tmp_path, monkeypatch):
    """An ODrive axis out of closed-loop velocity control applies no torque: its track is free
    (a robot could roll down), which the plant does not model, so its sprocket is held at 0.
    The plant's side is unchanged; the truth log says so, once per change."""
    import sitl.devices.emulator as em
    from companion.drivers import odrive_frames as F
    from companion.mcap_recover import read_log
    for drv in ("nlink", "witmotion", "bmp3xx", "vesc_can"):
        monkeypatch.setitem(em.EMULATORS, drv, _absent)
    robot = robot_in(tmp_path)
    p, start, _, belief = load_world(robot, None, [], 3)
    log = tmp_path / "truth.mcap"
    emu = DeviceEmulator(robot, p, start, belief=belief, log_path=log, allow_missing=True, say=lambda s: None)
    tr = emu.by_role["tracks"]
    try:
        emu.step(0.0)
        assert emu.world.cmd[:2] == (0.0, 0.0)  # both axes IDLE at power-up: no event
        for axis in (tr.left, tr.right):
            axis.axis_state, axis.control_mode, axis.input_vel_tps = (F.AXIS_STATE_CLOSED_LOOP_CONTROL,
                                                                      F.CONTROL_MODE_VELOCITY, 1.0)
        for k in range(1, 4):
            emu.step(k * emu.step_s)
        assert emu.world.cmd[0] == pytest.approx(tr.left.omega_cmd_rps) and emu.world.cmd[0] != 0.0
        tr.left.inject_fault(F.WATCHDOG_ERROR[tr.left.firmware])
        for k in range(4, 8):
            emu.step(k * emu.step_s)
        assert tr.left.omega_cmd_rps is None and emu.world.cmd[0] == 0.0  # as before: held at 0
        assert emu.world.cmd[1] == pytest.approx(tr.right.omega_cmd_rps)
    finally:
        emu.close("test end")
    events = [(round(e.t_s, 6), e.level, e.message) for e in read_log(log).events]
    assert [m for _, _, m in events] == [
        f"tracks: left axis (node {tr.left.node_id}) in closed-loop velocity control",
        f"tracks: right axis (node {tr.right.node_id}) in closed-loop velocity control",
        f"tracks: left axis (node {tr.left.node_id}) left closed-loop velocity control (axis state 1, error "
        f"{F.WATCHDOG_ERROR[tr.left.firmware]:#x}, control mode 2): its track would be free, a robot could "
        "roll down; the plant holds its sprocket at 0 rad/s",
        "run end: test end"]
    assert [lv for _, lv, _ in events[:3]] == ["info", "info", "warning"]
    assert events[2][0] == pytest.approx(4 * emu.step_s)
