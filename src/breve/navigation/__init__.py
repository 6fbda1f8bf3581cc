"""Navigation: sensors and the estimators a controller that flies on what it can know will read.

- :mod:`breve.navigation.sensors`: gyro (angle and rate random walk), star tracker (noise across
  and about the boresight, outages), joint encoders (resolution), relative position (noise
  growing with range, dropouts), with datasheet-class presets;
- :mod:`breve.navigation.attitude`: the multiplicative EKF for bus attitude and gyro bias, and
  the consistency statistics (NEES, its chi-square band, the innovations' whiteness bound);
- :mod:`breve.navigation.translation`: the Kalman filter of the CoM relative to the target, with
  the commanded thrust as input.

- :mod:`breve.navigation.delayed`: samples that arrive late (a sensor's latency), fused at the
  time they were taken by re-running the filter from there;
- :mod:`breve.navigation.navigator`: the filters flying along a mission (``navigation.enabled``),
  logging their errors against the truth, and the estimated state the controller and guidance
  fly on under ``navigation.control``.
"""

from breve.navigation.attitude import AttitudeMEKF, chi2_interval, lag1_bound, nees
from breve.navigation.sensors import Gyro, JointEncoders, RelativePosition, StarTracker
from breve.navigation.translation import RelativeKF

__all__ = ["AttitudeMEKF", "Gyro", "JointEncoders", "RelativeKF", "RelativePosition", "StarTracker",
           "chi2_interval", "lag1_bound", "nees"]
