"""The companion's side of the SITL hardware boundary: a Hardware (companion/hardware.py) that
talks to a separate simulator process (sitl/sitl_process.py) over MAVLink on UDP, in lockstep.

    companion --hardware companion.hw_hil:make_hardware      (SITL at WALLCLIMB_SITL, default
                                                             127.0.0.1:14560)

The link (the simulator's docstring has the reasoning for each message):
    companion -> SITL  HEARTBEAT                  hello (and goodbye: system_status POWEROFF)
                       HIL_ACTUATOR_CONTROLS      time_usec = the observation answered,
                                                  controls[0..2] = omega1, omega2 (rad/s), fan
                                                  (rpm), controls[3] = the step to advance (s)
    SITL -> companion  HIL_SENSOR id 0            IMU (accel, gyro; heading as a unit field
                                                  vector in xmag/ymag) or gauge (diff_pressure)
                       VISION_POSITION_ESTIMATE   UWB tag position (covariance[0] = sigma^2)
                       VISION_SPEED_ESTIMATE      UWB velocity (same usec), when the tag gives it
                       WHEEL_DISTANCE             sprocket speeds (distance[0..1], rad/s)
                       HIL_SENSOR id 1            true chamber pressure (for truth mode, metrics)
                       ODOMETRY                   the true pose and body twist; ends a step
Each record keeps its own sample time (time_usec); the ODOMETRY time is the hardware time.

The estimator (estimator/ekf.py) runs here, aboard, on the sensor records as it would on a
robot; ``estimator = "truth"`` gives the controllers the simulator's truth instead.

Losing the simulator: ``step`` resends its commands every ``resend_s`` and waits up to
``lost_after_s`` of wall time for the next observation. Past that the hardware is LOST: time
still advances by each step (so the companion's loop, its failsafe timers and its GCS link keep
running), each step waits at most ``lost_wait_s`` for the simulator to come back, and the
estimate's health is FAILED, which the companion's estimator failsafe turns into HOLD after
fs_persist_s. This module never imports sitl/.
"""

from __future__ import annotations

import math
import os
import select
import socket
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.hardware import HardwareSample, ideal_estimate  # noqa: E402
from common.messages import (EncoderMeasurement, Health, ImuMeasurement, PressureMeasurement,  # noqa: E402
                                StateEstimate, TrackCommand, TrueState, UwbMeasurement)
from companion.params import Params  # noqa: E402
# imported before the handshake: a cold import (~0.5 s) after the first observation made
# the simulator give up waiting for the answer
from estimator.ekf import Estimator  # noqa: E402

DEFAULT_SITL = "127.0.0.1:14560"
SYSID_COMPANION, SYSID_SITL = 1, 200
HIL_IMU_FIELDS = 0x1FF  # accel, gyro, mag
HIL_DIFF_PRESSURE = 1 << 10
NAN21 = [float("nan")] * 21


def default_spin_s() -> float:
    """How long a lockstep wait busy-polls its socket before it sleeps in select().

    Waking from select() on a datagram costs ~100 us on this class of machine, twice a tick,
    where the work of a tick is ~500 us: with a 0.5 ms spin the EKF-mode lockstep ran 22x real
    time against 14x without (paper_circle, 2 cores, python -m sitl.lockstep_check). Each side
    only spins while the other works, so it needs a second CPU: with one (by affinity, or by
    a container's CPU quota, which sched_yield does not give back) the spin would hold the
    CPU the other process needs, and it is off.
    """
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    quota = _cgroup_cpus()
    if quota is not None:
        n = min(n, quota)  # a container's CPU quota: affinity still lists every core
    return 0.0005 if n >= 2 else 0.0


def _cgroup_cpus() -> float | None:
    """CPUs the cgroup quota allows (v2 cpu.max, or v1 cfs quota/period), None if unlimited."""
    for path, parse in (("/sys/fs/cgroup/cpu.max", lambda t: t.split()),
                        ("/sys/fs/cgroup/cpu/cpu.cfs_quota_us", None)):
        try:
            with open(path) as f:
                text = f.read().strip()
            if parse:
                quota, period = parse(text)[:2]
            else:
                quota = text
                with open("/sys/fs/cgroup/cpu/cpu.cfs_period_us") as f:
                    period = f.read().strip()
            if quota in ("max", "-1"):
                return None
            return float(quota) / float(period)
        except (OSError, ValueError):
            continue
    return None


def us(t_s: float) -> int:
    return int(round(t_s * 1e6))


def decode_record(m) -> object | None:
    """A sensor record (common.messages) from one HIL message, or None."""
    name = m.get_type()
    if name == "HIL_SENSOR" and m.id == 0:
        t = m.time_usec / 1e6
        if m.fields_updated & HIL_DIFF_PRESSURE:
            return PressureMeasurement(t, m.diff_pressure * 100.0)
        return ImuMeasurement(t, math.atan2(-m.ymag, m.xmag), m.zgyro, m.xacc, m.yacc, m.zacc)
    if name == "VISION_POSITION_ESTIMATE":
        c0 = m.covariance[0]
        return UwbMeasurement(m.usec / 1e6, m.x, m.y, sigma_m=math.sqrt(c0) if c0 == c0 else float("nan"))
    if name == "WHEEL_DISTANCE":
        return EncoderMeasurement(m.time_usec / 1e6, m.distance[0], m.distance[1])
    return None


class HilHardware:
    """Hardware over MAVLink to sitl/sitl_process.py. ``HilHardware(params, addr)``.

    After each step: ``truth`` (the simulator's TrueState), ``records`` (the sensor records of the
    observation), ``gauge_pa`` (the last pressure record, NaN before the first), ``lost``.
    """

    lockstep = True

    def __init__(self, p: Params, addr: str | tuple[str, int] = DEFAULT_SITL, *, x_m: float = 1.0,
                 y_m: float = 1.0, psi_rad: float = math.pi / 2, connect_timeout_s: float = 10.0,
                 resend_s: float = 0.05, lost_after_s: float = 1.0, lost_wait_s: float = 0.005,
                 spin_s: float | None = None) -> None:
        if isinstance(addr, str):
            host, _, port = addr.rpartition(":")
            addr = (host or "127.0.0.1", int(port))
        self.p, self.addr = p, addr
        self.resend_s, self.lost_after_s, self.lost_wait_s = resend_s, lost_after_s, lost_wait_s
        self.spin_s = default_spin_s() if spin_s is None else spin_s  # busy-wait before select (0: off)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=SYSID_COMPANION, srcComponent=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.cmd = (0.0, 0.0, 0.0)
        self.truth: TrueState | None = None
        self.read_truth: TrueState | None = None
        self.records: list = []
        self._pending: list = []
        self._step_vel: dict[int, tuple[float, float]] = {}
        self.gauge_pa = float("nan")
        self.lost = False
        self.events: list[tuple[float, str]] = []  # STATUSTEXT from the simulator (plant events)
        self.steps = 0
        self._t = 0.0
        self.use_ekf = p.estimator == "ekf"
        self.vy_is_measured = p.estimator == "oracle"  # only the oracle carries the real sideslip
        self._events_told = 0
        self._fresh = False
        self._est: StateEstimate | None = None
        self._rx_wall = time.monotonic()  # last datagram from the simulator (wall clock)
        self._hello()
        deadline = time.monotonic() + connect_timeout_s
        while self.truth is None:  # bounded by connect_timeout_s
            if time.monotonic() >= deadline:
                self.sock.close()
                raise TimeoutError(f"no simulator at {addr[0]}:{addr[1]} within {connect_timeout_s:.0f} s")
            if not self._receive(min(0.2, deadline - time.monotonic())):
                self._hello()
        t0 = self.truth
        if self.use_ekf:
            self.estimator = Estimator(p, initial=(t0.x_m, t0.y_m, t0.psi_rad), t_s=t0.t_s)

    # --- link -------------------------------------------------------------------------------
    def _send(self, msg) -> None:
        try:
            self.sock.sendto(msg.pack(self.mav), self.addr)
        except OSError:
            pass  # nobody listening (the simulator is gone): the lost logic handles it

    def _hello(self, status: int = mavlink.MAV_STATE_ACTIVE) -> None:
        self._send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                     mavlink.MAV_AUTOPILOT_INVALID, 0, 0, status, 3))

    def _receive(self, timeout_s: float) -> bool:
        """Read datagrams until an observation completes or timeout_s passes."""
        now = time.monotonic()
        deadline = now + timeout_s
        spin_end = now + min(self.spin_s, timeout_s)
        for _ in range(100000):  # bounded in count as well as in time
            try:
                data = self.sock.recv(65536)
                self._rx_wall = time.monotonic()
            except BlockingIOError:
                now = time.monotonic()
                if now < spin_end:
                    os.sched_yield()  # busy-wait briefly, but hand the CPU to anyone runnable
                    continue
                left = deadline - now
                if left <= 0 or not select.select([self.sock], [], [], left)[0]:
                    return False
                continue
            except OSError:  # ICMP port unreachable on loopback: the simulator is gone
                if time.monotonic() >= deadline:
                    return False
                time.sleep(min(0.01, max(0.0, deadline - time.monotonic())))
                continue
            for m in self.rx.parse_buffer(data) or ():
                if self._take(m):
                    return True
        return False

    def _take(self, m) -> bool:
        name = m.get_type()
        if name == "ODOMETRY":
            t = m.time_usec / 1e6
            if self.truth is not None and t <= self.truth.t_s and not self.lost:
                self._pending.clear()  # a repeat of an observation already taken
                return False
            w, z = m.q[0], m.q[3]
            dp = self._pending_dp
            self.truth = TrueState(t, m.x, m.y, 2.0 * math.atan2(z, w), m.vx, m.vy, m.yawspeed, dp)
            recs = self._pending
            for r in recs:
                if isinstance(r, UwbMeasurement):
                    v = self._step_vel.get(us(r.t_s))
                    if v:
                        r.vx_mps, r.vy_mps = v
            self.records, self._pending, self._step_vel = recs, [], {}
            self._t = t
            self._fresh = True
            self.lost = False
            self.steps += 1
            return True
        if name == "HIL_SENSOR" and m.id == 1:
            self._pending_dp = m.diff_pressure * 100.0
            return False
        if name == "STATUSTEXT":
            self.events.append((self._t, m.text))
            return False
        if name == "VISION_SPEED_ESTIMATE":
            self._step_vel[m.usec] = (m.x, m.y)
            return False
        rec = decode_record(m)
        if rec is not None:
            self._pending.append(rec)
        return False

    _pending_dp = float("nan")

    def new_events(self) -> list[tuple[str, float]]:
        """The simulator's plant events (STATUSTEXT 'plant event: NAME') since last asked."""
        new = self.events[self._events_told:]
        self._events_told = len(self.events)
        return [(text.split(":", 1)[1].strip(), t) for t, text in new if text.startswith("plant event:")]

    # --- Hardware -------------------------------------------------------------------------------
    def now(self) -> float:
        return self._t

    def _update(self) -> None:
        if not self._fresh:
            return
        self._fresh = False
        tr = self.truth
        if self.use_ekf:
            for rec in self.records:
                self.estimator.update(rec)
                if isinstance(rec, PressureMeasurement):
                    self.gauge_pa = rec.dp_pa
            self.estimator.predict(tr.t_s)
            self._est = self.estimator.estimate()
        else:
            for rec in self.records:
                if isinstance(rec, PressureMeasurement):
                    self.gauge_pa = rec.dp_pa
            self._est = ideal_estimate(tr, self.p.estimator)

    def read(self) -> HardwareSample:
        self._update()
        est = self._est
        tr = self.read_truth = self.truth  # the simulator's truth at this sample (step moves .truth on)
        if self.use_ekf:
            dp = self.gauge_pa if math.isfinite(self.gauge_pa) else tr.dp_pa
        else:
            dp = tr.dp_pa
        if self.lost:
            est = StateEstimate(self._t, est.x_m, est.y_m, est.psi_rad, 0.0, 0.0, Health.FAILED,
                                est.pos_sigma_m, est.psi_sigma_rad)
        return HardwareSample(self._t, est, dp)

    def write(self, track: TrackCommand, fan_rpm: float) -> None:
        self.cmd = (track.omega1_rps, track.omega2_rps, fan_rpm)

    def _actuators(self, dt_s: float) -> None:
        c = self.cmd
        controls = [c[0], c[1], c[2], dt_s] + [0.0] * 12
        self._send(mavlink.MAVLink_hil_actuator_controls_message(us(self.truth.t_s), controls,
                                                                 mavlink.MAV_MODE_FLAG_HIL_ENABLED, 0))

    def step(self, dt_s: float) -> None:
        """Send the held commands, wait for the observation dt_s later (or go LOST)."""
        t_before = self._t
        self._actuators(dt_s)
        if self.lost:
            if not self._receive(self.lost_wait_s):
                self._t = t_before + dt_s
            return
        deadline = time.monotonic() + self.lost_after_s
        while True:  # bounded by lost_after_s
            left = deadline - time.monotonic()
            if left <= 0:
                break
            if self._receive(min(self.resend_s, left)):
                return
            self._actuators(dt_s)  # a datagram lost, or the simulator slow: ask again
        self.lost = True
        self._t = t_before + dt_s

    def keepalive(self) -> None:
        """A HEARTBEAT while the companion holds simulated time still (companion/app.py): the
        simulator counts it as not silent, and resends its observation. No datagram for
        lost_after_s: LOST, as in step() (health FAILED: the estimator failsafe then needs
        time to persist, so the companion lets it run and the lost steps advance it)."""
        self._hello()
        self._receive(0.0)  # take (and drop) the resent observation
        if not self.lost and time.monotonic() - self._rx_wall > self.lost_after_s:
            # our own stall can look like its silence: give this heartbeat its answer first
            self._receive(self.resend_s)
            if time.monotonic() - self._rx_wall > self.lost_after_s:
                self.lost = True

    def close(self) -> None:
        """Tell the simulator we are done (it then closes its log and exits)."""
        if self.sock.fileno() >= 0:
            for _ in range(3):
                self._hello(mavlink.MAV_STATE_POWEROFF)
            self.sock.close()


def make_hardware(params: Params, **kw) -> HilHardware:
    """``companion --hardware companion.hw_hil:make_hardware``: the simulator at $WALLCLIMB_SITL."""
    return HilHardware(params, os.environ.get("WALLCLIMB_SITL", DEFAULT_SITL), **kw)
