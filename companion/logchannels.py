"""The companion's log channels, declared once: what each MCAP topic holds, and the writer
that fills them from the control core's TickRecord and the vehicle's events.

Topics (fields in units as named; log_time is hardware time plus the log's epoch):
- /estimate, /reference, /errors, /commands, /pressure: numeric series at log_rate_hz
  (/reference and /errors only while the tracks follow a reference), and the estimated pose
  (foxglove FrameTransform/PoseInFrame, child ``base_link_estimate``);
- /mode: mode, armed, mission item and failsafe, on every change;
- /mavlink/commands: each command received and its result; /mavlink/mission: each mission
  stored;
- /events (foxglove.Log): every STATUSTEXT, mode change and failsafe.

Bounded: the per-message channels (/mode, /mavlink/commands, /mavlink/mission, /events) are
rate-limited, a token bucket per kind of record on the wall clock (``RateLimit``: log_msg_rate_hz
with bursts of log_msg_burst; a stored mission at a tenth of it), so a flood of commands cannot
fill the disk; what is dropped is counted and logged ("log dropped N ..."), at the next record
let through or within a second. A write that fails (OSError: the disk is full) stops the log,
not the robot: the log is abandoned, every later call is a no-op, and ``on_stop(text)`` (the
vehicle's STATUSTEXT) says so once. The abandoned file is no longer the log being written
(ground stations may erase it, pruning may delete it) and ends as it was offered while being
written (``end_abandoned``).
``sitl run`` writes these same channels through this same writer, beside the world's own
(/truth, /tracking: sitl/world.py), so ``sitl review`` reads a run and a flight alike.
"""

from __future__ import annotations

import functools
import math
import os
import time
from pathlib import Path
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from companion.core import TickRecord
from companion.mavlink.log_files import CLOSING_TAIL, PROFILE  # PROFILE: what the listing and pruning look for
from companion.mcaplog import McapLog
from companion.params import Params

EST_FIELDS = ("x_m", "y_m", "psi_rad", "v_mps", "psi_dot_rps", "vy_mps", "health", "pos_sigma_m",
              "psi_sigma_rad")
REF_FIELDS = ("x_m", "y_m", "psi_rad", "v_mps", "psi_dot_rps")
ERR_FIELDS = ("ex_m", "ey_m", "epsi_rad", "ky", "kpsi", "kp")  # ros2msg field names are lower case
CMD_FIELDS = ("omega1_cmd_rps", "omega2_cmd_rps", "force1_n", "force2_n", "saturated", "fan_cmd_rpm")
PRESSURE_FIELDS = ("dp_pa", "setpoint_pa", "dp_min_pa", "margin_pa")
SERIES = {"/estimate": EST_FIELDS, "/reference": REF_FIELDS, "/errors": ERR_FIELDS,
          "/commands": CMD_FIELDS, "/pressure": PRESSURE_FIELDS}

MODE_SCHEMA = {"type": "object", "title": "wallclimb.Mode", "properties": {
    "t_s": {"type": "number"}, "mode": {"type": "string"}, "armed": {"type": "boolean"},
    "mission_current": {"type": "integer"}, "mission_state": {"type": "integer"},
    "failsafe": {"type": "boolean"}, "reason": {"type": "string"}}}
COMMAND_SCHEMA = {"type": "object", "title": "wallclimb.MavlinkCommand", "properties": {
    "t_s": {"type": "number"}, "command": {"type": "integer"}, "name": {"type": "string"},
    "params": {"type": "array", "items": {"type": ["number", "null"]}},
    "source": {"type": "array", "items": {"type": "integer"}},
    "result": {"type": "integer"}, "result_name": {"type": "string"}, "reason": {"type": "string"}}}
MISSION_SCHEMA = {"type": "object", "title": "wallclimb.MissionStored", "properties": {
    "t_s": {"type": "number"}, "count": {"type": "integer"},
    "items": {"type": "array", "items": {"type": "object"}}}}
JSON_CHANNELS = {"/mode": MODE_SCHEMA, "/mavlink/commands": COMMAND_SCHEMA,
                 "/mavlink/mission": MISSION_SCHEMA}

LEVELS = ("debug", "info", "warning", "error")


def severity_level(severity: int) -> str:
    """The log level of a MAV_SEVERITY (0 EMERGENCY .. 7 DEBUG)."""
    return "error" if severity <= mavlink.MAV_SEVERITY_ERROR else \
        "warning" if severity == mavlink.MAV_SEVERITY_WARNING else "info"


def result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else str(result)


def command_name(cmd: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(cmd)
    return entry.name if entry is not None else f"MAV_CMD {cmd}"


def _finite_or_none(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def declare(log: McapLog) -> McapLog:
    """The companion's channels on an open log."""
    for topic, fields in SERIES.items():
        log.channel(topic, fields)
    for topic, schema in JSON_CHANNELS.items():
        log.json_channel(topic, schema)
    return log


#: log_msg_rate_hz / log_msg_burst when the log was not opened with the parameters (open_log)
DEFAULT_MSG_RATE_HZ, DEFAULT_MSG_BURST = 10.0, 50


def open_log(path: Path, now_s: float, params: Params, extra: dict | None = None, *,
             rotate: bool = True, epoch_ns: int | None = None) -> McapLog:
    """The companion's MCAP log aboard: log_time = hardware time + the UTC time of hardware
    time 0 (``now_s`` is the hardware time now; ``epoch_ns``, when given, is that time: every
    file a rotation opens takes the first file's, so one run keeps one time base even if the
    wall clock was stepped meanwhile, e.g. by NTP after boot), fsync every 2 s. A file already
    at ``path`` is never truncated: FileExistsError (companion/cli.py names logs so that none
    is taken)."""
    if epoch_ns is None:
        epoch_ns = time.time_ns() - round(now_s * 1e9)
    log = McapLog(path, profile=PROFILE, epoch_ns=epoch_ns, fsync_period_s=2.0,
                  sigterm=False, overwrite=False)
    st = os.stat(path, follow_symlinks=False)  # the file just created (never an existing one)
    log.file_id = (st.st_dev, st.st_ino)  # end_abandoned touches this file and no other
    log.metadata("companion_clock", {"time_base": "hardware (Hardware.now, monotonic)",
                                     "epoch_ns": str(epoch_ns),
                                     "epoch_is": "UTC wall clock when hardware time was 0"})
    log.metadata("params", {k: str(v) for k, v in params.as_dict().items()})
    if extra:
        log.metadata("companion", {k: str(v) for k, v in extra.items()})
    log.msg_limits = (params.log_msg_rate_hz, params.log_msg_burst)  # read by CompanionLog
    if rotate:  # a new file once this one is full, the directory bounded (companion/logrotate.py)
        from companion.logrotate import MB, Rotation
        log.rotation = Rotation(path, lambda p, t: open_log(p, t, params, extra, rotate=False, epoch_ns=epoch_ns),
                                int(params.log_file_max_mb * MB), int(params.log_dir_max_mb * MB))
        log.rotation.live = log
        log.rotation.prune(path)
    return declare(log)


def end_abandoned(log: McapLog) -> None:
    """An abandoned log file (the disk was full) cut back to the bytes it had flushed whole and
    ended in the log protocol's closing tail: the finished MCAP file (no summary) that ground
    stations were offered while it was written (companion/mavlink/log_files.py), now offered
    as it is. Only the file open_log made (``file_id``); best effort: if the disk takes no
    tail, it ends at its last whole record (companion/mcap_recover.py reads it). What is cut
    is the chunk being written when the write failed (under flush_period_s of log time)."""
    want, n = getattr(log, "file_id", None), log.flushed_bytes
    if want is None:
        return
    try:
        fd = os.open(log.path, os.O_WRONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return
    try:
        st = os.fstat(fd)
        if (st.st_dev, st.st_ino) == want and st.st_size >= n:
            os.ftruncate(fd, n)
            if os.pwrite(fd, CLOSING_TAIL, n) != len(CLOSING_TAIL):
                os.ftruncate(fd, n)  # a torn tail: end at the last whole record
    except OSError:
        pass
    finally:
        os.close(fd)


class RateLimit:
    """Token buckets, one per key: ``allow(key)`` takes a token (rate per second, up to
    ``burst`` saved) or counts the record as dropped. ``take_dropped(key)`` -> (count, since)
    of the records dropped since the last call, once the key may write again (or a second
    after the first drop, ``due``)."""

    def __init__(self, rate_hz: float, burst: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.rate, self.burst, self.clock = float(rate_hz), float(burst), clock
        self._b: dict[tuple, list[float]] = {}  # key -> [tokens, time of the last refill]
        self.dropped: dict[tuple, list[float]] = {}  # key -> [count, time of the first]
        self.total_dropped = 0

    def allow(self, key: tuple, rate_scale: float = 1.0) -> bool:
        now = self.clock()
        b = self._b.get(key)
        if b is None:
            b = self._b[key] = [self.burst, now]
        b[0] = min(self.burst, b[0] + (now - b[1]) * self.rate * rate_scale)
        b[1] = now
        if b[0] >= 1.0:
            b[0] -= 1.0
            return True
        d = self.dropped.setdefault(key, [0, now])
        d[0] += 1
        self.total_dropped += 1
        return False

    def due(self) -> list[tuple]:
        """Keys whose drops are a second old (the flood may have stopped: report them)."""
        now = self.clock()
        return [k for k, (n, t0) in self.dropped.items() if n and now - t0 >= 1.0]

    def take_dropped(self, key: tuple) -> tuple[int, float]:
        n, t0 = self.dropped.pop(key, (0, 0.0))
        return int(n), self.clock() - t0


def _guarded(fn):
    """A CompanionLog call that stops the log, not the caller, when the disk refuses a write."""
    @functools.wraps(fn)
    def call(self, *a, **kw):
        if self.stopped is not None:
            return None
        try:
            return fn(self, *a, **kw)
        except OSError as e:
            self._stop(e)
            return None
    return call


class CompanionLog:
    """Writes the companion's channels: one control period every ``every`` ticks, and the
    vehicle's mode changes, commands, missions and events as they happen, rate-limited
    (``limit``: RateLimit). ``stopped``: None, or why the log stopped (a write failed);
    ``on_stop(text)`` is called once then (the vehicle's STATUSTEXT)."""

    def __init__(self, log: McapLog, ctrl_rate_hz: float, log_rate_hz: float, *,
                 clock: Callable[[], float] = time.monotonic,
                 on_stop: Callable[[str], None] | None = None) -> None:
        self.mcap = log
        self.set_rate(ctrl_rate_hz, log_rate_hz)
        self._n = 0
        self.logged = False
        self._mode_key = None
        rate, burst = getattr(log, "msg_limits", (DEFAULT_MSG_RATE_HZ, DEFAULT_MSG_BURST))
        self.limit = RateLimit(rate, burst, clock)
        self.stopped: str | None = None
        self._on_stop = on_stop

    @property
    def on_stop(self) -> Callable[[str], None] | None:
        return self._on_stop

    @on_stop.setter
    def on_stop(self, fn: Callable[[str], None] | None) -> None:
        """Set once the vehicle can speak; a log that stopped before is reported then."""
        self._on_stop = fn
        if self.stopped is not None:
            self._say_stopped()

    def _stop(self, e: OSError) -> None:
        self.stopped = f"log stopped: {e.strerror or e}"[:50]  # a STATUSTEXT holds 50 characters
        whole = self.mcap.finished  # closed whole (its rotation's next file would not open): kept
        self.mcap.abandon()  # finished: LOG_ERASE and pruning no longer keep it as being written
        if not whole:
            end_abandoned(self.mcap)
        self._say_stopped()

    def _say_stopped(self) -> None:
        if self._on_stop is None:
            return
        try:
            self._on_stop(self.stopped)
        except Exception:  # noqa: BLE001 - telling the ground station must not stop the caller either
            pass

    def _allow(self, t: float, key: tuple, rate_scale: float = 1.0) -> bool:
        """A per-message record on ``key``: report what was dropped on it first, if anything."""
        if not self.limit.allow(key, rate_scale):
            return False
        self._report(t, key)
        return True

    def _report(self, t: float, key: tuple) -> None:
        n, span = self.limit.take_dropped(key)
        if n:
            self.mcap.event(t, f"log dropped {n} {'/'.join(map(str, key))} records in {span:.1f} s "
                               "(rate limit log_msg_rate_hz)", "warning", "log")

    def set_rate(self, ctrl_rate_hz: float, log_rate_hz: float) -> None:
        self.every = max(1, int(round(ctrl_rate_hz / log_rate_hz)))

    def due(self) -> bool:
        """Count a control period; True on the ones that are logged (the first, then every
        ``every``-th). ``logged`` keeps the answer, for a caller logging beside it."""
        self.logged = self._n % self.every == 0
        self._n = (self._n + 1) % self.every
        return self.logged

    def _rotate(self, t: float) -> None:
        """Go on in a new file; the old one is closed and the directory pruned off the tick
        (companion/logrotate.py hand_over)."""
        rot, old = self.mcap.rotation, self.mcap
        new = rot.next_path()
        old.event(t, f"log continues in {new.name}", "info", "log")
        try:
            self.mcap = rot.opener(new, t)
        except OSError:
            old.close()  # finished as it is; the log stops (_guarded)
            raise
        self.mcap.rotation = rot
        rot.hand_over(old, self.mcap)
        self.mcap.event(t, f"log rotated from {old.path.name}", "info", "log")
        rot.path = new

    def _rotation_reports(self, t: float, rot) -> None:
        """What the rotation's worker did (files deleted, a close that failed)."""
        while rot.reports:
            level, text = rot.reports.popleft()
            self.mcap.event(t, text, level, "log")

    @_guarded
    def tick(self, r: TickRecord) -> None:
        rot = getattr(self.mcap, "rotation", None)
        if rot is not None:
            if rot.reports:
                self._rotation_reports(r.t_s, rot)
            if rot.due(self.mcap):
                self._rotate(r.t_s)
        lg, t, est, cmd = self.mcap, r.t_s, r.estimate, r.command
        if self.limit.dropped:
            for key in self.limit.due():
                self._report(t, key)
        lg.write("/estimate", t, (est.x_m, est.y_m, est.psi_rad, est.v_mps, est.psi_dot_rps,
                                  est.vy_mps, float(est.health), est.pos_sigma_m, est.psi_sigma_rad))
        lg.write_pose(t, est.x_m, est.y_m, est.psi_rad, child="base_link_estimate")
        if r.reference is not None:
            ref = r.reference
            lg.write("/reference", t, (ref.x_m, ref.y_m, ref.psi_rad, ref.v_mps, ref.psi_dot_rps))
        if r.errors is not None:
            lg.write("/errors", t, (r.errors.ex_m, r.errors.ey_m, r.errors.epsi_rad, *r.errors.gains))
        lg.write("/commands", t, (cmd.omega1_rps, cmd.omega2_rps, cmd.force1_n, cmd.force2_n,
                                  float(cmd.saturated), r.fan_rpm))
        lg.write("/pressure", t, (r.dp_pa, r.fan.setpoint_pa, r.dp_min_pa, r.dp_pa - r.dp_min_pa))

    @_guarded
    def mode(self, t: float, mode: str, armed: bool, current: int, state: int, failsafe: bool,
             reason: str) -> None:
        """A /mode record if anything in it changed since the last one."""
        key = (mode, armed, current, state, failsafe)
        if key == self._mode_key:
            return
        self._mode_key = key  # kept even when dropped: mode_item follows the vehicle
        if not self._allow(t, ("/mode",)):
            return
        self.mcap.write_json("/mode", t, {"t_s": t, "mode": mode, "armed": armed,
                                          "mission_current": current, "mission_state": state,
                                          "failsafe": failsafe, "reason": reason})

    @property
    def mode_item(self) -> int | None:
        """The mission item of the last /mode record."""
        return None if self._mode_key is None else self._mode_key[2]

    @_guarded
    def command(self, t: float, cmd: int, params, source: tuple[int, int], result: int,
                why: str | None) -> None:
        if not self._allow(t, ("/mavlink/commands",)):
            return
        name, rname = command_name(cmd), result_name(result)
        self.mcap.write_json("/mavlink/commands", t, {
            "t_s": t, "command": cmd, "name": name, "params": [_finite_or_none(v) for v in params],
            "source": list(source), "result": result, "result_name": rname, "reason": why or ""})
        self.mcap.event(t, f"command {name}: {rname}" + (f" ({why})" if why else ""),
                        "info" if result == 0 else "warning", "mavlink")

    @_guarded
    def mission(self, t: float, items) -> None:
        if not self._allow(t, ("/mavlink/mission",), 0.1):
            return
        self.mcap.write_json("/mavlink/mission", t, {"t_s": t, "count": len(items), "items": [
            {"seq": it.seq, "frame": it.frame, "command": it.command,
             "params": [None if math.isnan(v) else v for v in (it.param1, it.param2, it.param3, it.param4)],
             "x": it.x, "y": it.y} for it in items]})

    @_guarded
    def event(self, t: float, text: str, severity: str, source: str = "companion") -> None:
        level = severity if severity in LEVELS else "info"
        if self._allow(t, ("/events", source, level)):
            self.mcap.event(t, text, level, source)

    @_guarded
    def close(self, t: float) -> None:
        rot = getattr(self.mcap, "rotation", None)
        if rot is not None:  # the previous files closed, the directory pruned, and said so
            rot.wait()
            self._rotation_reports(t, rot)
        for key in list(self.limit.dropped):
            self._report(t, key)
        if self.limit.total_dropped:
            self.mcap.metadata("log_dropped", {"records": self.limit.total_dropped})
        self.mcap.event(t, "companion closed", "info", "companion")
        self.mcap.close()
