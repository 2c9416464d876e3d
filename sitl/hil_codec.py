"""The simulator's side of the HIL wire codec (companion/hw_hil.py decodes), and the same codec
applied in-process so that sitl/runner.py feeds its estimator exactly what a companion behind
sitl/sitl_process.py decodes.

What the wire does to a record: times become whole microseconds, MAVLink float fields become
float32 (UWB x, y and sigma^2, the IMU's accelerations, gyro and heading field, the gauge in
hPa), WHEEL_DISTANCE's distances stay float64. The commands going the other way
(HIL_ACTUATOR_CONTROLS.controls) are float32. Real drivers hand over float32 samples too, so the
in-process runner loses nothing real by this; what it gains is that an estimator's gating
decisions (a Mahalanobis test at a threshold) no longer flip between the two paths on a
1e-7 difference, which made EKF-mode metrics differ by up to 1.5% before.
"""

from __future__ import annotations

import math
import os
import struct

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.hw_hil import HIL_DIFF_PRESSURE, HIL_IMU_FIELDS, NAN21, SYSID_SITL, decode_record, us  # noqa: E402
from common.messages import EncoderMeasurement, ImuMeasurement, PressureMeasurement, UwbMeasurement  # noqa: E402

_F32X3 = struct.Struct("<3f")
_F32, _F32X2, _F32X6 = struct.Struct("<f"), struct.Struct("<2f"), struct.Struct("<6f")


def encode_record(rec) -> list:
    """The HIL message(s) for one sensor record."""
    t = us(rec.t_s)
    if isinstance(rec, ImuMeasurement):
        return [mavlink.MAVLink_hil_sensor_message(
            t, rec.accel_x_mps2, rec.accel_y_mps2, rec.accel_z_mps2, 0.0, 0.0, rec.yaw_rate_rps,
            math.cos(rec.yaw_rad), -math.sin(rec.yaw_rad), 0.0, 0.0, 0.0, 0.0, 0.0, HIL_IMU_FIELDS, 0)]
    if isinstance(rec, PressureMeasurement):
        return [mavlink.MAVLink_hil_sensor_message(t, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0, rec.dp_pa / 100.0,
                                                   0.0, 0.0, HIL_DIFF_PRESSURE, 0)]
    if isinstance(rec, UwbMeasurement):
        cov = list(NAN21)
        if math.isfinite(rec.sigma_m):
            cov[0] = rec.sigma_m ** 2
        out = [mavlink.MAVLink_vision_position_estimate_message(t, rec.x_m, rec.y_m, 0.0, 0.0, 0.0, 0.0, cov)]
        if math.isfinite(rec.vx_mps) and math.isfinite(rec.vy_mps):
            out.append(mavlink.MAVLink_vision_speed_estimate_message(t, rec.vx_mps, rec.vy_mps, 0.0,
                                                                     [float("nan")] * 9))
        return out
    if isinstance(rec, EncoderMeasurement):
        return [mavlink.MAVLink_wheel_distance_message(t, 2, [rec.omega1_rps, rec.omega2_rps] + [0.0] * 14)]
    raise TypeError(f"no HIL message for {type(rec).__name__}")


def _f32(*v: float) -> tuple[float, ...]:
    """Values as a float32 MAVLink field holds them (struct 'f' rounds to nearest, as pymavlink)."""
    return struct.unpack(f"<{len(v)}f", struct.pack(f"<{len(v)}f", *v))


# One record kind as the wire delivers it, t its time in whole microseconds (WireCodec.record).
def _imu(rec, t: float) -> ImuMeasurement:
    ax, ay, az, gz, c, ms = _F32X6.unpack(_F32X6.pack(
        rec.accel_x_mps2, rec.accel_y_mps2, rec.accel_z_mps2, rec.yaw_rate_rps,
        math.cos(rec.yaw_rad), -math.sin(rec.yaw_rad)))
    return ImuMeasurement(t, math.atan2(-ms, c), gz, ax, ay, az)


def _uwb(rec, t: float) -> UwbMeasurement:
    x, y = _F32X2.unpack(_F32X2.pack(rec.x_m, rec.y_m))
    sigma = math.sqrt(_F32.unpack(_F32.pack(rec.sigma_m ** 2))[0]) if math.isfinite(rec.sigma_m) \
        else float("nan")
    out = UwbMeasurement(t, x, y, sigma_m=sigma)
    if math.isfinite(rec.vx_mps) and math.isfinite(rec.vy_mps):
        out.vx_mps, out.vy_mps = _F32X2.unpack(_F32X2.pack(rec.vx_mps, rec.vy_mps))
    return out


def _encoder(rec, t: float) -> EncoderMeasurement:  # WHEEL_DISTANCE.distance is float64
    return EncoderMeasurement(t, float(rec.omega1_rps), float(rec.omega2_rps))


def _pressure(rec, t: float) -> PressureMeasurement:
    return PressureMeasurement(t, _F32.unpack(_F32.pack(rec.dp_pa / 100.0))[0] * 100.0)


_WIRE = {ImuMeasurement: _imu, UwbMeasurement: _uwb, EncoderMeasurement: _encoder,
         PressureMeasurement: _pressure}
_BY_TYPE = dict(_WIRE)  # and each subclass met, with its nearest base's function


def _learn(kind: type):
    """The function for a type not met before: its nearest base's along the MRO, kept."""
    for base in kind.__mro__:
        if base in _WIRE:
            _BY_TYPE[kind] = fn = _WIRE[base]
            return fn
    raise TypeError(f"no HIL message for {kind.__name__}")


class WireCodec:
    """Records and commands as they come out of the HIL link, without a link.

    ``records(recs)`` gives each record as a companion behind sitl_process decodes it
    (hw_hil.decode_record, a UWB speed message joined to its position record as in
    HilHardware._take); ``time`` is a tick's time, ``pose`` the initial pose as the first
    ODOMETRY gives it; ``commands`` the actuator commands as the simulator reads them.

    ``records`` rounds the fields directly (0.6-1.8 us a record) instead of packing and
    parsing each message with pymavlink (13-17 us a record, 36 us a tick at the default rates:
    13% of an EKF-mode run); ``roundtrip`` is that real codec, and
    tests/test_sitl_process.py checks the two agree bit for bit.
    """

    def __init__(self) -> None:
        self._tx = mavlink.MAVLink(None, srcSystem=SYSID_SITL, srcComponent=mavlink.MAV_COMP_ID_ALL)
        self._rx = mavlink.MAVLink(None)

    def roundtrip(self, rec):
        """One record through encode_record, pymavlink's pack and parse, and decode_record."""
        msgs = [self._rx.parse_buffer(m.pack(self._tx))[0] for m in encode_record(rec)]
        got = decode_record(msgs[0])
        if len(msgs) > 1:  # VISION_SPEED_ESTIMATE with the same usec
            got.vx_mps, got.vy_mps = msgs[1].x, msgs[1].y
        return got

    @staticmethod
    def record(rec):
        """One record as the wire delivers it (the same numbers as ``roundtrip``): its kind's
        function, found by type() in a dict (a subclass's once, along its MRO: 2.0 -> 1.2 us
        against the isinstance chain), the fields rounded with precompiled structs."""
        t = us(rec.t_s) / 1e6
        try:
            fn = _BY_TYPE[type(rec)]
        except KeyError:
            fn = _learn(type(rec))
        return fn(rec, t)

    def records(self, recs) -> list:
        """``record`` of each, the dispatch inline: one Python call a record, as when ``record``
        held the four bodies (the same cost a tick, 6.4 us for six records)."""
        try:
            return [_BY_TYPE[type(r)](r, us(r.t_s) / 1e6) for r in recs]
        except KeyError:  # a subclass not met before (recs a list, as SimWorld hands them)
            for r in recs:
                _learn(type(r))
            return self.records(recs)

    @staticmethod
    def time(t_s: float) -> float:
        """A time as the link carries it (whole microseconds): the plant's clock sums its steps
        (0.35000000000000003 s), the wire says 0.35 s, and an estimator's delayed horizon
        decides on the difference which records it fuses."""
        return us(t_s) / 1e6

    @staticmethod
    def pose(x_m: float, y_m: float, psi_rad: float) -> tuple[float, float, float]:
        """A pose as ODOMETRY carries it (float32 x, y; yaw as a float32 quaternion), decoded as
        hw_hil does: what a companion behind the link initialises its estimator from."""
        h = 0.5 * psi_rad
        x, y, w, z = _f32(x_m, y_m, math.cos(h), math.sin(h))
        return x, y, 2.0 * math.atan2(z, w)

    @staticmethod
    def commands(omega1_rps: float, omega2_rps: float, fan_rpm: float) -> tuple[float, float, float]:
        return _F32X3.unpack(_F32X3.pack(omega1_rps, omega2_rps, fan_rpm))
