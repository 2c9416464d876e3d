"""An emulated ODrive axis on the emulated CAN bus (sitl/devices/can_emu.py node protocol),
speaking CANSimple as companion/drivers/odrive_frames.py describes it.

Per axis (one node id): the axis state (IDLE at power-up, CLOSED_LOOP_CONTROL on request
unless an axis error is set), the controller mode and the velocity set-point, the axis
error. It answers Set_Axis_State, Set_Controller_Mode, Set_Input_Vel, Clear_Errors, Estop and
remote requests for Heartbeat and Get_Encoder_Estimates, and transmits Heartbeat and
Get_Encoder_Estimates cyclically at ODrive's documented default rates, 100 ms and 10 ms
(``heartbeat_rate_ms``, ``encoder_rate_ms``; ODrive's docs/can-protocol.rst). ODrive's
``encoder_period_s = 0`` sends one Get_Encoder_Estimates per ``measure()`` instead, at the next
poll: what ``sitl devices`` uses, so each sample of the simulator's encoder model (enc_rate_hz,
50 Hz) reaches the driver once, when it is taken (a 10 ms timer repeated each 50 Hz sample: the
companion fused every sample twice, the repeat 10 ms stale: along-track estimate error 4.87 mm
rms against 4.76 mm on the model's own records, lateral and heading unchanged). ODrive's
watchdog (off by default, as on the ODrive) idles the axis with WATCHDOG_TIMER_EXPIRED once no
frame has reached it for ``watchdog_timeout_s``.

The plant's side: ``omega_cmd_rps`` is the sprocket speed set-point (rad/s) the axis drives,
None while it applies no torque (not in closed-loop velocity control: IDLE, errored): the
track is then free, which the plant does not model, so the emulator should treat None as the
fault it is. ``measure(omega_rps)`` takes the sprocket speed to report (the simulator's
EncoderMeasurement, where its noise is modelled, or the truth); the position estimate is
its integral. Tests: ``inject_fault(bits)`` sets an axis error (the axis disarms, as ODrive
does), ``silent = True`` makes the node neither answer nor transmit.
"""

from __future__ import annotations

import math
from collections import deque

import can

from companion.drivers import odrive_frames as F
from common.messages import EncoderMeasurement
from sitl.devices.can_emu import next_due

TWO_PI = 2.0 * math.pi


class ODriveAxisEmu:
    def __init__(self, node_id: int, *, gear_ratio: float = 20.0, sign: int = 1, firmware: str = "0.6",
                 heartbeat_period_s: float = 0.100, encoder_period_s: float = 0.010,
                 vel_limit_tps: float = 50.0, watchdog_timeout_s: float = 0.0) -> None:
        F.arbitration_id(node_id, 0)
        self.node_id = node_id
        self.gear_ratio, self.sign = gear_ratio, sign
        self.firmware = F.check_firmware(firmware)
        self.heartbeat_period_s, self.encoder_period_s = heartbeat_period_s, encoder_period_s
        self.vel_limit_tps, self.watchdog_timeout_s = vel_limit_tps, watchdog_timeout_s
        self.axis_state = F.AXIS_STATE_IDLE
        self.axis_error = 0
        self.control_mode, self.input_mode = 3, F.INPUT_MODE_PASSTHROUGH  # ODrive's defaults: position, passthrough
        self.input_vel_tps = 0.0
        self.vel_tps = 0.0  # the motor speed to report
        self.pos_turns = 0.0
        self.silent = False
        self.requested_states: list[int] = []  # every Set_Axis_State received
        self.log: deque = deque(maxlen=4096)  # (t_s, cmd_id, data) of every frame received
        self.bad_frames = 0
        self._t_last: float | None = None
        self._t_rx = -math.inf
        self._next_hb = self._next_enc = None
        self._measured = False  # a measure() not yet sent (encoder_period_s = 0)
        self._replies: list[can.Message] = []

    # --- the plant's side --------------------------------------------------------------------
    @property
    def omega_cmd_rps(self) -> float | None:
        if self.axis_state != F.AXIS_STATE_CLOSED_LOOP_CONTROL or self.control_mode != F.CONTROL_MODE_VELOCITY:
            return None
        v = max(-self.vel_limit_tps, min(self.vel_limit_tps, self.input_vel_tps))
        return self.sign * v * TWO_PI / self.gear_ratio

    def measure(self, omega_rps: float) -> None:
        """The sprocket speed (rad/s) this axis reports from now on."""
        self.vel_tps = self.sign * omega_rps * self.gear_ratio / TWO_PI
        self._measured = True

    def inject_fault(self, axis_error: int) -> None:
        self.axis_error |= axis_error
        self.axis_state = F.AXIS_STATE_IDLE

    # --- CanNode -----------------------------------------------------------------------------
    def on_frame(self, msg: can.Message, t_s: float) -> None:
        if msg.is_extended_id or self.silent:
            return
        node, cmd = F.split_id(msg.arbitration_id)
        if node != self.node_id:
            return
        self._t_rx = t_s  # every frame to the axis feeds ODrive's watchdog (can_simple.cpp)
        data = bytes(msg.data)
        self.log.append((t_s, cmd, data))
        if msg.is_remote_frame:
            if cmd == F.CMD_HEARTBEAT:
                self._replies.append(self._heartbeat())
            elif cmd == F.CMD_GET_ENCODER_ESTIMATES:
                self._replies.append(F.encoder_estimates(self.node_id, self.pos_turns, self.vel_tps))
            return
        try:
            self._command(cmd, data)
        except ValueError:
            self.bad_frames += 1

    def _command(self, cmd: int, data: bytes) -> None:
        if cmd == F.CMD_SET_AXIS_STATE:
            req = F.decode_u32(data)
            self.requested_states.append(req)
            if req == F.AXIS_STATE_IDLE:
                self.axis_state = F.AXIS_STATE_IDLE
            elif req == F.AXIS_STATE_CLOSED_LOOP_CONTROL and not self.axis_error:
                self.axis_state = req  # an axis with an error refuses to arm
        elif cmd == F.CMD_SET_CONTROLLER_MODE:
            self.control_mode, self.input_mode = F.decode_u32x2(data)
        elif cmd == F.CMD_SET_INPUT_VEL:
            vel, _torque_ff = F.decode_f32x2(data)
            self.input_vel_tps = vel
        elif cmd == F.CMD_CLEAR_ERRORS:
            self.axis_error = 0
        elif cmd == F.CMD_ESTOP:
            self.inject_fault(F.ESTOP_ERROR[self.firmware])

    def poll(self, t_s: float) -> list[can.Message]:
        if self._t_last is not None:
            self.pos_turns += self.vel_tps * max(0.0, t_s - self._t_last)
        self._t_last = t_s
        if self.silent:
            self._replies.clear()
            return []
        if (self.watchdog_timeout_s > 0.0 and self.axis_state == F.AXIS_STATE_CLOSED_LOOP_CONTROL
                and t_s - self._t_rx > self.watchdog_timeout_s):
            self.inject_fault(F.WATCHDOG_ERROR[self.firmware])
        out, self._replies = self._replies, []
        if self._next_hb is None:
            self._next_hb, self._next_enc = t_s, t_s
        if t_s >= self._next_hb:
            out.append(self._heartbeat())
            self._next_hb = next_due(self._next_hb, self.heartbeat_period_s, t_s)
        if self.encoder_period_s <= 0.0:
            if self._measured:
                out.append(F.encoder_estimates(self.node_id, self.pos_turns, self.vel_tps))
                self._measured = False
        elif t_s >= self._next_enc:
            out.append(F.encoder_estimates(self.node_id, self.pos_turns, self.vel_tps))
            self._next_enc = next_due(self._next_enc, self.encoder_period_s, t_s)
        return out

    def _heartbeat(self) -> can.Message:
        return F.heartbeat(self.node_id, F.Heartbeat(self.axis_error, self.axis_state))


def track_axes(left_node: int = 0, right_node: int = 1, *, gear_ratio: float = 20.0,
               sign_left: int = 1, sign_right: int = -1, **kw) -> tuple[ODriveAxisEmu, ODriveAxisEmu]:
    """The two track axes, wired as companion/drivers/odrive_can.ODriveTracks expects them."""
    return (ODriveAxisEmu(left_node, gear_ratio=gear_ratio, sign=sign_left, **kw),
            ODriveAxisEmu(right_node, gear_ratio=gear_ratio, sign=sign_right, **kw))


def feed(left: ODriveAxisEmu, right: ODriveAxisEmu, rec: EncoderMeasurement) -> None:
    """The simulator's encoder record -> what the two axes report."""
    left.measure(rec.omega1_rps)
    right.measure(rec.omega2_rps)
