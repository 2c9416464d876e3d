"""The drivable reference's tables built outside the control tick, a piece at a time.

``DrivableReference`` (companion/drivable.py) tabulates the heading a skid-steered robot
holds on a circle, one table per (speed, turn rate): 180 fixed-point solutions of the
sideslip, ~85 ms a table on this machine (0.46 ms an entry), and a crab angle per straight
(~4 ms). Built all at MISSION_START, 20 circles of different radii froze the 100 Hz loop
for 6.3 s (a false ground-station-lost failsafe) and 500 never answered. Here a mission's
tables are queued in the order the plan reaches them and built one entry at a time in the
scheduler's idle time (companion/scheduler.py gives ``work`` a deadline each period), so
MISSION_START only queues them and answers at once.

A circle reached before its table is ready is still driven on a consistent reference: the
nearest ready table of the same speed and turn direction scaled by the turn rate (the
sideslip angle grows about linearly with it), or, with none, the path's own tangent (the
paper's reference: the controller corrects the sideslip as a tracking error). That table
is moved to the front of the queue; once built, the next call of the reference uses it.

The entries are computed exactly as ``DrivableReference._build`` does (a test compares
them): the same function of the parameters, bit for bit, whether built here or at once.
The circles' tables are queued from the upload on (``circle_twists``: their speed and turn
rate do not depend on where the robot starts), so they are mostly ready at MISSION_START.

Why in the idle time rather than a worker thread or numpy (measured, bench/bench_link_flood.py):
an entry costs 0.5 ms of CPU (1.4 ms at most), so 20% of a 100 Hz period (PREP_SHARE in
companion/scheduler.py) builds a table in ~0.5 s, 1-2 tables a second on a loaded machine, far ahead of circles that last 10 s
and more each; MISSION_START of 500 distinct circles answered in 15-32 ms over MAVLink. A
thread would share the interpreter (the GIL) with the loop and take it at its own moments;
numpy would mean rewriting the nested Newton solutions of companion/skid.py and model.py,
no longer bit for bit the scalar code every run's metrics come from. A crab angle (one
call, 4-5 ms) takes a period's idle time of its own, and so does a table's last step, its
solution at the heading's own rate (companion/turn_table.py, 1.5-2.7 ms idle, 6.7 ms loaded).
"""

from __future__ import annotations

import math
import time
from collections import deque

from common.angles import wrap_pi
from companion import drivable
from companion.turn_table import turn_table

KIND_ENTRY, KIND_CRAB, KIND_SOLVE = "entry", "crab", "solve"
MIN_ENTRY_S = 0.001  # time left that one table entry is attempted in whatever its mean cost


class NotReadyTable(list):
    """A stand-in table while the real one is queued (never cached as the real one)."""
    not_ready = True


def table_key(v: float, w: float) -> tuple[float, float]:
    return (round(v, 9), round(w, 9))


class _TableJob:
    __slots__ = ("key", "v", "w", "raw")

    def __init__(self, key, v: float, w: float) -> None:
        self.key, self.v, self.w, self.raw = key, v, w, []


class TableBuilder:
    """Queued tables of one DrivableReference (attached as its ``pending``)."""

    def __init__(self, drivable, *, perf=time.perf_counter) -> None:
        self.d = drivable
        self.perf = perf
        self._jobs: deque = deque()  # _TableJob or ("crab", course, v)
        self._queued: set = set()
        self._ready: dict[tuple[float, float], list[float]] = {}
        self._fallbacks: dict[tuple[float, float], NotReadyTable] = {}
        self.cost = {KIND_ENTRY: 1e-3, KIND_CRAB: 5e-3, KIND_SOLVE: 5e-3}  # a unit's mean cost (s)
        self.stats = {"entries": 0, "tables": 0, "crabs": 0, "fallback_calls": 0}

    # --- the queue ------------------------------------------------------------------------------
    def enqueue(self, trajectory) -> None:
        """Queue what the pieces of a ReferenceTrajectory need, in the order they come,
        instead of what was queued (a table begun is kept if still needed)."""
        old = self._restart()
        if getattr(self.d, "path_heading", False):
            return  # the path's own heading: no table, no crab
        for piece in trajectory.pieces:
            seg = piece.seg
            if hasattr(seg, "radius_m"):
                self._add_table(seg.speed_mps, piece.turn * seg.speed_mps / seg.radius_m, old=old)
            elif hasattr(seg, "length_m"):
                ck = ("crab", round(piece.heading, 9), round(seg.speed_mps, 9))
                if ck not in self._queued and (ck[1], ck[2]) not in self.d._crabs:
                    self._queued.add(ck)
                    self._jobs.append((KIND_CRAB, piece.heading, seg.speed_mps, ck))

    def enqueue_twists(self, twists) -> None:
        """Queue the tables of (speed, turn rate) pairs (a mission's circles, at upload),
        instead of what was queued."""
        old = self._restart()
        if not getattr(self.d, "path_heading", False):
            for v, w in twists:
                self._add_table(v, w, old=old)

    def _restart(self) -> dict:
        old = {j.key: j for j in self._jobs if isinstance(j, _TableJob)}
        self._jobs.clear()
        self._queued.clear()
        return old

    def _add_table(self, v: float, w: float, front: bool = False, old: dict | None = None) -> None:
        key = table_key(v, w)
        if key in self.d._tables or key in self._ready:
            return
        if key in self._queued:
            if front:  # move it (its entries so far are kept)
                job = next(j for j in self._jobs if isinstance(j, _TableJob) and j.key == key)
                self._jobs.remove(job)
                self._jobs.appendleft(job)
            return
        self._queued.add(key)
        job = (old or {}).get(key) or _TableJob(key, v, w)
        self._jobs.appendleft(job) if front else self._jobs.append(job)

    @property
    def busy(self) -> bool:
        return bool(self._jobs)

    # --- what DrivableReference._table_for asks --------------------------------------------------
    def take(self, key) -> list[float] | None:
        """The table of key if built here (handed over once: the reference caches it)."""
        return self._ready.pop(key, None)

    def fallback(self, key, v: float, w: float) -> NotReadyTable:
        """The stand-in for a table not built yet; that table goes to the front of the queue."""
        self.stats["fallback_calls"] += 1
        tab = self._fallbacks.get(key)
        if tab is None:
            self._add_table(v, w, front=True)
            tab = self._fallbacks[key] = self._nearest_scaled(key)
        return tab

    def _nearest_scaled(self, key) -> NotReadyTable:
        n = self.d.N_TABLE
        best, ratio = None, 0.0
        for (v2, w2), tab in self.d._tables.items():
            if v2 == key[0] and w2 * key[1] > 0.0:
                r = key[1] / w2
                if 0.5 <= r <= 2.0 and (best is None or abs(math.log(r)) < abs(math.log(ratio))):
                    best, ratio = tab, r
        if best is None:
            return NotReadyTable([0.0] * (n + 1))
        return NotReadyTable([ratio * x for x in best])

    # --- the work ----------------------------------------------------------------------------------
    def work(self, deadline: float, slice_s: float = 0.002, room_end: float | None = None,
             max_unit_s: float = 0.007) -> int:
        """Build units (a table entry, a crab angle) while the next one is expected to end
        before ``deadline`` (perf_counter time), for at most about slice_s; the units done.
        A crab angle (one call of 4-5 ms) runs alone, in a period whose idle time it fits
        (``room_end``: the end of this period's idle time, given on its first call), table
        entries go on meanwhile; one costing more than max_unit_s is left to the tick that
        reaches its straight (DrivableReference computes it then, once)."""
        perf = self.perf
        t_end = min(deadline, perf() + slice_s)
        done = 0
        while self._jobs:
            t0 = perf()
            if done and t0 >= t_end:
                break
            job = self._jobs[0]
            if isinstance(job, _TableJob) and len(job.raw) == self.d.N_TABLE:
                # its entries done: the table's solve at the heading's rate (companion/
                # turn_table.py, 2-7 ms) runs alone, as a crab angle does, where it fits: in
                # this period's idle time, or with none given before the deadline
                end = room_end if room_end is not None else deadline
                if not done and t0 + self.cost[KIND_SOLVE] <= end:
                    self._timed(job, KIND_SOLVE)
                    return 1
                job = self._next_entry_job()
                if job is None:
                    break
            elif not isinstance(job, _TableJob):
                if self.cost[KIND_CRAB] > max_unit_s:
                    self._queued.discard(self._jobs.popleft()[3])
                    continue
                if not done and room_end is not None and t0 + self.cost[KIND_CRAB] <= room_end:
                    self._timed(job, KIND_CRAB)
                    return 1  # this period's idle time is used
                job = self._next_entry_job()
                if job is None:
                    break
            if t0 + self.cost[KIND_ENTRY] > deadline and (done or t0 + MIN_ENTRY_S > deadline):
                break  # (else one entry all the same, whatever its mean cost: progress)
            self._timed(job, KIND_ENTRY)
            done += 1
        return done

    def _next_entry_job(self):
        """The first queued table with an entry still to compute, or None."""
        return next((j for j in self._jobs if isinstance(j, _TableJob) and len(j.raw) < self.d.N_TABLE), None)

    def _timed(self, job, kind: str) -> None:
        """One unit; its cost is the thread's CPU time (another process taking the CPU
        meanwhile is not the unit's cost), averaged, not a maximum."""
        t0 = time.thread_time()
        self._unit(job)
        self.cost[kind] += 0.2 * (time.thread_time() - t0 - self.cost[kind])

    def _unit(self, job) -> None:
        d = self.d
        if not isinstance(job, _TableJob):
            _, course, v, ck = self._jobs.popleft()
            self._queued.discard(ck)
            d._crab(course, v)  # computes and caches it
            self.stats["crabs"] += 1
            return
        n = d.N_TABLE
        k = len(job.raw)
        if k == 0 and (d._params_key, job.key) in drivable._TABLES:  # built by another core
            self._jobs.remove(job)
            self._queued.discard(job.key)
            d._table_for(job.v, job.w)
            return
        if k < n:
            c = 2.0 * math.pi * k / n
            job.raw.append(wrap_pi(d.model.heading_for_course(c, job.v, job.w) - c))
            self.stats["entries"] += 1
            return
        self._jobs.remove(job)
        self._queued.discard(job.key)
        self._ready[job.key] = turn_table(job.raw, d.SMOOTH_DEG, job.v, job.w)
        self._fallbacks.clear()  # a nearer table may now exist
        d._table_for(job.v, job.w)  # hands it over (take) into the reference's own caches
        self.stats["tables"] += 1


def builder_of(drivable) -> TableBuilder:
    """The TableBuilder of a DrivableReference, attached on first use."""
    b = getattr(drivable, "pending", None)
    if b is None:
        b = drivable.pending = TableBuilder(drivable)
    return b


def circle_twists(items, p, home_item: bool) -> list[tuple[float, float]]:
    """(speed, turn rate) of each circle of a mission, as mission/items.py build_plan drives
    them from its first item (its speed changes applied in order): their tables can be
    built from the upload on, before MISSION_START."""
    from mission.items import DO_CHANGE_SPEED, NAV_LOITER_TIME, NAV_LOITER_TURNS
    speed, out = p.mis_speed_mps, []
    for it in items[1 if home_item else 0:]:
        if it.command in (NAV_LOITER_TURNS, NAV_LOITER_TIME):
            r = abs(it.param3)
            out.append((speed, (-1.0 if it.param3 > 0.0 else 1.0) * speed / r))
        elif it.command == DO_CHANGE_SPEED and not math.isnan(it.param2) and it.param2 > 0.0:
            speed = it.param2
    return out
