"""Typed records passed between the parts of the stack, units in the field names.

Data flows one way: sensors -> estimator -> controllers -> actuators, and
mission -> reference -> controllers. Every record carries the time it was sampled
(``t_s``, seconds on the one injected clock: sim time in SITL, monotonic aboard).
These are defined once here and logged as they are.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum


# --- sensors -> estimator --------------------------------------------------------------
@dataclass(slots=True)
class UwbMeasurement:
    """Position of the UWB tag in the wall frame (a LinkTrack TagFrame0 or NodeFrame2)."""
    t_s: float  # time the position is valid at (the device stamps it; it arrives later)
    x_m: float
    y_m: float
    vx_mps: float = float("nan")  # device velocity estimate, NaN if not given
    vy_mps: float = float("nan")
    sigma_m: float = float("nan")  # device-reported accuracy (eop), NaN if not given


@dataclass(slots=True)
class ImuMeasurement:
    t_s: float
    yaw_rad: float  # heading from the IMU's own fusion (psi convention of the wall frame)
    yaw_rate_rps: float  # gyro z, about the wall normal
    accel_x_mps2: float  # specific force in the body frame (x forward, y left, z out of the wall)
    accel_y_mps2: float
    accel_z_mps2: float


@dataclass(slots=True)
class EncoderMeasurement:
    t_s: float
    omega1_rps: float  # left sprocket
    omega2_rps: float  # right sprocket


@dataclass(slots=True)
class PressureMeasurement:
    t_s: float
    dp_pa: float  # ambient minus chamber pressure, > 0 when sucking


# --- estimator -> controllers ------------------------------------------------------------
class Health(IntEnum):
    OK = 0
    DEGRADED = 1  # predicting on a timed-out sensor, or many rejections
    FAILED = 2  # not usable for control


@dataclass(slots=True)
class StateEstimate:
    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    v_mps: float  # forward speed, body x
    psi_dot_rps: float
    health: Health = Health.OK
    pos_sigma_m: float = 0.0  # 1-sigma horizontal position uncertainty
    psi_sigma_rad: float = 0.0
    vy_mps: float = 0.0  # lateral speed, body y: a turning skid-steered robot slides sideways
    # what the estimator's model of the tracks does not explain (0 where it has none): the
    # tracks' slip beyond its prior (-) and the lateral speed beyond the skid turn's (m/s)
    slip_excess: float = 0.0
    vy_excess_mps: float = 0.0


# --- the simulator's truth (SITL only: a robot has none) --------------------------------------
@dataclass(slots=True)
class TrueState:
    """The true pose, twist and chamber pressure at one step: what the simulator knows and
    the companion is told over HIL (for truth-mode control and the metrics of a run)."""
    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    vx_mps: float  # body x
    vy_mps: float  # body y
    psi_dot_rps: float
    dp_pa: float


# --- mission -> controllers ----------------------------------------------------------------
@dataclass(slots=True)
class Reference:
    """The reference trajectory at one instant (Xr, Yr, psi_r, vr, psi_dot_r) and its rates."""
    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    v_mps: float
    psi_dot_rps: float
    a_mps2: float = 0.0  # vr_dot
    psi_ddot_rps2: float = 0.0


# --- controllers -> actuators ----------------------------------------------------------
@dataclass(slots=True)
class TrackCommand:
    t_s: float
    omega1_rps: float
    omega2_rps: float
    force1_n: float = float("nan")  # tractive force asked of each track (FLCT), NaN for PID
    force2_n: float = float("nan")
    saturated: bool = False  # a force beyond mu F_N or a speed beyond the motor limit


@dataclass(slots=True)
class FanCommand:
    t_s: float
    fan_rpm: float
    setpoint_pa: float
    dp_min_pa: float


@dataclass(slots=True)
class TrackingErrors:
    t_s: float
    ex_m: float
    ey_m: float
    epsi_rad: float
    gains: tuple[float, float, float] = field(default=(float("nan"),) * 3)  # Ky, Kpsi, Kp in use
