"""Logs off the robot (issue 13, item 7): the companion on the simulated robot serves its
MCAP logs with the MAVLink log protocol (companion/mavlink/log_protocol.py) to pymavlink, to
a QGroundControl-style download and to the real MAVProxy, and what arrives is the file,
which the mcap package's reader opens.

Client patterns: MAVProxy 1.8.75 (MAVProxy/modules/mavproxy_log.py: LOG_REQUEST_LIST(0,
0xffff); LOG_REQUEST_DATA(id, 0, 0xffffffff); done on count 0 or a short last message with
every bin before it; after 0.7 s of silence up to 20 missing ranges asked again);
QGroundControl (src/AnalyzeView/LogDownloadController.cc: 512-bin chunks of 90 bytes asked
one at a time, misaligned offsets ignored, the first gap of the chunk asked after 0.5 s of
silence or as soon as a retried bin meets one already received).
"""

from __future__ import annotations

import io
import math
import shutil
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as ml

from companion.mavlink.log_files import CLOSING_TAIL
from companion.mavlink.signing import passphrase_to_key
from companion.params import Params
from mavlink_support import Gcs, running_companion
from sitl.companion_sim import build_companion
from test_link_signing import Packer, _deliver, _setup
from test_mavlink_mavproxy import MavProxy

OLD = "companion-20260101T000000Z.mcap"
NOW = "companion-20260101T010000Z.mcap"
BIN, QGC_BINS = 90, 512


@pytest.fixture(scope="module")
def old_log(tmp_path_factory):
    """A finished log of a simulated run (1,000 control ticks), as a companion writes it."""
    path = tmp_path_factory.mktemp("run") / OLD
    app = build_companion(Params(), None, mcap=path)
    for _ in range(1000):
        app.tick()
    app.close()
    return path


@pytest.fixture
def log_dir(tmp_path, old_log):
    d = tmp_path / "logs"
    d.mkdir()
    shutil.copy2(old_log, d / OLD)
    return d


def messages(data: bytes) -> int:
    """How many messages mcap.reader.make_reader iterates in a file's bytes."""
    return sum(1 for _ in make_reader(io.BytesIO(data)).iter_messages())


def list_logs(gcs: Gcs) -> list:
    gcs.mav.log_request_list_send(1, 1, 0, 0xFFFF)
    first = gcs.wait("LOG_ENTRY", 3.0)
    assert first is not None, "no LOG_ENTRY"
    out = [first]
    while len(out) < first.num_logs:
        m = gcs.wait("LOG_ENTRY", 2.0)
        assert m is not None
        out.append(m)
    return out


def qgc_download(gcs: Gcs, log_id: int, size: int, drop_every: int = 0) -> tuple[bytes, int]:
    """QGC's sequence (module doc); every drop_every-th LOG_DATA is lost on the way, once per bin."""
    buf, got, lost, k, retries = bytearray(size), set(), set(), 0, 0
    for c in range(math.ceil(size / (QGC_BINS * BIN))):
        lo = c * QGC_BINS  # the chunk's first bin
        want = set(range(lo, lo + min(QGC_BINS, math.ceil((size - lo * BIN) / BIN))))

        def ask_gap():
            start = min(want - got)
            end = start
            while end + 1 in want and end + 1 not in got:
                end += 1
            gcs.mav.log_request_data_send(1, 1, log_id, start * BIN, (end + 1 - start) * BIN)
        gcs.mav.log_request_data_send(1, 1, log_id, lo * BIN, len(want) * BIN)
        while not want <= got:
            m = gcs.wait("LOG_DATA", 0.5)
            if m is None:
                retries += 1
                assert retries < 200, "the download does not progress"
                ask_gap()
                continue
            k, b = k + 1, m.ofs // BIN
            if drop_every and k % drop_every == 0 and b not in lost:
                lost.add(b)
                continue
            if m.ofs % BIN or m.id != log_id:
                continue
            buf[m.ofs:m.ofs + m.count] = bytes(m.data[:m.count])
            got.add(b)
            if b + 1 in got and not want <= got:  # a retried bin met received ones: next gap
                retries += 1
                ask_gap()
    return bytes(buf), retries


def everything(gcs: Gcs, log_id: int) -> bytes:
    """One LOG_REQUEST_DATA(0, 0xffffffff), until the end (MAVProxy's first request)."""
    gcs.mav.log_request_data_send(1, 1, log_id, 0, 0xFFFFFFFF)
    out = bytearray()
    while True:
        m = gcs.wait("LOG_DATA", 3.0)
        assert m is not None and m.ofs == len(out), "lost or out of order on loopback"
        out += bytes(m.data[:m.count])
        if m.count < BIN:
            return bytes(out)


# --- over loopback UDP -------------------------------------------------------------------------
@pytest.mark.process
def test_pymavlink_lists_downloads_qgc_style_and_erases(log_dir):
    with running_companion(mcap=log_dir / NOW) as (app, port):
        gcs = Gcs(port)
        try:
            gcs.connect()
            while app.hw.now() < 0.6:  # the log being written has flushed its first chunk
                gcs.wait("NONE", 0.05)
            entries = list_logs(gcs)
            assert [(m.id, m.num_logs, m.last_log_num) for m in entries] == [(1, 2, 2), (2, 2, 2)]
            raw = (log_dir / OLD).read_bytes()
            assert entries[0].size == len(raw)
            t0 = time.monotonic()
            got, retries = qgc_download(gcs, 1, entries[0].size, drop_every=20)
            dt = time.monotonic() - t0
            assert got == raw and retries > 0  # the lost bins were asked again and came
            assert messages(got) > 1000
            # the log being written: as listed, closed by the 50-byte tail, readable
            cur = everything(gcs, 2)
            assert len(cur) == entries[1].size
            assert cur[:-50] == (log_dir / NOW).read_bytes()[:len(cur) - 50] and cur[-50:] == CLOSING_TAIL
            assert messages(cur) > 0
            gcs.mav.log_request_end_send(1, 1)
            gcs.mav.log_erase_send(1, 1)
            assert gcs.wait("STATUSTEXT", 3.0, cond=lambda m: "log erase" in m.text).text.startswith(
                "log erase: 1 log(s) deleted")
            assert not (log_dir / OLD).exists()
            (only,) = list_logs(gcs)
            assert (only.id, only.num_logs) == (1, 1)
            print(f"QGC-style download of {len(raw)} bytes with 1 in 20 lost: {dt:.2f} s, {retries} requests again")
        finally:
            gcs.close()
    assert messages((log_dir / NOW).read_bytes()) > 0  # the robot kept logging; its log is whole


@pytest.mark.slow
@pytest.mark.process
def test_mavproxy_log_list_download_and_erase(log_dir, tmp_path):
    """The acceptance of issue 13, item 7: MAVProxy's ``log list`` and ``log download N FILE``
    fetch a companion log that the mcap reader opens."""
    raw = (log_dir / OLD).read_bytes()
    with running_companion(mcap=log_dir / NOW, speedup=10) as (app, port):
        mpx = MavProxy(port, tmp_path)
        try:
            mpx.expect("Detected vehicle 1:1", 15.0)
            mpx.send("module load log")
            mpx.expect("Loaded module log", 5.0)
            mpx.send("log list")
            mpx.expect(f"Log 1  numLogs 2 lastLog 2 size {len(raw)}", 5.0)
            mpx.expect("Log 2  numLogs 2 lastLog 2 size", 5.0)
            out = tmp_path / "log1.mcap"
            mpx.send(f"log download 1 {out}")
            mpx.expect(f"Finished downloading {out} ({len(raw)} bytes", 30.0)
            assert out.read_bytes() == raw
            assert messages(out.read_bytes()) > 1000
            mpx.send("log erase")
            mpx.expect("log erase: 1 log(s) deleted", 5.0)
            n0 = len(mpx.lines)
            mpx.send("log list")
            mpx.expect("Log 1  numLogs 1 lastLog 1", 5.0)
            assert not any("Log 2" in x for x in mpx.lines[n0:]) and not (log_dir / OLD).exists()
            print(next(x for x in mpx.lines if "Finished downloading" in x))
        finally:
            mpx.close()


# --- in the vehicle, frame by frame (the path signing and control take) ------------------------
def _vehicle(log_dir, params: Params, make_companion):
    app = make_companion(params, mcap=log_dir / NOW)
    said: list[str] = []
    app.vehicle.logs.say = lambda sev, text: said.append(text)
    app.vehicle.statustext = lambda sev, text: said.append(text)
    return app, said


def _erase_polled(app, timeout_s: float = 5.0) -> None:
    """Poll the log service until the erase it was handed is over (its worker deletes)."""
    logs, end = app.vehicle.logs, time.monotonic() + timeout_s
    logs.poll()
    while logs.busy and time.monotonic() < end:
        time.sleep(0.001)
        logs.poll()


def test_erase_takes_a_signed_message_when_signing_is_on(log_dir, make_companion, param_file):
    app = make_companion(Params(), mcap=log_dir / NOW, param_file=param_file)
    key = passphrase_to_key("wall-climber")
    _deliver(app, _setup(Packer(), key))
    assert app.vehicle.signing.key == key
    unsigned, signed = Packer(), Packer(key=key)
    _deliver(app, unsigned.frame(unsigned.mav.log_erase_encode(1, 1)))
    for _ in range(5):
        app.vehicle.logs.poll()
    assert (log_dir / OLD).exists()  # dropped by the parser: never dispatched
    _deliver(app, signed.frame(signed.mav.log_erase_encode(1, 1)))
    _erase_polled(app)
    assert not (log_dir / OLD).exists() and (log_dir / NOW).exists()


def test_erase_from_a_station_not_allowed_is_denied(log_dir, make_companion):
    app, said = _vehicle(log_dir, Params().replace(mav_gcs_sysid=200, mav_gcs_sysid_hi=201), make_companion)
    other = Packer(sysid=255)
    _deliver(app, other.frame(other.mav.log_erase_encode(1, 1)))
    app.vehicle.logs.poll()
    assert (log_dir / OLD).exists()
    assert said[-1] == "log erase denied: system 255 is not an allowed ground station (200..201)"
    ok = Packer(sysid=200)
    _deliver(app, ok.frame(ok.mav.log_erase_encode(1, 1)))
    _erase_polled(app)
    assert not (log_dir / OLD).exists()


def test_armed_log_requests_are_refused_with_ardupilots_words(log_dir, make_companion):
    app, said = _vehicle(log_dir, Params(estimator="truth"), make_companion)
    app.tick()
    gcs = Packer()
    _deliver(app, gcs.frame(gcs.mav.heartbeat_encode(ml.MAV_TYPE_GCS, 8, 0, 0, 0)))
    _deliver(app, gcs.frame(gcs.mav.command_long_encode(1, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                        1, 0, 0, 0, 0, 0, 0)))
    assert app.armed
    _deliver(app, gcs.frame(gcs.mav.log_request_list_encode(1, 1, 0, 0xFFFF)))
    _deliver(app, gcs.frame(gcs.mav.log_erase_encode(1, 1)))
    app.vehicle.logs.poll()
    assert "Disarm for log download" in said and "log erase refused: disarm first" in said
    assert (log_dir / OLD).exists() and app.vehicle.logs.stats["entries"] == 0


def test_a_corrupted_request_is_dropped_and_the_next_one_answered(log_dir, make_companion):
    """Datagrams through the vehicle's own receive path (one parse per datagram)."""
    app, said = _vehicle(log_dir, Params(), make_companion)
    sent: list = []
    app.vehicle.logs.send = sent.append
    app.vehicle.logs.heard = None  # no station heartbeat in this frame-by-frame test
    waiting: list[bytes] = []
    app.vehicle.conn.recv = lambda n=None: waiting.pop(0) if waiting else b""
    p = Packer()
    good = p.frame(p.mav.log_request_data_encode(1, 1, 1, 0, 180))
    bad = bytearray(good)
    bad[-1] ^= 0xFF  # its checksum no longer matches (MAVLink 2: CRC-16/MCRF4XX with CRC_EXTRA)
    waiting += [bytes(bad) + b"\xfd\x05garbage", p.frame(p.mav.log_erase_encode(1, 1))[:-3]]  # cut short
    app.vehicle.poll()
    assert sent == [] and (log_dir / OLD).exists() and app.vehicle.stats["bad"] >= 1
    waiting.append(good)
    app.vehicle.poll()
    assert [(m.ofs, m.count) for m in sent if m.get_type() == "LOG_DATA"] == [(0, 90), (90, 90)]
    assert bytes(sent[0].data) == (log_dir / OLD).read_bytes()[:90]


def test_the_vehicle_offers_the_directory_it_logs_to(tmp_path, make_companion, monkeypatch):
    app = make_companion(Params(), mcap=tmp_path / "flights" / "today.mcap")
    assert app.log_files.directory == tmp_path / "flights" and app.vehicle.logs.files is app.log_files
    assert make_companion(Params(), log_dir=tmp_path / "logs").log_files.directory == tmp_path / "logs"
    assert make_companion(Params()).log_files is None  # no log, no directory: "no logs"
    import companion.cli as cli  # the CLI: the default directory, also with --log off

    class Built(Exception):
        pass

    def companion(store, hw, link, **kw):
        raise Built(kw)
    monkeypatch.setattr(cli, "Companion", companion)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(Built) as e:
        cli.main(["--hardware", "sitl.companion_sim:make_hardware", "--log", "off",
                  "--param-file", str(tmp_path / "p.json")])
    assert e.value.args[0]["log_dir"] == Path("logs") and e.value.args[0]["mcap"] is None
