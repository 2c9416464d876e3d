"""The shared base every package builds on: typed messages, the parameter registry, angle
helpers. It imports no other package of this project."""

from common import robot_params  # noqa: F401  (registers the robot's own description)
