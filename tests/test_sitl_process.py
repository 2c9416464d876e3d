"""SITL as its own process (sitl/sitl_process.py) and the companion's side of the boundary
(companion/hw_hil.py): lockstep metrics against the in-process runner, speed, defined ends."""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from mcap.reader import make_reader

from companion.hw_hil import HilHardware, decode_record
from companion.mavlink import modes
from companion.params import Params
from sitl.lockstep_check import COMPARED, compare, run_lockstep, start_sitl
from sitl.runner import run
from sitl.scenario import load
from sitl.hil_codec import WireCodec, encode_record
from sitl.sitl_process import mavlink


@pytest.fixture
def procs():
    started: list[subprocess.Popen] = []
    yield started
    for p in started:  # teardown: whatever a test left running
        if p.poll() is None:
            p.kill()
        p.wait(5)


def _sitl(procs, scenario="paper_straight", sets=(), **kw):
    proc, port = start_sitl(scenario, list(sets), **kw)
    procs.append(proc)
    return proc, port


def _log_summary(path):
    with open(path, "rb") as f:
        r = make_reader(f)
        msgs = [(ch.topic, m.log_time, m.data) for _s, ch, m in r.iter_messages()]
    events = [json.loads(d)["message"] for t, _lt, d in msgs if t == "/events"]
    return msgs, events


def test_wire_codec_round_trip():
    from companion.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
    mav, rx = mavlink.MAVLink(None), mavlink.MAVLink(None)
    recs = [ImuMeasurement(1.23, -2.5, 0.125, 0.5, 9.75, -1.0), PressureMeasurement(0.5, 1234.5),
            UwbMeasurement(2.0, 1.5, -0.25, sigma_m=0.1), EncoderMeasurement(3.01, 1.0 / 3.0, -2.0)]
    for r in recs:
        (m,) = [rx.parse_buffer(x.pack(mav))[0] for x in encode_record(r)][:1]
        d = decode_record(m)
        assert type(d) is type(r) and d.t_s == r.t_s
        for f in r.__slots__:
            a, b = getattr(r, f), getattr(d, f)
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-6, abs=1e-6), f
    assert decode_record(rx.parse_buffer(encode_record(recs[3])[0].pack(mav))[0]).omega1_rps == 1.0 / 3.0


def test_lockstep_truth_mode_matches_in_process(procs):
    scn = load("paper_straight")
    sets = ["estimator=truth"]
    p = scn.make_params().with_assignments(sets)
    ref = run(scn, p, keep_series=False).metrics
    proc, port = _sitl(procs, sets=sets)
    got = run_lockstep(scn, p, port)
    assert proc.wait(10) == 0  # the goodbye ends the simulator at once
    assert not got["lost"] and got["ticks"] == 3000
    assert compare(ref, got) < 1e-6, {k: (ref[k], got[k]) for k in COMPARED}
    # speed is measured by bench/bench_lockstep.py, not asserted here


def test_in_process_wire_codec_is_bit_identical_to_the_mavlink_round_trip():
    """sitl/runner.py rounds its records as the link would (WireCodec.record, ~3 us); the real
    codec (encode_record -> pymavlink pack/parse -> decode_record) must give the same bits."""
    import numpy as np
    from companion.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
    w, rng = WireCodec(), np.random.default_rng(3)
    for k in range(2000):
        t = float(rng.uniform(0.0, 600.0))
        v = [float(x) for x in rng.normal(0.0, 4.0, 5)]
        r = [ImuMeasurement(t, *v), PressureMeasurement(t, abs(v[0]) * 2000.0),
             UwbMeasurement(t, v[0], v[1], sigma_m=abs(v[2]) / 10.0),
             UwbMeasurement(t, v[0], v[1], v[2], v[3]), EncoderMeasurement(t, v[0], v[1])][k % 5]
        assert repr(w.record(r)) == repr(w.roundtrip(r)), r
    assert w.time(0.35000000000000003) == 0.35
    assert w.pose(0.2, 0.1, 1.0) != (0.2, 0.1, 1.0)  # float32 on the wire
    assert w.pose(0.2, 0.1, 1.0) == pytest.approx((0.2, 0.1, 1.0), abs=1e-7)


def test_lockstep_ekf_matches_in_process(procs):
    """With the estimator in the loop a 1e-7 difference can flip a gating decision, so the two
    paths only agree because the in-process runner feeds its estimator the wire's numbers
    (sitl/hil_codec.py): the same records, times and initial pose. What is left is the float32
    of the truth the metrics are computed on."""
    scn = load("paper_straight")
    sets = ["estimator=ekf"]
    p = scn.make_params().with_assignments(sets)
    ref = run(scn, p, keep_series=False).metrics
    proc, port = _sitl(procs, sets=sets)
    got = run_lockstep(scn, p, port)
    assert proc.wait(10) == 0
    assert not got["lost"] and got["ticks"] == 3000
    assert compare(ref, got) < 1e-6, {k: (ref[k], got[k]) for k in COMPARED}


def test_same_seed_same_log(procs, tmp_path):
    scn = dataclasses.replace(load("paper_straight"), duration_s=2.0)
    sets = ["estimator=ekf", "seed=5"]
    p = scn.make_params().with_assignments(sets)
    logs = []
    for k in range(2):
        path = tmp_path / f"run{k}.mcap"
        proc, port = _sitl(procs, sets=sets, log=str(path), extra=["--duration", "2"])
        run_lockstep(scn, p, port)
        assert proc.wait(10) == 0
        logs.append(_log_summary(path)[0])
    assert len(logs[0]) > 100 and logs[0] == logs[1]


def test_sitl_stops_and_closes_its_log_when_the_companion_is_killed(procs, tmp_path):
    path = tmp_path / "killed.mcap"
    proc, port = _sitl(procs, log=str(path), timeout_s=0.5, speedup="1")
    companion = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        from companion.hw_hil import HilHardware
        from companion.messages import TrackCommand
        from companion.params import Params
        hw = HilHardware(Params(), ("127.0.0.1", {port}))
        print("connected", flush=True)
        for _ in range(100000):
            hw.read(); hw.write(TrackCommand(0.0, 0.5, 0.5), 20000.0); hw.step(0.01)
        """)], stdout=subprocess.PIPE, text=True)
    procs.append(companion)
    assert companion.stdout.readline().strip() == "connected"
    time.sleep(0.5)  # real time (speedup 1): about 50 steps
    companion.send_signal(signal.SIGKILL)
    companion.wait(5)
    t0 = time.monotonic()
    assert proc.wait(5) == 0
    assert time.monotonic() - t0 < 2.0  # the 0.5 s silence timeout, not a hang
    msgs, events = _log_summary(path)  # a complete file: the reader needs its summary
    assert any(t == "/truth" for t, _lt, _d in msgs)
    assert events[-1] == "run end: companion silent for 0.5 s"


def test_sitl_without_a_companion_exits(procs):
    proc = subprocess.Popen([sys.executable, "-m", "sitl.sitl_process", "--port", "0",
                             "--connect-timeout", "0.5"], stderr=subprocess.DEVNULL)
    procs.append(proc)
    assert proc.wait(20) == 3


def test_companion_without_sitl_goes_to_its_estimator_failsafe(procs):
    from companion.app import Companion
    from companion.mavlink.params_protocol import ParamStore
    from mavlink_support import free_udp_port
    from mission.items import home_item, waypoint_wall
    proc, port = _sitl(procs, scenario=None, sets=["estimator=truth"])  # at (1, 1), heading up
    store = ParamStore(Params(estimator="truth"), None)
    hw = HilHardware(store.params, ("127.0.0.1", port), lost_after_s=0.3)
    app = Companion(store, hw, f"udpin:127.0.0.1:{free_udp_port()}")
    try:
        p = app.params
        app.vehicle.mission._store([home_item(p), waypoint_wall(1, hw.truth.x_m, hw.truth.y_m + 1.0, p)])
        assert app.set_mode(modes.AUTO) is None and app.arm(True, False) is None
        for _ in range(100):
            app.tick()
        assert app.mode is modes.AUTO and not hw.lost and hw.truth.t_s == pytest.approx(1.0)
        proc.kill()
        proc.wait(5)
        t_kill = hw.now()
        for _ in range(int(2.0 * p.ctrl_rate_hz)):  # bounded: 2 s of hardware time
            app.tick()
            if app.mode is modes.HOLD:
                break
        assert hw.lost
        assert app.mode is modes.HOLD and "ekf" in [f.name for f in app.failsafes.active]
        assert hw.now() - t_kill == pytest.approx(p.fs_persist_s, abs=0.05)
        assert app.hw.cmd[0] == 0.0 and app.hw.cmd[1] == 0.0  # tracks stopped, fan still commanded
        assert app.hw.cmd[2] > 0.0
    finally:
        app.close()
        hw.close()


def test_an_idle_companion_faster_than_real_time_holds_time_and_keeps_the_simulator(procs):
    """At speedup > 1 time stands still while nothing drives (companion/app.py); its HEARTBEATs
    keep a simulator with a 0.5 s silence timeout running meanwhile."""
    from companion.app import Companion
    from companion.mavlink.params_protocol import ParamStore
    from mavlink_support import free_udp_port
    proc, port = _sitl(procs, scenario=None, sets=["estimator=truth"], timeout_s=0.5)
    store = ParamStore(Params(estimator="truth"), None)
    hw = HilHardware(store.params, ("127.0.0.1", port))
    app = Companion(store, hw, f"udpin:127.0.0.1:{free_udp_port()}", speedup=50)
    try:
        app.run(duration_s=1.5)
        assert hw.now() == 0.0 and proc.poll() is None  # 1.5 s of wall time, none simulated
        sn = app.snapshot()  # the telemetry is the robot's, not a default, before any tick
        assert (sn.x_m, sn.y_m) == pytest.approx((1.0, 1.0), abs=1e-6)
        assert sn.psi_rad == pytest.approx(math.pi / 2, abs=1e-6)
        assert sn.dp_pa > sn.dp_min_pa > 0.0 and sn.fan_cmd_rpm > 0.0
        app.hold_time_while_idle = False
        app._stop = False
        app.run(duration_s=0.2)
        assert hw.now() > 0.5  # at 50 ticks a period, time runs when asked to
    finally:
        app.close()
        hw.close()
    assert proc.wait(10) == 0


def test_an_idle_companion_holding_time_still_notices_a_dead_simulator(procs):
    """The keepalive finds the simulator gone after lost_after_s: health FAILED, and the
    estimator failsafe, which needs time to persist, lets time run (the lost steps) to HOLD."""
    from companion.app import Companion
    from companion.mavlink.params_protocol import ParamStore
    from mavlink_support import free_udp_port
    proc, port = _sitl(procs, scenario=None, sets=["estimator=truth"])
    store = ParamStore(Params(estimator="truth"), None)
    hw = HilHardware(store.params, ("127.0.0.1", port), lost_after_s=0.3)
    app = Companion(store, hw, f"udpin:127.0.0.1:{free_udp_port()}", speedup=50)
    try:
        app.run(duration_s=0.3)
        assert hw.now() == 0.0 and not hw.lost
        proc.kill()
        proc.wait(5)
        for _ in range(12):  # bounded: 6 s of wall time (each lost step waits lost_wait_s)
            app._stop = False
            app.run(duration_s=0.5)
            if app.failsafes.active:
                break
        assert hw.lost and "ekf" in [f.name for f in app.failsafes.active]
        assert app.mode is modes.HOLD and hw.now() >= app.params.fs_persist_s
        assert app.arm(True, False) is not None  # refused: the estimate is not usable
    finally:
        app.close()
        hw.close()


def test_gcs_failsafe_acts_while_an_idle_companion_holds_time_still():
    """Armed in HOLD (idle) at speedup > 1, a lost ground station still triggers its failsafe
    (it runs on the wall clock); its HOLD needs no simulated time, so time stays held (a
    run stays repeatable however long the ground station is gone)."""
    from mavlink_support import free_udp_port
    from sitl.companion_sim import build_companion
    app = build_companion(Params(estimator="truth", fs_gcs_timeout_s=0.5), f"udpin:127.0.0.1:{free_udp_port()}",
                          speedup=10)
    try:
        assert app.arm(True, False) is None and app.idle
        app.vehicle.gcs_last_heartbeat = time.monotonic()  # a ground station was there, then went
        app.run(duration_s=0.9)
        assert "gcs" in [f.name for f in app.failsafes.active]
        assert app.mode.name == "HOLD" and app.hw.now() == 0.0
    finally:
        app.close()


def _mission_job(log, seed=4):
    r = subprocess.run([sys.executable, "-m", "sitl.mission_job", "--plan", "paper_straight", "--log", str(log),
                        "--seed", str(seed), "--timeout", "50"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert f"log: {log}" in r.stdout
    return json.loads(r.stdout[r.stdout.index("{"):r.stdout.rindex("}") + 1])


def _relative(msgs):
    """Messages with log_time from the first one, and the absolute timestamps of the foxglove
    JSON messages (Log, FrameTransform, PoseInFrame) dropped: the companion's times carry the
    UTC epoch of its start (companion/app.py)."""
    t0 = msgs[0][1]
    out = []
    for topic, lt, data in msgs:
        if data[:13] == b'{"timestamp":' or data[:14] == b'{"timestamp": ':
            data = {k: v for k, v in json.loads(data).items() if k != "timestamp"}
        out.append((topic, lt - t0, data))
    return out


def test_mission_job_end_to_end_and_repeatable(tmp_path):
    """sitl + companion processes, a shipped .plan uploaded over MAVLink, flown to completion;
    twice with the same seed: the same logs (the companion holds simulated time still while it
    is idle, so the ground station's wall-clock round trips do not become simulated time)."""
    runs = []
    for k in range(2):
        log = tmp_path / f"job{k}.mcap"
        res = _mission_job(log)
        assert res["completed"] and res["items_reached"][-1] == 3
        assert res["companion_exit"] == 0 and res["sitl_exit"] == 0
        # the truth against the reference, joined across the two logs: on the EKF, as aboard
        assert res["tracking_truth_vs_reference"]["lateral_rms_tail_m"] < 0.02
        msgs, events = _log_summary(log)
        assert events[-1].startswith("run end") and sum(t == "/truth" for t, _l, _d in msgs) > 1000
        with open(res["companion_log"], "rb") as f:
            comp = [(ch.topic, m.log_time, m.data) for _s, ch, m in make_reader(f).iter_messages()]
        runs.append((msgs, _relative(comp)))
    assert runs[0][0] == runs[1][0]  # the simulator's log, byte for byte per message
    assert len(runs[0][1]) > 1000 and runs[0][1] == runs[1][1]  # the companion's, but for its epoch
