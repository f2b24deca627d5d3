"""adf_vio: stereo visual-inertial odometry with moment-matching or EKF inference.

The core (``gaussian``, ``geometry``, ``vio``, ``io``, ``sim``, ``eval``) never imports
rclpy; ``adf_vio.ros`` is the only ROS adapter.
"""

import logging

__version__ = '0.1.0'
__all__ = ['__version__']

logging.getLogger(__name__).addHandler(logging.NullHandler())
