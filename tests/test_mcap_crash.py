"""Logs survive a crash: a SITL run in a child process killed with SIGKILL mid-run leaves a
file whose complete chunks read back up to the last flush (at most McapLog.flush_period_s =
0.5 s of sim time is lost, the issue's bound is 1 s); the review says it was cut short;
recover() makes an indexed file of it. SIGTERM finishes the file (the writer's handler)."""

from __future__ import annotations

import mmap
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from companion.mcap_recover import read_log, recover
from companion.mcaplog import McapLog
from sitl.review import format_review, review

ROOT = Path(__file__).resolve().parents[1]

# The child runs a long scenario through sitl.runner.run; McapLog.write is wrapped to
# publish the last sim time it was handed in a shared 8-byte file, so the parent knows how
# much the killed process had logged (the data at stake) when it died.
CHILD = textwrap.dedent("""
    import dataclasses, mmap, struct, sys
    from companion import mcaplog
    from sitl import scenario
    from sitl.runner import run
    log_path, progress_path = sys.argv[1], sys.argv[2]
    with open(progress_path, "r+b") as f:
        shared = mmap.mmap(f.fileno(), 8)
    write = mcaplog.McapLog.write
    def tracked(self, topic, t_s, values):
        write(self, topic, t_s, values)
        struct.pack_into("<d", shared, 0, t_s)
    mcaplog.McapLog.write = tracked
    s = dataclasses.replace(scenario.load("paper_circle"), duration_s=3600.0)
    run(s, s.make_params().replace(estimator="truth"), mcap_path=log_path, keep_series=False)
""")


def _start(tmp_path: Path) -> tuple[subprocess.Popen, Path, mmap.mmap]:
    log, prog = tmp_path / "killed.mcap", tmp_path / "progress"
    prog.write_bytes(struct.pack("<d", -1.0))
    f = open(prog, "r+b")
    shared = mmap.mmap(f.fileno(), 8)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(log), str(prog)], cwd=ROOT, env=env)
    return child, log, shared


def _progress(shared: mmap.mmap) -> float:
    return struct.unpack_from("<d", shared, 0)[0]


def _kill_mid_run(tmp_path: Path, sig: int, min_sim_s: float = 8.0, timeout_s: float = 20.0):
    child, log, shared = _start(tmp_path)
    t0 = time.monotonic()
    try:
        while _progress(shared) < min_sim_s:  # it is running and has logged a few seconds
            assert child.poll() is None, "child ended early"
            assert time.monotonic() - t0 < timeout_s, "child did not start logging"
            time.sleep(0.02)
        time.sleep(0.3)
        child.send_signal(sig)
        rc = child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    return log, _progress(shared), rc


@pytest.mark.process
@pytest.mark.slow
def test_sigkill_mid_run_loses_under_a_second_and_review_says_cut_short(tmp_path):
    log, written_t, rc = _kill_mid_run(tmp_path, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    assert written_t > 8.0
    data = read_log(log)
    assert data.truncated
    assert data.metadata["run"]["scenario"] == "paper_circle"
    assert "version" in data.metadata and data.attachments.get("scenario.toml")
    lost = written_t - data.last_t_s
    print(f"\nSIGKILL at sim t = {written_t:.2f} s: readable up to {data.last_t_s:.2f} s, lost {lost:.3f} s")
    assert 0.0 <= lost <= 0.5 + 0.021  # the flush period, plus the sample in hand
    # every series reaches the last flush (chunks hold whole samples)
    # (the pose channels, /tf and /pose*, are written at their own 20 Hz; /mode on changes)
    lens = {t: len(s["t_s"]) for t, s in data.series.items()
            if t not in ("/tf", "/pose", "/mode") and not t.startswith("/pose/")}
    assert len(set(lens.values())) == 1, lens

    result = review([log], tmp_path / "review")
    r = result["logs"][0]
    assert r["cut_short"] and "cut short" in r["status"]
    assert "cut short" in format_review(result)
    assert r["metrics"]["completed"] is False
    assert abs(r["metrics"]["sim_time_s"] - data.last_t_s) < 1e-9
    assert Path(r["plots"]["path"]).exists()

    fixed = tmp_path / "recovered.mcap"
    recover(log, fixed)
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count == data.messages
        assert {m.name for m in reader.iter_metadata()} >= {"run", "params", "recovered"}
    again = read_log(fixed)
    assert not again.truncated and again.last_t_s == data.last_t_s


@pytest.mark.process
@pytest.mark.slow
def test_sigterm_finishes_the_file(tmp_path):
    log, written_t, rc = _kill_mid_run(tmp_path, signal.SIGTERM, min_sim_s=3.0)
    assert rc == -signal.SIGTERM  # still dies of the signal, after finishing the log
    data = read_log(log)
    assert not data.truncated
    assert written_t - data.last_t_s < 0.021  # nothing lost
    with open(log, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == data.messages


@pytest.mark.process
def test_killed_before_the_first_chunk_keeps_schemas_and_metadata(tmp_path):
    # A writer that never closed a chunk: its header, schemas, channels and metadata are on
    # disk already (written outside chunks), so the file is readable and says so.
    path = tmp_path / "early.mcap"
    code = textwrap.dedent(f"""
        import os, signal
        from companion.mcaplog import McapLog
        log = McapLog({str(path)!r})
        log.metadata("run", {{"scenario": "x"}})
        log.channel("/truth", ("x_m",))
        for k in range(10):
            log.write("/truth", k * 0.01, (k,))
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    rc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT))).returncode
    assert rc == -signal.SIGKILL
    data = read_log(path)
    assert data.truncated and data.messages == 0
    assert data.metadata["run"] == {"scenario": "x"}
    assert "/truth" not in data.series
    assert "cut short" in review([path], tmp_path / "r")["logs"][0]["status"]


def test_in_process_truncation_at_every_chunk_boundary(tmp_path):
    """Cutting a finished file anywhere leaves every chunk that ended before the cut."""
    path = tmp_path / "full.mcap"
    with McapLog(path, sigterm=False) as log:
        log.channel("/a", ("u",))
        for k in range(500):
            log.write("/a", k * 0.01, (k,))
    raw = path.read_bytes()
    full = read_log(path)
    assert not full.truncated and full.messages == 500
    prev = -1
    for frac in (0.3, 0.5, 0.7, 0.9, 0.99):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(raw[: int(len(raw) * frac)])
        d = read_log(cut)
        assert d.truncated
        n = d.messages
        assert n >= prev and n <= 500
        if n:
            assert list(d.series["/a"]["u"]) == list(range(n))  # a prefix, nothing torn
        prev = n
    assert prev >= 450
