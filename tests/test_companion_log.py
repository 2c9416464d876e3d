"""The companion's own MCAP log: estimate, reference, commands, modes and MAVLink
events, log_time on the companion's clock, closed cleanly on SIGTERM/SIGINT."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader

from companion.params import Params
from mavlink_support import Gcs, free_udp_port
from mission.items import change_speed, renumber, waypoint_wall
from pymavlink.dialects.v20 import common as ml
from sitl.companion_sim import build_companion
pytestmark = pytest.mark.process  # every test here talks over loopback UDP or to a subprocess

ROOT = Path(__file__).resolve().parents[1]


def read(path: Path):
    with open(path, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        msgs = [(ch.topic, sch.name, m.log_time, m.data) for sch, ch, m in r.iter_messages()]
        meta = {m.name: m.metadata for m in r.iter_metadata()}
    return summary, msgs, meta


def upload(gcs: Gcs, items) -> None:
    gcs.mav.mission_count_send(1, 1, len(items), 0)
    while True:
        m = gcs.wait(["MISSION_REQUEST_INT", "MISSION_ACK"], 2.0)
        assert m is not None
        if m.get_type() == "MISSION_ACK":
            assert m.type == 0
            return
        it = items[m.seq]
        gcs.mav.mission_item_int_send(1, 1, it.seq, it.frame, it.command, 0, 1, it.param1, it.param2,
                                      it.param3, it.param4, it.x, it.y, it.z, 0)


def test_companion_run_writes_a_log_with_modes_and_mavlink_events(tmp_path):
    p = Params()
    port = free_udp_port()
    path = tmp_path / "companion.mcap"
    app = build_companion(p, f"udpin:127.0.0.1:{port}", mcap=path, speedup=10)
    th = threading.Thread(target=app.run, daemon=True)
    th.start()
    gcs = Gcs(port)
    try:
        gcs.connect()
        items = renumber([change_speed(0, 0.1), waypoint_wall(0, 1.0, 1.3, p)])
        upload(gcs, items)
        assert gcs.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert gcs.command(ml.MAV_CMD_DO_SET_MODE, 1, 10).result == 0  # AUTO
        assert gcs.command(31000).result == ml.MAV_RESULT_UNSUPPORTED
        time.sleep(1.0)
    finally:
        gcs.close()
        app.stop()
        th.join(5)
        app.close()
    summary, msgs, meta = read(path)
    topics = Counter(t for t, *_ in msgs)
    for t in ("/estimate", "/reference", "/errors", "/commands", "/pressure", "/tf", "/events", "/mode",
              "/mavlink/commands", "/mavlink/mission"):
        assert topics[t] > 0, (t, topics)
    assert all(ch.schema_id in summary.schemas for ch in summary.channels.values())  # PlotJuggler
    # log_time = companion clock + epoch (UTC at hardware time 0): about now
    epoch = int(meta["companion_clock"]["epoch_ns"])
    assert abs(epoch / 1e9 - time.time()) < 120
    est = [json.loads(d) for t, _, lt, d in msgs if t == "/estimate"]
    lt = [lt for t, _, lt, d in msgs if t == "/estimate"]
    assert all(abs(l - (epoch + round(e["t_s"] * 1e9))) <= 1 for l, e in zip(lt, est))
    # the mode changes, the commands and their results, the mission upload
    modes_seen = [json.loads(d)["mode"] for t, _, _, d in msgs if t == "/mode"]
    assert modes_seen[0] == "HOLD" and "AUTO" in modes_seen
    events = [json.loads(d)["message"] for t, _, _, d in msgs if t == "/events"]
    assert "mode AUTO" in events and any(e.startswith("mission stored") for e in events)
    cmds = [json.loads(d) for t, _, _, d in msgs if t == "/mavlink/commands"]
    assert [(c["command"], c["result_name"]) for c in cmds] == [
        (400, "ACCEPTED"), (176, "ACCEPTED"), (31000, "UNSUPPORTED")]
    mission = [json.loads(d) for t, _, _, d in msgs if t == "/mavlink/mission"]
    assert mission[-1]["count"] == 2
    assert "companion closed" in events[-1]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_cli_log_closed_cleanly_on_signal(tmp_path, sig):
    port = free_udp_port()
    path = tmp_path / "cli.mcap"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "sitl.companion_sim", "--link", f"udpin:127.0.0.1:{port}",
                             "--param-file", str(tmp_path / "p.json"), "--log", str(path), "--duration", "30"],
                            cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    gcs = Gcs(port)
    try:
        gcs.connect(timeout=15.0)
        assert gcs.command(ml.MAV_CMD_DO_SET_MODE, 1, 0).result == 0  # MANUAL
        time.sleep(0.3)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=10)
    finally:
        gcs.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    summary, msgs, meta = read(path)  # the indexed reader: a finished file with its summary
    assert summary is not None and summary.statistics.message_count == len(msgs)
    modes_seen = [json.loads(d)["mode"] for t, _, _, d in msgs if t == "/mode"]
    assert modes_seen[:2] == ["HOLD", "MANUAL"] and modes_seen[-1] == "HOLD"
    assert meta["companion"]["link"] == f"udpin:127.0.0.1:{port}"


@pytest.mark.slow
def test_cli_default_log_name_and_off(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    base = [sys.executable, "-m", "sitl.companion_sim", "--link", f"udpin:127.0.0.1:{free_udp_port()}",
            "--param-file", str(tmp_path / "p.json"), "--duration", "0.3"]
    subprocess.run(base, cwd=tmp_path, env=env, check=True, timeout=30, capture_output=True)
    logs = list((tmp_path / "logs").glob("companion-*.mcap"))
    assert len(logs) == 1 and read(logs[0])[0] is not None
    off = tmp_path / "off"
    off.mkdir()
    subprocess.run(base + ["--log", "off"], cwd=off, env=env, check=True, timeout=30, capture_output=True)
    assert not (off / "logs").exists()
