"""The aiding sources, one module each (as PX4 ekf2's aid_sources/): how each sensor's
records are turned into measurement updates of the filter (estimator/filter.py).

- uwb: UWB tag position (gated, reset on a rejection timeout) and optional tag velocity;
- imu: gyro rate and the IMU's own yaw;
- gravity: heading from the accelerometer's in-plane specific force;
- encoders: track speed from the sprocket encoders (slip prior and state);
- pressure: the chamber gauge (sideslip model's normal force, freeze detection).
"""
