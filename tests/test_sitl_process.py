"""SITL as its own process (sitl/sitl_process.py) and the companion's side of the boundary
(companion/hw_hil.py): lockstep metrics against the in-process runner, speed, defined ends.

No assertion here is on elapsed wall time: what is asserted is simulated (hardware) time,
counts and order. Wall time only bounds waits (a hang fails on a timeout), and drives the
simulator's and the link's own wall-clock timeouts, which these tests exercise but do not time.
"""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import subprocess
import sys
import textwrap

import pytest
from mcap.reader import make_reader

from companion.hw_hil import HilHardware, decode_record
from companion.mavlink import modes
from companion.params import Params
from sitl.lockstep_check import COMPARED, compare, run_lockstep, start_sitl
from sitl.runner import run
from sitl.hil_codec import WireCodec, encode_record
from sitl.sitl_process import mavlink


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


def _sim_times(msgs, topic):
    """Sim time (s) of each message on topic: log_time from the simulator's first event
    ("sitl start", logged at sim time 0)."""
    t0 = next(lt for t, lt, _d in msgs if t == "/events")
    return [(lt - t0) / 1e9 for t, lt, _d in msgs if t == topic]


def test_wire_codec_round_trip():
    from common.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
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


@pytest.mark.process
@pytest.mark.slow
def test_lockstep_truth_mode_matches_in_process(procs, scenario_params):
    sets = ["estimator=truth"]
    scn, p = scenario_params("paper_straight", sets)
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
    from common.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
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


def test_wire_codec_takes_subclasses_of_the_records_as_the_round_trip_does():
    """A subclass of a record type goes the way of its base, twice over (the second time from
    the codec's per-type cache); a type that is no record is refused."""
    import numpy as np
    from common.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement
    kinds = [dataclasses.make_dataclass(f"Sub{b.__name__}", [], bases=(b,), slots=True)
             for b in (ImuMeasurement, PressureMeasurement, UwbMeasurement, EncoderMeasurement)]
    grand = dataclasses.make_dataclass("SubSubImu", [], bases=(kinds[0],), slots=True)
    w, rng = WireCodec(), np.random.default_rng(4)
    for k in range(200):
        t = float(rng.uniform(0.0, 600.0))
        v = [float(x) for x in rng.normal(0.0, 4.0, 5)]
        r = [kinds[0](t, *v), kinds[1](t, abs(v[0]) * 2000.0), kinds[2](t, v[0], v[1], sigma_m=abs(v[2]) / 10.0),
             kinds[2](t, v[0], v[1], v[2], v[3]), kinds[3](t, v[0], v[1]), grand(t, *v)][k % 6]
        got = w.record(r)
        assert type(got) in (ImuMeasurement, PressureMeasurement, UwbMeasurement, EncoderMeasurement)
        assert repr(got) == repr(w.roundtrip(r)), r
    # records, as SimWorld calls it: subclasses not met before amid the exact types
    fresh = [dataclasses.make_dataclass(f"Fresh{b.__name__}", [], bases=(b,), slots=True)
             for b in (EncoderMeasurement, UwbMeasurement)]
    recs = [ImuMeasurement(0.35000000000000003, 0.3, 0.1, 1.0, 9.8, 0.02), fresh[0](0.36, 1.0 / 3.0, 2.0),
            fresh[1](0.37, 0.1, 0.2, 0.01, 0.02), PressureMeasurement(0.38, 3456.7)]
    for _ in range(2):
        assert [repr(g) for g in w.records(recs)] == [repr(w.roundtrip(r)) for r in recs]
    stamped = dataclasses.make_dataclass("Stamped", [("t_s", float)])
    for _ in range(2):
        with pytest.raises(TypeError, match="no HIL message for Stamped"):
            w.record(stamped(1.0))
        with pytest.raises(TypeError, match="no HIL message for Stamped"):
            w.records(recs + [stamped(1.0)])


@pytest.mark.process
@pytest.mark.slow
def test_lockstep_ekf_matches_in_process(procs, scenario_params):
    """With the estimator in the loop a 1e-7 difference can flip a gating decision, so the two
    paths only agree because the in-process runner feeds its estimator the wire's numbers
    (sitl/hil_codec.py): the same records, times and initial pose. What is left is the float32
    of the truth the metrics are computed on."""
    sets = ["estimator=ekf"]
    scn, p = scenario_params("paper_straight", sets)
    ref = run(scn, p, keep_series=False).metrics
    proc, port = _sitl(procs, sets=sets)
    got = run_lockstep(scn, p, port)
    assert proc.wait(10) == 0
    assert not got["lost"] and got["ticks"] == 3000
    assert compare(ref, got) < 1e-6, {k: (ref[k], got[k]) for k in COMPARED}


@pytest.mark.process
@pytest.mark.slow
def test_same_seed_same_log(procs, tmp_path, scenario_params):
    sets = ["estimator=ekf", "seed=5"]
    scn, p = scenario_params("paper_straight", sets)
    scn = dataclasses.replace(scn, duration_s=2.0)
    logs = []
    for k in range(2):
        path = tmp_path / f"run{k}.mcap"
        proc, port = _sitl(procs, sets=sets, log=str(path), extra=["--duration", "2"])
        run_lockstep(scn, p, port)
        assert proc.wait(10) == 0
        logs.append(_log_summary(path)[0])
    assert len(logs[0]) > 100 and logs[0] == logs[1]


@pytest.mark.process
@pytest.mark.slow
def test_sitl_stops_and_closes_its_log_when_the_companion_is_killed(procs, tmp_path):
    """The companion answers N observations, then falls silent and is killed: the simulator
    ends on its silence timeout (the 0.5 s asked for, named in its run-end event) at the sim
    time of the last observation it sent (lockstep: not one step more), and closes its log."""
    n_steps, dt = 50, 0.01
    path = tmp_path / "killed.mcap"
    proc, port = _sitl(procs, log=str(path), timeout_s=0.5, speedup="1")
    companion = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys
        import estimator.ekf  # warm: HilHardware imports it between the first observation and
        # its answer, and cold that takes longer than the simulator's 0.5 s silence timeout
        from companion.hw_hil import HilHardware
        from common.messages import TrackCommand
        from companion.params import Params
        hw = HilHardware(Params(), ("127.0.0.1", {port}))
        print("connected", flush=True)
        for _ in range({n_steps}):
            hw.read(); hw.write(TrackCommand(0.0, 0.5, 0.5), 20000.0); hw.step({dt})
        print(f"stepped {{hw.now()!r}} lost={{hw.lost}}", flush=True)
        sys.stdin.read()  # alive but silent until killed
        """)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    procs.append(companion)
    assert companion.stdout.readline().strip() == "connected"
    word, t_companion, lost = companion.stdout.readline().split()
    assert word == "stepped" and lost == "lost=False"  # every step answered by the simulator
    assert float(t_companion) == pytest.approx(n_steps * dt, abs=1e-6)
    companion.send_signal(signal.SIGKILL)
    companion.wait(5)
    assert proc.wait(5) == 0  # a hang fails here (TimeoutExpired)
    msgs, events = _log_summary(path)  # a complete file: the reader needs its summary
    assert events[0].startswith("sitl start") and events[-1] == "run end: companion silent for 0.5 s"
    t_end = _sim_times(msgs, "/events")[-1]  # of the run-end event
    assert t_end == pytest.approx(n_steps * dt, abs=1e-6)  # where the companion left it
    truth = _sim_times(msgs, "/truth")
    assert truth and truth[0] == 0.0 and max(truth) <= t_end + 1e-9
    assert truth == sorted(truth)


@pytest.mark.process
def test_sitl_without_a_companion_exits(procs):
    proc = subprocess.Popen([sys.executable, "-m", "sitl.sitl_process", "--port", "0",
                             "--connect-timeout", "0.5"], stderr=subprocess.DEVNULL)
    procs.append(proc)
    assert proc.wait(20) == 3


@pytest.mark.process
def test_companion_without_sitl_goes_to_its_estimator_failsafe(procs, udp_link):
    from companion.app import Companion
    from companion.mavlink.params_protocol import ParamStore
    from mission.items import home_item, waypoint_wall
    proc, port = _sitl(procs, scenario=None, sets=["estimator=truth"])  # at (1, 1), heading up
    store = ParamStore(Params(estimator="truth"), None)
    hw = HilHardware(store.params, ("127.0.0.1", port), lost_after_s=0.3)
    app = Companion(store, hw, udp_link)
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
        ticks = 0
        for _ in range(int(2.0 * p.ctrl_rate_hz)):  # bounded: 2 s of hardware time
            app.tick()
            ticks += 1
            if app.mode is modes.HOLD:
                break
        assert hw.lost
        assert app.mode is modes.HOLD and "ekf" in [f.name for f in app.failsafes.active]
        # hardware time, which the lost steps advance one period each: the persistence
        assert hw.now() - t_kill == pytest.approx(ticks / p.ctrl_rate_hz, abs=1e-9)
        assert hw.now() - t_kill == pytest.approx(p.fs_persist_s, abs=0.05)
        assert app.hw.cmd[0] == 0.0 and app.hw.cmd[1] == 0.0  # tracks stopped, fan still commanded
        assert app.hw.cmd[2] > 0.0
    finally:
        app.close()
        hw.close()


@pytest.mark.process
def test_an_idle_companion_faster_than_real_time_holds_time_and_keeps_the_simulator(procs, udp_link):
    """At speedup > 1 time stands still while nothing drives (companion/app.py); its HEARTBEATs
    keep a simulator with a 0.5 s silence timeout running meanwhile (for 1.5 s of wall time:
    the simulator's timeout is on its wall clock)."""
    from companion.app import Companion
    from companion.mavlink.params_protocol import ParamStore
    speedup = 50
    proc, port = _sitl(procs, scenario=None, sets=["estimator=truth"], timeout_s=0.5)
    store = ParamStore(Params(estimator="truth"), None)
    hw = HilHardware(store.params, ("127.0.0.1", port))
    app = Companion(store, hw, udp_link, speedup=speedup)
    try:
        app.run(duration_s=1.5)
        assert hw.now() == 0.0 and proc.poll() is None  # 1.5 s of wall time, none simulated
        sn = app.snapshot()  # the telemetry is the robot's, not a default, before any tick
        assert (sn.x_m, sn.y_m) == pytest.approx((1.0, 1.0), abs=1e-6)
        assert sn.psi_rad == pytest.approx(math.pi / 2, abs=1e-6)
        assert sn.dp_pa > sn.dp_min_pa > 0.0 and sn.fan_cmd_rpm > 0.0
        app.hold_time_while_idle = False
        app._stop = False
        app.tick_wall.clear()
        app.run(duration_s=0.2, record_ticks=True)
        periods = len(app.tick_wall)
        assert periods >= 1 and not hw.lost
        # time runs when asked to: 50 ticks (of one control period each) a wall period
        assert hw.now() == pytest.approx(periods * speedup / app.params.ctrl_rate_hz, abs=1e-6)
    finally:
        app.close()
        hw.close()
    assert proc.wait(10) == 0


@pytest.mark.process
def test_an_idle_companion_holding_time_still_notices_a_dead_simulator(procs, udp_link):
    """The keepalive finds the simulator gone after lost_after_s: health FAILED, and the
    estimator failsafe, which needs time to persist, lets time run (the lost steps) to HOLD."""
    from companion.app import Companion
    from companion.mavlink.params_protocol import ParamStore
    proc, port = _sitl(procs, scenario=None, sets=["estimator=truth"])
    store = ParamStore(Params(estimator="truth"), None)
    hw = HilHardware(store.params, ("127.0.0.1", port), lost_after_s=0.3)
    app = Companion(store, hw, udp_link, speedup=50)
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


def test_gcs_failsafe_acts_while_an_idle_companion_holds_time_still(make_companion, manual_clock):
    """Armed in HOLD (idle) at speedup > 1, a lost ground station still triggers its failsafe
    (it runs on the wall clock, here an injected one the loop's waits advance); its HOLD needs
    no simulated time, so time stays held (a run stays repeatable however long the ground
    station is gone)."""
    p = Params(estimator="truth", fs_gcs_timeout_s=0.5)
    for run_s, fires in ((0.4, False), (0.9, True)):  # each run ends in the safe state: a new one
        app = manual_clock.drive(make_companion(p, speedup=10, wall_clock=manual_clock))
        assert app.arm(True, False) is None and app.idle
        app.vehicle.control.heartbeat(0, manual_clock())  # a ground station was there, then went
        app.run(duration_s=run_s)
        assert ("gcs" in [f.name for f in app.failsafes.active]) is fires, run_s
        assert app.mode.name == "HOLD" and app.hw.now() == 0.0


def _mission_job(log, seed=4):
    r = subprocess.run([sys.executable, "-m", "sitl.mission_job", "--plan", "paper_straight", "--log", str(log),
                        "--seed", str(seed), "--timeout", "50"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert f"log: {log}" in r.stdout
    return json.loads(r.stdout[r.stdout.index("{"):r.stdout.rindex("}") + 1])


def _relative(msgs):
    """Messages with log_time from the first one, and the absolute timestamps of the foxglove
    JSON messages (Log, FrameTransform, PoseInFrame) dropped: the companion's times carry the
    UTC epoch of its start (companion/app.py). The loop's timing report (companion/scheduler.py)
    is of the wall clock, and is dropped too."""
    t0 = msgs[0][1]
    out = []
    for topic, lt, data in msgs:
        if data[:13] == b'{"timestamp":' or data[:14] == b'{"timestamp": ':
            data = {k: v for k, v in json.loads(data).items() if k != "timestamp"}
            if str(data.get("message", "")).startswith("loop "):
                continue
        out.append((topic, lt - t0, data))
    return out


@pytest.mark.process
@pytest.mark.slow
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
