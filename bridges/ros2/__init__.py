"""ROS 2 through rclpy: a ros2_control robot as the plant (``--plant ros2``), a simulated
robot serving the project's plant, and a telemetry sink (``--telemetry ros2``).

One module per role:

- :mod:`.env`: the loopback-only DDS environment (shipped Fast DDS / Cyclone DDS profiles,
  the domain id, a free domain for tests), the rclpy import with a clear refusal;
- :mod:`.config`: the link config (``[ros2]``: topics, joints, QoS, supervision);
- :mod:`.mapping`: pure joint <-> wheel and pose <-> Odometry maps (no rclpy);
- :mod:`.node`: one context / node / executor; QoS profiles and mismatch checks;
- :mod:`.link`: :class:`Ros2Link` (registry name ``ros2``);
- :mod:`.robot`: the simulated ros2_control robot (its own process);
- :mod:`.telemetry`: :class:`Ros2TelemetryPublisher` (Odometry, Path, DiagnosticArray);
- :mod:`.odometry`: the pose from the joint states by the project's estimator.

Nothing here imports rclpy at import time: a base install imports this package.
"""

from .config import Ros2Config, load as load_config
from .link import Ros2Link
from .telemetry import Ros2TelemetryPublisher

__all__ = ["Ros2Config", "Ros2Link", "Ros2TelemetryPublisher", "load_config"]
