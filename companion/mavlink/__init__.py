"""The MAVLink 2 vehicle endpoint: the companion is the vehicle (there is no autopilot aboard).

vehicle.py owns the link and dispatches; modes.py, params_protocol.py, commands.py,
mission_protocol.py and telemetry.py each implement one MAVLink micro-service.
docs/mavlink.md says which identity and encodings are used and why.
"""
