"""The companion's log over a long day: the file rotates by size and its directory is bounded,
so a robot running for days cannot fill its disk (a full disk already stops the log, not the
robot: companion/logchannels.py).

``Rotation(path, opener, file_max_bytes, dir_max_bytes)`` is attached to the open log
(companion/logchannels.py open_log, from the parameters log_file_max_mb and log_dir_max_mb).
Once the file holds ``file_max_bytes``, CompanionLog opens a new one, the same name stamped
with the UTC time (``companion-<time>-<n>.mcap`` beside ``companion-<time>.mcap``; never a
name already taken: ``unused``), with the same metadata and channels and an event in both
saying where the log went on, and goes on writing there.

Off the tick: the loop only opens the new file (1-2 ms; the rotating tick took 3-5 ms in all,
bench/bench_log_rotation.py on the shared development machine). The old one is handed to a
worker thread (``hand_over``) that closes it (its last chunk, the summary, the fsync) and then
prunes the directory, which in line took 30-120 ms of a 10 ms tick for an hour of log: the
close 5-15 ms, deleting a 24 MB file 15-110 ms (and writing the summary's 7200 chunk indexes
another 45 ms, until companion/mcaplog.py wrote each as its chunk closed). The worker is
started with the log, idle until then (starting it in the tick took 2.5 ms). The loop never
touches a file it has handed over; until the worker has closed it, that file is offered to
ground stations as being written (``writing``: its bytes at the hand-over,
companion/mavlink/log_files.py) and is never erased or pruned.

Pruning (after each rotation, and at the start): the oldest of the companion's logs in that
directory are deleted until they hold at most ``dir_max_bytes`` (0: no bound). A companion
log is what companion/mavlink/log_files.py offers: a regular file ``*.mcap`` whose MCAP
header has the companion's profile; no symbolic link or other file is ever deleted, nor a
file being written or closed.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Callable

from companion.mavlink.log_files import LogFiles, delete

CHECK_EVERY = 50  # logged periods between size checks (1 s at log_rate_hz 50)
#: the worker waits this long before it starts (s): the rotating tick ends first, unimpeded (a
#: worker holding the GIL while the tick waits in a syscall delayed that tick to 10-15 ms)
HEAD_START_S = 0.005
MB = 1024 * 1024


def unused(path: Path) -> Path:
    """``path``, or the first of ``<stem>-2<suffix>``, ``-3``... beside it that is not taken:
    a new log never replaces a file (the open itself refuses to: companion/logchannels.py)."""
    path, n = Path(path), 1
    p = path
    while os.path.lexists(p):
        n += 1
        p = path.with_name(f"{path.stem}-{n}{path.suffix}")
    return p


def start_worker(name: str) -> ThreadPoolExecutor:
    """A one-thread pool, its thread started and idle before the caller goes on (joined at exit,
    concurrent.futures: what it was given finishes): the worker that deletes logs off the loop."""
    pool = ThreadPoolExecutor(1, thread_name_prefix=name)
    pool.submit(int).result()
    return pool


def _ino(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path, follow_symlinks=False)
    except OSError:
        return None
    return st.st_dev, st.st_ino


class Rotation:
    def __init__(self, path: Path, opener: Callable[[Path, float], object], file_max_bytes: int,
                 dir_max_bytes: int = 0) -> None:
        self.path, self.opener = Path(path), opener
        self.file_max_bytes, self.dir_max_bytes = file_max_bytes, dir_max_bytes
        self.stem = self.path.stem
        self.rotations = 0
        self.deleted: list[str] = []
        self.live = None  # the log being written (open_log sets it, then hand_over)
        #: (level, text) from the worker, for the live log's /events (CompanionLog writes them)
        self.reports: deque[tuple[str, str]] = deque()
        self._closing: dict[Path, int] = {}  # file handed over -> its bytes flushed then
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None
        self._start_worker()
        self._files = LogFiles(self.path.parent)  # its header probes are kept between prunes
        self._n = 0

    def due(self, log) -> bool:
        """Checked every CHECK_EVERY calls: the file has reached its size."""
        self._n += 1
        if self._n < CHECK_EVERY:
            return False
        self._n = 0
        try:
            return log.size() >= self.file_max_bytes
        except (OSError, ValueError):
            return False

    def next_path(self) -> Path:
        self.rotations += 1
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        return unused(self.path.with_name(f"{self.stem}-{stamp}-{self.rotations}{self.path.suffix}"))

    def writing(self) -> list[tuple[Path, int]]:
        """The files not finished, as (path, bytes flushed whole): those being closed, oldest
        first, then the live log (until it is closed)."""
        with self._lock:
            out = list(self._closing.items())
        live = self.live
        if live is not None and not live.finished:
            out.append((live.path, live.flushed_bytes))
        return out

    def _start_worker(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = start_worker("log-rotate")
        return self._pool

    def submit(self, fn: Callable, *args) -> Future:
        """Run ``fn(*args)`` on the worker, after what it was handed before (a LOG_ERASE's
        deletions: companion/mavlink/log_protocol.py; one thread, so never beside a prune)."""
        return self._start_worker().submit(fn, *args)

    def hand_over(self, old, new) -> None:
        """The loop goes on in ``new``; the worker closes ``old`` and then prunes."""
        self.live = new
        with self._lock:
            self._closing[old.path] = old.flushed_bytes
        self._start_worker().submit(self._finish, old, new.path)

    def _finish(self, old, current: Path) -> None:
        time.sleep(HEAD_START_S)
        try:
            old.close()
        except Exception as e:  # noqa: BLE001 - a worker's failure is reported in the log, not lost
            self.reports.append(("warning", f"closing {old.path.name} failed: {getattr(e, 'strerror', None) or e}"))
        finally:
            with self._lock:
                self._closing.pop(old.path, None)
        try:
            gone = self.prune(current)
        except Exception as e:  # noqa: BLE001 - as above
            self.reports.append(("warning", f"log pruning failed: {e}"))
            return
        if gone:
            self.reports.append(("info", f"log deleted {', '.join(gone)} (log_dir_max_mb)"))

    def wait(self) -> None:
        """Until every handed-over file is closed and the directory pruned (the log's close)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def prune(self, current: Path) -> list[str]:
        """Delete the oldest companion logs beyond dir_max_bytes; returns their names."""
        if self.dir_max_bytes <= 0:
            return []
        keep = {_ino(p) for p in (current, *(p for p, _ in self.writing()))}
        logs = self._files.logs()  # oldest first
        total = sum(f.size for f in logs)
        gone = []
        for f in logs:
            if total <= self.dir_max_bytes:
                break
            if f.ino in keep or delete(f) is not None:
                continue
            total -= f.size
            gone.append(f.path.name)
        self.deleted += gone
        return gone
