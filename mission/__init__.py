"""Missions: items, plan files, the MAVLink mission protocol, and the reference trajectory a mission becomes."""

from mission import params  # noqa: F401  (registers the mission's parameters)
