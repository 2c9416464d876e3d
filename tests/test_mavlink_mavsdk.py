"""MAVSDK 4 (the native binding, its mavsdk_server inside) as the ground station.

The vehicle sends (udpout) to MAVSDK listening on udpin://0.0.0.0:PORT on loopback. The
simulated robot runs at 10x real time (lockstep hardware), the link in real time.
"""

from __future__ import annotations

import math
import time

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem as RawItem  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

from companion.params import Params  # noqa: E402
from mavlink_support import free_udp_port, running_companion  # noqa: E402
from mission.items import WallMap  # noqa: E402
pytestmark = pytest.mark.process  # every test here talks over loopback UDP or to a subprocess


@pytest.fixture(scope="module")
def sdk():
    port = free_udp_port()
    p = Params()
    with running_companion(p, link=f"udpout:127.0.0.1:{port}", speedup=10) as (app, _):
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        m.add_any_connection(f"udpin://0.0.0.0:{port}")
        system = m.first_autopilot(5.0)
        assert system is not None, "MAVSDK found no autopilot"
        # Arming needs the station's own HEARTBEAT (a commanding ground station, pre-arm check):
        # MAVSDK sends its first within a second of finding the vehicle.
        end = time.monotonic() + 3.0
        while not app.vehicle.control.heard and time.monotonic() < end:
            time.sleep(0.05)
        yield app, system, WallMap.from_params(p)
        m.destroy()


def test_mission_upload_arm_start_progress_to_completion(sdk):
    app, system, wm = sdk
    mis, act, tel = Mission(system), Action(system), Telemetry(system)
    items = []
    for x, y in [(1.0, 1.25), (1.25, 1.25)]:
        lat, lon = wm.wall_to_latlon(x, y)
        items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=0.0,
                                 speed_m_s=0.1, is_fly_through=True))
    mis.upload_mission(MissionPlan(items))
    down = mis.download_mission()
    assert len(down.mission_items) == 2
    assert down.mission_items[1].longitude_deg == pytest.approx(items[1].longitude_deg, abs=1e-7)
    act.arm()
    time.sleep(0.3)
    assert tel.armed()
    mis.start_mission()
    end = time.monotonic() + 20
    while time.monotonic() < end and not mis.is_mission_finished():
        time.sleep(0.2)
    assert mis.is_mission_finished()
    # the last item is reported reached when the robot reaches it; the plan's end (and HOLD)
    # can follow a few ticks later, and this thread may look in between
    end = time.monotonic() + 5
    while time.monotonic() < end and app.mode.name != "HOLD":
        time.sleep(0.05)
    assert app.mode.name == "HOLD"
    s = app.snapshot()
    assert math.hypot(s.x_m - 1.25, s.y_m - 1.25) < 0.1
    pos = tel.position()
    x, y = wm.latlon_to_wall(pos.latitude_deg, pos.longitude_deg)
    assert math.hypot(x - s.x_m, y - s.y_m) < 0.05
    act.disarm()


def test_param_get_set(sdk):
    app, system, _ = sdk
    prm = Param(system)
    assert prm.get_param_float("CTRL_KX") == pytest.approx(app.params.Kx, rel=1e-6)
    prm.set_param_float("CTRL_KX", 0.61)
    assert app.params.Kx == pytest.approx(0.61)
    assert prm.get_param_int("MIS_MAX_ITEMS") == 500
    prm.set_param_int("MIS_MAX_ITEMS", 400)
    assert app.params.mis_max_items == 400
    # refused with PARAM_ERROR: MAVSDK names the reason at once (it said TIMEOUT after retries)
    with pytest.raises(Exception, match="VALUE_OUT_OF_RANGE"):
        prm.set_param_float("SUCT_KS", 99.0)
    assert app.params.Ks == Params().Ks


def test_every_exposed_parameter_reads_choices_included(sdk):
    """Issue 13: MAVSDK reads no UINT8 parameter (WRONG_TYPE): choices go as INT32 indices."""
    from companion.mavlink.params_protocol import EXPOSED, param_id_of

    app, system, _ = sdk
    prm = Param(system)
    allp = prm.get_all_params()
    got = {p.name for p in allp.int_params} | {p.name for p in allp.float_params}
    assert got == {param_id_of(s.name) for s in EXPOSED}
    spec = next(s for s in EXPOSED if s.name == "fs_gcs_action")
    assert prm.get_param_int("FS_GCS_ACTION") == spec.choices.index(app.params.fs_gcs_action)


def test_mission_raw_local_frame(sdk):
    app, system, _ = sdk
    raw = MissionRaw(system)
    pts = [(2.0, 2.0), (2.5, 2.0)]  # wall X, Y in LOCAL_ENU, metres x 1e4 (spec)
    items = [RawItem(seq=k, frame=4, command=16, current=int(k == 0), autocontinue=1, param1=0.0,
                     param2=0.0, param3=0.0, param4=float("nan"), x=int(x * 1e4), y=int(y * 1e4),
                     z=0.0, mission_type=0) for k, (x, y) in enumerate(pts)]
    raw.upload_mission(items)
    assert [(i.frame, i.x / 1e4, i.y / 1e4) for i in app.items] == [(4, 2.0, 2.0), (4, 2.5, 2.0)]
    got = raw.download_mission()
    assert [(i.x, i.y) for i in got] == [(i.x, i.y) for i in items]
    bad = [RawItem(seq=0, frame=4, command=16, current=1, autocontinue=1, param1=0.0, param2=0.0,
                   param3=0.0, param4=0.0, x=int(50 * 1e4), y=int(2e4), z=0.0, mission_type=0)]
    with pytest.raises(Exception):
        raw.upload_mission(bad)
    assert len(app.items) == 2


def test_health_is_ok_and_armable_on_the_wall(sdk):
    """Issue 13: MAVSDK's usual 'wait until position is OK' loop ends. SYS_STATUS reports the
    UWB tag as the position source, the pre-arm checks' bit and the wall as the geofence."""
    _, system, _ = sdk
    tel = Telemetry(system)
    end = time.monotonic() + 5.0
    h = tel.health()
    while not (h.is_global_position_ok and h.is_local_position_ok and h.is_armable) and time.monotonic() < end:
        time.sleep(0.2)
        h = tel.health()
    assert h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok and h.is_armable, h


def test_geofence_upload_download_clear(sdk):
    """Issue 13, item 4: MAVSDK's Geofence plugin uploads an inclusion polygon inside the wall
    and an exclusion circle; the vehicle's fence is theirs; a download returns them; clear
    brings back the wall (its four corners)."""
    from mavsdk.plugins.geofence import Circle, FenceType, Geofence, GeofenceData, Point, Polygon
    app, system, wm = sdk
    geo = Geofence(system)
    corners = [Point(*wm.wall_to_latlon(x, y)) for x, y in [(0.5, 0.5), (6.0, 0.5), (6.0, 6.0), (0.5, 6.0)]]
    hole = Circle(Point(*wm.wall_to_latlon(3.0, 3.0)), 0.5, FenceType.EXCLUSION)
    geo.upload_geofence(GeofenceData([Polygon(corners, FenceType.INCLUSION)], [hole]))
    f = app.vehicle.fence
    assert [i.command for i in f.items] == [5001] * 4 + [5004]
    assert f.clearance(2.0, 2.0) > 0.5 and f.clearance(3.0, 3.0) < 0.0 and f.clearance(8.0, 8.0) < 0.0
    down = geo.download_geofence()
    assert len(down.polygons) == 1 and len(down.polygons[0].points) == 4 and len(down.circles) == 1
    assert down.polygons[0].fence_type == FenceType.INCLUSION and down.circles[0].fence_type == FenceType.EXCLUSION
    assert down.circles[0].radius == pytest.approx(0.5)
    assert down.polygons[0].points[2].latitude_deg == pytest.approx(corners[2].latitude_deg, abs=1e-7)
    geo.clear_geofence()
    assert app.vehicle.fence.items == []
    assert len(geo.download_geofence().polygons[0].points) == 4  # the wall's corners


def test_goto_location_drives_in_guided(sdk):
    """Issue 13 item 6: Action.goto_location (MAVSDK 4.1 on ArduPilot: DO_SET_MODE GUIDED,
    then COMMAND_INT DO_REPOSITION frame GLOBAL_INT with the CHANGE_MODE flag) drives there."""
    from companion.mavlink import modes
    app, system, wm = sdk
    act = Action(system)
    act.arm()
    try:
        lat, lon = wm.wall_to_latlon(app.pose().x_m + 0.3, app.pose().y_m + 0.2)
        target = wm.latlon_to_wall(lat, lon)
        act.goto_location(lat, lon, 0.0, 0.0)
        assert app.mode is modes.GUIDED and app.plan is not None
        end = time.monotonic() + 15.0
        while app.plan is not None and time.monotonic() < end:
            time.sleep(0.1)
        s = app.snapshot()
        assert app.plan is None and math.hypot(s.x_m - target[0], s.y_m - target[1]) < 0.05
        with pytest.raises(Exception, match="DENIED"):  # off the wall: refused with the reason
            act.goto_location(*wm.wall_to_latlon(30.0, 1.0), 0.0, 0.0)
    finally:
        act.hold()
        act.disarm()


def test_manual_control_input_drives_in_manual(sdk):
    """MAVSDK ManualControl.set_manual_control_input (MANUAL_CONTROL x, y, z, r x 1000) drives
    in MANUAL. MAVSDK cannot select MANUAL on an ArduPilot Rover itself (start_position_control
    fails: "Cannot translate flight mode to ArduPilot Rover mode"), so the mode is set here."""
    from mavsdk.plugins.manual_control import ManualControl
    from companion.mavlink import modes
    app, system, _ = sdk
    act, mc = Action(system), ManualControl(system)
    act.arm()
    try:
        assert app.set_mode(modes.MANUAL) is None
        psi0 = app.hw.read_truth.psi_rad
        end = time.monotonic() + 0.5  # 100 Hz wall: 0.1 s apart at 10x, within man_timeout_s
        while time.monotonic() < end:
            mc.set_manual_control_input(0.0, 0.0, 0.5, 1.0)  # r = 1: yaw right; z (thrust) not read
            time.sleep(0.01)
        assert app.hw.read_truth.psi_rad < psi0 - 0.1
        time.sleep(0.2)  # quiet: 2 s simulated, the tracks stopped
        assert app.record.command.omega1_rps == 0.0 and abs(app.hw.read_truth.psi_dot_rps) < 1e-3
    finally:
        act.hold()
        act.disarm()
