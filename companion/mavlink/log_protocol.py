"""The MAVLink log protocol (LOG_REQUEST_LIST, LOG_ENTRY, LOG_REQUEST_DATA, LOG_DATA,
LOG_REQUEST_END, LOG_ERASE), serving the companion's own MCAP logs
(companion/mavlink/log_files.py says which files, in what order, and what is offered of the
log being written). MAVProxy's ``log`` module and QGroundControl's log download page use it.

Behaviour, after ArduPilot's AP_Logger_MAVLinkLogTransfer.cpp and AP_Logger_File.cpp, the
vehicle side these clients are written against:

- **Ids** from 1 (ArduPilot identity; QGC subtracts 1 for ArduPilot) or from 0 (PX4
  identity; QGC uses PX4 ids as indexes), in time order, the log being written last.
- **LOG_REQUEST_LIST(start, end)**: a new snapshot of the directory; one LOG_ENTRY(id,
  num_logs, last_log_num, time_utc, size) per log in start..end clipped to the logs there
  are; last_log_num is the highest id, time_utc the file's modification time (s, UTC), size
  in bytes. No logs: one LOG_ENTRY with id 0, num_logs 0 (ArduPilot's answer). A range with
  no log in it: a STATUSTEXT, no LOG_ENTRY.
- **LOG_REQUEST_DATA(id, ofs, count)**: LOG_DATA with 90 bytes each (the last one fewer)
  from ofs, at most count bytes, of the log as listed (the last snapshot; a first request
  with none takes one). ofs at or beyond the end, or count 0: one LOG_DATA(ofs, count 0).
  A request reaching beyond the end whose last LOG_DATA is a full 90 bytes is closed with
  LOG_DATA(end, count 0), so a client asking for "everything" (MAVProxy: ofs 0, count
  0xFFFFFFFF) knows at once that it has it. An unknown id: a STATUSTEXT, no data (ArduPilot
  sends nothing). Requests for the log being served queue behind it (at most
  ``MAX_PENDING``; MAVProxy asks for up to 20 gaps at once, QGC one 46,080-byte chunk at a
  time and its first gap after 0.5 s of silence); a request for another log replaces them.
  A file that cannot be read answers count 0 at that offset (ArduPilot: "report as EOF").
- **LOG_REQUEST_END**: the transfer stops. Logging never stopped (ArduPilot closes the log
  it reads; the companion goes on writing its own).
- **LOG_ERASE**: deletes every listed log but the one being written (the robot keeps
  logging) on a worker thread, never the loop's (unlinking a synced 24 MB file takes 10-13 ms
  here, ext4, a tick is 10): the log rotation's worker (companion/logrotate.py: one thread,
  so an erase never runs beside a prune), else one of its own alike. The poll that finds it
  done says how many in a STATUSTEXT; the logs being deleted are not listed meanwhile. It
  is a write: signing applies as to every message, and the vehicle asks the ground-station
  control (companion/mavlink/gcs_control.py) first.
- **A station gone quiet**: as ArduPilot, nothing is sent while the requesting station's last
  HEARTBEAT is older than ``HEARTBEAT_WAIT_S`` (or none was heard): a client that went away
  is not streamed the rest of a log; one that comes back is served where it stopped.
- **Armed**: as ArduPilot, log requests are refused while armed ("Disarm for log download",
  once per arming) and a transfer in progress pauses until the vehicle is disarmed; an erase
  is refused (one handed to the worker before arming goes on, off the loop). The link's
  bandwidth and the loop's time belong to driving then.

Never stalling the 100 Hz loop: LOG_ENTRY and LOG_DATA leave through a token bucket of
``TX_PER_S`` messages a second on a network link (25 a control period at 100 Hz, 225 kB/s of
log), at most ``TX_BURST`` at once, and each poll stops at its deadline (the receive
budget's, and ``POLL_S`` at most). On a serial link (``link_rate``) the rate is
``SERIAL_SHARE`` of what its baud rate carries and the burst 50 ms of it: pyserial's write
blocks when the port's buffer is full, and the loop would wait on it. A LOG_DATA costs
~10 us to encode and ~10 us to send; bench/bench_log_download.py measures the throughput
and the tick period during a download (docs/mavlink.md gives the figures).
"""

from __future__ import annotations

import os
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable

from companion.logrotate import start_worker
from companion.mavlink.log_files import LogFile, LogFiles, delete
from companion.mavlink.rate_limit import RateLimit
from companion.mavlink.receive_budget import TokenBucket

DATA_LEN = 90  # LOG_DATA.data: bytes per message (MAVLink common.xml)
TX_PER_S, TX_BURST = 2500.0, 50.0  # LOG_ENTRY + LOG_DATA messages a second, and at most at once
SERIAL_SHARE = 0.3  # of a serial link's capacity, the rest left to telemetry and commands
FRAME_BYTES = 110  # a LOG_DATA frame: MAVLink 2 header 10, payload 97, checksum 2, and a bit
POLL_S = 0.002  # time spent sending per poll at most (s, perf_counter)
MAX_PENDING = 32  # LOG_REQUEST_DATA ranges queued at most
HEARTBEAT_WAIT_S = 3.0  # nothing sent while the requester's HEARTBEAT is older (ArduPilot's 3 s)
LOG_TYPES = frozenset({"LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE"})


def link_rate(conn) -> float:
    """LOG messages a second for a pymavlink connection: TX_PER_S, or on a serial port (the
    only kind with a ``baud``) SERIAL_SHARE of its capacity (10 bits a byte on the wire)."""
    try:
        baud = int(getattr(conn, "baud", 0) or 0)
    except (TypeError, ValueError):
        baud = 0
    return min(TX_PER_S, SERIAL_SHARE * baud / 10.0 / FRAME_BYTES) if baud > 0 else TX_PER_S


@dataclass
class _Range:
    ofs: int  # next byte to send
    end: int  # one past the last byte to send (clipped to the log's size)
    close: bool  # then LOG_DATA(end, count 0): the request reached beyond the end


class LogProtocol:
    """One vehicle's log service. ``handle(m)`` takes LOG_* messages (True if it did; LOG_ERASE
    only through ``erase()``, after the vehicle's control check), ``poll()`` sends within the
    budget."""

    def __init__(self, mav, files: LogFiles | None, *, send: Callable, statustext: Callable[[int, str], None],
                 armed: Callable[[], bool], first_id: Callable[[], int],
                 heard: Callable[[int], float | None] | None = None, rate: float | None = None,
                 clock: Callable[[], float] = time.monotonic, perf: Callable[[], float] = time.perf_counter) -> None:
        """``heard(sysid)``: clock time of that station's last HEARTBEAT, or None (no check if
        ``heard`` is None); ``rate``: messages a second (default TX_PER_S; ``link_rate``)."""
        self.mav, self.files, self.send, self.say = mav, files or LogFiles(None), send, statustext
        self.armed, self.first_id, self.heard, self.clock, self.perf = armed, first_id, heard, clock, perf
        self._src = 0  # system id of the station whose requests are served
        rate = TX_PER_S if rate is None else max(1.0, rate)
        self.tokens = TokenBucket(rate, min(TX_BURST, max(1.0, rate / 20.0)), clock())  # burst <= 50 ms
        self.listing: list[LogFile] | None = None
        self._entries: deque[int] = deque()  # ids whose LOG_ENTRY is still to send
        self._log: LogFile | None = None  # the log being served
        self._id = -1
        self._fd: int | None = None
        self._ranges: deque[_Range] = deque()
        self._erase: list[LogFile] = []  # being deleted by the worker (not listed meanwhile)
        self._erasing: Future | None = None  # its deletions: (deleted, why not for the others)
        self._pool: ThreadPoolExecutor | None = None  # the worker, when the log has no rotation:
        if self.files.directory is not None and self._rotation() is None:  # started here, not in a tick
            self._pool = start_worker("log-erase")
        self._warned_armed = False
        self._said = RateLimit(clock)  # the same STATUSTEXT at most once a second
        self.stats = {"entries": 0, "data": 0, "bytes": 0, "refused": 0, "dropped": 0, "erased": 0}

    # --- requests ----------------------------------------------------------------------------
    def handle(self, m) -> bool:
        t = m.get_type()
        if t not in LOG_TYPES or t == "LOG_ERASE":
            return False
        if t == "LOG_REQUEST_END":  # stopping is never refused
            self.end()
            self._entries.clear()
            return True
        if self.armed():
            self._refuse_armed()
            return True
        self._warned_armed = False
        self._src = m.get_srcSystem()
        if t == "LOG_REQUEST_LIST":
            self._list(int(m.start), int(m.end))
        else:
            self._request(int(m.id), int(m.ofs), int(m.count))
        return True

    def _refuse_armed(self) -> None:
        self.stats["refused"] += 1
        if not self._warned_armed:
            self._warned_armed = True
            self.say(3, "Disarm for log download")  # ArduPilot's words: clients know them

    def _scan(self) -> list[LogFile]:
        erasing = {f.path for f in self._erase}
        self.listing = [f for f in self.files.scan() if f.path not in erasing]
        return self.listing

    def _ids(self) -> str:
        n, first = len(self.listing or ()), self.first_id()
        return f"logs {first}..{first + n - 1}" if n else "no logs"

    def _list(self, start: int, end: int) -> None:
        logs = self._scan()
        first = self.first_id()
        self._entries.clear()
        if not logs:
            self._entries.append(-1)  # id 0, num_logs 0
            return
        lo, hi = max(start, first), min(end, first + len(logs) - 1)
        if lo > hi:
            self._say_once(6, f"log list {start}..{end}: no log there ({self._ids()})")
            return
        self._entries.extend(range(lo, hi + 1))

    def _request(self, log_id: int, ofs: int, count: int) -> None:
        logs = self.listing if self.listing is not None else self._scan()
        k = log_id - self.first_id()
        if not 0 <= k < len(logs):
            self._say_once(4, f"log {log_id}: no such log ({self._ids()})")
            return
        f = logs[k]
        if f != self._log or log_id != self._id:
            self.end()
            try:
                self._fd = f.open()
            except OSError as e:
                self._say_once(3, f"log {log_id}: cannot read {f.path.name}: {e.strerror or e}")
                self._id = log_id  # answered as the end of the log (ArduPilot: EOF on error)
                self._ranges.append(_Range(ofs, ofs, close=True))
                return
            self._log, self._id = f, log_id
        if ofs >= f.size or count == 0:
            r = _Range(ofs, ofs, close=True)  # nothing there: count 0 says so (ArduPilot)
        else:
            end = min(ofs + count, f.size)
            r = _Range(ofs, end, close=ofs + count > f.size and (end - ofs) % DATA_LEN == 0)
        if any(q.ofs == r.ofs and q.end == r.end for q in self._ranges):
            return  # already queued (a client retrying)
        if len(self._ranges) >= MAX_PENDING:
            self.stats["dropped"] += 1  # the client asks again for what it lacks
            return
        self._ranges.append(r)

    def end(self) -> None:
        """Stop serving (LOG_REQUEST_END, another log asked for, an erase, close)."""
        self._ranges.clear()
        self._log, self._id = None, -1
        if self._fd is not None:
            try:
                os.close(self._fd)
            except OSError:
                pass
            self._fd = None

    def erase(self) -> None:
        """LOG_ERASE from a station allowed to write: the finished logs, handed to the worker."""
        if self.armed():
            self._say_once(4, "log erase refused: disarm first")
            return
        if self._erasing is not None:
            return  # erasing already
        self.end()
        self._entries.clear()
        self._erase = self.files.erasable()
        self.listing = None
        if not self._erase:
            self.say(6, "log erase: no finished log to delete")
            return
        worker = self._rotation()
        if worker is None:
            if self._pool is None:  # closed, and asked again
                self._pool = start_worker("log-erase")
            worker = self._pool
        self._erasing = worker.submit(_delete_all, list(self._erase))

    def _rotation(self):
        """The log rotation's worker (companion/logrotate.py Rotation.submit), if the log rotates."""
        return getattr(self.files.current, "rotation", None)

    def _erase_done(self) -> None:
        """The worker's deletions are over: say so (each failure, then how many)."""
        try:
            erased, whys = self._erasing.result()
        except Exception as e:  # noqa: BLE001 - the worker's failure is said, never raised into the loop
            erased, whys = 0, [f"failed: {e}"]
        self._erase, self._erasing = [], None
        for why in whys:
            self._say_once(4, f"log erase: {why}")
        self.stats["erased"] += erased
        kept = f", {len(whys)} could not be deleted" if whys else ""
        self.say(6, f"log erase: {erased} log(s) deleted{kept}; the log being written is kept")

    def _say_once(self, severity: int, text: str) -> None:
        if self._said.due(text):
            self.say(severity, text)

    # --- sending -------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        """Something is waiting to be sent, or being deleted."""
        return bool(self._entries or self._ranges or self._erasing is not None)

    def poll(self, deadline: float | None = None) -> None:
        """Send what is due within the budget, until ``deadline`` (perf_counter) at the latest."""
        if self._erasing is not None and self._erasing.done():
            self._erase_done()
        if not self.busy or self.armed():
            return  # nothing to do, or paused while armed (ArduPilot's handle_log_send)
        stop = self.perf() + POLL_S
        if deadline is not None:
            stop = min(stop, deadline)
        if self.heard is not None:
            last = self.heard(self._src)
            if last is None or self.clock() - last > HEARTBEAT_WAIT_S:
                return
        tokens = self.tokens
        tokens.refill(self.clock())
        while tokens.tokens >= 1.0 and (self._entries or self._ranges) and self.perf() < stop:
            if self._send_entry(self._entries.popleft()) if self._entries else self._send_next():
                tokens.tokens -= 1.0

    def _send_entry(self, log_id: int) -> bool:
        """LOG_ENTRY of one listed log (-1: the "no logs" entry); False if it is not listed."""
        logs = self.listing or []
        first = self.first_id()
        if log_id < 0:
            msg = self.mav.log_entry_encode(0, 0, 0, 0, 0)
        elif 0 <= log_id - first < len(logs):
            f = logs[log_id - first]
            msg = self.mav.log_entry_encode(log_id, len(logs), first + len(logs) - 1, f.time_utc, f.size)
        else:
            return False
        self.send(msg)
        self.stats["entries"] += 1
        return True

    def _send_next(self) -> bool:
        """One LOG_DATA of the first queued range; False if none was sent (range finished)."""
        r = self._ranges[0]
        if r.ofs >= r.end:
            self._ranges.popleft()
            if r.close:
                self._send_data(self._id, r.end, b"")
                return True
            return False
        try:
            data = self._log.read(self._fd, r.ofs, min(DATA_LEN, r.end - r.ofs))
        except OSError as e:
            self._say_once(3, f"log {self._id}: read failed at {r.ofs}: {e.strerror or e}")
            data = b""
        self._send_data(self._id, r.ofs, data)
        if len(data) < min(DATA_LEN, r.end - r.ofs):  # the file ended early or failed: that was the end
            self._ranges.popleft()
        else:
            r.ofs += len(data)
        return True

    def _send_data(self, log_id: int, ofs: int, data: bytes) -> None:
        self.send(self.mav.log_data_encode(log_id, ofs, len(data), data.ljust(DATA_LEN, b"\0")))
        self.stats["data"] += 1
        self.stats["bytes"] += len(data)

    def close(self) -> None:
        self.end()
        if self._pool is not None:  # its deletions finish first (the rotation's: at the log's close)
            self._pool.shutdown(wait=True)
            self._pool = None


def _delete_all(files: list[LogFile]) -> tuple[int, list[str]]:
    """On the worker: delete each listed log that is still the file listed; how many, and
    why not for the others."""
    erased, whys = 0, []
    for f in files:
        why = delete(f)
        if why is None:
            erased += 1
        else:
            whys.append(why)
    return erased, whys
