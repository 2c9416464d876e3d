"""The track motors: two ODrive axes on CAN (CANSimple, companion/drivers/odrive_frames.py).

Why ODrive: a widely used BLDC motor controller with encoder inputs, a closed velocity loop
on the board, and an open, documented CAN protocol (CANSimple) that python-can speaks as it
is; the paper's robot drives each track's sprocket at a commanded speed, which is what an
ODrive axis in velocity control does. One axis per track: one ODrive with two axes (two node
ids) or two single-axis ODrives (Pro, S1, Micro). Firmware 0.6.x is implemented, 0.5.x
(v3.6) accepted (``firmware="0.5"``; the frames used here are the same, the error bits differ).

:class:`ODriveTracks` is the companion's TrackDriver and the SensorDriver of the sprocket
speeds (EncoderMeasurement):
  - set_speeds(omega1_rps, omega2_rps): sprocket rad/s (left, right) -> Set_Input_Vel in motor
    turns/s = sign * omega * gear_ratio / 2 pi, clamped to +-motor_vel_limit_tps (counted).
  - stop(): velocity 0 in closed loop, an axis not in closed loop re-armed into it. Never IDLE:
    an idle axis lets its track turn freely, and on a wall free tracks let the robot roll down.
    Nothing here ever requests IDLE.
  - measurements(timeout_s): the encoder estimates (sent by the ODrive every 10 ms by default)
    converted back to sprocket rad/s; one record once both axes have reported since the last,
    stamped at the later frame's reception on the host clock. NaN, infinite, or faster than
    absurd_factor * motor_vel_limit_tps: counted and dropped.
Start-up (``start()``, or the first set_speeds): Clear_Errors, Set_Controller_Mode (velocity
control, ``input_mode`` passthrough or vel_ramp, the ramp rate being the ODrive's own config),
Set_Input_Vel 0, Set_Axis_State CLOSED_LOOP_CONTROL. ``closed_loop`` says which axes' heartbeats
show closed loop; ``start(wait_s)`` can wait for both.
Monitoring, from the heartbeats (every 100 ms by default): ``fault`` describes every axis that
reports an axis error, is not in closed loop (after startup_timeout_s, or at once once it had
been), or whose heartbeat has been silent beyond heartbeat_timeout_s. While there is a fault,
set_speeds commands 0 to both axes (a healthy track driving on while the other is lost would
turn the robot), re-arms the faulted axes (Clear_Errors, 0, CLOSED_LOOP_CONTROL) at most every
rearm_interval_s so that a track brakes again rather than rolls, and raises OSError:
RobotHardware counts it, reports FAILED health and its failsafe acts.
ODrive's own watchdog (axis.config.enable_watchdog) is fed by every frame to the axis; whether
to enable it is the robot builder's choice, a trade-off while the companion is down: an
expired watchdog IDLEs the axis, its track free (on a wall the robot rolls down unless the
gearbox does not back-drive or a brake holds it); none keeps the last set-point, so a
companion that dies while driving leaves the robot driving. The companion re-arms both axes
at velocity 0 as soon as it starts again (companion/robot_devices.py).
The CAN port is shared (the fan's VESC is on it): close() leaves it open for its opener.
"""

from __future__ import annotations

import math
import select
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

from companion.drivers import odrive_frames as F
from companion.drivers.can_bus import CanPort
from common.messages import EncoderMeasurement

TWO_PI = 2.0 * math.pi


@dataclass
class ODriveStats:
    frames: int = 0  # frames from our nodes taken off the port
    records: int = 0  # EncoderMeasurements produced
    bad_frames: int = 0  # wrong length, or a remote frame where data was due
    absurd: int = 0  # NaN / infinite / beyond the motor's limit: dropped
    clamped: int = 0  # set-points beyond motor_vel_limit_tps, sent clamped
    faults: int = 0  # set_speeds calls refused (OSError) because of a fault
    rearms: int = 0  # re-arm sequences sent to a faulted axis
    sends: int = 0  # frames sent
    last_rx_s: float = float("nan")  # host time of the last good frame


class _Axis:
    def __init__(self, name: str, node: int, sign: int) -> None:
        self.name, self.node, self.sign = name, node, sign
        self.armed_s: float | None = None  # host time the arming sequence was first sent
        self.hb_s: float | None = None  # host time of the last heartbeat
        self.error = 0
        self.state = 0
        self.was_closed = False  # has reached closed loop (from then on, leaving it is a fault at once)
        self.last_rearm_s = -math.inf
        self.vel: float | None = None  # motor turns/s, fresh since the last record
        self.vel_t = 0.0


class ODriveTracks:
    """ODriveTracks(port, left_node, right_node, *, clock, gear_ratio, sign_left, sign_right, ...).

    gear_ratio: motor turns per sprocket turn. sign_left/right: +1 or -1, the motor turning
    positive for the track moving forward (the two motors face each other: one is -1).
    motor_vel_limit_tps: set-points are clamped to it (motor turns/s; keep it at or below the
    ODrive's vel_limit); readings beyond absurd_factor times it are dropped.
    heartbeat_timeout_s: a heartbeat older than this is a fault (3.5 default periods).
    startup_timeout_s: how long after the first arming an axis may take to report closed loop.
    rearm_interval_s: least time between re-arming attempts of a faulted axis (0: never).
    pair_window_s: the two axes' encoder frames further apart than this make no record.
    ``clock`` must be the port's: frames are stamped by CanPort.pump on its clock.
    """

    #: set_speeds reads the port itself only if measurements() has not within this (s): the
    #: companion reads then writes every tick, and a read costs the most on SLCAN (python-can
    #: reads the serial port a byte at a time, and waits out its 1 ms timeout at the end)
    SET_PUMP_AGE_S = 0.02

    def __init__(self, port: CanPort, left_node: int, right_node: int, *,
                 clock: Callable[[], float] = time.monotonic, gear_ratio: float = 20.0,
                 sign_left: int = 1, sign_right: int = -1, motor_vel_limit_tps: float = 50.0,
                 absurd_factor: float = 1.5, heartbeat_timeout_s: float = 0.35,
                 startup_timeout_s: float = 2.0, rearm_interval_s: float = 1.0, pair_window_s: float = 0.05,
                 input_mode: str = "passthrough", firmware: str = "0.6") -> None:
        F.arbitration_id(left_node, 0), F.arbitration_id(right_node, 0)  # ValueError beyond 0..63
        if left_node == right_node:
            raise ValueError(f"left_node = right_node = {left_node}: each track needs its own axis")
        for name, s in (("sign_left", sign_left), ("sign_right", sign_right)):
            if s not in (1, -1):
                raise ValueError(f"{name}={s!r}: +1 or -1")
        for name, v in (("gear_ratio", gear_ratio), ("motor_vel_limit_tps", motor_vel_limit_tps),
                        ("heartbeat_timeout_s", heartbeat_timeout_s), ("startup_timeout_s", startup_timeout_s)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}={v!r}: a positive number")
        if not absurd_factor >= 1.0 or not rearm_interval_s >= 0.0 or not pair_window_s > 0.0:
            raise ValueError(f"absurd_factor={absurd_factor!r} (>= 1), rearm_interval_s={rearm_interval_s!r} "
                             f"(>= 0, 0 = never), pair_window_s={pair_window_s!r} (> 0)")
        if input_mode not in F.INPUT_MODES:
            raise ValueError(f"input_mode={input_mode!r}: one of {sorted(F.INPUT_MODES)}")
        self.port, self.clock = port, clock
        self.firmware = F.check_firmware(firmware)
        self.gear_ratio, self.motor_vel_limit_tps = float(gear_ratio), float(motor_vel_limit_tps)
        self.absurd_tps = absurd_factor * self.motor_vel_limit_tps
        self.heartbeat_timeout_s, self.startup_timeout_s = heartbeat_timeout_s, startup_timeout_s
        self.rearm_interval_s, self.pair_window_s = rearm_interval_s, pair_window_s
        self.input_mode = F.INPUT_MODES[input_mode]
        self.axes = (_Axis("left", left_node, sign_left), _Axis("right", right_node, sign_right))
        self._by_node = {a.node: a for a in self.axes}
        self.stats = ODriveStats()
        self._records: deque = deque(maxlen=256)
        self._processed_s = -math.inf
        nodes = frozenset(self._by_node)
        self._inbox = port.subscribe(lambda m: not m.is_extended_id and (m.arbitration_id >> F.CMD_ID_BITS) in nodes)

    # --- scaling -----------------------------------------------------------------------------
    def to_motor_tps(self, axis: _Axis, omega_rps: float) -> float:
        return axis.sign * omega_rps * self.gear_ratio / TWO_PI

    def to_sprocket_rps(self, axis: _Axis, vel_tps: float) -> float:
        return axis.sign * vel_tps * TWO_PI / self.gear_ratio

    # --- start-up ----------------------------------------------------------------------------
    def start(self, wait_s: float = 0.0) -> dict[str, bool]:
        """Send the arming sequence to both axes; with wait_s > 0, read heartbeats until both
        show closed loop or wait_s has passed. Returns closed_loop."""
        for a in self.axes:
            self._arm(a)
        deadline = self.clock() + wait_s
        for _ in range(math.ceil(max(0.0, wait_s) / 0.01)):  # bounded in steps too: an injected clock may stand still
            if all(self.closed_loop.values()) or self.clock() >= deadline:
                break
            self._wait(min(0.01, max(0.0, deadline - self.clock())))
            self._process()
        return self.closed_loop

    @property
    def started(self) -> bool:
        return all(a.armed_s is not None for a in self.axes)

    @property
    def closed_loop(self) -> dict[str, bool]:
        """Per track: its last heartbeat shows CLOSED_LOOP_CONTROL and no axis error."""
        return {a.name: a.hb_s is not None and a.state == F.AXIS_STATE_CLOSED_LOOP_CONTROL and not a.error
                for a in self.axes}

    def _arm(self, a: _Axis) -> None:
        for msg in (F.clear_errors(a.node, self.firmware),
                    F.set_controller_mode(a.node, F.CONTROL_MODE_VELOCITY, self.input_mode),
                    F.set_input_vel(a.node, 0.0),  # closed loop must not start on a stale set-point
                    F.set_axis_state(a.node, F.AXIS_STATE_CLOSED_LOOP_CONTROL)):
            self._send(msg)
        if a.armed_s is None:  # the start-up grace is counted from the first arming only
            a.armed_s = self.clock()

    # --- TrackDriver -------------------------------------------------------------------------
    def set_speeds(self, omega1_rps: float, omega2_rps: float) -> None:
        if not (math.isfinite(omega1_rps) and math.isfinite(omega2_rps)):
            raise ValueError(f"set_speeds({omega1_rps!r}, {omega2_rps!r}): sprocket speeds must be finite rad/s")
        if not self.started:
            self.start()
        self._process(max_age_s=self.SET_PUMP_AGE_S)
        now = self.clock()
        bad = [(a, why) for a in self.axes if (why := self._axis_fault(a, now))]
        if bad:
            self.stats.faults += 1
            self._stop_all()
            for a, _ in bad:
                if self.rearm_interval_s > 0.0 and now - a.last_rearm_s >= self.rearm_interval_s:
                    a.last_rearm_s = now
                    self.stats.rearms += 1
                    self._arm(a)
            raise OSError("ODrive tracks: " + "; ".join(why for _, why in bad))
        for a, omega in zip(self.axes, (omega1_rps, omega2_rps)):
            v = self.to_motor_tps(a, omega)
            if abs(v) > self.motor_vel_limit_tps:
                self.stats.clamped += 1
                v = math.copysign(self.motor_vel_limit_tps, v)
            self._send(F.set_input_vel(a.node, v))

    def stop(self) -> None:
        """Velocity 0 on both axes, in closed loop: an axis whose last heartbeat does not show
        closed loop without error (IDLE after its watchdog expired or an error, or not heard
        from yet) is re-armed (Clear_Errors, velocity 0, CLOSED_LOOP_CONTROL), so that its track
        brakes rather than turns freely. Never IDLE (see the module's docstring)."""
        try:
            self._process()  # the latest heartbeats
        except OSError:
            pass  # the port is gone: the sends below say so
        closed = self.closed_loop
        for a in self.axes:
            if closed[a.name]:
                self._send(F.set_input_vel(a.node, 0.0))
            else:
                self._arm(a)

    def _stop_all(self) -> None:
        for a in self.axes:
            self._send(F.set_input_vel(a.node, 0.0))

    def _send(self, msg) -> None:
        self.port.send(msg)  # OSError when the adapter is gone
        self.stats.sends += 1

    # --- monitoring --------------------------------------------------------------------------
    @property
    def fault(self) -> str | None:
        """What is wrong with the axes now (after reading what is waiting, unless measurements()
        or set_speeds read it within SET_PUMP_AGE_S: each read costs most on SLCAN), None when
        nothing."""
        try:
            self._process(max_age_s=self.SET_PUMP_AGE_S)
        except OSError as e:
            return f"CAN: {e}"
        now = self.clock()
        whys = [why for a in self.axes if (why := self._axis_fault(a, now))]
        return "; ".join(whys) or None

    def _axis_fault(self, a: _Axis, now: float) -> str:
        if a.armed_s is None:
            return ""
        who = f"{a.name} (node {a.node})"
        if a.hb_s is None:
            if now - a.armed_s > self.startup_timeout_s:
                return f"{who}: no heartbeat {now - a.armed_s:.2f} s after start-up"
            return ""
        if now - a.hb_s > self.heartbeat_timeout_s:
            return f"{who}: heartbeat silent for {now - a.hb_s:.2f} s"
        if a.error:
            return f"{who}: axis error {F.error_names(a.error, self.firmware)}"
        if a.state != F.AXIS_STATE_CLOSED_LOOP_CONTROL and (a.was_closed or now - a.armed_s > self.startup_timeout_s):
            return f"{who}: axis state {a.state}, not closed loop ({F.AXIS_STATE_CLOSED_LOOP_CONTROL})"
        return ""

    # --- SensorDriver ------------------------------------------------------------------------
    def fileno(self) -> int:
        return self.port.fileno()

    def measurements(self, timeout_s: float = 0.0) -> list[EncoderMeasurement]:
        self._process()
        deadline = self.clock() + timeout_s
        for _ in range(math.ceil(max(0.0, timeout_s) / 0.005)):
            if self._records or self.clock() >= deadline:
                break
            self._wait(min(0.005, max(0.0, deadline - self.clock())))
            self._process()
        out = list(self._records)
        self._records.clear()
        return out

    def close(self) -> None:
        """Nothing to release: the port is shared and its opener closes it."""

    def _wait(self, dt_s: float) -> None:
        if self.port.buffered():  # frames read ahead past a pump's cap: no wait for the descriptor
            return
        fd = self.port.fileno()
        if fd >= 0:
            select.select([fd], [], [], dt_s)
        else:
            time.sleep(dt_s)

    def _process(self, max_age_s: float = 0.0) -> None:
        """Everything waiting on the port -> axis state and records; with max_age_s, only if
        the port was not read as recently as that."""
        now = self.clock()
        if max_age_s > 0.0 and now - self._processed_s < max_age_s:
            return
        self._processed_s = now
        self.port.pump()
        inbox, st = self._inbox, self.stats
        while inbox:
            msg = inbox.popleft()
            st.frames += 1
            node, cmd = F.split_id(msg.arbitration_id)
            a = self._by_node[node]
            if cmd == F.CMD_HEARTBEAT:
                self._on_heartbeat(a, msg)
            elif cmd == F.CMD_GET_ENCODER_ESTIMATES:
                self._on_encoder(a, msg)
            # our own commands echoed by a loop-back adapter, and other cyclic messages: not ours

    def _on_heartbeat(self, a: _Axis, msg) -> None:
        try:
            if msg.is_remote_frame:
                raise ValueError("remote frame")
            hb = F.decode_heartbeat(msg.data)
        except ValueError:
            self.stats.bad_frames += 1
            return
        a.hb_s = self.stats.last_rx_s = msg.timestamp
        a.error, a.state = hb.axis_error, hb.axis_state
        if a.state == F.AXIS_STATE_CLOSED_LOOP_CONTROL:
            a.was_closed = True

    def _on_encoder(self, a: _Axis, msg) -> None:
        if msg.is_remote_frame:  # a request on the bus (ours or another host's), not an answer
            return
        try:
            pos, vel = F.decode_f32x2(msg.data)
        except ValueError:
            self.stats.bad_frames += 1
            return
        if not (math.isfinite(pos) and math.isfinite(vel)) or abs(vel) > self.absurd_tps:
            self.stats.absurd += 1
            return
        self.stats.last_rx_s = msg.timestamp
        a.vel, a.vel_t = vel, msg.timestamp
        left, right = self.axes
        other = right if a is left else left
        if other.vel is not None and a.vel_t - other.vel_t > self.pair_window_s:
            other.vel = None  # the other axis went quiet: never pair a new speed with a stale one
        if left.vel is not None and right.vel is not None:
            self._records.append(EncoderMeasurement(max(left.vel_t, right.vel_t),
                                                    self.to_sprocket_rps(left, left.vel),
                                                    self.to_sprocket_rps(right, right.vel)))
            self.stats.records += 1
            left.vel = right.vel = None
