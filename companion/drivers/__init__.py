"""Drivers for the robot's real devices, behind the companion's hardware boundary.

Each driver turns a device's byte stream (or register map) into companion.messages records;
a real-robot Hardware implementation (companion/hardware.py) composes them. They never
import sitl/. Present: nlink (Nooploop LinkTrack UWB tag over serial).
"""
