"""The companion's log rotation and the bound on its directory (companion/logrotate.py): only
the companion's own logs are pruned (a regular ``*.mcap`` file whose MCAP Header record has
the profile ``wallclimb-companion``; the Header record layout is the MCAP specification's,
https://mcap.dev/spec#header-op0x01), and the old file is closed and the directory pruned by
a worker thread, not in the control tick."""

from __future__ import annotations

import io
import json
import os
import threading
from pathlib import Path

import pytest
from mcap.reader import make_reader

from companion.logchannels import CompanionLog, open_log
from companion.logrotate import MB, unused
from companion.mcaplog import McapLog
from companion.params import Params


def companion_log(path: Path, pad_bytes: int, mtime: float | None = None) -> Path:
    """A finished companion log (open_log: its profile) of about ``pad_bytes`` (an attachment)."""
    log = open_log(path, 0.0, Params(), rotate=False)
    log.attachment("pad", os.urandom(pad_bytes))
    log.close()
    if mtime is not None:
        os.utime(path, (mtime, mtime))
    return path


def events(path: Path) -> list[str]:
    with open(path, "rb") as f:
        r = make_reader(f)
        assert r.get_summary() is not None  # a finished file
        return [json.loads(m.data)["message"] for _, ch, m in r.iter_messages() if ch.topic == "/events"]


def test_pruning_deletes_only_the_companions_own_logs_oldest_first(tmp_path):
    d = tmp_path / "logs"
    old = [companion_log(d / f"companion-{k}.mcap", 300_000, mtime=10 + k) for k in range(3)]
    junk = d / "companion-junk.mcap"
    junk.write_bytes(b"x" * 90_000)  # named like a log, not one
    sitl = McapLog(d / "companion-sitl.mcap", profile="wallclimb-sitl", sigterm=False)
    sitl.attachment("pad", b"y" * 90_000)
    sitl.close()
    target = companion_log(tmp_path / "elsewhere" / "companion-t.mcap", 90_000)
    os.symlink(target, d / "companion-link.mcap")  # a link to a companion log: never followed
    (d / "companion-notes.txt").write_bytes(b"z" * 90_000)
    for p in (junk, d / "companion-sitl.mcap", target, d / "companion-notes.txt"):
        os.utime(p, (1, 1))  # older than every log: deleted first if they counted
    now = open_log(d / "companion-now.mcap", 0.0, Params(log_dir_max_mb=450_000 / MB))  # prunes at start
    try:
        rot = now.rotation
        assert rot.deleted == ["companion-0.mcap", "companion-1.mcap"]  # 3 x 300 kB + the new one > 450 kB
        assert not old[0].exists() and not old[1].exists() and old[2].exists()
        assert {p.name for p in d.iterdir()} == {"companion-2.mcap", "companion-now.mcap", "companion-junk.mcap",
                                                 "companion-sitl.mcap", "companion-link.mcap", "companion-notes.txt"}
        assert target.exists()
        rot.dir_max_bytes = 1  # nothing fits: every finished log goes, never the one being written
        assert rot.prune(now.path) == ["companion-2.mcap"] and now.path.exists()
    finally:
        now.close()


def test_a_rotation_closes_and_prunes_on_a_worker_and_says_so_in_the_new_file(tmp_path):
    """Closing an hour's file takes tens of ms (bench/bench_log_rotation.py): the caller only
    opens the new file; the worker closes the old one, then prunes, and the new file's
    /events say what it deleted."""
    first = open_log(tmp_path / "companion-a.mcap", 0.0, Params())
    clog = CompanionLog(first, 100.0, 50.0)
    rot = first.rotation
    prev = companion_log(tmp_path / "companion-0.mcap", 50_000, mtime=1)
    rot.dir_max_bytes = 40_000  # the previous log no longer fits
    where: dict[str, threading.Thread] = {}
    close, prune = first.close, rot.prune

    def closing():
        where["close"] = threading.current_thread()
        close()

    def pruning(current):
        where["prune"] = threading.current_thread()
        return prune(current)
    first.close, rot.prune = closing, pruning
    for k in range(100):
        first.write("/estimate", k * 0.02, [float(k)] * 9)
    clog._rotate(2.0)
    second = clog.mcap
    assert second is not first and rot.live is second
    clog.close(3.0)  # waits for the worker
    assert where["close"] is not threading.current_thread() and where["prune"] is where["close"]
    assert first.finished and not prev.exists() and rot.deleted == ["companion-0.mcap"]
    assert f"log continues in {second.path.name}" in events(first.path)
    assert events(second.path)[:3] == ["log rotated from companion-a.mcap",
                                       "log deleted companion-0.mcap (log_dir_max_mb)", "companion closed"]


def test_a_new_file_that_will_not_open_leaves_the_old_one_finished(tmp_path):
    first = open_log(tmp_path / "companion-a.mcap", 0.0, Params())
    clog = CompanionLog(first, 100.0, 50.0)

    def refuse(path, t):
        raise PermissionError(13, "Permission denied")
    first.rotation.opener = refuse
    with pytest.raises(OSError):
        clog._rotate(1.0)  # in a tick, _guarded then stops the log
    assert first.finished and clog.mcap is first
    assert "log continues in" in events(first.path)[-1]


def test_a_new_log_never_takes_a_name_in_use(tmp_path):
    a = tmp_path / "companion-x.mcap"
    assert unused(a) == a
    a.write_bytes(b"")
    os.symlink(tmp_path / "nowhere", tmp_path / "companion-x-2.mcap")  # a dangling link is a name in use
    assert unused(a) == tmp_path / "companion-x-3.mcap"


def test_opening_an_existing_log_refuses_to_truncate_it(tmp_path):
    path = companion_log(tmp_path / "companion-x.mcap", 10)
    before = path.read_bytes()
    with pytest.raises(FileExistsError):
        open_log(path, 0.0, Params())
    assert path.read_bytes() == before
    assert make_reader(io.BytesIO(before)).get_summary() is not None


def test_every_file_of_a_run_shares_the_first_files_time_base(tmp_path, monkeypatch):
    """The epoch (UTC of hardware time 0) is taken once, by the first file: a rotated file
    recomputed it from the wall clock, a few ms off, and an hour off after an NTP step."""
    import time as _time
    from companion.mcap_recover import read_log
    wall = [1_800_000_000 * 10**9]
    monkeypatch.setattr(_time, "time_ns", lambda: wall[0])
    first = open_log(tmp_path / "companion-a.mcap", 5.0, Params())
    clog = CompanionLog(first, 100.0, 50.0)
    assert first.epoch_ns == wall[0] - 5 * 10**9
    wall[0] += 3600 * 10**9 + 7_000_000  # the wall clock stepped (NTP), the hardware clock did not
    clog._rotate(7.0)
    second = clog.mcap
    assert second is not first and second.epoch_ns == first.epoch_ns
    clog.close(8.0)
    lg = read_log(second.path)
    assert lg.epoch_ns == first.epoch_ns and int(lg.metadata["companion_clock"]["epoch_ns"]) == first.epoch_ns
    assert [round(e.t_s, 6) for e in lg.events][:1] == [7.0]
