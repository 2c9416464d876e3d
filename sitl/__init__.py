"""The simulated world and its tools: plant, sensors, runs, review, report.

Importing it registers the simulated world's parameters after the companion's."""

import companion  # noqa: F401
from sitl import params  # noqa: F401
