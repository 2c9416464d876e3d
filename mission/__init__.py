"""Missions: items, plan files, the MAVLink mission protocol, and the reference trajectory a mission becomes."""
