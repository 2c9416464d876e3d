"""An emulated VESC: the fan's motor controller on the CAN bus, as companion/drivers/vesc_can.py
(VescFan) sees the real one (VESC firmware comm/comm_can.c and timeout.c, as cited there).

A CanNode (the protocol of sitl/devices/can_emu.py): ``on_frame(msg, t_s)`` takes what the
companion sent, ``poll(t_s)`` gives the frames the VESC transmits by then. The simulator closes
the loop through two calls: :meth:`VescNode.commanded_rpm` is the fan speed set-point for the
plant (which applies the fan's own lag, fan_tau_s), and :meth:`VescNode.set_measured_rpm` hands
back the plant's fan speed, which the STATUS frames then report.

What the firmware does and this does too:
- SET_RPM (int32 ERPM) addressed to its controller id or to 255 sets the speed loop's target
  and resets the command timeout; other packets are ignored here (counted);
- no SET_RPM for ``timeout_s`` (App "Timeout", default 1 s; 0 disables): the motor is released
  (Timeout Brake Current 0: the fan coasts, so the plant's fan decays with its own lag). Before
  the first command it is released too (the firmware's timer starts at boot);
- |ERPM| below ``min_erpm`` (s_pid_min_erpm): the speed loop releases the motor;
- STATUS_1 at ``status_rate_hz``, STATUS_4 and STATUS_5 at ``slow_rate_hz`` (the two "CAN
  Status Messages Rate" settings), whether or not it is commanded.
Faults for tests: ``fault = "silent"`` (transmits nothing, still obeys), ``"stall"`` (the rotor
is held: ERPM 0 at ``stall_current_a``, and the plant gets 0 rpm).
Current and duty are a plausible fan load, not a motor model: power rated_power_w x (rpm /
rated_rpm)^3, duty rpm / (rated_rpm / 0.9), motor current = input current / duty.
"""

from __future__ import annotations

import math

import can

from sitl.devices.can_emu import BusBridge, next_due

from companion.drivers.vesc_can import (BROADCAST_ID, SET_RPM, decode_set_rpm, encode_status_1, encode_status_4,
                                        encode_status_5, split_id)

FAULTS = (None, "silent", "stall")
_EPS_S = 1e-9  # polls on the period's multiples must not miss one to rounding


class VescNode:
    def __init__(self, controller_id: int, *, pole_pairs: int = 7, timeout_s: float = 1.0, min_erpm: float = 900.0,
                 status_rate_hz: float = 50.0, slow_rate_hz: float = 5.0, v_in_v: float = 14.8,
                 temp_c: float = 35.0, rated_rpm: float = 30000.0, rated_power_w: float = 120.0,
                 stall_current_a: float = 40.0) -> None:
        if not 0 <= controller_id < BROADCAST_ID:
            raise ValueError(f"controller_id {controller_id}: 0..254")
        if status_rate_hz <= 0.0 or slow_rate_hz < 0.0 or pole_pairs < 1:
            raise ValueError("status_rate_hz > 0, slow_rate_hz >= 0 (0: off), pole_pairs >= 1")
        self.controller_id, self.pole_pairs, self.timeout_s, self.min_erpm = controller_id, pole_pairs, timeout_s, min_erpm
        self.period_s = 1.0 / status_rate_hz
        self.slow_period_s = 1.0 / slow_rate_hz if slow_rate_hz > 0.0 else math.inf
        self.v_in_v, self.temp_c = v_in_v, temp_c
        self.rated_rpm, self.rated_power_w, self.stall_current_a = rated_rpm, rated_power_w, stall_current_a
        self.erpm_cmd = 0
        self.t_cmd = float("nan")  # when the last SET_RPM arrived
        self.measured_rpm = 0.0
        self.fault: str | None = None
        self.commands = 0  # SET_RPM frames taken
        self.ignored = 0  # other frames addressed to it
        self.timeouts = 0  # times the command timeout released the fan
        self._was_timed_out = False
        self._tach = 0.0  # tachometer counts (6 per electrical revolution)
        self._t_last = float("nan")
        self._next = self._next_slow = float("-inf")

    # --- CanNode -----------------------------------------------------------------------------
    def on_frame(self, msg: can.Message, t_s: float) -> None:
        if not msg.is_extended_id:
            return  # 11-bit frames are the track controllers'
        packet, cid = split_id(msg.arbitration_id)
        if cid not in (self.controller_id, BROADCAST_ID):
            return
        if packet == SET_RPM and len(msg.data) >= 4:
            self.erpm_cmd = decode_set_rpm(bytes(msg.data))
            self.t_cmd = t_s
            self.commands += 1
        else:
            self.ignored += 1

    def poll(self, t_s: float) -> list[can.Message]:
        self._update(t_s)
        out: list[can.Message] = []
        if t_s >= self._next - _EPS_S:
            self._next = next_due(self._next, self.period_s, t_s, _EPS_S)
            out.append(self._status_1())
        if t_s >= self._next_slow - _EPS_S:
            self._next_slow = next_due(self._next_slow, self.slow_period_s, t_s, _EPS_S)
            out += [encode_status_4(self.controller_id, self.temp_c, self.temp_c, self._power_w() / self.v_in_v),
                    encode_status_5(self.controller_id, self._tach_i32(), self.v_in_v)]
        if self.fault == "silent":
            return []
        for m in out:
            m.timestamp = t_s
        return out

    # --- the plant's side --------------------------------------------------------------------
    def timed_out(self, t_s: float) -> bool:
        return self.timeout_s > 0.0 and not t_s - self.t_cmd <= self.timeout_s  # True before any command

    def commanded_rpm(self, t_s: float) -> float:
        """The fan motor's target (mechanical rpm, >= 0): 0 while released (timed out, never
        commanded, below min_erpm) or stalled."""
        self._update(t_s)
        if self.fault == "stall" or self.timed_out(t_s) or abs(self.erpm_cmd) < self.min_erpm:
            return 0.0
        return abs(self.erpm_cmd) / self.pole_pairs

    def set_measured_rpm(self, rpm: float) -> None:
        """The plant's fan speed (mechanical rpm), reported from the next STATUS_1 on."""
        self.measured_rpm = abs(float(rpm))

    # --- inside ------------------------------------------------------------------------------
    def _update(self, t_s: float) -> None:
        out = self.timed_out(t_s)
        self.timeouts += out and not self._was_timed_out and self.commands > 0
        self._was_timed_out = out
        if not math.isnan(self._t_last) and t_s > self._t_last:
            self._tach += self._erpm_now() * 6.0 / 60.0 * (t_s - self._t_last)
        self._t_last = t_s

    def _erpm_now(self) -> float:
        if self.fault == "stall":
            return 0.0
        return math.copysign(self.measured_rpm * self.pole_pairs, self.erpm_cmd or 1)

    def _power_w(self) -> float:
        return self.rated_power_w * (self.measured_rpm / self.rated_rpm) ** 3 if self.fault != "stall" else 0.0

    def _tach_i32(self) -> int:
        return (int(self._tach) + 2**31) % 2**32 - 2**31  # the firmware's int32 wraps

    def _status_1(self) -> can.Message:
        if self.fault == "stall":
            return encode_status_1(self.controller_id, 0, self.stall_current_a, 0.02)
        duty = min(1.0, self.measured_rpm / (self.rated_rpm / 0.9))
        current = self._power_w() / self.v_in_v / duty if duty > 0.02 else 0.0
        erpm = round(self._erpm_now())
        return encode_status_1(self.controller_id, erpm, current, math.copysign(duty, erpm or 1))


def serve(bus: can.BusABC, nodes: list, t_s: float) -> None:
    """One exchange between a python-can bus (``virtual`` in tests) and emulated CanNodes:
    can_emu.BusBridge's, once."""
    BusBridge(bus, nodes).service(t_s)
