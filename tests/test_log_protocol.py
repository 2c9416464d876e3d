"""The MAVLink log protocol's engine (companion/mavlink/log_protocol.py) and the files it
offers (companion/mavlink/log_files.py), without a link: requests go in as pymavlink message
objects, what would be sent is collected.

Expected values come from the MAVLink common message set (LOG_ENTRY: id, num_logs,
last_log_num, time_utc, size; LOG_DATA: id, ofs, count, data[90]) and ArduPilot's vehicle side
(AP_Logger_MAVLinkLogTransfer.cpp: ids from 1, 90-byte LOG_DATA from the requested offset,
count 0 at or beyond the end, no log list entries but one with num_logs 0 when there are no
logs, "Disarm for log download" while armed; AP_Logger_File::EraseAll refuses while armed).
"""

from __future__ import annotations

import io
import os
import threading
import time

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as ml

from companion.logchannels import open_log
from companion.mavlink import log_protocol as lp
from companion.mavlink.log_files import CLOSING_TAIL, LogFiles, is_companion_log, log_files_for
from companion.mavlink.log_protocol import DATA_LEN, LogProtocol, link_rate
from companion.mcaplog import McapLog
from companion.params import Params

MAV = ml.MAVLink(None, 255, 190)
_PARSER = ml.MAVLink(None, 1, 1)


def wire(msg):
    """The message as the vehicle receives it: packed by system 255 and parsed (its header)."""
    return _PARSER.decode(bytearray(msg.pack(MAV)))


def make_log(path, n: int, mtime: float | None = None, close: bool = True) -> McapLog:
    """A companion log (open_log: its profile) of n /estimate samples."""
    log = open_log(path, 0.0, Params())
    for k in range(n):
        log.write("/estimate", k * 0.01, [float(k)] * 9)
    if close:
        log.close()
        if mtime is not None:
            os.utime(path, (mtime, mtime))
    else:
        log.flush()
    return log


class Vehicle:
    """The engine with a manual clock; ``run()`` polls until nothing is left to send."""

    def __init__(self, directory, current=None, first_id: int = 1, rate: float | None = None,
                 perf=time.perf_counter) -> None:
        self.t = 100.0
        self.armed = False
        self.sent: list = []
        self.said: list[str] = []
        self.files = LogFiles(directory, current)
        self.proto = LogProtocol(MAV, self.files, send=self.sent.append,
                                 statustext=lambda sev, text: self.said.append(text),
                                 armed=lambda: self.armed, first_id=lambda: first_id,
                                 rate=rate, clock=lambda: self.t, perf=perf)

    def ask(self, msg) -> None:
        assert self.proto.handle(wire(msg))

    def run(self, max_polls: int = 100000) -> list:
        n0 = len(self.sent)
        for _ in range(max_polls):
            if not self.proto.busy:
                break
            if self.proto._erasing is not None:
                self.proto._erasing.result(5.0)  # the worker's deletions (the next poll says so)
            self.t += 0.01
            self.proto.poll()
        return self.sent[n0:]

    def start(self, log_id: int) -> None:
        """List, ask for all of a log, and send the first poll's worth."""
        self.listing()
        self.ask(MAV.log_request_data_encode(1, 1, log_id, 0, 0xFFFFFFFF))
        self.proto.poll()

    def listing(self, start: int = 0, end: int = 0xFFFF) -> list:
        self.ask(MAV.log_request_list_encode(1, 1, start, end))
        return [m for m in self.run() if m.get_type() == "LOG_ENTRY"]

    def data(self, log_id: int, ofs: int = 0, count: int = 0xFFFFFFFF) -> list:
        self.ask(MAV.log_request_data_encode(1, 1, log_id, ofs, count))
        return [m for m in self.run() if m.get_type() == "LOG_DATA"]


def joined(msgs) -> bytes:
    """The bytes of consecutive LOG_DATA, checking each starts where the last ended."""
    out = bytearray()
    ofs0 = msgs[0].ofs
    for m in msgs:
        assert m.ofs == ofs0 + len(out), (m.ofs, ofs0 + len(out))
        out += bytes(m.data[:m.count])
    return bytes(out)


@pytest.fixture
def logs(tmp_path):
    """Three finished logs (mtimes out of name order), one being written, and files that are
    not the companion's logs."""
    d = tmp_path / "logs"
    make_log(d / "companion-b.mcap", 300, mtime=1_700_000_100)
    make_log(d / "companion-a.mcap", 200, mtime=1_700_000_200)
    make_log(d / "companion-c.mcap", 100, mtime=1_700_000_050)
    McapLog(d / "other.mcap", profile="wallclimb-sitl", sigterm=False).close()  # not our profile
    (d / "notes.mcap").write_bytes(b"not an mcap file at all, long enough to be probed")
    (d / "old.txt").write_text("x")
    os.symlink(d / "companion-a.mcap", d / "link.mcap")  # never through a link
    make_log(d / "sub" / "companion-z.mcap", 10)  # nor in a subdirectory
    outside = make_log(tmp_path / "elsewhere.mcap", 10)
    os.symlink(outside.path, d / "elsewhere.mcap")
    cur = make_log(d / "companion-now.mcap", 150, close=False)
    yield d, cur
    cur.close()


# --- listing ---------------------------------------------------------------------------------
def test_only_the_companions_own_logs_are_listed_in_time_order_the_current_last(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    entries = v.listing()
    names = [f.path.name for f in v.proto.listing]
    assert names == ["companion-c.mcap", "companion-b.mcap", "companion-a.mcap", "companion-now.mcap"]
    assert [m.id for m in entries] == [1, 2, 3, 4]
    assert {(m.num_logs, m.last_log_num) for m in entries} == {(4, 4)}
    for m, name in zip(entries[:3], names):
        st = os.stat(d / name)
        assert (m.time_utc, m.size) == (int(st.st_mtime), st.st_size)
    # the log being written: what it had flushed, and the closing records
    assert entries[3].size == cur.flushed_bytes + len(CLOSING_TAIL) and len(CLOSING_TAIL) == 50


def test_px4_identity_numbers_from_0_and_a_partial_range_is_clipped(logs):
    d, cur = logs
    v = Vehicle(d, cur, first_id=0)
    assert [m.id for m in v.listing()] == [0, 1, 2, 3]
    assert [(m.id, m.last_log_num) for m in v.listing(2, 9)] == [(2, 3), (3, 3)]
    assert v.listing(7, 9) == [] and "no log there" in v.said[-1]


def test_no_logs_is_one_entry_with_num_logs_0(tmp_path):
    for v in (Vehicle(tmp_path / "empty"), Vehicle(None)):
        (m,) = v.listing()
        assert (m.id, m.num_logs, m.last_log_num, m.size) == (0, 0, 0, 0)


def test_header_probe_and_where_a_vehicle_looks(tmp_path):
    log = make_log(tmp_path / "x.mcap", 1)
    head = (tmp_path / "x.mcap").read_bytes()[:64]
    assert is_companion_log(head)
    assert not is_companion_log(head[:20]) and not is_companion_log(b"\0" * 64)
    assert log_files_for(log).directory == tmp_path
    assert log_files_for(None, "logs").directory.name == "logs" and log_files_for(None) is None


# --- data ------------------------------------------------------------------------------------
def test_a_finished_log_downloads_byte_for_byte_and_mcap_reads_it(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    v.listing()
    msgs = v.data(3)  # companion-a.mcap
    raw = (d / "companion-a.mcap").read_bytes()
    assert all(m.id == 3 for m in msgs)
    assert [m.count for m in msgs[:-1]] == [DATA_LEN] * (len(msgs) - 1) and 0 < msgs[-1].count < DATA_LEN
    assert joined(msgs) == raw
    r = make_reader(io.BytesIO(joined(msgs)))
    assert sum(1 for _ in r.iter_messages()) == 200


def test_the_log_being_written_downloads_as_listed_closed_for_any_reader(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    (entry,) = v.listing(4, 4)
    for k in range(150, 400):  # it goes on growing after the listing
        cur.write("/estimate", k * 0.01, [float(k)] * 9)
    cur.flush()
    got = joined(v.data(4))
    assert len(got) == entry.size
    assert got[:-50] == (d / "companion-now.mcap").read_bytes()[:entry.size - 50] and got[-50:] == CLOSING_TAIL
    r = make_reader(io.BytesIO(got))
    assert r.get_header().profile == "wallclimb-companion"
    assert sum(1 for _ in r.iter_messages()) == 150
    assert v.listing(4, 4)[0].size > entry.size  # a new listing sees the new size


def test_offsets_counts_and_the_end(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    v.listing()
    raw = (d / "companion-c.mcap").read_bytes()
    size = len(raw)
    msgs = v.data(1, 180, 200)
    assert [(m.ofs, m.count) for m in msgs] == [(180, 90), (270, 90), (360, 20)]
    assert joined(msgs) == raw[180:380]
    assert [(m.ofs, m.count) for m in v.data(1, 7, 100)] == [(7, 90), (97, 10)]  # unaligned: as asked
    for ofs in (size, size + 10, 0xFFFFFFFF):  # at or beyond the end: count 0 at that offset
        assert [(m.ofs, m.count) for m in v.data(1, ofs, 90)] == [(ofs, 0)]
    assert [(m.ofs, m.count) for m in v.data(1, 90, 0)] == [(90, 0)]  # count 0 (ArduPilot)
    tail = v.data(1, size - 95)  # the last bytes: a short message ends it
    assert [(m.ofs, m.count) for m in tail] == [(size - 95, 90), (size - 5, 5)]
    assert [(m.ofs, m.count) for m in v.data(1, size - 90, 90)] == [(size - 90, 90)]  # exactly to the end
    closed = v.data(1, size - 180, 1000)  # beyond the end on a 90-byte boundary: count 0 closes it
    assert [(m.ofs, m.count) for m in closed] == [(size - 180, 90), (size - 90, 90), (size, 0)]


def test_unknown_ids_and_extreme_values_are_answered_and_never_raise(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    for log_id in (0, 5, 0xFFFF):  # ArduPilot ids start at 1; four logs listed
        assert v.data(log_id) == []
        assert v.said[-1] == f"log {log_id}: no such log (logs 1..4)"
    assert [(m.ofs, m.count) for m in v.data(2, 0xFFFFFFFF, 0xFFFFFFFF)] == [(0xFFFFFFFF, 0)]
    assert v.listing(0xFFFF, 0) == []  # start after end: nothing there
    assert v.listing(0, 0) == [] and [m.id for m in v.listing(0, 1)] == [1]  # start 0: the first


def test_a_log_deleted_after_listing_ends_with_count_0(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    v.listing()
    os.unlink(d / "companion-b.mcap")
    assert [(m.ofs, m.count) for m in v.data(2, 90)] == [(90, 0)]
    assert "cannot read companion-b.mcap" in v.said[-1]


# --- pacing ----------------------------------------------------------------------------------
def test_a_poll_sends_at_most_the_burst_then_the_rate_per_period(logs):
    d, cur = logs
    # the per-poll time budget (POLL_S of perf_counter) held still: on a loaded machine it ran
    # out before the burst was sent, and this test is about the rate, not the budget
    v = Vehicle(d, cur, perf=lambda: 0.0)
    v.listing()
    v.ask(MAV.log_request_data_encode(1, 1, 2, 0, 0xFFFFFFFF))
    n = len(v.sent)
    v.t += 1.0
    v.proto.poll()  # a second after the listing: the burst, at once
    assert len(v.sent) - n == lp.TX_BURST
    for _ in range(5):  # then a 100 Hz period's worth a period
        n = len(v.sent)
        v.t += 0.01
        v.proto.poll()
        assert abs((len(v.sent) - n) - lp.TX_PER_S * 0.01) <= 1


def test_a_serial_link_gets_a_share_of_its_baud_rate():
    class Serial:
        baud = "57600"  # pymavlink keeps what it was given: "device,baud" gives a string
    assert link_rate(Serial()) == pytest.approx(0.3 * 57600 / 10 / 110)
    assert link_rate(object()) == lp.TX_PER_S  # UDP, TCP: no baud
    v = Vehicle(None, rate=link_rate(Serial()))
    assert v.proto.tokens.burst == 1.0  # no burst a slow port's buffer would have to take


def test_gap_requests_queue_behind_the_stream_duplicates_once(logs):
    """MAVProxy asks for up to 20 missing ranges at once; all are served, in order."""
    d, cur = logs
    v = Vehicle(d, cur)
    v.listing()
    raw = (d / "companion-b.mcap").read_bytes()
    for ofs in (900, 90, 900, 4500):
        v.ask(MAV.log_request_data_encode(1, 1, 2, ofs, 180))
    got = [(m.ofs, m.count) for m in v.run()]
    assert got == [(900, 90), (990, 90), (90, 90), (180, 90), (4500, 90), (4590, 90)]
    for k in range(lp.MAX_PENDING + 5):
        v.ask(MAV.log_request_data_encode(1, 1, 2, k * 90, 90))
    assert v.proto.stats["dropped"] == 5
    assert joined(v.run()) == raw[:lp.MAX_PENDING * 90]


def test_request_end_stops_the_transfer(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    v.start(2)
    v.ask(MAV.log_request_end_encode(1, 1))
    assert not v.proto.busy and v.run() == []


def test_nothing_is_sent_while_the_requester_is_not_heard():
    """ArduPilot: no log message while the link's last HEARTBEAT is over 3 s old."""
    heard: dict[int, float] = {}
    v = Vehicle(None)
    v.proto.heard = heard.get
    v.ask(MAV.log_request_list_encode(1, 1, 0, 0xFFFF))  # from system 255
    v.proto.poll()
    assert v.sent == []
    heard[255] = v.t - 3.5
    v.proto.poll()
    assert v.sent == []
    heard[255] = v.t
    v.proto.poll()
    assert [m.get_type() for m in v.sent] == ["LOG_ENTRY"]


# --- armed -----------------------------------------------------------------------------------
def test_armed_requests_are_refused_once_and_a_transfer_pauses(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    v.start(1)
    n = len(v.sent)
    v.armed = True
    for _ in range(3):
        v.ask(MAV.log_request_list_encode(1, 1, 0, 0xFFFF))
        v.proto.poll()
    assert len(v.sent) == n  # paused, and the list not answered
    assert v.said.count("Disarm for log download") == 1 and v.proto.stats["refused"] == 3
    v.armed = False
    rest = [m for m in v.run() if m.get_type() == "LOG_DATA"]
    assert joined([m for m in v.sent if m.get_type() == "LOG_DATA"]) == (d / "companion-c.mcap").read_bytes()
    assert rest and not any(m.get_type() == "LOG_ENTRY" for m in v.sent[n:])


# --- erase -----------------------------------------------------------------------------------
def test_erase_deletes_the_finished_logs_only_and_logging_goes_on(logs):
    d, cur = logs
    v = Vehicle(d, cur)
    v.armed = True
    v.proto.erase()
    assert v.said[-1] == "log erase refused: disarm first" and (d / "companion-a.mcap").exists()
    v.armed = False
    v.proto.erase()
    v.run()
    assert v.said[-1] == "log erase: 3 log(s) deleted; the log being written is kept"
    left = sorted(str(p.relative_to(d)) for p in d.rglob("*"))
    assert left == ["companion-now.mcap", "elsewhere.mcap", "link.mcap", "notes.mcap", "old.txt", "other.mcap",
                    "sub", "sub/companion-z.mcap"]
    assert (d.parent / "elsewhere.mcap").exists()  # a link's target is not ours to delete
    cur.write("/estimate", 9.0, [0.0] * 9)
    cur.flush()
    (m,) = v.listing()
    assert (m.id, m.num_logs, m.size) == (1, 1, cur.flushed_bytes + 50)
    v.proto.erase()
    v.run()
    assert v.said[-1] == "log erase: no finished log to delete" and (d / "companion-now.mcap").exists()


def test_erase_deletes_on_a_worker_never_in_a_poll(tmp_path, monkeypatch):
    """Unlinking a large file takes milliseconds (10-13 ms for a synced 24 MB one here), more
    than a 10 ms tick: no poll deletes; a worker thread does, and the erase always ends."""
    d = tmp_path / "logs"
    for k in range(20):
        make_log(d / f"companion-{k:02}.mcap", 1, mtime=1_700_000_000 + k)
    real, threads = lp.delete, []

    def slow_delete(f):
        threads.append(threading.current_thread())
        time.sleep(0.003)
        return real(f)

    monkeypatch.setattr(lp, "delete", slow_delete)
    v = Vehicle(d)
    v.proto.erase()
    longest, t_end = 0.0, time.monotonic() + 10.0
    while v.proto.busy and time.monotonic() < t_end:
        t0 = time.perf_counter()
        v.proto.poll(deadline=t0 + 0.00035)
        longest = max(longest, time.perf_counter() - t0)
        time.sleep(0.001)
    assert not v.proto.busy and not list(d.glob("*.mcap"))
    assert v.said[-1] == "log erase: 20 log(s) deleted; the log being written is kept"
    assert len(threads) == 20 and all(t.name.startswith("log-erase") for t in threads)
    assert threading.main_thread() not in threads
    assert longest < 0.003, f"a poll took {longest * 1e3:.2f} ms"  # never one deletion's time
    v.proto.close()


# --- rotation --------------------------------------------------------------------------------
def test_after_a_rotation_the_live_file_is_never_offered_as_finished_nor_erased(tmp_path, monkeypatch):
    """The vehicle's LogFiles holds the first log object (companion/app.py); the log goes on in
    new files (companion/logrotate.py). The file being written is offered as being written and
    is never erased; so is the old one while the worker is still closing it."""
    from companion.logchannels import CompanionLog
    d = tmp_path / "logs"
    first = make_log(d / "companion-a.mcap", 50, close=False)
    v = Vehicle(d, first)  # as log_files_for(first)
    clog = CompanionLog(first, 100.0, 50.0)
    gate, close = threading.Event(), first.close
    first.close = lambda: (gate.wait(5.0), close())
    at_hand_over = first.flushed_bytes
    clog._rotate(1.0)
    live = clog.mcap
    names = [f.path.name for f in v.files.scan()]
    assert names == ["companion-a.mcap", live.path.name] and all(f.current for f in v.files.scan())
    assert v.files.erasable() == [] and v.files.scan()[0].size == at_hand_over + len(CLOSING_TAIL)
    v.listing()
    got = joined(v.data(1))  # the old file while it is being closed: what it had flushed, closed
    assert sum(1 for _ in make_reader(io.BytesIO(got)).iter_messages()) == 50
    gate.set()
    live.rotation.wait()
    for k in range(20):
        live.write("/estimate", 1.0 + k * 0.01, [float(k)] * 9)
    live.flush()
    old, cur = v.files.scan()
    assert (old.current, old.size) == (False, first.path.stat().st_size) and first.finished
    assert cur.current and cur.path == live.path and cur.size == live.flushed_bytes + len(CLOSING_TAIL)
    threads, real = [], lp.delete
    monkeypatch.setattr(lp, "delete", lambda f: (threads.append(threading.current_thread().name), real(f))[1])
    v.proto.erase()
    v.run()
    assert threads and all(t.startswith("log-rotate") for t in threads)  # the rotation's worker
    assert v.said[-1] == "log erase: 1 log(s) deleted; the log being written is kept"
    assert not first.path.exists() and live.path.exists()
    assert [(m.id, m.size) for m in v.listing()] == [(1, live.flushed_bytes + len(CLOSING_TAIL))]
    clog.close(2.0)
