"""The companion's log is bounded (issue 11, part 8): the per-message channels are
rate-limited under floods, with a count of what was dropped, and a full disk stops the log,
not the robot (companion/logchannels.py, companion/mcaplog.py)."""

from __future__ import annotations

import errno
import json
import os
import threading
import time
from collections import Counter

import pytest
from mcap.reader import make_reader

from common.messages import Health
from companion.logchannels import CompanionLog, RateLimit, declare
from companion.mcaplog import McapLog
from companion.params import Params
from mavlink_support import Gcs, free_udp_port
from pymavlink.dialects.v20 import common as ml
from sitl.companion_sim import build_companion

#: the plant events after which the robot is not where its controller has it
ENDING = {"slid", "tipped", "detached"}


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def read(path):
    with open(path, "rb") as f:
        r = make_reader(f)
        msgs = [(ch.topic, m.data) for _, ch, m in r.iter_messages()]
        meta = {m.name: m.metadata for m in r.iter_metadata()}
    return msgs, meta


def _events(msgs):
    return [json.loads(d)["message"] for t, d in msgs if t == "/events"]


# --- the rate limit -------------------------------------------------------------------------
def test_token_bucket_lets_a_burst_through_then_the_rate_and_counts_the_rest():
    clk = Clock()
    lim = RateLimit(10.0, 5, clk)
    assert [lim.allow(("a",)) for _ in range(8)] == [True] * 5 + [False] * 3
    assert lim.allow(("b",))  # another kind has its own bucket
    clk.t += 0.25  # 2.5 tokens
    assert [lim.allow(("a",)) for _ in range(4)] == [True, True, False, False]
    assert lim.total_dropped == 5
    assert lim.due() == []
    clk.t += 1.0
    assert lim.due() == [("a",)]
    n, span = lim.take_dropped(("a",))
    assert n == 5 and span == pytest.approx(1.25)
    assert lim.take_dropped(("a",))[0] == 0


def test_a_flood_of_commands_is_cut_to_the_rate_and_the_drops_are_logged(tmp_path):
    clk = Clock()
    path = tmp_path / "flood.mcap"
    mcap = declare(McapLog(path, sigterm=False))
    log = CompanionLog(mcap, 100.0, 50.0, clock=clk)
    rate, burst = log.limit.rate, log.limit.burst
    n, dt = 20000, 1e-4  # 10,000 commands per second for 2 s
    for k in range(n):
        clk.t += dt
        log.command(k * dt, ml.MAV_CMD_DO_SET_MODE, (1.0, 4.0, 0, 0, 0, 0, 0), (255, 190), 0, None)
        log.event(k * dt, "refused: not the ground station in control", "warning", "mavlink")
    log.event(2.5, "a companion event still gets through", "info")
    log.close(3.0)
    msgs, meta = read(path)
    topics = Counter(t for t, _ in msgs)
    allowed = burst + rate * n * dt + 1
    assert topics["/mavlink/commands"] <= allowed
    events = _events(msgs)
    assert "a companion event still gets through" in events
    dropped = [e for e in events if e.startswith("log dropped")]
    n_dropped = sum(int(e.split()[2]) for e in dropped)
    assert n_dropped == log.limit.total_dropped == 2 * n - topics["/mavlink/commands"] - \
        sum(1 for e in events if e.startswith("refused"))
    assert int(meta["log_dropped"]["records"]) == n_dropped
    assert os.path.getsize(path) < 64 * 1024  # 40,000 records unlimited: about 6 MB


@pytest.mark.slow
@pytest.mark.process
def test_a_command_flood_over_the_link_keeps_the_log_under_its_bound(tmp_path):
    """COMMAND_LONG at about 1,000 a second for 3 s (what the loop digests on this machine;
    the measured 92 KB/s was a flood like it): the command records stay at the rate limit
    and the file grows like an idle companion's."""
    def run(flood: bool, path, seconds=3.0) -> tuple[int, Counter, int]:
        port = free_udp_port()
        app = build_companion(Params(), f"udpin:127.0.0.1:{port}", mcap=path)
        th = threading.Thread(target=app.run, daemon=True)
        th.start()
        gcs = Gcs(port)
        sent = 0
        try:
            gcs.connect()
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                if flood:
                    for _ in range(10):
                        gcs.mav.command_long_send(1, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
                    sent += 10
                    while gcs.conn.recv_match(blocking=False) is not None:
                        pass
                    time.sleep(0.01)
                else:
                    gcs.wait("NONE", 0.05)
            ack = gcs.command(ml.MAV_CMD_REQUEST_MESSAGE, 148, timeout=10.0)
            assert ack is not None  # still answering
        finally:
            gcs.close()
            app.stop()
            th.join(5)
            app.close()
        msgs, _ = read(path)
        return os.path.getsize(path), Counter(t for t, _ in msgs), sent

    idle_size, _, _ = run(False, tmp_path / "idle.mcap")
    size, topics, sent = run(True, tmp_path / "flood.mcap")
    p = Params()
    assert sent > 1000
    assert topics["/mavlink/commands"] <= p.log_msg_burst + p.log_msg_rate_hz * 4.0 + 2
    assert (size - idle_size) / 3.0 < 8 * 1024, (size, idle_size)  # bytes per second of flood


# --- a full disk ------------------------------------------------------------------------------
class FullDisk:
    """A log file whose writes and flushes fail as on a full disk."""

    def __init__(self, f) -> None:
        self._f = f
        self.calls = 0

    def write(self, b):
        self.calls += 1
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def flush(self):
        self.calls += 1
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def fileno(self):
        return self._f.fileno()

    def close(self):
        self._f.close()


def _full_disk_companion(tmp_path):
    from mission.items import home_item, waypoint_wall
    from companion.mavlink import modes
    app = build_companion(Params(), None, mcap=tmp_path / "full.mcap")
    p = app.params
    app.vehicle.mission._store([home_item(p), waypoint_wall(1, 1.0, 2.0, p)])
    assert app.set_mode(modes.AUTO) is None and app.arm(True, False) is None
    for _ in range(100):
        app.tick()
    disk = app.log.mcap._f = FullDisk(app.log.mcap._f)
    return app, disk


def test_a_full_disk_stops_the_log_not_the_robot(tmp_path):
    app, disk = _full_disk_companion(tmp_path)
    t0 = app.hw.now()
    for _ in range(300):  # 3 s: chunks are flushed every 0.5 s of log time
        app.tick()
    assert app.hw.now() - t0 == pytest.approx(3.0, abs=0.02)  # still ticking
    assert app.log.stopped == "log stopped: No space left on device"
    calls = disk.calls
    app._log("warning", "an event after the log stopped")  # no write, no exception
    for _ in range(50):
        app.tick()
    assert disk.calls == calls  # nothing more is tried
    assert app.armed and app.sample.estimate.health != Health.FAILED
    assert app.hw.cmd[0] != 0.0 or app.hw.cmd[1] != 0.0  # still driving the mission
    assert not ENDING & set(app.hw.plant.events), app.hw.plant.events  # on the wall
    app.close()  # closing a stopped log is harmless
    # what reached the disk before it filled is there
    assert (tmp_path / "full.mcap").stat().st_size > 0


def test_a_full_disk_says_so_to_the_ground_station(tmp_path):
    app, _ = _full_disk_companion(tmp_path)
    for _ in range(100):
        app.tick()
    assert app.log.stopped
    assert any("log stopped" in text for _, _, text in app.events)
    app.close()


def test_on_stop_set_after_the_log_stopped_still_reports_it(tmp_path):
    mcap = declare(McapLog(tmp_path / "x.mcap", sigterm=False))
    log = CompanionLog(mcap, 100.0, 50.0)
    mcap._f = FullDisk(mcap._f)
    log.event(0.0, "first", "info")
    for k in range(200):  # past a flush
        log.event(0.01 * k, "more", "info", source=f"s{k}")
    assert log.stopped
    said = []
    log.on_stop = said.append
    assert said == ["log stopped: No space left on device"]


def test_an_abandoned_log_is_no_longer_the_one_being_written(tmp_path):
    """A log the full disk stopped is finished: not offered as being written, so LOG_ERASE
    and pruning may delete it (they kept it for the rest of the run); its file ends as it was
    offered while written (the bytes flushed whole and the closing tail), a finished MCAP file
    that reads to its end."""
    import io
    from companion.logchannels import open_log
    from companion.mavlink.log_files import CLOSING_TAIL, LogFiles
    from companion.mcap_recover import read_log
    first = open_log(tmp_path / "companion-a.mcap", 0.0, Params())
    clog = CompanionLog(first, 100.0, 50.0)
    for k in range(60):  # past a flush
        clog.event(0.02 * k, f"before {k}", "info", source=f"s{k}")
    first._f = FullDisk(first._f)  # nothing more reaches the disk
    files = LogFiles(tmp_path, first)
    (live,) = files.scan()
    assert live.current and files.erasable() == []
    fd = live.open()
    offered = live.read(fd, 0, live.size)
    os.close(fd)
    for k in range(60, 200):
        clog.event(0.02 * k, f"after {k}", "info", source=f"s{k}")
    assert clog.stopped and first.finished
    assert first.rotation.writing() == []
    (gone,) = files.scan()
    assert not gone.current and files.erasable() == [gone]
    data = first.path.read_bytes()
    assert data == offered and data.endswith(CLOSING_TAIL) and len(data) == first.flushed_bytes + len(CLOSING_TAIL)
    texts = [json.loads(m.data)["message"] for _, ch, m in make_reader(io.BytesIO(data)).iter_messages()
             if ch.topic == "/events"]
    assert texts[0] == "before 0" and len(texts) >= 25
    assert read_log(first.path).events[0].message == "before 0"
    first.rotation.dir_max_bytes = 1  # nothing fits: pruning may take it now
    assert first.rotation.prune(tmp_path / "companion-b.mcap") == ["companion-a.mcap"]
    clog.close(5.0)  # harmless


def test_only_the_file_open_log_made_is_ended(tmp_path):
    """end_abandoned touches the file open_log created and no other: a log not opened by it,
    or whose path now names another file, is left as it is."""
    from companion.logchannels import end_abandoned, open_log
    plain = declare(McapLog(tmp_path / "plain.mcap", sigterm=False))
    plain.flush()
    plain.abandon()
    before = plain.path.read_bytes()
    end_abandoned(plain)
    assert plain.finished and plain.path.read_bytes() == before
    log = open_log(tmp_path / "companion-a.mcap", 0.0, Params(), rotate=False)
    log.flush()
    log.abandon()
    os.replace(plain.path, log.path)  # another file under its name
    end_abandoned(log)
    assert log.path.read_bytes() == before


def test_a_log_closed_whole_before_it_stopped_is_kept_as_it_is(tmp_path):
    """A rotation whose next file will not open closes the old file whole and then stops the
    log (_guarded): that file keeps its summary, nothing is cut or appended."""
    from companion.logchannels import open_log
    first = open_log(tmp_path / "companion-a.mcap", 0.0, Params())
    clog = CompanionLog(first, 100.0, 50.0)
    clog.event(0.0, "one", "info")
    first.close()
    before = first.path.read_bytes()
    clog._stop(OSError(errno.EACCES, os.strerror(errno.EACCES)))
    assert clog.stopped and first.finished and first.path.read_bytes() == before
    with open(first.path, "rb") as f:
        assert make_reader(f).get_summary() is not None
