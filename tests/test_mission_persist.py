"""The stored mission survives a restart of the companion (issue 13: ArduPilot keeps its
mission in storage), and a saved mission the vehicle would refuse now is not restored."""

from __future__ import annotations

import json
import time

import pytest
from pymavlink.dialects.v20 import common as ml

from companion.mavlink.mission_file import MissionFile, mission_path_for
from companion.params import Params
from mavlink_support import Gcs, running_companion
from mission import plan as mp
from test_mission_protocol import upload, wp_items

pytestmark = pytest.mark.process


def _wait_items(app, n, timeout_s=3.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and len(app.items) != n:
        time.sleep(0.02)
    return app.items


def test_mission_kept_across_a_restart_and_clear_kept_too(tmp_path):
    pf = tmp_path / "wallclimb-params.json"
    items = wp_items(4)
    with running_companion(Params(), param_file=pf) as (app, port):
        gcs = Gcs(port)
        gcs.heartbeat()
        assert upload(gcs, items).type == ml.MAV_MISSION_ACCEPTED
        stored = list(app.items)
    assert mission_path_for(pf).exists()
    with running_companion(Params(), param_file=pf) as (app, port):
        assert mp.same_items(_wait_items(app, 4), stored, wire=True)
        gcs = Gcs(port)
        gcs.heartbeat()
        gcs.mav.mission_clear_all_send(1, 1, 0)
        assert gcs.wait("MISSION_ACK").type == ml.MAV_MISSION_ACCEPTED
    with running_companion(Params(), param_file=pf) as (app, _):
        time.sleep(0.3)
        assert app.items == []


def test_a_saved_mission_the_vehicle_would_refuse_now_is_ignored(tmp_path):
    pf = tmp_path / "p.json"
    mf = MissionFile(mission_path_for(pf))
    mf.save(wp_items(3))
    warned = []
    assert MissionFile(mission_path_for(pf), warned.append).load(lambda its: None)  # readable
    doc = json.loads(mission_path_for(pf).read_text())
    doc["items"][1]["x"] = 2 ** 31 - 1  # far outside the wall
    mission_path_for(pf).write_text(json.dumps(doc))
    with running_companion(Params(), param_file=pf) as (app, _):
        time.sleep(0.3)
        assert app.items == []
    assert MissionFile(mission_path_for(pf), warned.append).load(lambda its: (_ for _ in ()).throw(ValueError("no"))) == []
    assert warned and "ignored" in warned[-1]
