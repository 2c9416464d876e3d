"""State estimation aboard the robot: sensor records in, StateEstimate + Health out."""

from estimator import params  # noqa: F401  (registers the estimator's parameters)
from estimator.ekf import Estimator, UnicycleEKF, f_state, jacobian_f  # noqa: F401
