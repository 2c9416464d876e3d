"""The companion computer aboard the wall-climbing robot. It never imports sitl.

Importing it registers its parameters and those of the packages it builds on."""

import estimator  # noqa: F401
import mission  # noqa: F401
from companion import params  # noqa: F401
